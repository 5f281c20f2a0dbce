"""The render worker, driven step by step on the test's thread."""

import os
import sys
import threading

import numpy as np
import pytest

from pencilstudio.core.params import Params
from pencilstudio.core.pipeline import Pipeline, Sources
from pencilstudio.gui.worker import RenderRequest, RenderThread, rho_overlay, to_bgrx


@pytest.fixture
def worker(qapp):
    thread = RenderThread("test", cache_bytes=256 << 20)
    frames, failures = [], []
    thread.frameReady.connect(frames.append)
    thread.failed.connect(failures.append)
    thread.frames, thread.failures = frames, failures
    return thread


IMAGE = np.random.default_rng(3).random((64, 80, 3), dtype=np.float32)


def request(generation, paint, revision, box):
    s = Sources(
        IMAGE,
        None,
        None,
        paint,
        keys={"image": "img", "texture": None, "labels": None, "rho_paint": revision},
    )
    return RenderRequest(generation, s, Params(texture="none"), "drawing", box)


def test_only_the_latest_request_is_rendered_and_boxes_fold(worker):
    paint = np.zeros((64, 80, 2), np.float32)
    worker.submit(request(1, paint, 1, None))
    assert worker.step()
    assert [f.generation for f in worker.frames] == [1]
    paint[10:20, 10:20] = (0.0, 1.0)
    worker.submit(request(2, paint, 2, (10, 20, 10, 20)))
    paint[40:50, 60:70] = (0.0, 1.0)
    worker.submit(request(3, paint, 3, (40, 50, 60, 70)))
    assert worker.step()
    frame = worker.frames[-1]
    assert [f.generation for f in worker.frames] == [1, 3]
    assert frame.box == (10, 50, 10, 70)
    assert set(frame.computed) == {"rho", "strength", "outline", "drawing"}
    assert frame.layers["rho"][15, 15] == 0 and frame.layers["rho"][45, 65] == 0


def test_a_cancelled_run_leaves_its_region_to_the_next(worker):
    paint = np.zeros((64, 80, 2), np.float32)
    worker.submit(request(1, paint, 1, None))
    worker.step()
    paint[10:20, 10:20] = (0.0, 1.0)
    worker.submit(request(2, paint, 2, (10, 20, 10, 20)))
    stages = []

    def cancel_after_the_first(progress):  # (a newer request is coming)
        stages.append(progress[2])
        if len(stages) == 1:
            worker.cancel()

    worker.progressed.connect(cancel_after_the_first)
    worker.step()
    worker.progressed.disconnect(cancel_after_the_first)
    assert len(stages) == 1  # it stopped at the next stage boundary
    assert [f.generation for f in worker.frames] == [1]  # generation 2 was dropped
    paint[40:50, 60:70] = (0.0, 1.0)
    worker.submit(request(3, paint, 3, (40, 50, 60, 70)))
    worker.step()
    frame = worker.frames[-1]
    assert frame.generation == 3 and frame.box == (10, 50, 10, 70)
    assert frame.layers["rho"][15, 15] == 0


def test_changed_params_render_everything(worker):
    from pencilstudio.core.pipeline import Pipeline

    paint = np.zeros((64, 80, 2), np.float32)
    worker.submit(request(1, paint, 1, None))
    worker.step()
    paint[30:40, 30:40] = (0.0, 1.0)
    r = request(2, paint, 2, (30, 40, 30, 40))
    params = Params(texture="none", gamma=3.0)
    worker.submit(RenderRequest(2, r.sources, params, "drawing", r.box))
    worker.step()
    frame = worker.frames[-1]
    assert frame.box is None  # not a box update: the whole image was converted
    assert "drawing" in frame.computed
    fresh = Pipeline(cache_bytes=0).run(r.sources, params)
    for name in ("drawing", "rho"):
        np.testing.assert_array_equal(frame.layers[name], fresh[name])
    np.testing.assert_array_equal(frame.image, to_bgrx(fresh["drawing"]))


def test_a_borrowed_pipeline_waits_for_the_running_render_and_goes_first(worker, qtbot):
    import threading

    rendering, release_render = threading.Event(), threading.Event()
    borrowed, release_job = threading.Event(), threading.Event()
    order = []
    real_run = worker.pipeline.run

    def held_run(*args, **kwargs):
        order.append("render")
        if not rendering.is_set():
            rendering.set()
            release_render.wait(10)
        return real_run(*args, **kwargs)

    def job():
        with worker.borrow() as pipeline:
            assert pipeline is worker.pipeline
            order.append("job")
            borrowed.set()
            release_job.wait(10)

    worker.pipeline.run = held_run
    settled = []
    worker.settled.connect(settled.append)
    worker.start()
    other = threading.Thread(target=job)
    try:
        worker.submit(request(1, None, None, None))
        assert rendering.wait(10)
        other.start()
        qtbot.waitUntil(lambda: worker.waiting_jobs == 1)  # it waits for the render
        worker.submit(request(2, None, None, None))  # and this one waits for it
        release_render.set()
        assert borrowed.wait(10)
        qtbot.waitUntil(lambda: settled == [1])  # (cancelled by the newer request)
        assert worker.running_generation is None and order == ["render", "job"]
        release_job.set()
        other.join(10)
        qtbot.waitUntil(lambda: len(worker.frames) == 1)
        assert [f.generation for f in worker.frames] == [2]
        assert order == ["render", "job", "render"]
    finally:
        release_render.set()
        release_job.set()
        worker.stop()


def test_a_failed_render_is_one_plain_line_and_its_details_go_to_the_log(worker, caplog, data_dir):
    def broken(*args, **kwargs):
        raise RuntimeError("boom")

    worker.pipeline.run = broken
    worker.submit(request(1, None, None, None))
    worker.step()
    log = data_dir / "logs" / "pencilstudio.log"
    reason = f"an error inside PencilStudio (the details are in {log})"
    assert worker.failures == [("test", 1, reason)]
    assert worker.frames == []
    assert "boom" in caplog.text
    assert "RuntimeError: boom" in log.read_text() and "px at this size" in log.read_text()


def test_a_snapshot_is_made_into_sources_on_the_worker_and_a_stroke_is_its_box(worker, qapp):
    """A request of the editor carries a snapshot: the worker's feed makes its
    arrays and says the box the paint changed in (the tiles a stroke touched),
    and a failure there is a failed render like any other."""
    from pencilstudio.core.brush import Brush, Stroke
    from pencilstudio.gui.document import Document

    doc = Document(Params(texture="none"))
    doc.set_photo(IMAGE)

    def state_request(generation):
        return RenderRequest(generation, None, doc.params, state=doc.snapshot())

    worker.submit(state_request(1))
    worker.step()
    stroke = Stroke(doc.ensure_paint(), Brush(radius=6, target=0.0))
    doc.paint_edited(stroke.to((20, 20)))
    worker.submit(state_request(2))
    worker.step()
    frame = worker.frames[-1]
    assert frame.generation == 2 and frame.box == (0, 64, 0, 80)  # (the tile: 128 px)
    assert frame.layers["rho"][20, 20] == 0.0 and "rho" in frame.computed
    fresh = Pipeline().run(doc.sources(), doc.params)
    np.testing.assert_array_equal(frame.layers["drawing"], fresh["drawing"])

    def broken(*args):
        raise RuntimeError("boom")

    worker.feed.sources = broken
    worker.submit(state_request(3))
    worker.step()
    assert [f[:2] for f in worker.failures] == [("test", 3)]


def test_stop_ends_a_running_thread(worker, qtbot):
    worker.start()
    worker.submit(request(1, None, None, None))
    qtbot.waitUntil(lambda: len(worker.frames) == 1, timeout=5000)
    worker.stop()
    assert not worker.isRunning()


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a nice value per thread")
def test_renders_run_below_the_gui_threads_priority(worker, qtbot):
    from pencilstudio.gui.jobs import BACKGROUND_NICE

    def nice():
        return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())

    gui = nice()
    if gui + BACKGROUND_NICE > 19:
        pytest.skip("the test runs at the lowest priority already")
    seen, real_run = [], worker.pipeline.run

    def run(*args, **kwargs):
        seen.append(nice())
        return real_run(*args, **kwargs)

    worker.pipeline.run = run
    worker.start()
    try:
        worker.submit(request(1, None, None, None))
        qtbot.waitUntil(lambda: len(worker.frames) == 1, timeout=5000)
    finally:
        worker.stop()
    assert seen == [gui + BACKGROUND_NICE] and nice() == gui


def test_display_conversions():
    rgb = np.array([[[1.0, 0.5, 0.0]]], np.float32)
    assert to_bgrx(rgb)[0, 0, :3].tolist() == [0, 128, 255]
    rho = np.array([[0.0, 1.0, 1.0, 0.0]], np.float32)
    assert rho_overlay(None, None, (2, 2)).sum() == 0
    automatic = rho_overlay(rho, None, (1, 4))
    assert automatic[0, 0, 3] == 128 and automatic[0, 1].tolist() == [0, 0, 0, 0]
    # painted: toward 1 over 1, toward 0 over 1, toward 0 over the automatic 0; and not
    paint = np.array([[[1.0, 1.0], [0.0, 1.0], [0.0, 1.0], [0.0, 0.0]]], np.float32)
    painted = rho_overlay(np.array([[1.0, 0.0, 0.0, 0.0]], np.float32), paint, (1, 4))
    assert painted[..., 3].tolist() == [[255, 255, 255, 128]]
    assert painted[0, 0, :3].tolist() == [255, 70, 40]  # BGR: blue
    assert painted[0, 1, :3].tolist() == [32, 96, 255] == painted[0, 2, :3].tolist()  # orange


def test_cancel_stops_a_render_not_yet_started_and_not_the_next_one_asked(worker):
    paint = np.zeros((64, 80, 2), np.float32)
    worker.submit(request(1, paint, 1, None))
    worker.cancel()  # (before the worker took it up)
    assert worker.step()
    assert worker.frames == [] and worker.failures == []
    worker.submit(request(2, paint, 1, None))
    worker.step()
    assert [f.generation for f in worker.frames] == [2]


def test_cancel_stops_the_running_render_and_keeps_its_region(worker):
    paint = np.zeros((64, 80, 2), np.float32)
    worker.submit(request(1, paint, 1, None))
    worker.step()
    paint[10:20, 10:20] = (0.0, 1.0)
    worker.submit(request(2, paint, 2, (10, 20, 10, 20)))
    original = worker.pipeline.run

    def run_and_cancel(*args, **kwargs):
        worker.cancel()
        return original(*args, **kwargs)

    worker.pipeline.run = run_and_cancel
    worker.step()
    assert [f.generation for f in worker.frames] == [1]
    worker.pipeline.run = original
    worker.submit(request(3, paint, 3, (30, 31, 30, 31)))
    worker.step()
    assert worker.frames[-1].generation == 3 and worker.frames[-1].box == (10, 31, 10, 31)


def test_coarse_tiles_are_rendered_in_parts_to_the_bits_of_the_whole_drawing_shrunk(
    qapp, monkeypatch
):
    """A tile of level 2 (1024 px a side) is rendered in boxes of 512 px, one at a
    time, shrunk into its images: with rho paint and an object, the view, the overlay, the tint
    and the photo are those of the whole drawing shrunk 4 times, also where a side
    at the photo's edge is no multiple of 4 (that side is left uncut)."""
    import cv2
    from skimage import data

    from pencilstudio import engine
    from pencilstudio.core.brush import Brush, Stroke
    from pencilstudio.core.objects import SceneObject
    from pencilstudio.core.pipeline import LAYERS
    from pencilstudio.core.tiles import Layer
    from pencilstudio.gui import preview
    from pencilstudio.gui import worker as worker_module
    from pencilstudio.gui.board import keys_in, tile_box
    from pencilstudio.gui.document import Document
    from pencilstudio.gui.worker import PART, TileThread, parts, shrunk

    h, w = 1624, 2651  # (the last row and column of tiles: 600 and 603 px)
    image = cv2.resize(data.coffee(), (w, h), interpolation=cv2.INTER_CUBIC)
    doc = Document(Params())
    doc.set_photo(image)
    doc.paint_edited(Stroke(doc.ensure_paint(), Brush(radius=300, target=0.0)).to((1000, 600)))
    mask = Layer((h, w), bool)
    mask.write((200, 1250, 700, 1900), np.ones((1050, 1200), bool))
    colour = (200, 30, 30)
    doc.set_objects([SceneObject("a", colour, True, mask)])
    keys = tuple(keys_in((h, w), (0, h, 0, w), 2))
    assert sorted(len(parts(tile_box((h, w), k), 2)) for k in keys) == [2, 2, 4, 4, 4, 4]

    asked, busy, most = [], [], []
    region = engine.Drawing.region

    def watched(self, box, *a, **k):  # (and how many parts are in flight at once)
        asked.append(box)
        busy.append(box)
        most.append(len(busy))
        try:
            return region(self, box, *a, **k)
        finally:
            busy.remove(box)

    monkeypatch.setattr(engine.Drawing, "region", watched)
    monkeypatch.setattr(worker_module, "thread_budget", lambda cap: cap)  # (as on 2 cores)
    thread = TileThread("test", cache_bytes=256 << 20)
    frames = []
    thread.frameReady.connect(frames.append)
    thread.submit(RenderRequest(1, None, doc.params, state=doc.snapshot(), tiles=keys))
    thread.step()
    assert [f.key for f in frames] == list(keys)
    assert max(b[1] - b[0] for b in asked) == PART and max(b[3] - b[2] for b in asked) == 603
    assert max(most) == 1  # (one part at a time: its pointwise stages take every core)
    state = doc.snapshot()
    fresh = engine.render(state.sources, state.params, LAYERS)
    drawing, paint = to_bgrx(fresh["drawing"]), state.sources.rho_paint
    labels = state.tile_sources.labels
    for frame in frames:
        y0, y1, x0, x1 = box = frame.box
        crop = (slice(y0, y1), slice(x0, x1))
        want = {
            "image": drawing[crop],
            "overlay": rho_overlay(fresh["rho"][crop], paint[crop], (y1 - y0, x1 - x0)),
            "tint": preview.tint_box(labels, [colour], box),
            "before": to_bgrx(image[crop] / np.float32(255)),
        }
        for name, full in want.items():
            expected = shrunk(np.ascontiguousarray(full), 2)
            np.testing.assert_array_equal(getattr(frame, name), expected, err_msg=f"{box} {name}")


def test_the_tiles_of_a_view_go_two_at_once_after_a_states_first(qapp, monkeypatch):
    """A state's first tile is rendered alone (its global stages use every core),
    then the others two at once, on the worker's thread and a helper; the worker's
    thread passes the frames on in the request's order, each the whole drawing's."""
    from skimage import data

    from pencilstudio import engine
    from pencilstudio.core.pipeline import LAYERS
    from pencilstudio.gui import worker as worker_module
    from pencilstudio.gui.board import keys_in
    from pencilstudio.gui.document import Document
    from pencilstudio.gui.worker import TileThread

    monkeypatch.setattr(worker_module, "thread_budget", lambda cap: cap, raising=False)  # 2 cores
    doc = Document(Params())
    doc.set_photo(data.astronaut()[:600, :700])
    keys = tuple(keys_in(doc.shape, (0, 600, 0, 700), 0))
    lock, busy, began = threading.Lock(), set(), []
    both = threading.Event()  # two boxes were in flight at once
    region = engine.Drawing.region

    def watched(drawing, box, *args, **kwargs):
        with lock:
            began.append((box, set(busy), threading.get_ident()))
            busy.add(box)
            if len(busy) == 2:
                both.set()
        try:
            if len(began) > 1:
                both.wait(10)  # (held until another box is in flight: none comes, before)
            return region(drawing, box, *args, **kwargs)
        finally:
            with lock:
                busy.discard(box)

    monkeypatch.setattr(engine.Drawing, "region", watched)
    thread = TileThread("test", cache_bytes=256 << 20)
    frames = []
    thread.frameReady.connect(lambda frame: frames.append((frame, threading.get_ident())))
    thread.submit(RenderRequest(1, None, doc.params, state=doc.snapshot(), tiles=keys))
    thread.step()
    thread.stop()
    assert both.is_set()
    assert began[0][1] == set() and began[1][1] == set()  # the first alone, then the next
    assert len({ident for _, _, ident in began}) == 2
    assert [f.key for f, _ in frames] == list(keys)
    assert {ident for _, ident in frames} == {threading.get_ident()}
    state = doc.snapshot()
    drawing = to_bgrx(engine.render(state.sources, state.params, LAYERS)["drawing"])
    for frame, _ in frames:
        y0, y1, x0, x1 = frame.box
        np.testing.assert_array_equal(frame.image, drawing[y0:y1, x0:x1], err_msg=str(frame.box))


@pytest.mark.parametrize("pace", [0.0, 3600.0])
def test_a_views_tiles_after_its_first_are_passed_on_together_as_the_pace_passes(
    qapp, monkeypatch, pace
):
    """Each frame passed on costs the GUI thread a paint: a view's first tile goes at
    once, the others together once FRAME_PACE_S has passed since frames last went,
    the last at once; in order, each with its progress. (A pace of 0: each as made.)"""
    from skimage import data

    from pencilstudio import engine
    from pencilstudio.gui import worker as worker_module
    from pencilstudio.gui.board import keys_in
    from pencilstudio.gui.document import Document
    from pencilstudio.gui.worker import TileThread

    monkeypatch.setattr(worker_module, "FRAME_PACE_S", pace)
    monkeypatch.setattr(worker_module, "thread_budget", lambda cap: 1)  # (one at a time)
    doc = Document(Params())
    doc.set_photo(data.astronaut()[:600, :700])
    keys = tuple(keys_in(doc.shape, (0, 600, 0, 700), 0))
    made = []
    region = engine.Drawing.region

    def counted(drawing, box, *args, **kwargs):
        out = region(drawing, box, *args, **kwargs)
        made.append(box)
        return out

    monkeypatch.setattr(engine.Drawing, "region", counted)
    thread = TileThread("test", cache_bytes=256 << 20)
    passed, progress = [], []
    thread.frameReady.connect(lambda frame: passed.append((frame.key, len(made))))
    thread.progressed.connect(lambda info: progress.append(info[3:]))
    thread.submit(RenderRequest(1, None, doc.params, state=doc.snapshot(), tiles=keys))
    thread.step()
    thread.stop()
    n = len(keys)
    assert n >= 4
    assert [key for key, _ in passed] == list(keys)
    assert progress == [(k, n) for k in range(1, n + 1)]
    if pace:  # the first as made, the rest with the last
        assert [count for _, count in passed] == [1] + [n] * (n - 1)
    else:
        assert [count for _, count in passed] == list(range(1, n + 1))
