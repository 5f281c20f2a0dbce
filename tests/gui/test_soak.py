"""Issue 14's soak, short: seeded random edits of every kind on the real window
(bench/soak.py's driver), then the drawing on screen against a fresh render, after
undoing everything against the first drawing, after redoing everything against the
final one. No exception, no Qt warning, every drawing within one 8-bit level."""

import gc
import importlib.util
import io
import sys
import time
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parents[2] / "bench" / "soak.py"


@pytest.fixture(scope="module")
def soak():
    spec = importlib.util.spec_from_file_location("bench_soak", BENCH)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # (dataclasses look their module up)
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


# small windows; the resizes range over sizes where the preview of a 0.25 MP photo
# is the full-size render and where it is smaller (the full render starts and stops)
OPTIONS = dict(window_size=(760, 560), sizes=((700, 1100), (500, 760)), settle_s=60)


@pytest.mark.parametrize("seed, megapixels", [(1, 0.8), (2, 0.8), (3, 0.25)])
def test_random_edits_end_exact_and_undo_never_lies(soak, qapp, tmp_path, seed, megapixels):
    summary = soak.run(seed, edits=30, megapixels=megapixels, folder=tmp_path, **OPTIONS)
    assert summary.exceptions == []
    assert summary.warnings == []
    assert summary.problems == []
    assert {"open", "final", "undo", "redo"} <= set(summary.diffs)
    assert all(d <= 1 for d in summary.diffs.values()), summary.diffs
    assert sum(summary.kinds.values()) == 30


def test_random_edits_stay_exact_with_the_oldest_steps_let_go(soak, qapp, tmp_path):
    """The same soak with an undo memory limit of 1 MB: the oldest steps go all the
    time, the steps kept undo and redo exactly, and undo-all stops at the oldest."""
    summary = soak.run(5, edits=40, megapixels=0.8, folder=tmp_path, undo_limit_mb=1, **OPTIONS)
    assert summary.exceptions == [] and summary.warnings == [] and summary.problems == []
    assert {"open", "final", "undo", "redo"} <= set(summary.diffs)
    assert all(d <= 1 for d in summary.diffs.values()), summary.diffs
    assert summary.dropped > 0


def test_the_checks_catch_an_undo_that_lies(soak, qapp, tmp_path, monkeypatch):
    """The soak fails when undo leaves paint behind (a stroke's patch that restores
    nothing), so a clean summary means something."""
    from pencilstudio.core.brush import Patch

    monkeypatch.setattr(Patch, "swap", lambda self: self.box)
    summary = soak.run(
        4,
        edits=24,
        megapixels=0.8,
        folder=tmp_path,
        **OPTIONS,
    )
    assert summary.kinds.get("rho stroke", 0) + summary.kinds.get("object paint", 0) > 0
    assert not summary.ok
    assert summary.diffs["undo"] > 1 or summary.problems


def _busy_on_the_gui_thread(seconds):
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        sum(range(1000))


def test_the_stall_sampler_names_what_the_gui_thread_did(soak):
    """--sample-stalls: the samples of a stall are kept, and its table names the
    function the GUI thread was in."""
    sampler = soak.StallSampler(threshold_ms=80)
    sampler.start()
    try:
        start = time.perf_counter()
        _busy_on_the_gui_thread(0.15)
        gc.collect()  # (a pass holds the GIL: the table names it)
        _busy_on_the_gui_thread(0.15)
        end = time.perf_counter()
        sampler.stall(start, end, (end - start) * 1000, "busy")
        sampler.stall(end, end + 0.01, 10.0, "short")  # under the threshold: not kept
    finally:
        sampler.stop()
    assert [s["kind"] for s in sampler.kept] == ["busy"]
    summary = sampler.summary(sampler.kept[0])
    assert summary["n"] >= 2
    assert "_busy_on_the_gui_thread" in summary["leaf"].most_common(1)[0][0]
    out = io.StringIO()
    sampler.report(out)
    assert "busy" in out.getvalue() and "GUI thread on a core" in out.getvalue()
    assert 2 in [gen for gen, _, _ in summary["gc"]]
    assert "gc pass of generation 2" in out.getvalue()
    # every thread's CPU through the stall: the GUI thread's busy loop most of it
    name, (run, _) = summary["around"][0]
    assert name.startswith("GUI/") and run > 0.2e9


def _parked(event, levels=2):
    """A thread's frames, at a known place: waiting on ``event``."""
    if levels:
        return _parked(event, levels - 1)
    return event.wait()  # (the line the sampler names)


def _parked_thread():
    import threading

    event, ready = threading.Event(), threading.Event()
    thread = threading.Thread(target=lambda: (ready.set(), _parked(event)), name="parked")
    thread.start()
    ready.wait()
    return thread, event


def test_stacks_reads_every_threads_frames_innermost_first(soak):
    """Every thread's frames, read by one dump: the parked thread's innermost frames
    of this file are _parked, three deep, at the line of its wait, under its
    target; the calling thread's innermost frame is stacks itself."""
    import inspect
    import threading

    thread, event = _parked_thread()
    try:
        found = soak.stacks()
    finally:
        event.set()
        thread.join()
    frames = soak.StallSampler._frames(found[thread.ident])
    mine = [(line, name) for path, line, name in frames if path == __file__]
    source, first = inspect.getsourcelines(_parked)
    wait = first + next(i for i, text in enumerate(source) if "event.wait()" in text)
    assert mine[:3] == [(wait, "_parked")] + [(wait - 1, "_parked")] * 2
    assert mine[3][1] == "<lambda>"
    assert frames[-1][2] == "_bootstrap"  # (outermost last)
    assert soak.StallSampler._frames(found[threading.get_ident()])[0][2] == "stacks"


def test_the_stall_sampler_names_what_the_other_threads_did(soak):
    """--sample-stalls: each sample of a stall holds the other threads' stacks (a
    parked thread's, where it waits), never the sampler's own; the report says how
    long the sampler's reads of the stacks took."""
    thread, event = _parked_thread()
    sampler = soak.StallSampler(threshold_ms=80)
    sampler.start()
    try:
        start = time.perf_counter()
        _busy_on_the_gui_thread(0.15)
        end = time.perf_counter()
        sampler.stall(start, end, (end - start) * 1000, "busy")
    finally:
        sampler.stop()
        event.set()
        thread.join()
    samples = sampler.kept[0]["samples"]
    assert len(samples) >= 2
    for _, gui, others, _, _ in samples:
        assert sampler._thread.ident not in others
        parked = [n for path, _, n in sampler._frames(others[thread.ident]) if path == __file__]
        assert parked[0] == "_parked"
        assert "test_the_stall_sampler_names_what_the_other_threads_did" in {
            name for _, _, name in sampler._frames(gui)
        }
    out = io.StringIO()
    sampler.report(out)
    assert f"its reads of the stacks (their dump holds the GIL): {len(sampler.took)}, median" in (
        out.getvalue()
    )


def test_the_stall_meter_counts_the_stalls_over_30_and_50_ms(soak, qapp):
    """Besides the five longest, the meter counts every stall past 30 and 50 ms."""
    meter = soak.StallMeter()
    for late_ms in (45, 65, 5, 120):
        meter._last = time.perf_counter() - (late_ms + soak.TICK_MS) / 1000
        meter._tick()
    assert meter.over == {30: 3, 50: 2}
    assert [kind for _, kind in meter.stalls] == ["start", "start"]
