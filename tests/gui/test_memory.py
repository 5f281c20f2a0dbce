"""The render caches' budgets follow what they render (the preview, the view) and
the machine, and are emptied when another photo opens."""

import numpy as np
import pytest
from PySide6.QtCore import QPointF

from pencilstudio.gui import memory
from pencilstudio.gui.memory import cache_budget, preview_budget, tile_budget

GB = 1 << 30


def test_the_budget_is_a_number_of_colour_layers_of_the_photo():
    four, twelve = (1728, 2304), (3000, 4000)
    assert cache_budget(four, layers=8, share=0.25, ram=64 * GB) == 8 * 1728 * 2304 * 12
    assert cache_budget(twelve, layers=8, share=0.25, ram=64 * GB) == 8 * 12_000_000 * 12
    # proportional to the pixels, and to the layers
    assert cache_budget(twelve, layers=8, share=1, ram=64 * GB) == 2 * cache_budget(
        (3000, 2000), layers=8, share=1, ram=64 * GB
    )
    assert cache_budget(four, layers=3, share=1, ram=64 * GB) == 3 * 1728 * 2304 * 12


def test_the_tile_budget_follows_the_view_not_the_photo():
    view = (1000, 1600)
    layers = memory.TILE_LAYERS * 1000 * 1600 * 12
    assert tile_budget(view, (3000, 4000), ram=64 * GB) == layers
    assert tile_budget(view, (8000, 12_000, 3), ram=64 * GB) == layers  # 96 MP: the same
    assert tile_budget(view, (600, 800), ram=64 * GB) == memory.TILE_LAYERS * 600 * 800 * 12


def test_the_budget_never_takes_more_than_its_share_of_the_memory():
    huge = (20_000, 20_000)
    assert cache_budget(huge, layers=8, share=0.25, ram=8 * GB) == 2 * GB
    assert tile_budget(huge, huge, ram=4 * GB) == int(memory.SHARE * 4 * GB)
    assert preview_budget(huge, ram=4 * GB) == int(memory.SHARE * 4 * GB)
    # the machine's own memory when none is given
    assert cache_budget(huge, layers=8, share=0.5) == memory.physical_memory() // 2


def test_bad_budgets_say_why():
    with pytest.raises(ValueError, match="share must lie in"):
        cache_budget((10, 10), layers=1, share=0)
    with pytest.raises(ValueError, match="layers must not be negative"):
        cache_budget((10, 10), layers=-1, share=0.5)


def test_physical_memory_is_the_machines(monkeypatch):
    pages = {"SC_PHYS_PAGES": 1000, "SC_PAGE_SIZE": 4096}
    monkeypatch.setattr(memory.os, "sysconf", lambda name: pages[name])
    assert memory.physical_memory() == 4096 * 1000

    def unknown(name):
        raise ValueError(name)

    monkeypatch.setattr(memory.os, "sysconf", unknown)
    assert memory.physical_memory() == memory.DEFAULT_RAM


def held_within_budgets(window) -> bool:
    """Whether both render caches and the board of tiles hold no more than their
    budgets (and hold something: they are in use)."""
    r = window.renderer
    pipelines = [r.threads[c].pipeline for c in ("preview", "full")]
    return all(0 < p.cached_bytes <= p.cache_bytes for p in pipelines) and (
        r.board.nbytes <= r.board.budget
    )


def test_the_caches_are_budgeted_for_the_photo_and_emptied_for_the_next(
    window, qtbot, ui, photo, small_photo
):
    ui.wait_frames(qtbot, window, lambda: window.open_photo(photo))
    ui.wait_frames(qtbot, window, window.canvas.actual_size, edit=False)  # (tiles)
    r = window.renderer
    full, preview = r.threads["full"].pipeline, r.threads["preview"].pipeline
    view = (window.canvas.height(), window.canvas.width())
    assert full.cache_bytes == tile_budget(view, window.document.image.shape)
    assert preview.cache_bytes == preview_budget(r.shape)
    assert held_within_budgets(window)

    ui.wait_frames(qtbot, window, lambda: window.open_photo(small_photo))
    assert r.preview_is_full
    assert full.cache_bytes == tile_budget(view, (240, 240)) < 240 * 240 * 12 * 30
    assert preview.cache_bytes == preview_budget((240, 240))
    # what the caches hold fits the small photo's budgets: less than one colour layer of
    # the first photo's preview, so nothing of it is left
    assert preview.cached_bytes <= preview.cache_bytes < r.board.budget
    assert full.cached_bytes <= full.cache_bytes


def test_memory_stays_within_the_budgets_through_edits_zoomed_in(opened, qtbot, ui):
    """At 100 %, slider edits, strokes and pans: after each, the caches and the
    board of tiles hold no more than their budgets, and the view is whole."""
    w, canvas = opened, opened.canvas
    ui.look_at(qtbot, w, 300, 250)
    w.brush.update(size=80, hardness=0.5, opacity=0.6)
    w.set_tool("min")
    edits = [
        lambda: w.tone.kappa.setValue(0.3),
        lambda: ui.drag(canvas, [canvas.to_widget(QPointF(x, 260)) for x in (200, 320, 420)]),
        lambda: w.outline.gamma.setValue(1.4),
        lambda: canvas.pan(-500, -400),  # (tiles not seen yet)
        lambda: w.tone.kappa.setValue(0.1),
        lambda: canvas.pan(500, 400),  # (back)
    ]
    for edit in edits:
        ui.wait_frames(qtbot, w, edit, edit=False)
        assert held_within_budgets(w)
        assert canvas.shown_tiles()  # (at 100 %, the drawing from the tiles)


def test_past_100_percent_and_at_fit_the_tile_cache_keeps_no_tiles_stages(
    make_window, qtbot, ui, photo
):
    """A view of level 1 covers four times its pixels at full resolution: its tiles'
    stages would overflow the tile cache before the next edit could reuse them, so
    from 100 % to Fit the cache lets go of them and keeps the global stages of the
    drawing shown only (an edit there replaces them; a kappa edit's read keeps the
    8-bit photo's codes too); back at 100 % it keeps the tiles' stages again."""
    window = make_window(size=(700, 500))
    ui.wait_frames(qtbot, window, lambda: window.open_photo(photo))
    canvas, full = window.canvas, window.renderer.threads["full"].pipeline
    gamma = window.outline.gamma
    ui.look_at(qtbot, window, 600, 450)
    ui.wait_frames(qtbot, window, lambda: gamma.setValue(1.4))
    at_100 = full.cached_bytes
    ui.wait_frames(qtbot, window, canvas.fit, edit=False)
    qtbot.waitUntil(lambda: full.cached_bytes < at_100)  # (once the worker is free)
    globals_only = full.cached_bytes
    ui.wait_frames(qtbot, window, lambda: canvas.set_zoom(0.45), edit=False)
    assert {t.key[0] for t in canvas.shown_tiles()} == {1}
    ui.wait_frames(qtbot, window, lambda: gamma.setValue(1.6))
    assert {t.key[0] for t in canvas.shown_tiles()} == {1}
    assert full.cached_bytes == globals_only  # (gamma changes no global stage)
    ui.wait_frames(qtbot, window, lambda: window.tone.kappa.setValue(0.3))
    codes = 2 * window.document.shape[0] * window.document.shape[1]  # (its first kappa edit's)
    assert full.cached_bytes == globals_only + codes  # (the exponent of kappa 0.3, not both)
    ui.look_at(qtbot, window, 600, 450)
    ui.wait_frames(qtbot, window, lambda: gamma.setValue(1.8))
    assert full.cached_bytes - globals_only > (at_100 - globals_only) / 2
    assert held_within_budgets(window)


def test_a_rebudget_waits_for_the_job_holding_the_pipeline(qtbot):
    from pencilstudio import engine
    from pencilstudio.gui.worker import RenderThread

    thread = RenderThread("test", cache_bytes=1 << 24)
    thread.start()
    try:
        sources = engine.sources_from(np.full((64, 64, 3), 0.5, np.float32), "hatching")
        with thread.borrow() as pipeline:  # (as a job has it)
            pipeline.run(sources, engine.Params(), ("drawing",))
            held = pipeline.cached_bytes
            thread.rebudget(123)
            assert pipeline.cache_bytes == 1 << 24 and pipeline.cached_bytes == held > 0
        assert thread.pipeline.cache_bytes == 123 and thread.pipeline.cached_bytes == 0
    finally:
        thread.stop()


def test_a_worker_returns_freed_memory_once_each_time_renders_pause(qtbot, monkeypatch):
    from pencilstudio import engine
    from pencilstudio.gui import worker

    trims = []
    monkeypatch.setattr(worker, "IDLE_TRIM_S", 0.01)
    monkeypatch.setattr(worker, "release_freed", lambda keep: trims.append(keep))
    thread = worker.RenderThread("test", cache_bytes=0)
    sources = engine.sources_from(np.full((64, 64, 3), 0.5, np.float32), "hatching")
    thread.start()
    try:
        for n in (1, 2):
            with qtbot.waitSignal(thread.settled, timeout=20000):
                thread.submit(worker.RenderRequest(n, sources, engine.Params()))
            qtbot.waitUntil(lambda n=n: len(trims) >= n, timeout=20000)
            # once per pause: none before the first render, none more while idle
            assert trims == [memory.KEEP_FREED] * n
    finally:
        thread.stop()


def test_an_emptied_cache_is_trimmed_by_the_worker_not_the_gui_thread(qtbot, monkeypatch):
    """Another photo or a resized window empties a cache from the GUI thread; the
    trim that returns its memory (5-40 ms) runs on the worker's thread."""
    import threading

    from pencilstudio import engine
    from pencilstudio.gui import worker

    trims = []
    monkeypatch.setattr(worker, "release_freed", lambda keep=0: trims.append(threading.get_ident()))
    thread = worker.RenderThread("test", cache_bytes=1 << 24)
    sources = engine.sources_from(np.full((64, 64, 3), 0.5, np.float32), "hatching")
    thread.start()
    try:
        with qtbot.waitSignal(thread.settled, timeout=20000):
            thread.submit(worker.RenderRequest(1, sources, engine.Params()))
        qtbot.waitUntil(lambda: thread.pipeline.cached_bytes > 0 and not thread._rendering)
        thread.rebudget(123)
        qtbot.waitUntil(lambda: thread.pipeline.cached_bytes == 0, timeout=20000)
        qtbot.waitUntil(lambda: len(trims) >= 1, timeout=20000)
        assert threading.get_ident() not in trims
    finally:
        thread.stop()
    assert not thread.isRunning()
    thread.rebudget(0)  # (a stopped worker: at once, on the calling thread)
    assert trims[-1] == threading.get_ident()


def test_a_cache_emptied_from_the_gui_thread_is_emptied_by_the_worker(qtbot, monkeypatch):
    """A resized window or another photo empties a cache from the GUI thread: the
    worker's thread frees its arrays (a few ms for a 12 MP preview's), before it
    renders again, with the new budget; the GUI thread only says so."""
    import threading

    from pencilstudio import engine
    from pencilstudio.gui import worker

    monkeypatch.setattr(worker, "release_freed", lambda keep=0: None)
    thread = worker.RenderThread("test", cache_bytes=1 << 24)
    clears, clear = [], thread.pipeline.clear
    monkeypatch.setattr(
        thread.pipeline, "clear", lambda: clears.append(threading.get_ident()) or clear()
    )
    sources = engine.sources_from(np.full((64, 64, 3), 0.5, np.float32), "hatching")
    budgets = []
    run = thread.pipeline.run
    monkeypatch.setattr(
        thread.pipeline,
        "run",
        lambda *a, **k: budgets.append(thread.pipeline.cache_bytes) or run(*a, **k),
    )
    thread.start()
    try:
        with qtbot.waitSignal(thread.settled, timeout=20000):
            thread.submit(worker.RenderRequest(1, sources, engine.Params()))
        qtbot.waitUntil(lambda: thread.pipeline.cached_bytes > 0 and not thread._rendering)
        with qtbot.waitSignal(thread.settled, timeout=20000):
            thread.rebudget(1 << 23)
            thread.submit(worker.RenderRequest(2, sources, engine.Params()))  # (at once)
        assert len(clears) == 1 and threading.get_ident() not in clears
        assert budgets[-1] == 1 << 23 and thread.pipeline.cached_bytes > 0  # (rendered anew)
    finally:
        thread.stop()


def test_the_threshold_keeps_tiles_and_strips_in_the_heap_and_maps_layers():
    from pencilstudio.core.pipeline import STRIP_PIXELS
    from pencilstudio.core.tiles import TILE

    assert TILE * TILE * 2 * 4 < memory.MMAP_BYTES  # a paint tile
    assert STRIP_PIXELS * 3 * 4 < memory.MMAP_BYTES  # a colour strip
    assert 1000 * 1000 * 4 * 3 > memory.MMAP_BYTES  # a colour layer of 1 MP


def _cache_test_sources():
    import cv2

    from pencilstudio import engine

    rng = np.random.default_rng(3)
    image = cv2.resize(rng.random((250, 333, 3), dtype=np.float32), (1333, 1000))
    labels = np.zeros((1000, 1333), np.uint8)
    labels[200:800, 300:1000] = 1
    labels[300:600, 500:800] = 2
    paint = np.zeros((1000, 1333, 2), np.float32)
    paint[60:300, 60:600] = (0.0, 1.0)
    return image, engine.sources_from(image, "hatching", labels=labels, paint=paint)


EDITS = ({}, {"kappa": 0.2}, {"gamma": 1.4}, {"kappa": 0.05}, {"neighborhood": 9})


def test_the_preview_cache_holds_the_whole_state_with_everything_on_through_edits():
    """Strokes update the pointwise stages in their box, and sliders recompute from
    the stages upstream: both need the current state's stages still cached after
    each edit, with objects, paint, denoising and strokes that follow the photo.
    (At a megapixel or more: the texture's canvas has a part whose size does not
    follow the photo's, which takes a larger share of a small photo's budget.)"""
    from pencilstudio import engine
    from pencilstudio.core.pipeline import STAGES, Pipeline

    image, sources = _cache_test_sources()
    pipeline = Pipeline(preview_budget(image.shape))
    params = engine.Params(texture_direction="follow", denoise=0.05)
    for edit in EDITS:
        params = engine.Params(**{**params.__dict__, **edit})
        pipeline.run(sources, params)
        keys = pipeline.stage_keys(sources, params)
        fresh = Pipeline(cache_bytes=0)
        fresh.run(sources, params)  # the stages this state needs (no auto mask: no saliency)
        kept = [s.name for s in STAGES if s.name in fresh.last_computed and s.kind != "reduce"]
        assert len(kept) >= len(STAGES) - 6
        assert all(keys[name] in pipeline for name in kept), edit


def test_the_tile_cache_holds_the_views_tiles_with_everything_on_through_edits():
    """The same for the tiles of a view at 100 %: after each edit, every stage of
    every tile of the view is still cached, so the next edit recomputes only what
    it changes (a gamma drag the fusion, a stroke its tiles' stages after rho)."""
    from pencilstudio import engine
    from pencilstudio.core.pipeline import Pipeline
    from pencilstudio.gui.board import keys_in, tile_box

    image, sources = _cache_test_sources()
    view = (700, 900)  # (a view smaller than the photo: its tiles reach past it)
    pipeline = Pipeline(tile_budget(view, image.shape))
    boxes = [tile_box(image.shape, k) for k in keys_in(image.shape, (150, 850, 200, 1100), 0)]
    params = engine.Params(texture_direction="follow", denoise=0.05)
    for edit in EDITS:
        params = engine.Params(**{**params.__dict__, **edit})
        drawing = engine.Drawing(sources, params, pipeline=pipeline)
        for box in boxes:
            drawing.region(box, engine.LAYERS)
        for box in boxes:
            drawing.region(box, engine.LAYERS)
            assert pipeline.last_computed == [], (edit, box)  # all of it from the cache
