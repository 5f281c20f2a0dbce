"""Layers of tiles: snapshots never change, writes copy shared tiles first, an
edit's replaced tiles swap back exactly, arrays follow by the tiles that changed."""

import numpy as np
import pytest

from pencilstudio.core.tiles import (
    Assembly,
    Derived,
    Layer,
    Tiles,
    box_of,
    changed,
    one_valued,
    tile_box,
    tiles_of,
)


def random_layer(rng, shape=(150, 230, 2), tile=32, empty=0.4):
    """A float32 layer with some all-zero tiles (left empty)."""
    array = rng.random(shape, dtype=np.float32)
    for key in tiles_of((0, shape[0], 0, shape[1]), tile):
        if rng.random() < empty:
            y0, y1, x0, x1 = tile_box(shape, key, tile)
            array[y0:y1, x0:x1] = 0
    return array


def test_a_layer_holds_its_array_and_leaves_zero_tiles_empty():
    rng = np.random.default_rng(0)
    array = random_layer(rng)
    layer = Layer.from_array(array, tile=32)
    np.testing.assert_array_equal(layer.array(), array)
    np.testing.assert_array_equal(np.asarray(layer), array)
    assert 0 < len(layer) < 5 * 8
    assert layer.nbytes < array.nbytes  # (the empty tiles cost nothing)
    box = (17, 133, 40, 201)
    np.testing.assert_array_equal(layer.read(box), array[17:133, 40:201])
    key = next(k for k in tiles_of((0, 150, 0, 230), 32) if k not in layer.keys())
    empty = layer.tile(key)  # (the shared empty tile)
    assert not empty.any() and not empty.flags.writeable and empty is layer.tile(key)
    y0, y1, x0, x1 = tile_box(array.shape, key, 32)
    assert empty.shape == (y1 - y0, x1 - x0, 2)


def test_a_snapshot_never_changes_and_costs_no_pixel_copy():
    rng = np.random.default_rng(1)
    array = random_layer(rng, empty=0.0)
    layer = Layer.from_array(array, tile=32)
    frozen = layer.snapshot()
    assert all(frozen.table[k] is layer.get(k) for k in layer.keys())  # (shared)
    layer.writable((1, 1))[:] = 7.0  # a write after it copies the tile first
    layer.write((0, 10, 0, 10), np.full((10, 10, 2), 3.0, np.float32))
    np.testing.assert_array_equal(frozen.array(), array)
    assert (layer.read((40, 60, 40, 60)) == 7.0).all()
    assert frozen.changed(layer.snapshot()) == {(1, 1), (0, 0)}


def test_a_tile_handed_out_is_shared_and_a_tile_of_its_own_is_written_in_place():
    layer = Layer((64, 64), np.float32, tile=32)
    own = layer.writable((0, 0))
    assert layer.writable((0, 0)) is own  # (its own: written in place)
    kept = layer.get((0, 0))  # someone keeps it (a stroke, for undo)
    tile = layer.writable((0, 0))
    assert tile is not kept  # (copied before the write)
    tile[:] = 1.0
    assert not kept.any()
    layer.snapshot()
    assert layer.writable((0, 0)) is not tile  # (shared by the snapshot)


def test_swap_puts_tiles_in_and_returns_those_they_replaced():
    rng = np.random.default_rng(2)
    before = random_layer(rng)
    layer = Layer.from_array(before, tile=32)
    edit = {key: None for key in list(layer.keys())[:3]}  # (made empty)
    edit[(4, 7)] = np.ones((22, 6, 2), np.float32)
    replaced = layer.swap(edit)
    assert (layer.read((128, 150, 224, 230)) == 1).all()
    assert replaced[(4, 7)] is None or not before[128:, 224:].any()
    layer.swap(replaced)  # undo
    np.testing.assert_array_equal(layer.array(), before)


def test_write_returns_what_undoes_it_and_leaves_cleared_tiles_empty():
    layer = Layer((100, 100), bool, tile=32)
    old = layer.write((10, 50, 10, 50), np.ones((40, 40), bool))
    assert set(old) == {(0, 0), (0, 1), (1, 0), (1, 1)} and len(layer) == 4
    layer.write((0, 100, 0, 100), np.zeros((100, 100), bool))
    assert len(layer) == 0
    layer.swap(old)
    assert len(layer) == 0 and not layer.array().any()


def test_tiles_of_one_value_share_one_array():
    tiles = Tiles.from_array(np.full((300, 300, 2), (0.5, 1.0), np.float32), tile=100)
    assert len(tiles) == 9 and len({id(t) for t in tiles.table.values()}) == 1
    assert (tiles.array() == (0.5, 1.0)).all()
    assert len(Tiles.from_array(np.zeros((300, 300), bool), 100)) == 0


@pytest.mark.parametrize("shape", [(300, 400), (300, 400, 2), (100, 70, 3), (129, 257)])
def test_one_valued_tiles_are_those_whose_pixels_all_equal_their_first(shape):
    """Row-wise, as each tile checked alone: a pixel differing in one channel, in
    the last pixel of a tile, in the narrower last tile; NaN is never one value."""
    h, w = shape[:2]
    array = np.full(shape, 0.5, np.float32)
    array[: h // 2, : w // 3] = 0.25
    array[5, min(127, w - 1)] = 0.5 + np.float32(1e-7)
    array[min(127, h - 1), min(255, w - 1)] = 0.75
    array[-1, -1, ...] = 0.0
    array[256:, 256:384] = np.nan  # (a whole tile where the photo is that big)
    if len(shape) == 3:
        array[min(50, h - 1) :, w // 2, -1] = 1.0  # (one channel differs)
    tiles = Tiles.from_array(array, tile=128)
    for y0 in range(0, h, 128):
        row = array[y0 : y0 + 128]
        got = one_valued(row, 128)
        for tx, x0 in enumerate(range(0, w, 128)):
            part = row[:, x0 : x0 + 128]
            assert got[tx] == bool((part == part[0, 0]).all()), (y0, x0)
    np.testing.assert_array_equal(tiles.array(), array)
    uniform = [k for k, t in tiles.table.items() if (t == t[0, 0]).all()]
    assert len({id(tiles.table[k]) for k in uniform}) == len(
        {(tiles.table[k].shape, tiles.table[k][0, 0].tobytes()) for k in uniform}
    )


@pytest.mark.parametrize("seed", range(4))
def test_an_assembly_follows_the_tiles_that_changed(seed):
    rng = np.random.default_rng(seed)
    layer = Layer.from_array(random_layer(rng), tile=32)
    assembly = Assembly()
    assert assembly.update(layer.snapshot()) == set(layer.keys())  # (from an empty layer)
    for _ in range(5):
        edit = {}
        for _ in range(int(rng.integers(0, 6))):
            key = (int(rng.integers(0, 5)), int(rng.integers(0, 8)))
            y0, y1, x0, x1 = tile_box(layer.shape, key, 32)
            edit[key] = (
                None if rng.random() < 0.3 else rng.random((y1 - y0, x1 - x0, 2), dtype=np.float32)
            )
        before = layer.snapshot()
        layer.swap(edit)
        after = layer.snapshot()
        assert (
            assembly.update(after)
            == after.changed(before)
            == {k for k in edit if before.table.get(k) is not after.table.get(k)}
        )
        np.testing.assert_array_equal(assembly.array, layer.array())
    other = Layer((10, 10, 2), np.float32)
    assert assembly.update(other.snapshot()) is None  # another shape: made anew
    assert assembly.array.shape == (10, 10, 2)


def test_changed_is_the_symmetric_difference_by_identity():
    a, b = np.zeros(3), np.zeros(3)
    assert changed({(0, 0): a, (0, 1): b}, {(0, 0): a, (0, 1): b.copy(), (1, 1): a}) == {
        (0, 1),
        (1, 1),
    }
    assert changed({(0, 0): a}, {}) == {(0, 0)}
    assert box_of((100, 100), [(0, 1), (2, 0)], 32) == (0, 96, 0, 64)
    assert box_of((100, 100), []) is None


def test_a_derived_layer_works_out_only_the_tiles_whose_inputs_changed():
    calls = []

    def count(pairs, shape, dtype):
        calls.append(len(pairs))
        out = np.zeros(shape, dtype)
        for i, tile in pairs:
            out += (i + 1) * tile
        return out

    a = Layer.from_array(np.ones((64, 96), np.int32), tile=32)
    b = Layer((64, 96), np.int32, tile=32)
    derived = Derived(count, (64, 96), np.int32, tile=32)
    derived.update([a.snapshot(), b.snapshot()])
    assert len(calls) == 6 and derived.changed == set(a.keys())
    b.write((0, 10, 0, 10), np.ones((10, 10), np.int32))
    derived.update([a.snapshot(), b.snapshot()])
    assert derived.changed == {(0, 0)} and len(calls) == 7
    assert (
        derived.tiles.read((0, 1, 0, 1))[0, 0] == 3
        and derived.tiles.read((20, 21, 0, 1))[0, 0] == 1
    )
    derived.update([b.snapshot(), a.snapshot()])  # (the order changed: all again)
    assert len(calls) == 13 and derived.tiles.read((0, 1, 0, 1))[0, 0] == 3
    assert derived.tiles.read((20, 21, 0, 1))[0, 0] == 2
