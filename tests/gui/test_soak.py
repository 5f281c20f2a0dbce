"""Issue 14's soak, short: seeded random edits of every kind on the real window
(bench/soak.py's driver), then the drawing on screen against a fresh render, after
undoing everything against the first drawing, after redoing everything against the
final one. No exception, no Qt warning, every drawing within one 8-bit level."""

import importlib.util
import sys
from pathlib import Path

import cv2
import pytest
from skimage import data

BENCH = Path(__file__).resolve().parents[2] / "bench" / "soak.py"


@pytest.fixture(scope="module")
def soak():
    spec = importlib.util.spec_from_file_location("bench_soak", BENCH)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # (dataclasses look their module up)
    spec.loader.exec_module(module)
    yield module
    sys.modules.pop(spec.name, None)


# a small photo in a small window, the preview always smaller than the photo: the
# full-size render has its own channel (see the xfail test below for why "always")
OPTIONS = dict(window_size=(760, 560), sizes=((700, 1100), (500, 760)), settle_s=60)
@pytest.mark.parametrize("seed", [1, 2])
def test_random_edits_end_exact_and_undo_never_lies(soak, qapp, tmp_path, seed):
    summary = soak.run(
        seed,
        edits=30,
        megapixels=0.8,
        folder=tmp_path,
        **OPTIONS,
    )
    assert summary.exceptions == []
    assert summary.warnings == []
    assert summary.problems == []
    assert {"open", "final", "undo", "redo"} <= set(summary.diffs)
    assert all(d <= 1 for d in summary.diffs.values()), summary.diffs
    assert sum(summary.kinds.values()) == 30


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


@pytest.mark.xfail(
    strict=True,
    reason="found by the soak; gui/renderer.py (budget's) set_view_size schedules no "
    "full-size render when a resize makes the preview smaller than the photo",
)
def test_a_window_shrunk_below_the_photo_gets_its_full_size_drawing(
    make_window, qtbot, ui, tmp_path
):
    photo = tmp_path / "coffee.png"
    cv2.imwrite(str(photo), cv2.resize(data.coffee()[..., ::-1], (600, 450)))
    w = make_window((1600, 1000))
    ui.wait_frames(qtbot, w, lambda: w.open_photo(photo))
    assert w.renderer.preview_is_full  # 600 x 450 in a large canvas
    w.resize(800, 560)  # now the preview is smaller than the photo ...
    qtbot.waitUntil(lambda: not w.renderer.preview_is_full, timeout=5000)
    r, shown = w.renderer, w.canvas._after
    # ... and the full-size drawing must come, for zooms past the preview's scale
    qtbot.waitUntil(
        lambda: "full" in shown and shown["full"].generation == r.generation, timeout=5000
    )
