import numpy as np
import pytest

from pencilstudio.core.brush import (
    Brush,
    Stroke,
    capsule_weights,
    composite,
    inverted,
    segment_box,
    union,
)
from pencilstudio.core.mask import compose_rho
from pencilstudio.core.tiles import TILE, Layer, Tiles, tile_box, tiles_of


def empty(h=64, w=80, tile=TILE):
    return Layer((h, w, 2), np.float32, tile=tile)


def px(layer):
    """The layer's pixels as an array."""
    return np.asarray(layer)


def test_dab_is_round_soft_and_clipped_to_radius():
    w = capsule_weights((0, 41, 0, 41), (20.5, 20.5), (20.5, 20.5), 10.0, 0.5)
    assert w[20, 20] == pytest.approx(1.0)
    assert w[20, 24] == pytest.approx(1.0)  # inside hardness * radius
    assert 0.0 < w[20, 27] < 1.0  # the soft edge
    assert w[20, 31] == 0.0 and w[20, 9] == 0.0 and w[31, 20] == 0.0
    np.testing.assert_allclose(w, w.T, atol=1e-6)
    np.testing.assert_allclose(w, w[::-1, ::-1], atol=1e-6)


def test_hard_brush_has_no_soft_edge():
    w = capsule_weights((0, 41, 0, 41), (20.5, 20.5), (20.5, 20.5), 10.0, 1.0)
    assert set(np.unique(w)) == {0.0, 1.0}


def test_over_toward_target_is_over_on_the_composed_rho():
    rng = np.random.default_rng(1)
    old = rng.random((16, 16, 2), dtype=np.float32)
    auto = rng.random((16, 16), dtype=np.float32)
    cover = rng.random((16, 16), dtype=np.float32)
    for target in (0.0, 1.0):
        new = composite(old, cover, target)
        rho_old = compose_rho(auto, old)
        expected = target * cover + rho_old * (1 - cover)
        np.testing.assert_allclose(compose_rho(auto, new), expected, atol=1e-5)


def test_eraser_moves_rho_back_to_the_automatic_value():
    layer = empty()
    Stroke(layer, Brush(radius=30, hardness=1.0, target=0.0)).to((40, 32))
    auto = np.full(layer.shape[:2], 0.25, np.float32)
    assert compose_rho(auto, px(layer))[32, 40] == 0.0
    stroke = Stroke(layer, Brush(radius=30, hardness=1.0, opacity=0.5, target=None))
    stroke.to((40, 32))
    assert compose_rho(auto, px(layer))[32, 40] == pytest.approx(0.125)
    Stroke(layer, Brush(radius=30, hardness=1.0, target=None)).to((40, 32))
    assert compose_rho(auto, px(layer))[32, 40] == pytest.approx(0.25)


def test_fast_stroke_has_no_gaps():
    layer = empty(40, 400)
    stroke = Stroke(layer, Brush(radius=3, hardness=1.0, target=0.0))
    stroke.to((5, 20))
    stroke.to((395, 20))  # one mouse move across the whole layer
    assert (px(layer)[20, 5:395, 1] == 1.0).all()
    assert (px(layer)[20, 5:395, 0] == 0.0).all()


def test_overlapping_dabs_of_one_stroke_do_not_build_up():
    layer = empty()
    stroke = Stroke(layer, Brush(radius=8, hardness=1.0, opacity=0.4, target=0.0))
    for x in range(20, 60, 2):
        stroke.to((x, 30))
    stroke.finish()
    assert px(layer)[30, 40, 1] == pytest.approx(0.4)
    # a second stroke adds on top, as "over" does
    Stroke(layer, Brush(radius=8, hardness=1.0, opacity=0.4, target=0.0)).to((40, 30))
    assert px(layer)[30, 40, 1] == pytest.approx(0.4 + 0.6 * 0.4)


def test_changes_stay_inside_the_returned_box():
    layer = empty()
    before = px(layer)
    stroke = Stroke(layer, Brush(radius=5, target=1.0))
    box = union(stroke.to((20, 20)), stroke.to((30, 25)))
    y0, y1, x0, x1 = box
    changed = np.argwhere((px(layer) != before).any(axis=2))
    assert changed.size
    assert changed[:, 0].min() >= y0 and changed[:, 0].max() < y1
    assert changed[:, 1].min() >= x0 and changed[:, 1].max() < x1
    assert stroke.box == box


def test_patch_undoes_and_redoes_exactly_by_swapping_tiles():
    layer, before, after, patch = painted_patch()
    assert not np.array_equal(after, before)
    tiles = {k: layer.get(k) for k in layer.keys()}
    patch.swap()
    np.testing.assert_array_equal(px(layer), before)
    patch.swap()
    np.testing.assert_array_equal(px(layer), after)
    assert all(layer.get(k) is t for k, t in tiles.items())  # (the same tiles: no copy)


def test_patch_keeps_the_tiles_it_replaced_not_the_layer():
    rng = np.random.default_rng(2)
    layer = Layer.from_array(rng.random((1024, 1024, 2), dtype=np.float32), tile=64)
    stroke = Stroke(layer, Brush(radius=4))
    stroke.to((10, 10))
    stroke.to((1000, 1000))  # a diagonal: its bounding box is the whole layer
    patch = stroke.finish()
    assert patch.box[1] - patch.box[0] > 990
    assert 0 < patch.nbytes < layer.nbytes / 4
    # on an empty layer it keeps nothing: the tiles it replaced were empty
    stroke = Stroke(empty(1024, 1024, tile=64), Brush(radius=4))
    stroke.to((10, 10))
    stroke.to((1000, 1000))
    assert stroke.finish().nbytes == 0


def test_stroke_outside_the_layer_changes_nothing():
    layer = empty()
    stroke = Stroke(layer, Brush(radius=4))
    assert stroke.to((-100, -100)) is None
    assert stroke.finish() is None
    assert len(layer) == 0
    assert segment_box(layer.shape, (-100, 5), (-50, 5), 4) is None


def test_an_inverted_layer_is_1_minus_rho_at_full_cover_and_shares_its_uniform_tiles():
    rho = np.ones((300, 400), np.float32)
    rho[100:150, 50:90] = 0.25
    tiles = inverted([(0, 300, rho)], rho.shape)
    layer = tiles.array()
    np.testing.assert_array_equal(layer[..., 0], 1.0 - rho)
    assert (layer[..., 1] == 1.0).all()
    # the two tiles the square touches, and those of rho = 1, (0, 1) throughout,
    # one array for each tile shape (the edges' are smaller)
    assert len(tiles) == 12 and len({id(t) for t in tiles.table.values()}) == 2 + 4
    assert (inverted([(0, 300, None)], rho.shape).array() == (0.0, 1.0)).all()


def test_an_inverted_layer_made_in_bands_is_the_one_made_whole():
    """Bands of tile rows (rho None where it is 1 throughout) give the same tiles,
    the uniform ones shared across bands; a band off the tile rows is refused."""
    rng = np.random.default_rng(3)
    rho = np.ones((300, 400), np.float32)
    rho[140:290, 30:350] = rng.random((150, 320), np.float32)
    whole = inverted([(0, 300, rho)], rho.shape)
    bands = [(0, 128, None), (128, 256, rho[128:256]), (256, 300, rho[256:])]
    banded = inverted(bands, rho.shape)
    assert banded.keys() == whole.keys()
    for key in whole.keys():
        np.testing.assert_array_equal(banded.tile(key), whole.tile(key))
    assert len({id(t) for t in banded.table.values()}) == len({id(t) for t in whole.table.values()})
    with pytest.raises(ValueError, match="tile rows"):
        inverted([(0, 100, rho[:100]), (100, 300, rho[100:])], rho.shape)


def inverted_tile_by_tile(bands, shape):
    """The invert as it was first written: each tile made and checked on its own."""

    def parts():
        for y0, y1, rho in bands:
            for key in tiles_of((y0, y1, 0, shape[1])):
                ty0, ty1, tx0, tx1 = tile_box(shape, key)
                tile = np.empty((ty1 - ty0, tx1 - tx0, 2), np.float32)
                tile[..., 0] = 0.0 if rho is None else 1.0 - rho[ty0 - y0 : ty1 - y0, tx0:tx1]
                tile[..., 1] = 1.0
                yield key, tile

    table, uniform = {}, {}  # (each tile checked as Tiles.assembled did, before rows)
    for key, part in parts():
        first = part[0, 0]
        if not (part == first).all():
            table[key] = part.copy()
        elif first.any():
            kind = (part.shape, np.asarray(first).tobytes())
            table[key] = uniform.setdefault(kind, part.copy())
    return Tiles((*shape[:2], 2), np.float32, table)


def sharing(tiles):
    """Which positions share one array: position -> the first position of its array."""
    first = {}
    return {key: first.setdefault(id(t), key) for key, t in sorted(tiles.table.items())}


@pytest.mark.parametrize("shape", [(300, 400), (256, 384), (100, 70), (129, 257), (640, 300)])
def test_an_inverted_layer_made_a_row_of_tiles_at_a_time_is_the_one_made_tile_by_tile(shape):
    """Edges of paint on the tile borders, one pixel off them and at the photo's
    borders; values whose 1 - rho rounds to one value (a uniform tile); bands of
    several tile rows, None bands: the same keys, bits, tile shapes and sharing."""
    h, w = shape
    rng = np.random.default_rng(h * w)
    rho = np.ones(shape, np.float32)
    rho[:, :TILE] = 0.25  # a whole column of tiles, edge on a tile border
    rho[: min(h, TILE + 1), TILE - 1 : TILE + 1] = 0.5  # one pixel across it
    rho[h - 3 :, :] = rng.random((3, w), np.float32)  # the bottom border
    rho[:, w - 1] = 0.75  # the right border
    rho[: min(h, 20), min(w - 1, 2 * TILE) :] = 1e-9  # rounds to 1 - rho = 1.0 ...
    rho[0, w - 1] = 2e-9  # ... with a different rho in it
    if h > 2 * TILE:
        rho[TILE : 2 * TILE] = 0.0  # a row of tiles of one value
    for bands in (
        [(0, h, rho)],
        [(y0, min(h, y0 + TILE), rho[y0 : y0 + TILE]) for y0 in range(0, h, TILE)],
        [(0, min(h, 2 * TILE), None), *([(2 * TILE, h, rho[2 * TILE :])] if h > 2 * TILE else [])],
    ):
        old, new = inverted_tile_by_tile(bands, shape), inverted(bands, shape)
        assert new.shape == old.shape and new.dtype == old.dtype
        assert new.keys() == old.keys()
        for key in old.keys():
            a, b = old.tile(key), new.tile(key)
            assert b.shape == a.shape and b.flags.c_contiguous
            assert b.tobytes() == a.tobytes()
        assert sharing(new) == sharing(old)


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"radius": 0}, "radius"),
        ({"radius": 3, "hardness": 1.5}, "hardness"),
        ({"radius": 3, "opacity": -0.1}, "opacity"),
        ({"radius": 3, "target": 2.0}, "target"),
    ],
)
def test_bad_brush_is_rejected(kwargs, match):
    with pytest.raises(ValueError, match=match):
        Brush(**kwargs)


def test_stroke_needs_a_float32_two_plane_layer():
    with pytest.raises(ValueError, match="paint layer"):
        Stroke(Layer((8, 8), np.float32), Brush(radius=2))


# -- a large brush recomputes only what a move can change ------------------------------


def full_recompute(layer, brush, points, tile):
    """The stroke the slow way: each segment's capsule over its whole box (the
    first one a whole dab, the others without their start cap, as
    ``capsule_weights`` defines them), the coverage kept at its per-pixel maximum."""
    from pencilstudio.core.brush import front_box

    cover = np.zeros(layer.shape[:2], np.float32)
    last = None
    for point in points:
        p1 = (float(point[0]), float(point[1]))
        p0 = p1 if last is None else last
        step = max(tile, 2.0 * brush.radius)
        pieces = max(1, int(np.ceil(np.hypot(p1[0] - p0[0], p1[1] - p0[1]) / step)))
        for k in range(pieces):
            a = tuple(p0[i] + (p1[i] - p0[i]) * k / pieces for i in (0, 1))
            b = tuple(p0[i] + (p1[i] - p0[i]) * (k + 1) / pieces for i in (0, 1))
            box = segment_box(layer.shape, a, b, brush.radius)
            if last is not None:
                box = front_box(layer.shape, a, b, brush.radius)
            if box is None:
                continue
            y0, y1, x0, x1 = box
            w = capsule_weights(box, a, b, brush.radius, brush.hardness, start_cap=last is None)
            np.maximum(cover[y0:y1, x0:x1], w, out=cover[y0:y1, x0:x1])
        last = p1
    return cover, composite(layer, cover * np.float32(brush.opacity), brush.target)


def random_path(rng, shape, n, spread):
    h, w = shape[:2]
    start = rng.uniform((0.1 * w, 0.1 * h), (0.9 * w, 0.9 * h))
    return start + np.cumsum(rng.normal(0, spread, (n, 2)), axis=0)


@pytest.mark.parametrize(
    "brush, spread",
    [
        (Brush(radius=90, hardness=0.5, opacity=1.0, target=0.0), 6),
        (Brush(radius=90, hardness=0.0, opacity=0.6, target=1.0), 30),
        (Brush(radius=60, hardness=1.0, opacity=0.8, target=0.3), 12),
        (Brush(radius=70, hardness=0.4, opacity=0.9, target=None), 8),
        (Brush(radius=5, hardness=0.5, opacity=1.0, target=1.0), 40),
    ],
)
def test_a_large_brush_paints_what_the_full_recompute_paints(brush, spread):
    rng = np.random.default_rng(int(brush.radius + 10 * spread))
    before = rng.random((180, 230, 2), dtype=np.float32)
    before[rng.random(before.shape[:2]) < 0.3] = 0.0  # unpainted pixels too
    layer = Layer.from_array(before, tile=16)
    points = random_path(rng, layer.shape, 25, spread)
    cover, expected = full_recompute(before, brush, points, tile=16)
    stroke = Stroke(layer, brush)
    boxes = [stroke.to(p) for p in points]
    touched = cover > 0
    assert touched.sum() > 1000 and not touched.all()
    np.testing.assert_array_equal(px(layer)[touched], expected[touched])
    # elsewhere unchanged (up to the rounding of compositing with zero coverage)
    np.testing.assert_allclose(px(layer)[~touched], before[~touched], atol=1e-6)
    # every change lies in the box its move returned
    stroke2 = Stroke(Layer.from_array(before, tile=16), brush)
    for p, box in zip(points, boxes, strict=True):
        was = px(stroke2.layer)
        assert stroke2.to(p) == box
        moved = np.any(px(stroke2.layer) != was, axis=2)
        if box is None:
            assert not moved.any()
        else:
            y0, y1, x0, x1 = box
            moved[y0:y1, x0:x1] = False
            assert not moved.any()
    patch = stroke.finish()
    patch.swap()
    np.testing.assert_array_equal(px(layer), before)


def test_leaving_out_the_start_caps_paints_what_whole_capsules_paint():
    """The front-only segments cover what whole capsules cover (their start cap
    lies in the previous end cap), to the rounding of the distances."""
    brush = Brush(radius=40, hardness=0.3, opacity=1.0, target=0.0)
    rng = np.random.default_rng(5)
    layer = empty(150, 200, tile=32)
    points = random_path(rng, layer.shape, 30, 10)
    stroke = Stroke(layer, brush)
    for p in points:
        stroke.to(p)
    whole = np.zeros(layer.shape[:2], np.float32)
    last = None
    for p in points:
        p0 = p if last is None else last
        box = segment_box(layer.shape, p0, p, brush.radius)
        if box is not None:
            y0, y1, x0, x1 = box
            w = capsule_weights(box, p0, p, brush.radius, brush.hardness)
            np.maximum(whole[y0:y1, x0:x1], w, out=whole[y0:y1, x0:x1])
        last = p
    assert (whole > 0).mean() > 0.2
    np.testing.assert_allclose(px(layer)[..., 1], whole, atol=1e-5)


def test_a_short_move_of_a_large_brush_recomputes_a_fraction_of_its_box(monkeypatch):
    from pencilstudio.core import brush as brush_module

    computed = []
    weights = brush_module.capsule_weights

    def counting(box, *args, **kwargs):
        computed.append((box[1] - box[0]) * (box[3] - box[2]))
        return weights(box, *args, **kwargs)

    monkeypatch.setattr(brush_module, "capsule_weights", counting)
    layer = empty(1200, 1600)
    stroke = Stroke(layer, Brush(radius=400, hardness=0.5, target=0.0))
    stroke.to((800, 600))
    assert sum(computed) > 0.9 * 801 * 801  # the first dab: all of it
    computed.clear()
    stroke.to((806, 603))
    box = segment_box(layer.shape, (800, 600), (806, 603), 400)
    assert 0 < sum(computed) < 0.6 * (box[1] - box[0]) * (box[3] - box[2])  # (was all)


def painted_patch():
    rng = np.random.default_rng(5)
    before = rng.random((200, 260, 2), dtype=np.float32)
    layer = Layer.from_array(before, tile=64)
    stroke = Stroke(layer, Brush(radius=12, hardness=0.4, opacity=0.6, target=1.0))
    for x in range(10, 250, 30):
        stroke.to((x, 0.6 * x + 20))
    return layer, before, px(layer), stroke.finish()


def test_a_stroke_never_writes_a_tile_a_snapshot_holds():
    """A snapshot (an autosave, a render) taken mid-stroke keeps the layer as it was
    then, however the stroke goes on; the layer copies a shared tile first."""
    layer = empty(200, 300, tile=32)
    stroke = Stroke(layer, Brush(radius=20, hardness=0.5, target=0.0))
    stroke.to((50, 100))
    held = layer.snapshot()
    kept = held.array()
    for x in range(60, 260, 10):
        stroke.to((x, 100 + (x % 30)))
        stroke.to((x, 100))  # (the tiles it painted before the snapshot again)
    np.testing.assert_array_equal(held.array(), kept)
    assert not np.array_equal(px(layer), kept)
    patch = stroke.finish()
    patch.swap()
    assert len(layer) == 0 and np.array_equal(held.array(), kept)


@pytest.mark.parametrize("target", [0.0, 1.0, 0.4, None])
def test_composite_into_a_view_of_the_layer_writes_what_it_returns(target):
    rng = np.random.default_rng(8)
    old = rng.random((40, 50, 2), dtype=np.float32)
    old[:5, :, 1] = 0.0  # (no alpha: the value stays)
    coverage = rng.random((40, 50), dtype=np.float32)
    coverage[:, :3] = 0.0
    layer = np.full((60, 80, 2), 7.0, np.float32)
    view = layer[10:50, 20:70]
    result = composite(old, coverage, target, out=view)
    assert result is view
    np.testing.assert_array_equal(view, composite(old, coverage, target))
    assert (layer[:10] == 7.0).all() and (layer[:, :20] == 7.0).all()  # nothing outside


# -- capsule weights computed in place are the plain expressions' bits -----------------


def plain_capsule_weights(box, p0, p1, radius, hardness, *, start_cap=True):
    """capsule_weights as plain numpy expressions (its earlier code): the reference
    for the in-place version, bit for bit."""
    y0, y1, x0, x1 = box
    ys = np.arange(y0, y1, dtype=np.float32)[:, None] + np.float32(0.5)
    xs = np.arange(x0, x1, dtype=np.float32)[None, :] + np.float32(0.5)
    ax, ay = np.float32(p0[0]), np.float32(p0[1])
    dx, dy = np.float32(p1[0] - p0[0]), np.float32(p1[1] - p0[1])
    length2 = float(dx * dx + dy * dy)
    px, py = xs - ax, ys - ay
    behind = None
    if length2 > 1e-12:
        t = (px * dx + py * dy) * np.float32(1.0 / length2)
        behind, beyond = t <= 0.0, t >= 1.0
        np.clip(t, 0.0, 1.0, out=t)
        ex, ey = px - t * dx, py - t * dy
        d2 = ex * ex + ey * ey
        if beyond.any():
            bx, by = xs - np.float32(p1[0]), ys - np.float32(p1[1])
            np.copyto(d2, bx * bx + by * by, where=beyond)
        if start_cap:
            behind = None
    elif not start_cap:
        return np.zeros((y1 - y0, x1 - x0), np.float32)
    else:
        d2 = px * px + py * py
    inner = hardness * radius
    if radius - inner < 1e-6:
        out = (d2 <= np.float32(radius * radius)).astype(np.float32)
    else:
        u = np.sqrt(d2, dtype=np.float32)
        u -= np.float32(inner)
        u *= np.float32(1.0 / (radius - inner))
        np.clip(u, 0.0, 1.0, out=u)
        out = 1.0 - u * u * (3.0 - 2.0 * u)
    if behind is not None:
        out[behind] = 0.0
    return out


def test_capsule_weights_in_place_are_the_plain_expressions_bit_for_bit():
    rng = np.random.default_rng(11)
    for _ in range(400):
        radius = float(rng.uniform(0.5, 300))
        hardness = float(rng.choice([0.0, 1.0, rng.uniform()]))
        p0 = rng.uniform(-50, 350, 2)
        p1 = p0 + rng.normal(0, rng.choice([0.0, 1.0, 30.0, 300.0]), 2)
        y0, x0 = (int(v) for v in rng.integers(-10, 300, 2))
        box = (y0, y0 + int(rng.integers(1, 140)), x0, x0 + int(rng.integers(1, 140)))
        for cap in (True, False):
            got = capsule_weights(box, p0, p1, radius, hardness, start_cap=cap)
            want = plain_capsule_weights(box, p0, p1, radius, hardness, start_cap=cap)
            assert got.dtype == np.float32 and got.shape == want.shape
            np.testing.assert_array_equal(got.view(np.uint32), want.view(np.uint32))


# -- a stroke painted in slices is the stroke painted at once --------------------------

SLICED_BRUSHES = [
    (Brush(radius=90, hardness=0.5, opacity=1.0, target=0.0), 6),  # big, soft
    (Brush(radius=90, hardness=0.0, opacity=0.6, target=1.0), 30),
    (Brush(radius=60, hardness=1.0, opacity=0.8, target=0.3), 12),  # hard
    (Brush(radius=70, hardness=0.4, opacity=0.9, target=None), 8),  # erase
    (Brush(radius=5, hardness=0.5, opacity=1.0, target=1.0), 40),  # small
    (Brush(radius=3, hardness=1.0, opacity=0.5, target=None), 25),
]


def sliced(stroke, points, rng):
    """Queue the points, doing one tile of work (``run(deadline=0)``) now and then,
    and the rest at the end; the boxes the slices returned."""
    boxes = []
    for p in points:
        stroke.queue(p)
        for _ in range(int(rng.integers(0, 3))):
            boxes.append(stroke.run(deadline=0.0))
    while stroke.pending:
        boxes.append(stroke.run(deadline=0.0))
    return boxes


@pytest.mark.parametrize("brush, spread", SLICED_BRUSHES)
def test_a_stroke_painted_in_slices_is_bit_for_bit_the_stroke_painted_at_once(brush, spread):
    rng = np.random.default_rng(int(brush.radius + 10 * spread))
    before = rng.random((180, 230, 2), dtype=np.float32)
    before[rng.random(before.shape[:2]) < 0.3] = 0.0  # unpainted pixels too
    layer = Layer.from_array(before, tile=16)
    # partly off the layer: from inside, drifting out past the left edge
    h, w = layer.shape[:2]
    drift = np.linspace((0.0, 0.0), (-0.45 * w - brush.radius - 3 * spread, 0.2 * h), 30)
    points = (0.45 * w, 0.4 * h) + np.cumsum(rng.normal(0, spread / 3, (30, 2)), axis=0) + drift
    assert (points[:, 0] < -brush.radius).any() and (points[:, 0] > 0).any()
    whole = Stroke(Layer.from_array(before, tile=16), brush)
    for p in points:
        whole.to(p)
    at_once = px(whole.layer)
    stroke = Stroke(layer, brush)
    boxes = sliced(stroke, points, rng)
    assert len(boxes) > len(points)  # it did go in slices
    np.testing.assert_array_equal(px(layer).view(np.uint32), at_once.view(np.uint32))
    # and both are the reference computed in one go, where the stroke painted
    cover, expected = full_recompute(before, brush, points, tile=16)
    touched = cover > 0
    assert touched.sum() > 200 and not touched.all()
    np.testing.assert_array_equal(px(layer)[touched], expected[touched])
    # each slice's changes lie in the box it returned; together they are the stroke's
    assert stroke.box == whole.box
    moved = np.any(px(layer) != before, axis=2)
    for box in boxes:
        if box is not None:
            moved[box[0] : box[1], box[2] : box[3]] = False
    assert not moved.any()
    patch = stroke.finish()
    patch.swap()  # undo: exactly the layer before
    np.testing.assert_array_equal(px(layer).view(np.uint32), before.view(np.uint32))
    patch.swap()  # redo
    np.testing.assert_array_equal(px(layer).view(np.uint32), at_once.view(np.uint32))


def test_finishing_a_stroke_does_its_queued_work_first():
    layer = empty(200, 300, tile=32)
    stroke = Stroke(layer, Brush(radius=40, hardness=0.5, target=0.0))
    stroke.queue((50, 100))
    stroke.queue((250, 100))
    assert stroke.pending > 3 and not px(layer).any()
    patch = stroke.finish()
    assert stroke.pending == 0 and px(layer)[100, 150, 1] == 1.0
    patch.swap()
    assert not px(layer).any()


def test_a_deadline_stops_a_slice_after_a_tile_and_dropping_forgets_the_rest():
    layer = empty(200, 300, tile=32)
    stroke = Stroke(layer, Brush(radius=60, hardness=0.5, target=1.0))
    stroke.queue((150, 100))
    queued = stroke.pending
    box = stroke.run(deadline=0.0)  # (long past)
    assert stroke.pending == queued - 1
    assert box is not None and box[1] - box[0] <= 32 and box[3] - box[2] <= 32
    stroke.drop()
    assert stroke.pending == 0 and stroke.run() is None
    assert stroke.finish().box == box  # what was painted before the drop, no more
