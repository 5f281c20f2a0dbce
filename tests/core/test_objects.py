import numpy as np
import pytest

from pencilstudio.core.brush import capsule_weights, front_box, pieces, segment_box
from pencilstudio.core.mask import rho_from_labels
from pencilstudio.core.objects import (
    ObjectStroke,
    SceneObject,
    contour_coherence,
    cut_out_change,
    labels_from_masks,
    set_mask,
    tiled_labels,
)
from pencilstudio.core.outline import max_difference, min_difference, outline_strength
from pencilstudio.core.tiles import TILE, Layer
from pencilstudio.errors import PencilError


def layers(masks, tile=TILE):
    return [Layer.from_array(m, tile) for m in masks]


def arrays(masks):
    return [np.asarray(m) for m in masks]


def scene(kind: int, size=96, noise=0.003):
    """Synthetic overlapping objects of distinct brightness, with their true labels.

    Sensor noise adds outline strength on both sides of every boundary alike, so
    it lowers the measure; 0.003 is about one 8-bit level.
    """
    rng = np.random.default_rng(kind)
    yy, xx = np.mgrid[:size, :size]
    count = 3 + kind % 2
    levels = rng.permutation(np.linspace(0.08, 0.92, count + 1))  # >= 0.17 apart
    g = np.full((size, size), levels[0], np.float32)
    masks = []
    for level in levels[1:]:
        cy, cx, r = rng.uniform(25, 70), rng.uniform(25, 70), rng.uniform(14, 26)
        if rng.random() < 0.5:
            m = (yy - cy) ** 2 + (xx - cx) ** 2 < r**2
        else:
            m = (np.abs(yy - cy) < r) & (np.abs(xx - cx) < r * 0.8)
        g[m] = level
        masks.append(m)
    g += rng.normal(0, noise, g.shape).astype(np.float32)
    return np.clip(g, 0, 1), labels_from_masks(masks)


def strength(g, rho, n=5):
    return outline_strength(max_difference(g, n), min_difference(g, n), rho)


@pytest.mark.parametrize("kind", range(8))
def test_depth_ordered_rho_is_coherent(kind):
    g, labels = scene(kind)
    rho = rho_from_labels(g, labels, 5)
    assert contour_coherence(strength(g, rho), labels, 5) >= 0.95


def test_coherence_scale():
    yy, xx = np.mgrid[:64, :64]
    inside = (yy - 32) ** 2 + (xx - 32) ** 2 < 18**2
    g = np.where(inside, 0.9, 0.1).astype(np.float32)
    labels = inside.astype(np.uint8)
    # the paper's default rho = 1 puts the contour of a bright object outside it
    assert contour_coherence(strength(g, None), labels, 5) < 0.05
    # a symmetric gradient operator scores about one half
    gy, gx = np.gradient(g)
    assert contour_coherence(np.hypot(gx, gy).astype(np.float32), labels, 5) == pytest.approx(
        0.5, abs=0.1
    )


def test_labels_follow_depth_and_visibility():
    a = np.zeros((4, 4), bool)
    b = np.zeros((4, 4), bool)
    a[:3, :3] = True
    b[1:, 1:] = True
    labels = labels_from_masks([a, b])
    assert labels[0, 0] == 1 and labels[1, 1] == 2 and labels[3, 0] == 0
    assert labels_from_masks([a, b], [True, False])[1, 1] == 1
    assert labels_from_masks([a], [False]) is None


def test_labels_take_any_nonzero_uint8_mask_and_go_past_255_objects():
    masks = [np.zeros((3, 400), np.uint8) for _ in range(300)]
    for k, m in enumerate(masks):
        m[:, k : k + 2] = 255 if k % 2 else 1  # each covers the next one's first column
    labels = labels_from_masks(masks)
    assert labels.dtype == np.uint16
    np.testing.assert_array_equal(labels[0, :301], np.arange(1, 302).clip(max=300))
    assert not labels[:, 301:].any()


def test_a_scene_object_checks_its_fields():
    mask = np.zeros((4, 4), bool)
    assert SceneObject("cup", [1, 2, 3], True, mask).colour == (1, 2, 3)
    with pytest.raises(PencilError, match="colour must be three whole numbers"):
        SceneObject("cup", (300, 0, 0), True, mask)
    with pytest.raises(PencilError, match="visible must be true or false"):
        SceneObject("cup", (1, 2, 3), 1, mask)
    with pytest.raises(PencilError, match=r"its mask must be an \(H, W\) bool array"):
        SceneObject("cup", (1, 2, 3), True, np.zeros((4, 4), np.float32))
    assert SceneObject("cup", (1, 2, 3), True, Layer((4, 4), bool)).visible  # (the editor's)


def disc(shape, cx, cy, r):
    yy, xx = np.mgrid[: shape[0], : shape[1]]
    return (xx + 0.5 - cx) ** 2 + (yy + 0.5 - cy) ** 2 <= r * r


def test_painting_the_front_object_over_the_back_one_leaves_the_back_ones_mask_as_it_was():
    shape = (600, 800)  # 5 x 7 tiles
    back, front = layers([np.ones(shape, bool), np.zeros(shape, bool)])
    stroke = ObjectStroke(front, radius=20, hardness=1.0, erase=False)
    assert stroke.to((50, 60)) == (40, 81, 30, 71)
    stroke.to((750, 560))
    patch = stroke.finish()
    painted = np.asarray(front)
    assert painted[60, 50] and painted[560, 750] and not painted[300, 50]
    assert np.asarray(back).all()  # the object behind keeps what it had
    np.testing.assert_array_equal(labels_from_masks(arrays([back, front])), 1 + painted)
    # hidden (or removed), the front object gives its area back: no hole
    assert (labels_from_masks(arrays([back, front]), [True, False]) == 1).all()
    assert patch.box == stroke.box
    patch.swap()  # undo
    assert len(front) == 0 and np.asarray(back).all()  # (empty again: its tiles gone)
    patch.swap()  # redo
    np.testing.assert_array_equal(np.asarray(front), painted)
    # only the painted mask's changed tiles are kept
    assert [layer for layer, _ in patch.tiles] == [front]
    assert patch.nbytes == 0  # (they were empty: nothing to keep)


def test_erasing_the_front_object_shows_the_one_behind_again():
    shape = (64, 64)
    back, front = layers([disc(shape, 32, 32, 30), disc(shape, 32, 32, 20)])
    before = arrays([back, front])
    stroke = ObjectStroke(front, radius=5, hardness=1.0, erase=True)
    stroke.to((32, 32))
    patch = stroke.finish()
    erased = before[1] & ~np.asarray(front)
    assert erased[30:34, 30:34].all()
    np.testing.assert_array_equal(np.asarray(back), before[0])  # never erased from
    assert (labels_from_masks(arrays([back, front]))[erased] == 1).all()  # the cup, not a hole
    assert [layer for layer, _ in patch.tiles] == [front]
    patch.swap()
    np.testing.assert_array_equal(np.asarray(front), before[1])
    empty = Layer(shape, bool)
    assert ObjectStroke(empty, 5, 1.0, True).to((32, 32)) is None  # nothing to erase
    assert ObjectStroke(empty, 5, 1.0, False).finish() is None  # never moved
    outside = ObjectStroke(empty, 5, 1.0, False)
    assert outside.to((-50, -50)) is None and outside.finish() is None


def test_set_mask_makes_an_object_exactly_the_cut_out_and_undoes():
    shape = (40, 50)
    before = [disc(shape, 20, 20, 15), disc(shape, 35, 20, 10)]
    back, front = layers(before, tile=16)
    new = np.zeros(shape, bool)
    new[5:35, 10:30] = True
    patch = set_mask(front, new)
    np.testing.assert_array_equal(np.asarray(front), new)
    np.testing.assert_array_equal(np.asarray(back), before[0])  # the one behind kept whole
    patch.swap()
    np.testing.assert_array_equal(np.asarray(front), before[1])
    patch.swap()
    np.testing.assert_array_equal(np.asarray(front), new)
    assert set_mask(front, new.copy()) is None  # no change, no patch


@pytest.mark.parametrize("seed", range(5))
def test_set_mask_keeps_the_tiles_it_does_not_change(seed):
    rng = np.random.default_rng(seed)
    shape = (60, 80)
    old = np.zeros(shape, bool)
    y, x = rng.integers(0, 40), rng.integers(0, 60)
    old[y : y + 20, x : x + 20] = True
    old[:3, :3] = True  # far from the change
    mask = Layer.from_array(old, tile=16)
    kept = mask.get((0, 0))
    new = old.copy()
    y, x = rng.integers(16, 30), rng.integers(16, 40)
    new[y : y + 30, x : x + 35] = ~new[y : y + 30, x : x + 35]
    patch = set_mask(mask, new)
    np.testing.assert_array_equal(np.asarray(mask), new)
    assert mask.get((0, 0)) is kept  # (not copied: the same tile)
    assert patch.box == (y, y + 30, x, x + 35) and (0, 0) not in patch.tiles[0][1]
    patch.swap()
    np.testing.assert_array_equal(np.asarray(mask), old)


@pytest.mark.parametrize("seed", range(12))
def test_a_cut_out_worked_out_ahead_is_set_mask(seed):
    """What a job works out for a cut-out from snapshots of the masks, once made,
    is what set_mask does, and its patch undoes it (objects it overlaps, a hidden
    one, a new object); it writes no mask, and changes no other object's."""
    shape = (240, 320)
    rng = np.random.default_rng(seed)

    def blob():
        return disc(shape, rng.uniform(40, 280), rng.uniform(40, 200), rng.uniform(15, 80))

    objects = tuple(
        SceneObject(f"o{i}", (9, 9, 9), bool(rng.random() > 0.2), Layer.from_array(blob()))
        for i in range(4)
    )
    new = blob()
    into = int(rng.integers(-1, len(objects)))  # (-1: a new object)
    target = objects[into].mask if into >= 0 else None
    masks = [Layer.from_array(np.asarray(o.mask)) for o in objects]
    masks += [] if into >= 0 else [Layer(shape, bool)]
    expected = set_mask(masks[into], new)

    before = arrays(o.mask for o in objects)
    cut = cut_out_change(objects, [o.mask.snapshot() for o in objects], new, target)
    for o, b in zip(objects, before, strict=True):
        np.testing.assert_array_equal(np.asarray(o.mask), b)  # nothing written yet
    assert cut.index == into and cut.patch.box == expected.box
    cut.patch.swap()
    after = [o.mask for o in objects] + ([] if into >= 0 else [cut.mask])
    for got, want in zip(after, masks, strict=True):
        np.testing.assert_array_equal(np.asarray(got), np.asarray(want))
    cut.patch.swap()  # undo
    for got, b in zip(after, [*before, np.zeros(shape, bool)], strict=False):
        np.testing.assert_array_equal(np.asarray(got), b)


def test_an_empty_cut_out_makes_no_object():
    objects = (SceneObject("o", (9, 9, 9), True, Layer((40, 50), bool)),)
    empty = np.zeros((40, 50), bool)
    assert cut_out_change(objects, [objects[0].mask.snapshot()], empty, None) is None


# -- an object stroke paints each segment's front, tile by tile, in slices -------------


def one_go_region(shape, points, radius, hardness, tile):
    """What an object stroke covers, computed in one go: each segment's capsule over
    its whole box (the first a whole dab, the others their front only), > 1/2."""
    region = np.zeros(shape, bool)
    last = None
    for point in points:
        p1 = (float(point[0]), float(point[1]))
        p0 = p1 if last is None else last
        for a, b in pieces(p0, p1, max(tile, 2.0 * radius)):
            first = last is None
            box = (segment_box if first else front_box)(shape, a, b, radius)
            if box is not None:
                y0, y1, x0, x1 = box
                w = capsule_weights(box, a, b, radius, hardness, start_cap=first)
                region[y0:y1, x0:x1] |= w > 0.5
        last = p1
    return region


def three_objects(rng, shape):
    return [rng.random(shape) < p for p in (0.5, 0.3, 0.2)]  # (overlapping)


@pytest.mark.parametrize(
    "radius, hardness, erase, spread",
    [
        (60.0, 0.5, False, 8),  # big, soft
        (45.0, 1.0, False, 25),  # hard
        (50.0, 0.2, True, 10),  # erase
        (4.0, 0.5, False, 30),  # small
        (3.0, 1.0, True, 20),
    ],
)
def test_an_object_stroke_in_slices_paints_exactly_the_one_go_region(
    radius, hardness, erase, spread
):
    rng = np.random.default_rng(int(radius * 7 + spread))
    shape = (170, 220)
    before = three_objects(rng, shape)
    masks = layers(before, tile=16)
    # from inside, drifting out past the right edge
    drift = np.linspace((0.0, 0.0), (0.5 * shape[1] + radius + 3 * spread, -0.1 * shape[0]), 25)
    points = (0.5 * shape[1], 0.5 * shape[0]) + np.cumsum(rng.normal(0, spread / 3, (25, 2)), 0)
    points = points + drift
    assert (points[:, 0] > shape[1] + radius).any()
    stroke = ObjectStroke(masks[1], radius, hardness, erase)
    boxes, left = [], []
    for p in points:
        stroke.queue(p)
        for _ in range(int(rng.integers(0, 3))):
            boxes.append(stroke.run(deadline=0.0))  # one tile
            left.append(stroke.pending)
    while stroke.pending:
        boxes.append(stroke.run(deadline=0.0))
    assert sum(n > 0 for n in left) > 5  # slices left work queued

    region = one_go_region(shape, points, radius, hardness, tile=16)
    assert region.sum() > 50 and not region.all()
    expected = [m.copy() for m in before]
    expected[1][region] = not erase  # (the other objects never change)
    for got, want in zip(masks, expected, strict=True):
        np.testing.assert_array_equal(np.asarray(got), want)
    # each change inside a box a slice returned
    moved = np.logical_or.reduce([np.asarray(m) != b for m, b in zip(masks, before, strict=True)])
    for box in boxes:
        if box is not None:
            moved[box[0] : box[1], box[2] : box[3]] = False
    assert not moved.any()
    # and painted at once, the same
    again = layers(before, tile=16)
    at_once = ObjectStroke(again[1], radius, hardness, erase)
    for p in points:
        at_once.to(p)
    for got, want in zip(again, expected, strict=True):
        np.testing.assert_array_equal(np.asarray(got), want)
    patch = stroke.finish()
    patch.swap()  # undo
    for got, want in zip(masks, before, strict=True):
        np.testing.assert_array_equal(np.asarray(got), want)
    patch.swap()  # redo
    for got, want in zip(masks, expected, strict=True):
        np.testing.assert_array_equal(np.asarray(got), want)


def test_a_move_of_a_big_object_brush_computes_its_front_only(monkeypatch):
    from pencilstudio.core import objects as objects_module

    computed = []
    weights = objects_module.capsule_weights

    def counting(box, *args, **kwargs):
        computed.append((box[1] - box[0]) * (box[3] - box[2]))
        return weights(box, *args, **kwargs)

    monkeypatch.setattr(objects_module, "capsule_weights", counting)
    masks = [Layer((1200, 1600), bool)]
    stroke = ObjectStroke(masks[0], radius=400, hardness=0.5, erase=False)
    stroke.to((800, 600))
    assert sum(computed) > 0.9 * 801 * 801  # the first dab: all of it
    computed.clear()
    stroke.to((806, 603))
    box = segment_box(masks[0].shape, (800, 600), (806, 603), 400)
    # (the whole segment box before; now the front, less the tiles painted throughout)
    assert 0 < sum(computed) < 0.5 * (box[1] - box[0]) * (box[3] - box[2])


def random_discs(rng, n=5, shape=(90, 120)):
    """``n`` overlapping discs of random centres and radii: a scene of objects."""
    yy, xx = np.mgrid[: shape[0], : shape[1]]
    h, w = shape
    return [
        (yy - rng.uniform(0, h)) ** 2 + (xx - rng.uniform(0, w)) ** 2 < rng.uniform(10, 50) ** 2
        for _ in range(n)
    ]


@pytest.mark.parametrize("seed", range(10))
def test_tiled_labels_follow_every_edit_and_work_out_only_the_tiles_it_changed(seed):
    """The labels worked out tile by tile after a stroke, a hide, a move in depth or
    a removal are those made again from the masks; only the tiles where the masks
    changed (and, for a list edit, where the objects in front lie) are worked out."""
    rng = np.random.default_rng(seed)
    masks = layers(random_discs(rng, 5, (200, 260)), tile=32)

    def check(shown, derived):
        want = labels_from_masks([np.asarray(m) for m in shown])
        np.testing.assert_array_equal(derived.tiles.array(), want)

    def frozen(shown):
        return [m.snapshot() for m in shown]

    labels = tiled_labels(frozen(masks))
    check(masks, labels)
    assert labels.changed == set().union(*(m.keys() for m in masks))
    # a stroke on one object: the tiles it changed only
    before = frozen(masks)
    stroke = ObjectStroke(masks[2], radius=30, hardness=1.0, erase=False)
    stroke.to((60, 50))
    stroke.finish()
    after = frozen(masks)
    edited = set().union(*(a.changed(b) for a, b in zip(after, before, strict=True)))
    assert edited and edited <= {(ty, tx) for ty in range(3) for tx in range(3)}
    again = tiled_labels(after, labels)
    assert again is labels and labels.changed == edited
    check(masks, labels)
    # hidden (or removed): where it lay, and where the objects in front of it lie
    k = int(rng.integers(0, 5))
    shown = masks[:k] + masks[k + 1 :]
    tiled_labels(frozen(shown), labels)
    check(shown, labels)
    assert labels.changed <= set().union(*(m.keys() for m in masks[k:]))
    # one moved in depth
    i, j = rng.choice(4, 2, replace=False)
    order = [shown[n] for n in range(4) if n != i]
    order.insert(j, shown[i])
    tiled_labels(frozen(order), labels)
    check(order, labels)
    # nothing changed: nothing worked out
    assert not tiled_labels(frozen(order), labels).changed
    assert tiled_labels([]) is None


def test_tiled_labels_go_past_255_objects():
    masks = [np.zeros((3, 400), bool) for _ in range(300)]
    for k, m in enumerate(masks):
        m[:, k : k + 2] = True
    derived = tiled_labels([m.snapshot() for m in layers(masks)])
    assert derived.tiles.dtype == np.uint16
    np.testing.assert_array_equal(derived.tiles.array(), labels_from_masks(masks))
