import gc
import threading

import numpy as np
import pytest

from pencilstudio.core.params import Params
from pencilstudio.core.pipeline import LAYERS, STAGES, Cancelled, Pipeline, Sources

H, W = 48, 64
TONE = ["lightness", "target_grid", "exponent", "texture", "tone"]  # what kappa changes
#: the texture laid over the photo (a whole render keeps no reduction: it averages
#: its cached full-size stage onto the grid again)
STROKES = ["lightness_grid", "strokes", "canvas"]
TEXTURE = ["target_grid", "exponent", "texture", "tone", "drawing"]  # the solve and after
STAGE_COUNT = 21  # all but the saliency's three
OUTLINE = ["rho", "strength", "outline"]


@pytest.fixture
def image():
    rng = np.random.default_rng(0)
    img = rng.random((H, W, 3), dtype=np.float32) * 0.2
    img[10:30, 20:45] += 0.7  # a bright object
    return img


@pytest.fixture
def texture():
    return np.random.default_rng(1).uniform(0.6, 1.0, (16, 16)).astype(np.float32)


def run(pipe, sources, params=Params()):
    pipe.run(sources, params)
    return list(pipe.last_computed)


def test_first_run_computes_every_stage(image, texture):
    pipe = Pipeline()
    out = pipe.run(Sources(image, texture), Params())
    assert set(out) == set(LAYERS)
    assert len(pipe.last_computed) == STAGE_COUNT
    unused = {s.name for s in STAGES} - set(pipe.last_computed)
    assert unused == {"image_small", "saliency_map", "saliency"}  # no auto mask
    assert out["rho"] is None  # rho = 1 everywhere by default
    assert out["drawing"].dtype == np.float32 and out["drawing"].shape == (H, W, 3)
    assert not out["drawing"].flags.writeable


def test_same_inputs_compute_nothing(image, texture):
    pipe = Pipeline()
    src = Sources(image, texture)
    run(pipe, src)
    assert run(pipe, Sources(image.copy(), texture.copy())) == []


def test_a_cached_stage_is_read_by_its_key(image, texture):
    pipe = Pipeline()
    sources = Sources(image, texture)
    drawing = pipe.run(sources, Params(), ("drawing",))["drawing"]
    keys = pipe.stage_keys(sources, Params())
    assert pipe.cached(keys["drawing"]) is drawing
    lightness = pipe.cached(keys["lightness"])
    assert lightness.shape == (H, W) and not lightness.flags.writeable
    with pytest.raises(KeyError):
        pipe.cached(pipe.stage_keys(sources, Params(gamma=1.0))["drawing"])


def test_gamma_recomputes_only_fusion(image, texture):
    pipe = Pipeline()
    run(pipe, Sources(image, texture))
    assert run(pipe, Sources(image, texture), Params(gamma=1.0)) == ["drawing"]


def test_kappa_never_recomputes_the_outline(image, texture):
    pipe = Pipeline()
    run(pipe, Sources(image, texture))
    assert run(pipe, Sources(image, texture), Params(kappa=0.3)) == [*TONE, "drawing"]


def test_saturation_mode_recomputes_tone_and_after(image, texture):
    pipe = Pipeline()
    run(pipe, Sources(image, texture))
    perceptual = Params(saturation="perceptual")
    assert run(pipe, Sources(image, texture), perceptual) == ["tone", "outline", "drawing"]


def test_grey_saturation_draws_in_grey(image, texture):
    from pencilstudio.core.color import lightness

    out = Pipeline().run(Sources(image, texture), Params(saturation="grey"))
    colour = Pipeline().run(Sources(image, texture), Params())
    for name in ("drawing", "tone", "outline"):
        layer = out[name]
        assert np.array_equal(layer[..., 0], layer[..., 1]), name
        assert np.array_equal(layer[..., 0], layer[..., 2]), name
    # the paper's lightness, only without colour
    np.testing.assert_allclose(out["tone"][..., 0], lightness(colour["tone"]), atol=1e-6)


def test_texture_recomputes_texture_and_after(image, texture):
    pipe = Pipeline()
    run(pipe, Sources(image, texture))
    assert run(pipe, Sources(image, None)) == TEXTURE[1:]  # (no canvas to lay, no solve)
    assert run(pipe, Sources(image, texture * 0.9)) == ["canvas", *TEXTURE]


def test_texture_strength_recomputes_texture_and_after(image, texture):
    pipe = Pipeline()
    run(pipe, Sources(image, texture))
    done = run(pipe, Sources(image, texture), Params(texture_strength=0.5))
    assert done == TEXTURE


@pytest.mark.parametrize(
    "change", [{"texture_direction": "fixed"}, {"texture_angle": 30.0}, {"smoothness": 0.5}]
)
def test_stroke_settings_lay_the_texture_again(image, texture, change):
    pipe = Pipeline()
    run(pipe, Sources(image, texture))
    done = run(pipe, Sources(image, texture), Params(**change))
    laid = STROKES if "smoothness" not in change else ["canvas"]
    assert done == [*laid, *TEXTURE]


def test_rho_recomputes_only_d_c_p(image, texture):
    pipe = Pipeline()
    paint = np.zeros((H, W, 2), np.float32)
    run(pipe, Sources(image, texture, rho_paint=paint))
    paint2 = paint.copy()
    paint2[5:9, 5:9] = (0.0, 1.0)
    assert run(pipe, Sources(image, texture, rho_paint=paint2)) == [*OUTLINE, "drawing"]


def test_neighborhood_recomputes_outline_not_tone(image, texture):
    pipe = Pipeline()
    run(pipe, Sources(image, texture))
    done = run(pipe, Sources(image, texture), Params(neighborhood=3))
    assert done == ["dmax", "dmin", "gate", "auto_rho", *OUTLINE, "drawing"]


def test_foreground_builds_rho(image, texture):
    labels = np.zeros((H, W), np.uint8)
    labels[10:30, 20:45] = 1
    out = Pipeline().run(Sources(image, texture, labels=labels), Params())
    rho = out["rho"]
    assert rho.min() == 0 and rho[0, 0] == 1 and rho[20, 32] == 1


def test_only_requested_outputs_are_computed(image, texture):
    pipe = Pipeline()
    out = pipe.run(Sources(image, texture), Params(), ("tone",))
    assert list(out) == ["tone"]
    assert pipe.last_computed == ["photo_lightness", "lightness", *STROKES, *TEXTURE[:-1]]


@pytest.mark.parametrize("evicted", [False, True])
def test_region_update_equals_full_render(image, texture, evicted):
    """Evicted: with the previous layers held elsewhere (a job saves them), a box
    update copies them, and a tight cache evicts the previous state's stages to make
    room; one that a later stage of the same run would patch is computed whole."""
    pipe = Pipeline()
    paint = np.zeros((H, W, 2), np.float32)
    before = Sources(image, texture, rho_paint=paint)
    held = pipe.run(before, Params(), hold=evicted)
    if evicted:
        # a kappa edit came between, then was undone: it used the stages it shares,
        # so the previous drawing is the least recently used, and goes first
        pipe.run(before, Params(kappa=0.3), hold=False)
        pipe.cache_bytes = pipe.cached_bytes + 1  # (full: each copy evicts)
    else:
        del held  # (patched in place)
    paint2 = paint.copy()
    paint2[12:20, 22:30] = (0.0, 0.8)
    after = Sources(image, texture, rho_paint=paint2)
    out = pipe.run(after, Params(), update_from=before, box=(12, 20, 22, 30), hold=False)
    assert pipe.last_computed == [*OUTLINE, "drawing"]
    full = Pipeline().run(after, Params())
    for name in LAYERS:
        np.testing.assert_array_equal(out[name], full[name])


def test_a_region_update_patches_in_place_what_nothing_else_holds(image, texture):
    """A stroke's update writes its box into the previous layers (no full-size copy)
    unless a caller that keeps them was handed them: what such a caller holds never
    changes. The render worker lets go of its results (hold=False)."""
    pipe = Pipeline()
    paint = np.zeros((H, W, 2), np.float32)
    sources = [Sources(image, texture, rho_paint=paint.copy())]
    layers = pipe.run(sources[0], Params(), hold=False).items()
    ids = {name: id(layer) for name, layer in layers}
    held = pipe.run(sources[0], Params(), ("drawing",))["drawing"]  # a job keeps the drawing
    kept = held.copy()
    for k, box in enumerate([(12, 20, 22, 30), (0, 8, 0, 8)], start=1):
        paint[box[0] : box[1], box[2] : box[3]] = (k % 2, 1.0)
        sources.append(Sources(image, texture, rho_paint=paint.copy()))
        out = pipe.run(sources[-1], Params(), update_from=sources[-2], box=box, hold=False)
        full = Pipeline().run(sources[-1], Params())
        for name in LAYERS:
            np.testing.assert_array_equal(out[name], full[name])
            assert not out[name].flags.writeable
        redone = ("rho", "outline_strength", "outline", "drawing")
        patched = {name for name in redone if id(out[name]) == ids[name]}
        ids = {name: id(layer) for name, layer in out.items()}
        del out, full  # (held, they would be copied next time)
        assert patched == set(redone) - ({"drawing"} if k == 1 else set())  # held at first
    np.testing.assert_array_equal(held, kept)  # copied once: the held drawing is as it was
    # the previous state is not kept under its name: asked again, it is computed again
    again = pipe.run(sources[0], Params())
    assert "outline" in pipe.last_computed
    np.testing.assert_array_equal(again["drawing"], kept)


def test_progress_and_cancel(image, texture):
    seen = []
    Pipeline().run(Sources(image, texture), Params(), progress=lambda *a: seen.append(a))
    n = STAGE_COUNT
    assert seen[0] == ("photo_lightness", 1, n) and seen[-1] == ("drawing", n, n)

    calls = []

    def cancelled():
        calls.append(1)
        return len(calls) > 3

    pipe = Pipeline()
    with pytest.raises(Cancelled):
        pipe.run(Sources(image, texture), Params(), cancelled=cancelled)
    assert len(pipe.last_computed) == 3
    # the stages finished before the cancel are cached (a whole render's reductions
    # are not: the third, lightness_grid, is averaged again from the first)
    assert pipe.last_computed == ["photo_lightness", "lightness", "lightness_grid"]
    pipe.run(Sources(image, texture), Params())
    assert len(pipe.last_computed) == STAGE_COUNT - 2


def test_cache_budget_evicts(image, texture):
    pipe = Pipeline(cache_bytes=0)
    run(pipe, Sources(image, texture))
    assert len(run(pipe, Sources(image, texture))) == STAGE_COUNT


def test_a_run_leaves_nothing_for_the_garbage_collector(image, texture):
    """Its arrays go when it returns, finished or cancelled (a reference cycle would
    keep a whole render's arrays until the collector's next full pass)."""
    pipe = Pipeline(cache_bytes=1)  # nothing fits: every intermediate is the run's own
    gc.collect()
    gc.disable()
    try:
        pipe.run(Sources(image, texture), Params())
        with pytest.raises(Cancelled):
            pipe.run(Sources(image, texture), Params(kappa=0.3), cancelled=lambda: True)
        found = gc.collect()
    finally:
        gc.enable()
    assert found == 0


def test_explicit_keys_skip_hashing(image, texture):
    pipe = Pipeline()
    keys = {"image": "photo-1", "texture": "hatching"}
    run(pipe, Sources(image, texture, keys=keys))
    other = image.copy()
    other[0, 0] = 0.5  # a caller-supplied key is trusted
    assert run(pipe, Sources(other, texture, keys=keys)) == []


def test_sources_validate_shapes(image):
    with pytest.raises(ValueError, match="labels"):
        Sources(image, labels=np.zeros((3, 3), np.uint8))
    with pytest.raises(ValueError, match="float32"):
        Sources(image.astype(np.float64))


def test_render_api_checks_float_images():
    from pencilstudio.api import as_image
    from pencilstudio.errors import PencilError

    img = np.full((4, 4, 3), 0.5, np.float32)
    np.testing.assert_array_equal(as_image(img), img)
    np.testing.assert_array_equal(as_image(np.full((4, 4, 3), 255, np.uint8)), 1.0)
    for bad in (np.nan, 1.5, -0.1):
        broken = img.copy()
        broken[1, 2, 0] = bad
        with pytest.raises(PencilError, match=r"\[0, 1\]"):
            as_image(broken)


@pytest.mark.parametrize("saturation", ["paper", "perceptual", "grey"])
def test_pointwise_stages_in_strips_equal_whole_images(monkeypatch, texture, saturation):
    import pencilstudio.core.pipeline as pipeline

    rng = np.random.default_rng(3)
    monkeypatch.setattr(pipeline, "STRIP_PIXELS", 40 * 64)  # strips of 64 rows
    tall = rng.random((64 * 5 + 7, 40, 3), dtype=np.float32)
    labels = np.zeros(tall.shape[:2], np.uint8)
    labels[50:250, 10:30] = 1
    sources = Sources(tall, texture, labels=labels)
    params = Params(gamma=1.7, saturation=saturation)
    strips = Pipeline(cache_bytes=0).run(sources, params)
    monkeypatch.setattr(pipeline, "STRIP_PIXELS", 10**9)
    whole = Pipeline(cache_bytes=0).run(sources, params)
    for name in LAYERS:
        np.testing.assert_allclose(strips[name], whole[name], atol=1e-6)


def test_a_cache_that_fits_one_state_keeps_it_whole_through_edits(image, texture):
    """The cache evicts other states' stages first: with room for one state and a
    little more, a kappa edit then a stroke's region update recompute only their
    own stages (not the outline operators a kappa run never reads)."""
    paint = np.zeros((H, W, 2), np.float32)
    sources = Sources(image, texture, rho_paint=paint.copy())
    probe = Pipeline(cache_bytes=1 << 30)
    probe.run(sources, Params())
    pipe = Pipeline(cache_bytes=probe.cached_bytes + H * W * 12)  # a state + one layer
    pipe.run(sources, Params())
    for k, kappa in enumerate([0.2, 0.25, 0.3, 0.12]):
        assert run(pipe, sources, Params(kappa=kappa)) == [*TONE, "drawing"]
        box = (4 * k, 4 * k + 6, 10, 20)
        paint[box[0] : box[1], box[2] : box[3]] = (k % 2, 0.9)
        painted = Sources(image, texture, rho_paint=paint.copy())
        pipe.run(painted, Params(kappa=kappa), update_from=sources, box=box)
        assert pipe.last_computed == [*OUTLINE, "drawing"]
        sources = painted
    full = Pipeline(cache_bytes=0).run(sources, Params(kappa=0.12))
    out = pipe.run(sources, Params(kappa=0.12))
    assert pipe.last_computed == []
    for name in LAYERS:
        np.testing.assert_array_equal(out[name], full[name])


def test_turning_the_auto_mask_on_reads_the_photo_for_its_saliency(image, texture):
    """Its reduction reads the photo itself, which no other stage of the run reads
    when the rest is cached (it failed: the photo in floats was never made)."""
    pipe = Pipeline()
    run(pipe, Sources(image, texture))
    out = pipe.run(Sources(image, texture), Params(auto_mask=True))
    assert pipe.last_computed[:3] == ["image_small", "saliency_map", "saliency"]
    fresh = Pipeline(cache_bytes=0).run(Sources(image, texture), Params(auto_mask=True))
    for name in LAYERS:
        if fresh[name] is None:
            assert out[name] is None
        else:
            np.testing.assert_array_equal(out[name], fresh[name])


@pytest.fixture
def tile_threads(monkeypatch):
    """The names of the threads the texture's tile is looked up or prepared on, in
    order (the tile caches empty, a pool of two threads)."""
    from pencilstudio.core import texture as tiles

    monkeypatch.setattr(tiles, "_TILES", tiles.OrderedDict())
    monkeypatch.setattr(tiles, "_STORE", None)
    monkeypatch.setattr(tiles, "thread_budget", lambda cap: 2)
    began = []
    prepare = tiles._tile

    def tile(*args):
        began.append(threading.current_thread().name)
        return prepare(*args)

    monkeypatch.setattr(tiles, "_tile", tile)
    return began


def test_a_render_begins_its_tile_before_its_stages_and_lays_that_one(
    monkeypatch, image, texture, tile_threads
):
    """The texture's tile is read or prepared on the pool's threads while the first
    stages run, and that tile is the one laid: the drawing has the bits of one
    whose tile was prepared where it is laid (a pool of one thread starts none)."""
    from pencilstudio.core import texture as tiles

    drawing = Pipeline().run(Sources(image, texture), Params(), ("drawing",))["drawing"]
    assert len(tile_threads) == 1 and tile_threads[0].startswith("pencilstudio-texture")
    assert tiles._STARTED is None  # (taken)
    tiles._TILES.clear()
    tile_threads.clear()
    monkeypatch.setattr(tiles, "thread_budget", lambda cap: 1)
    alone = Pipeline().run(Sources(image, texture), Params(), ("drawing",))["drawing"]
    assert tile_threads == [threading.current_thread().name]
    assert np.array_equal(drawing, alone)


def test_a_region_lays_its_tile_on_its_own_thread(image, texture, tile_threads):
    """A region's render (an editor's tile: many at once, each finding the tile
    cached) begins no tile on the pool; it looks up the one it lays itself."""
    h, w = image.shape[:2]
    box = (h // 4, h // 2, w // 4, w // 2)
    Pipeline().run(Sources(image, texture), Params(), ("drawing",), region=box)
    assert tile_threads == [threading.current_thread().name]
