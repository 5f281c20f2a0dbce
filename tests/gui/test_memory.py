"""The render caches' budgets follow the photo and the machine, and are
emptied when another photo opens."""

import numpy as np
import pytest

from pencilstudio.gui import memory
from pencilstudio.gui.memory import cache_budget, full_budget, preview_budget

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
    assert full_budget((3000, 4000, 3), ram=64 * GB) == memory.FULL_LAYERS * 12_000_000 * 12


def test_the_budget_never_takes_more_than_its_share_of_the_memory():
    huge = (20_000, 20_000)
    assert cache_budget(huge, layers=8, share=0.25, ram=8 * GB) == 2 * GB
    assert full_budget(huge, ram=4 * GB) == int(memory.FULL_SHARE * 4 * GB)
    assert preview_budget(huge, ram=4 * GB) == int(memory.PREVIEW_SHARE * 4 * GB)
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


def test_the_caches_are_budgeted_for_the_photo_and_emptied_for_the_next(
    window, qtbot, ui, photo, small_photo
):
    ui.wait_frames(qtbot, window, lambda: window.open_photo(photo))
    r = window.renderer
    full, preview = r.threads["full"].pipeline, r.threads["preview"].pipeline
    assert full.cache_bytes == full_budget(window.document.image.shape)
    assert preview.cache_bytes == preview_budget(r.shape)
    assert full._cache and preview._cache
    old_keys = set(full._cache) | set(preview._cache)

    ui.wait_frames(qtbot, window, lambda: window.open_photo(small_photo))
    assert r.preview_is_full
    assert full.cache_bytes == full_budget((240, 240)) < 240 * 240 * 12 * 20
    assert preview.cache_bytes == preview_budget((240, 240))
    # nothing of the first photo is left in either cache
    assert not old_keys & (set(full._cache) | set(preview._cache))
    assert preview._cached_bytes <= preview.cache_bytes
    assert sum(memory_of(v) for v in preview._cache.values()) == preview._cached_bytes


def memory_of(value):
    if isinstance(value, tuple):
        return sum(memory_of(v) for v in value)
    return value.nbytes if isinstance(value, np.ndarray) else 0


def test_a_rebudget_waits_for_the_running_render(qtbot):
    from pencilstudio.gui.worker import RenderThread

    thread = RenderThread("test", cache_bytes=1 << 20)
    thread.pipeline._cache["stale"] = np.zeros(10)
    thread._rendering = True  # (as the worker has it during a render)
    thread.rebudget(123)
    assert thread.pipeline.cache_bytes == 1 << 20 and "stale" in thread.pipeline._cache
    with thread._cond:  # the render ends
        thread._rendering = False
        thread._apply_budget()
    assert thread.pipeline.cache_bytes == 123 and not thread.pipeline._cache


def test_a_worker_returns_freed_memory_once_renders_pause(qtbot, monkeypatch):
    from pencilstudio.gui import worker

    trims = []
    monkeypatch.setattr(worker, "IDLE_TRIM_S", 0.01)
    monkeypatch.setattr(worker, "release_freed", lambda keep: trims.append(keep))
    thread = worker.RenderThread("test", cache_bytes=0)
    thread.start()
    try:
        qtbot.wait(100)
        assert trims == []  # nothing was rendered: nothing to return
        thread._trimmed = False  # (as after a render)
        with thread._cond:
            thread._cond.notify_all()
        qtbot.waitUntil(lambda: trims == [memory.KEEP_FREED])
        qtbot.wait(100)
        assert trims == [memory.KEEP_FREED]  # once per pause
    finally:
        thread.stop()


def test_the_threshold_keeps_tiles_and_strips_in_the_heap_and_maps_layers():
    from pencilstudio.core.pipeline import STRIP_PIXELS
    from pencilstudio.core.tiles import TILE

    assert TILE * TILE * 2 * 4 < memory.MMAP_BYTES  # a paint tile
    assert STRIP_PIXELS * 3 * 4 < memory.MMAP_BYTES  # a colour strip
    assert 1000 * 1000 * 4 * 3 > memory.MMAP_BYTES  # a colour layer of 1 MP


@pytest.mark.parametrize("budget", [full_budget, preview_budget])
def test_a_cache_holds_the_whole_state_with_everything_on_through_edits(budget):
    """Strokes update the pointwise stages in their box, and sliders recompute from
    the stages upstream: both need the current state's stages still cached after
    each edit, with objects, paint, denoising and strokes that follow the photo.
    (At a megapixel or more: the texture's canvas has a part whose size does not
    follow the photo's, which takes a larger share of a small photo's budget.)"""
    import cv2

    from pencilstudio import engine
    from pencilstudio.core.pipeline import STAGES, Pipeline

    rng = np.random.default_rng(3)
    image = cv2.resize(rng.random((250, 333, 3), dtype=np.float32), (1333, 1000))
    labels = np.zeros((1000, 1333), np.uint8)
    labels[200:800, 300:1000] = 1
    labels[300:600, 500:800] = 2
    paint = np.zeros((1000, 1333, 2), np.float32)
    paint[60:300, 60:600] = (0.0, 1.0)
    sources = engine.sources_from(image, "hatching", labels=labels, paint=paint)
    pipeline = Pipeline(budget(image.shape))
    params = engine.Params(texture_direction="follow", denoise=0.05)
    for edit in ({}, {"kappa": 0.2}, {"gamma": 1.4}, {"kappa": 0.05}, {"neighborhood": 9}):
        params = engine.Params(**{**params.__dict__, **edit})
        pipeline.run(sources, params)
        keys = pipeline.stage_keys(sources, params)
        fresh = Pipeline(cache_bytes=0)
        fresh.run(sources, params)  # the stages this state needs (no auto mask: no saliency)
        kept = [s.name for s in STAGES if s.name in fresh.last_computed and s.kind != "reduce"]
        assert len(kept) >= len(STAGES) - 6
        assert all(keys[name] in pipeline._cache for name in kept), edit
