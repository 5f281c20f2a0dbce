"""A region of a drawing is the same crop of the whole drawing, bit for bit.

Whatever the settings, the box and its place (the photo's borders, a pixel wide),
and whether the global stages were computed for it or shared: the editor shows
boxes, the command line writes bands, and both must be the whole drawing's pixels.
"""

import threading

import cv2
import numpy as np
import pytest
from skimage import data

from pencilstudio import engine
from pencilstudio.core import grid, lanes, noise
from pencilstudio.core.objects import SceneObject
from pencilstudio.core.params import Params
from pencilstudio.core.pipeline import LAYERS, STAGES, Cancelled, Pipeline

GLOBAL = {s.name for s in STAGES if s.kind != "local"}


def photo(size, *, grain=0.0, seed=0):
    """Chelsea at ``size`` (w, h), float32, with film grain of ``grain`` levels."""
    img = cv2.resize(data.chelsea(), size, interpolation=cv2.INTER_CUBIC).astype(np.float32)
    if grain:
        img += np.random.default_rng(seed).normal(0.0, grain, img.shape).astype(np.float32)
    return np.clip(img / 255, 0, 1, out=img)


def scene(shape):
    """Two overlapping objects (the nearer inside the farther) and painted rho."""
    h, w = shape
    far = np.zeros(shape, bool)
    far[h // 5 : 4 * h // 5, w // 4 : 3 * w // 4] = True
    near = np.zeros(shape, bool)
    near[2 * h // 5 : 3 * h // 5, 2 * w // 5 : 4 * w // 5] = True  # across far's edge
    objects = [
        SceneObject("cat", (200, 0, 0), True, far),
        SceneObject("eye", (0, 200, 0), True, near),
    ]
    paint = np.zeros((h, w, 2), np.float32)
    paint[: h // 4, w // 2 :] = (0.0, 1.0)
    paint[3 * h // 4 :, : w // 3] = (1.0, 0.6)
    return objects, paint


def boxes(shape, rng, n=6):
    """Random boxes, and the ones at the borders: the corners, a column a pixel
    wide at the right edge, a row at the bottom, a tiny box."""
    h, w = shape
    out = [(0, 9, 0, 13), (h - 5, h, w - 70, w), (0, h, w - 1, w), (h - 1, h, 0, w), (3, 4, 5, 6)]
    for _ in range(n):
        y0, x0 = int(rng.integers(0, h)), int(rng.integers(0, w))
        out.append((y0, int(rng.integers(y0 + 1, h + 1)), x0, int(rng.integers(x0 + 1, w + 1))))
    return out


def assert_regions_are_crops(sources, params, rng, n=6):
    whole = Pipeline(cache_bytes=0).run(sources, params, (*LAYERS, "noise"))
    drawing = engine.Drawing(sources, params)
    for box in boxes(sources.image.shape[:2], rng, n):
        part = drawing.region(box, LAYERS)
        y0, y1, x0, x1 = box
        for name in LAYERS:
            if whole[name] is None:
                assert part[name] is None, (box, name)
                continue
            expected = whole[name][y0:y1, x0:x1]
            assert part[name].shape == expected.shape, (box, name)
            assert np.array_equal(part[name], expected), (box, name)
    return whole


# 1700 x 1013: odd-sized (the gate's half size averages fractional cells), and over
# 1.5 px per texel (the paper's tooth); 651 x 433: smaller than its texture grid
CASES = [
    ((1700, 1013), dict()),
    ((1700, 1013), dict(texture="crosshatch", saturation="perceptual", neighborhood=7)),
    ((1700, 1013), dict(texture="grain", saturation="grey", neighborhood_shape="round")),
    ((1700, 1013), dict(texture="tooth", denoise=0.04, neighborhood=9, gamma=1.7)),
    ((1701, 1014), dict(texture="none", denoise="auto", neighborhood_shape="round")),
    ((1700, 1014), dict(texture_direction="fixed", kappa=0.3, texture_strength=1.6)),
    ((651, 433), dict(texture="hatching", saturation="perceptual", denoise=0.03)),
    ((651, 433), dict(texture="tooth", denoise="off", neighborhood=3)),
]


@pytest.mark.parametrize(("size", "settings"), CASES)
def test_a_region_of_a_drawing_with_objects_and_paint_is_its_crop(size, settings):
    noisy = settings.get("denoise") == "auto"
    image = photo(size, grain=6.0 if noisy else 0.0)
    params = Params(**settings)
    objects, paint = scene(image.shape[:2])
    sources = engine.sources_from(image, params.texture, objects=objects, paint=paint)
    whole = assert_regions_are_crops(sources, params, np.random.default_rng(len(settings)))
    assert whole["rho"].min() == 0.0  # the objects and the paint shaped rho
    if noisy:
        assert noise.noise_level(whole["noise"], denoise="auto") is not None  # the gate ran


@pytest.mark.parametrize("size", [(1700, 1013), (480, 321)])
def test_a_region_of_an_auto_masked_drawing_is_its_crop(size):
    params = Params(auto_mask=True, saturation="perceptual", neighborhood_shape="round")
    sources = engine.sources_from(photo(size), params.texture)
    whole = assert_regions_are_crops(sources, params, np.random.default_rng(7), n=4)
    assert whole["rho"].min() == 0.0  # the saliency found the cat


def test_an_integer_photo_draws_as_its_floats():
    """A photo as decoded (uint8, uint16) is converted box by box, to the floats
    ``load_image`` would give."""
    image8 = (photo((640, 480)) * 255).round().astype(np.uint8)
    params = Params(texture="grain")
    floats = engine.render(engine.sources_from(image8.astype(np.float32) / 255, "grain"), params)
    for image, scale in ((image8, 255), (image8.astype(np.uint16) * 257, 65535)):
        sources = engine.sources_from(image, params.texture)
        assert np.array_equal(image.astype(np.float32) / scale, image8.astype(np.float32) / 255)
        assert_regions_are_crops(sources, params, np.random.default_rng(2), n=3)
        layers = engine.render(sources, params)
        for name in LAYERS:
            assert np.array_equal(layers[name], floats[name]) or layers[name] is floats[name]


@pytest.mark.parametrize("shape", [(1, 1), (4, 1), (1, 4), (3, 2), (9, 70)])
def test_a_tiny_integer_photo_draws_as_its_floats(shape):
    """A column of one to four pixels: OpenCV could take it for a number."""
    image = np.random.default_rng(3).integers(0, 256, (*shape, 3), dtype=np.uint8)
    params = Params(texture="tooth", saturation="perceptual")
    floats = engine.render(engine.sources_from(image.astype(np.float32) / 255, "tooth"), params)
    layers = engine.render(engine.sources_from(image, "tooth"), params)
    for name in ("drawing", "tone", "outline", "outline_strength"):
        assert np.array_equal(layers[name], floats[name]), name


def test_the_global_stages_are_computed_once_for_all_regions():
    sources = engine.sources_from(photo((900, 600)), "hatching")
    pipeline = Pipeline(cache_bytes=0)
    drawing = engine.Drawing(sources, Params(), pipeline=pipeline)
    drawing.region((0, 50, 0, 50))
    first = set(pipeline.last_computed)
    assert {"strokes", "canvas", "exponent", "lightness_grid", "target_grid"} <= first
    drawing.region((500, 600, 800, 900))
    assert not set(pipeline.last_computed) & GLOBAL  # shared, not computed again
    # a cache that holds them gives them to another Drawing of the same state
    cached = Pipeline()
    engine.Drawing(sources, Params(), pipeline=cached).region((0, 10, 0, 10))
    engine.Drawing(sources, Params(), pipeline=cached).region((10, 20, 0, 10))
    assert not set(cached.last_computed) & GLOBAL


def test_a_drawing_works_out_its_stage_keys_once_for_all_its_regions(monkeypatch):
    """The editor's tiles of one state: the stage keys (a hash per stage) once, not
    per tile; each tile's stages are cached under the same keys as a run's own."""
    sources = engine.sources_from(photo((900, 600)), "hatching")
    tiles = [(y, y + 150, x, x + 300) for y in range(0, 600, 150) for x in range(0, 900, 300)]
    by_run = Pipeline()
    for box in tiles:
        by_run.run(sources, Params(), LAYERS, region=box)
    calls = []
    worked_out = Pipeline.stage_keys
    monkeypatch.setattr(
        Pipeline, "stage_keys", staticmethod(lambda *a: calls.append(a) or worked_out(*a))
    )
    by_drawing = Pipeline()
    drawing = engine.Drawing(sources, Params(), pipeline=by_drawing)
    for box in tiles:
        drawing.region(box, LAYERS)
    assert len(calls) == 1  # (12 before: one per tile)
    assert sorted(by_drawing._cache) == sorted(by_run._cache)


def test_a_cached_region_of_a_new_state_recomputes_only_what_changed():
    """The editor's tiles: with a cache, a box's local stages are kept by their keys
    and their box, so after a gamma edit the same tile recomputes the fusion only,
    and after a kappa edit the tone only (the outline operators are kept)."""
    sources = engine.sources_from(photo((900, 600)), "hatching")
    pipeline = Pipeline()
    box = (100, 356, 128, 640)
    first = engine.Drawing(sources, Params(), pipeline=pipeline).region(box)
    gamma = Params(gamma=1.5)
    tile = engine.Drawing(sources, gamma, pipeline=pipeline).region(box)
    assert pipeline.last_computed == ["drawing"]
    assert not np.array_equal(tile["drawing"], first["drawing"])
    assert np.array_equal(tile["drawing"], Pipeline().run(sources, gamma, region=box)["drawing"])
    engine.Drawing(sources, Params(kappa=0.3), pipeline=pipeline).region(box)
    done = set(pipeline.last_computed)
    assert {"lightness", "target_grid", "exponent", "texture", "tone", "drawing"} <= done
    assert not done & {"dmax", "dmin", "strength", "outline", "strokes", "canvas"}
    # another box of the same state is computed, its globals not
    engine.Drawing(sources, gamma, pipeline=pipeline).region((0, 50, 0, 50))
    assert "dmax" in pipeline.last_computed and not set(pipeline.last_computed) & GLOBAL


def test_regions_rendered_on_two_threads_at_once_are_the_crops_over_one_cache():
    """The editor renders two tiles of a state at once over one pipeline: each is the
    whole drawing's crop, the cache stays within its budget while both evict, and
    each thread's last_computed is that of its own last run."""
    sources = engine.sources_from(photo((900, 600)), "hatching")
    whole = Pipeline(cache_bytes=0).run(sources, Params(), LAYERS)
    pipeline = Pipeline(cache_bytes=12 << 20)  # (a few boxes' stages: evicted as they go)
    drawing = engine.Drawing(sources, Params(), pipeline=pipeline)
    drawing.region((0, 64, 0, 64))  # (the global stages, once)
    here = list(pipeline.last_computed)
    tiles = [
        (y, min(y + 128, 600), x, min(x + 128, 900))
        for y in range(0, 600, 128)
        for x in range(0, 900, 128)
    ]
    parts, computed, errors = {}, {}, []
    start = threading.Barrier(2)

    def render(mine):
        start.wait()
        try:
            for box in mine:
                parts[box] = drawing.region(box, LAYERS)
        except Exception as error:  # (a cache changed under the other thread's run)
            errors.append(error)
        computed[threading.current_thread().name] = list(pipeline.last_computed)

    threads = [threading.Thread(target=render, args=(tiles[i::2],), name=f"t{i}") for i in (0, 1)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    assert not errors and len(parts) == len(tiles)
    for (y0, y1, x0, x1), layers in parts.items():
        for name in ("drawing", "tone", "outline", "outline_strength"):
            expected = whole[name][y0:y1, x0:x1]
            assert np.array_equal(layers[name], expected), ((y0, y1, x0, x1), name)
    assert 0 < pipeline.cached_bytes <= pipeline.cache_bytes
    assert "dmax" in computed["t0"] and "dmax" in computed["t1"]
    assert pipeline.last_computed == here  # (this thread's run, not theirs)


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.float32])
def test_a_kappa_edit_of_a_cached_region_is_the_crop_of_the_whole_drawing(dtype):
    """After a kappa edit the texture's target is averaged from the photo alone
    (its lightness on the grid is kept): straight from an 8-bit photo's channels
    through a table, the same bits as the whole render's."""
    image = photo((1700, 1013))
    if dtype != np.float32:
        top = np.iinfo(dtype).max
        image = (image * top).round().astype(dtype)
    sources = engine.sources_from(image, "hatching")
    pipeline = Pipeline()
    box = (380, 636, 640, 1152)
    engine.Drawing(sources, Params(), pipeline=pipeline).region(box)
    for kappa in (0.1, 0.31):
        params = Params(kappa=kappa)
        tile = engine.Drawing(sources, params, pipeline=pipeline).region(box, LAYERS)
        assert "target_grid" in pipeline.last_computed
        assert "lightness_grid" not in pipeline.last_computed
        whole = Pipeline(cache_bytes=0).run(sources, params)
        for name in ("drawing", "tone"):
            assert np.array_equal(tile[name], whole[name][380:636, 640:1152]), (kappa, name)


def test_kappa_edits_read_an_8_bit_photo_s_codes_kept_from_the_first(monkeypatch):
    """The target's read after a kappa edit starts from the photo's pair codes,
    which no parameter changes: the first edit keeps them (in the cache's budget,
    if they take at most CODES_SHARE of it), the next ones read them, and each tile
    is still the whole drawing's crop."""
    from pencilstudio.core import pipeline as pipe

    image = (photo((1700, 1013)) * 255).round().astype(np.uint8)
    sources = engine.sources_from(image, "hatching")
    made = []
    real = pipe.tone.photo_codes
    monkeypatch.setattr(pipe.tone, "photo_codes", lambda rgb: made.append(rgb.shape) or real(rgb))
    cache = Pipeline()
    box = (380, 636, 640, 896)
    engine.Drawing(sources, Params(), pipeline=cache).region(box)
    assert made == []  # (the first read of a photo makes its lightness on the grid too)
    before = cache.cached_bytes
    for i, kappa in enumerate((0.1, 0.31, 0.2)):
        params = Params(kappa=kappa)
        tile = engine.Drawing(sources, params, pipeline=cache).region(box, LAYERS)
        assert "target_grid" in cache.last_computed
        assert sum(rows for rows, _, _ in made) == 1013  # (every row, once)
        whole = Pipeline(cache_bytes=0).run(sources, params)
        assert np.array_equal(tile["drawing"], whole["drawing"][380:636, 640:896]), kappa
        if i == 0:
            assert cache.cached_bytes >= before + image.shape[0] * image.shape[1] * 2
    # a cache that they would take more than CODES_SHARE of keeps none (nor makes them)
    made.clear()
    small = Pipeline()
    monkeypatch.setattr(pipe, "CODES_SHARE", (image.shape[0] * image.shape[1] * 2 - 1) / (2 << 30))
    engine.Drawing(sources, Params(), pipeline=small).region(box)
    for kappa in (0.2, 0.31):
        tile = engine.Drawing(sources, Params(kappa=kappa), pipeline=small).region(box, LAYERS)
        assert "target_grid" in small.last_computed and "lightness_grid" not in small.last_computed
    assert sum(rows for rows, _, _ in made) == 2 * 1013  # (every row, each time)
    whole = Pipeline(cache_bytes=0).run(sources, Params(kappa=0.31))
    assert np.array_equal(tile["drawing"], whole["drawing"][380:636, 640:896])


def test_a_kappa_edit_converts_the_photo_over_the_tile_alone(monkeypatch):
    """A cached tile's kappa edit recomputes the tone, the one stage it computes
    that reads the photo's floats: they are converted over its box, not over the
    margins the cached outline stages read (2-3 times a 256 px tile)."""
    from pencilstudio.core import pipeline as pipe

    image = (photo((1700, 1013)) * 255).round().astype(np.uint8)
    sources = engine.sources_from(image, "hatching")
    cache = Pipeline()
    box = (380, 636, 640, 896)
    first = engine.Drawing(sources, Params(), pipeline=cache).region(box, LAYERS)
    converted = []
    real = pipe.image_box
    monkeypatch.setattr(pipe, "image_box", lambda a, b: converted.append(b) or real(a, b))
    params = Params(kappa=0.2)
    tile = engine.Drawing(sources, params, pipeline=cache).region(box, LAYERS)
    assert converted == [box]
    assert not np.array_equal(tile["tone"], first["tone"])
    whole = Pipeline(cache_bytes=0).run(sources, params)
    assert np.array_equal(tile["drawing"], whole["drawing"][380:636, 640:896])


def test_a_pipeline_that_caches_no_boxes_keeps_the_global_stages_only():
    """The editor's tile cache past 100 % (a view of many more photo pixels than it
    can hold): no region's local stages are kept, and those kept go; the global
    stages serve the next state, those of other states go (without the boxes'
    turnover they would stay until the budget), and whole renders are cached."""
    sources = engine.sources_from(photo((900, 600)), "hatching")
    pipeline = Pipeline()
    box = (100, 356, 128, 640)
    tile = engine.Drawing(sources, Params(), pipeline=pipeline).region(box)
    boxed = pipeline.cached_bytes
    pipeline.cache_boxes(False)
    globals_only = pipeline.cached_bytes
    assert 0 < globals_only < boxed
    again = engine.Drawing(sources, Params(), pipeline=pipeline).region(box)
    assert np.array_equal(again["drawing"], tile["drawing"])
    assert "dmax" in pipeline.last_computed and not set(pipeline.last_computed) & GLOBAL
    assert pipeline.cached_bytes == globals_only  # (its local stages not kept)
    engine.Drawing(sources, Params(gamma=1.5), pipeline=pipeline).region(box)
    assert not set(pipeline.last_computed) & GLOBAL
    exponent = pipeline.stage_keys(sources, Params())["exponent"]
    engine.Drawing(sources, Params(kappa=0.3), pipeline=pipeline).region(box)
    assert "exponent" in pipeline.last_computed and "canvas" not in pipeline.last_computed
    assert exponent not in pipeline and pipeline.cached_bytes == globals_only
    pipeline.run(sources, Params())
    assert pipeline.cached_bytes > globals_only  # (a whole render's stages)
    pipeline.cache_boxes(True)
    engine.Drawing(sources, Params(gamma=1.5), pipeline=pipeline).region(box)
    engine.Drawing(sources, Params(gamma=1.5), pipeline=pipeline).region(box)
    assert pipeline.last_computed == []


def test_the_cached_bytes_are_read_before_or_after_a_drop_never_during_it(monkeypatch):
    """The editor's worker lets go of the boxes' stages one by one on its own
    thread; a reader on another thread (the budget's checks, the tests) sees the
    total before or after, not a count halfway through."""
    from pencilstudio.core import pipeline as module

    sources = engine.sources_from(photo((900, 600)), "hatching")
    pipeline = Pipeline()
    engine.Drawing(sources, Params(), pipeline=pipeline).region((100, 356, 128, 640))
    before, seen, readers, calls = pipeline.cached_bytes, [], [], []
    nbytes = module._nbytes

    def read_in_the_middle(value):
        calls.append(value)
        if len(calls) == 2:  # (one stage let go of, the next going)
            reader = threading.Thread(target=lambda: seen.append(pipeline.cached_bytes))
            readers.append(reader)
            reader.start()
            reader.join(0.5)  # (a reader that need not wait is done by then)
        return nbytes(value)

    monkeypatch.setattr(module, "_nbytes", read_in_the_middle)
    pipeline.cache_boxes(False)
    readers[0].join()
    assert len(calls) > 2 and seen == [pipeline.cached_bytes] and 0 < seen[0] < before


def test_a_region_is_cancelled_between_stages():
    sources = engine.sources_from(photo((640, 480)), "hatching")
    calls = []

    def cancelled():
        calls.append(1)
        return len(calls) > 4

    drawing = engine.Drawing(sources, Params())
    with pytest.raises(Cancelled):
        drawing.region((100, 200, 100, 200), cancelled=cancelled)
    assert len(calls) == 5


def test_a_region_outside_the_photo_is_refused():
    drawing = engine.Drawing(engine.sources_from(photo((64, 48)), "none"), Params())
    for box in [(0, 49, 0, 10), (5, 5, 0, 10), (-1, 4, 0, 4), (0, 4, 60, 70)]:
        with pytest.raises(ValueError, match="not a box of the picture"):
            drawing.region(box)


@pytest.mark.parametrize("rows", [1, 7, 64, 1000])
def test_bands_of_any_height_make_the_whole_drawing(rows):
    sources = engine.sources_from(photo((700, 467)), "tooth")
    params = Params(denoise=0.03)
    whole = Pipeline(cache_bytes=0).run(sources, params, LAYERS)
    drawing = engine.Drawing(sources, params)
    covered = 0
    for y0, y1, band in drawing.bands(LAYERS, rows=rows):
        assert y0 == covered and y1 - y0 <= rows
        covered = y1
        for name in ("drawing", "tone", "outline_strength"):
            assert np.array_equal(band[name], whole[name][y0:y1])
    assert covered == 467


def test_a_banded_render_is_the_whole_render(monkeypatch):
    monkeypatch.setattr(engine, "BAND_PIXELS", 50_000)  # bands of 71 rows
    monkeypatch.setattr(engine, "WHOLE_PIXELS", 0)  # (a larger picture's)
    sources = engine.sources_from(photo((701, 500)), "crosshatch")
    params = Params(saturation="perceptual")
    banded = engine.render(sources, params)
    whole = Pipeline(cache_bytes=0).run(sources, params)
    assert banded["rho"] is None and whole["rho"] is None
    for name in ("drawing", "tone", "outline", "outline_strength"):
        assert np.array_equal(banded[name], whole[name])
        assert not banded[name].flags.writeable


@pytest.mark.parametrize(
    ("suffix", "depth"), [(".png", 8), (".png", 16), (".jpg", 8), (".tif", 16)]
)
def test_a_drawing_saved_in_bands_is_the_whole_drawing_saved(tmp_path, monkeypatch, suffix, depth):
    from pencilstudio.io.images import save_image

    monkeypatch.setattr(engine, "BAND_PIXELS", 40_000)
    sources = engine.sources_from(photo((603, 401)), "grain")
    banded, whole = tmp_path / f"banded{suffix}", tmp_path / f"whole{suffix}"
    engine.save_drawing(banded, sources, Params(), bit_depth=depth)
    drawing = Pipeline(cache_bytes=0).run(sources, Params(), ("drawing",))["drawing"]
    save_image(whole, drawing, bit_depth=depth)
    assert banded.read_bytes() == whole.read_bytes()


# ------------------------------------------------------------------ the pieces


def test_opencv_rounds_a_runs_tail_apart_and_lanes_does_not():
    """cv2.pow computes a run's last values (fewer than a vector) apart, with other
    roundings: three values alone are not what they are in a long run (the check
    sees it); lanes.power's values do not depend on where they lie."""
    rng = np.random.default_rng(1)
    x = rng.uniform(0.001, 1.0, (300, 203)).astype(np.float32)
    runs = cv2.pow(x, 1 / 3)
    alone = np.concatenate([cv2.pow(x[i : i + 1, :3].copy(), 1 / 3) for i in range(300)])
    assert not np.array_equal(alone, runs[:, :3])
    whole = lanes.power(x, 1 / 3)
    for x0, x1 in ((0, 201), (64, 203), (128, 130), (192, 195)):
        assert np.array_equal(lanes.power(x[:, x0:x1], 1 / 3), whole[:, x0:x1])
        assert np.array_equal(lanes.power(x[7:8, x0:x1], 1 / 3), whole[7:8, x0:x1])


@pytest.mark.parametrize(
    ("source", "size"),
    [((400, 600), (200, 300)), ((1000, 3000), (333, 1000)), ((577, 801), (171, 250))],
)
def test_shrink_in_bands_is_opencvs_area_average(source, size):
    image = np.random.default_rng(0).random((*source, 3), dtype=np.float32)
    expected = cv2.resize(image, size[::-1], interpolation=cv2.INTER_AREA)
    for band in (1, 13, source[0]):
        assert np.array_equal(grid.shrink(image, size, band=band), expected)


@pytest.mark.parametrize(
    ("source", "size"),
    [
        ((400, 600), (200, 300)),
        ((1000, 3000), (333, 1000)),
        ((577, 801), (171, 250)),
        ((3, 2000), (5, 1024)),
    ],
)
def test_shrink_of_strips_on_threads_handed_on_in_order_is_opencvs_area_average(source, size):
    """How a reduction reads the picture: strips of rows averaged across on several
    threads, in whatever order they finish, then handed on in order."""
    from concurrent.futures import ThreadPoolExecutor

    image = np.random.default_rng(1).random(source, dtype=np.float32)
    expected = grid.shrink(image, size, band=source[0])
    assert np.array_equal(expected, grid.resample(image, size))
    shrink = grid.Shrink(source, size)
    rows = 3 * shrink.unit
    starts = list(range(0, source[0], rows))
    with ThreadPoolExecutor(4) as pool:
        parts = list(pool.map(lambda y: shrink.across(image[y : y + rows]), starts[::-1]))
    for y, part in zip(starts, parts[::-1], strict=True):
        shrink.add_across(min(rows, source[0] - y), part)
    assert np.array_equal(shrink.result(), expected)


def test_shrink_in_bands_holds_a_few_bands_not_the_picture():
    """The rows averaged across are averaged down as the rows of each grid row have
    come: shrinking a tall picture band by band holds a few bands, however tall it
    is (a 48 MP photo's rows across its texture grid are 24 MB, held whole and then
    copied once more before)."""
    import tracemalloc

    source, size = (12032, 1999), (1536, 256)
    band = np.random.default_rng(2).random((32, source[1]), dtype=np.float32)
    picture = np.tile(band, (source[0] // 32, 1))
    expected = cv2.resize(picture, size[::-1], interpolation=cv2.INTER_AREA)
    del picture
    shrink = grid.Shrink(source, size)
    tracemalloc.start()
    try:
        for _ in range(source[0] // 32):
            shrink.add(band)
        result = shrink.result()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert np.array_equal(result, expected)
    across = source[0] * size[1] * 4  # every row averaged across
    assert peak < across / 2, peak  # (before: twice it)


def test_a_region_of_a_photo_its_texture_grid_divides_is_its_crop():
    """2048 x 600 onto a 1024 x 300 grid: the reductions average whole cells, in
    strips of whole cell rows."""
    params = Params(texture="crosshatch", auto_mask=True)
    image = (photo((2048, 600)) * 255).round().astype(np.uint8)
    assert grid.texture_grid(image.shape) == (300, 1024)
    sources = engine.sources_from(image, params.texture)
    assert_regions_are_crops(sources, params, np.random.default_rng(11), n=2)


def test_linear_box_is_opencvs_bilinear_resize():
    rng = np.random.default_rng(4)
    small = rng.random((37, 53), dtype=np.float32)
    expected = cv2.resize(small, (411, 300), interpolation=cv2.INTER_LINEAR)
    assert np.array_equal(
        grid.linear_box(small, (0, 0), small.shape, (300, 411), (0, 300, 0, 411)), expected
    )
    part = grid.linear_box(
        small[5:20, 10:30], (5, 10), small.shape, (300, 411), (60, 140, 100, 210)
    )
    assert np.array_equal(part, expected[60:140, 100:210])


def test_cubic_box_is_any_crop_of_the_whole_and_near_opencvs():
    rng = np.random.default_rng(5)
    small = (1 + 0.3 * rng.standard_normal((68, 102))).astype(np.float32)
    whole = grid.cubic_box(small, (283, 424), (0, 283, 0, 424))
    assert np.array_equal(grid.cubic_box(small, (283, 424), (17, 18, 400, 424)), whole[17:18, 400:])
    opencv = cv2.resize(small, (424, 283), interpolation=cv2.INTER_CUBIC)
    assert np.abs(whole - opencv).max() < 1e-6
    # a large box (run by run of rows) and the tiles of it (gathered at once)
    assert 600 * 424 > grid.CUBIC_GATHER_PIXELS
    large = grid.cubic_box(small, (600, 424), (0, 600, 0, 424))
    for y0, y1, x0, x1 in [(0, 256, 0, 256), (256, 512, 168, 424), (599, 600, 0, 424)]:
        tile = grid.cubic_box(small, (600, 424), (y0, y1, x0, x1))
        assert np.array_equal(tile, large[y0:y1, x0:x1])
