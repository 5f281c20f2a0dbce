"""Layers made of tiles, shared copy-on-write (MyPaint's tiled surface).

A layer of shape ``(H, W)`` or ``(H, W, C)`` is a table from tile position
``(row, column)`` to a small array: the pixels of :func:`tile_box` of that
position. A position missing from the table is an empty tile (all zeros), which
costs nothing: :meth:`Tiles.tile` gives one shared read-only array for it.

:class:`Layer` is the layer being edited; :class:`Tiles` is a layer at one
moment, never changed. :meth:`Layer.snapshot` is a copy of the table, whatever
the layer's size: from then on every tile it holds is shared, and the layer
writes a shared tile only after putting a private copy of it in its table
(:meth:`Layer.writable`). The layer knows which tiles are its own (those it
copied since its tiles were last handed out), never by counting references, so
nothing a snapshot, an undo step or a job holds is ever written.

An edit replaces tiles and keeps the ones it replaced (:meth:`Layer.swap`
exchanges them back: undo and redo). What differs between two tables is the
positions whose tiles are not the same objects (:func:`changed`): what to
redraw, what to bring an array up to date with (:class:`Assembly`), what a
layer derived tile by tile must work out again (:class:`Derived`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence

import numpy as np

Box = tuple[int, int, int, int]  # (y0, y1, x0, x1), end-exclusive
Key = tuple[int, int]  # (row, column) of a tile
#: Side of a tile in pixels.
TILE = 128


def tiles_of(box: Box, tile: int = TILE) -> Iterator[Key]:
    """The (row, column) of every tile that ``box`` touches."""
    y0, y1, x0, x1 = box
    for ty in range(y0 // tile, (y1 - 1) // tile + 1):
        for tx in range(x0 // tile, (x1 - 1) // tile + 1):
            yield ty, tx


def tile_box(shape: tuple[int, ...], key: Key, tile: int = TILE) -> Box:
    """The pixels of tile ``key`` = (row, column), clipped to ``shape``."""
    ty, tx = key
    h, w = shape[:2]
    return ty * tile, min((ty + 1) * tile, h), tx * tile, min((tx + 1) * tile, w)


def all_tiles(shape: tuple[int, ...], tile: int = TILE) -> Iterator[Key]:
    """Every tile position of a layer of ``shape``."""
    h, w = shape[:2]
    if h and w:
        yield from tiles_of((0, h, 0, w), tile)


def box_of(shape: tuple[int, ...], keys: Iterable[Key], tile: int = TILE) -> Box | None:
    """The smallest box holding the tiles ``keys`` (None for none)."""
    keys = list(keys)
    if not keys:
        return None
    rows, cols = [k[0] for k in keys], [k[1] for k in keys]
    y0, _, x0, _ = tile_box(shape, (min(rows), min(cols)), tile)
    _, y1, _, x1 = tile_box(shape, (max(rows), max(cols)), tile)
    return y0, y1, x0, x1


@functools.cache
def _empty(shape: tuple[int, ...], dtype: np.dtype) -> np.ndarray:
    tile = np.zeros(shape, dtype)
    tile.flags.writeable = False
    return tile


def unique_bytes(tiles: Iterable[np.ndarray | None]) -> int:
    """Bytes of ``tiles``, each array once (None for an empty tile: nothing)."""
    return sum({id(t): t.nbytes for t in tiles if t is not None}.values())


def one_valued(row: np.ndarray, tile: int = TILE) -> np.ndarray:
    """Whether each tile of a row of tiles holds one value throughout (each pixel,
    every channel, ``==`` the tile's first), one bool a tile from the left.
    ``row`` is at most ``tile`` rows of a layer, its whole width: the full tiles
    are checked in whole-array calls, then the narrower last one (not a Python
    loop over tiles, which holds the GIL between them)."""
    h, w = row.shape[:2]
    c = int(np.prod(row.shape[2:]))
    full = w - w % tile
    out = np.empty(-(-w // tile), bool)
    for x0, x1, side in ((0, full, tile), (full, w, w - full)):
        if x0 < x1:
            n = (x1 - x0) // side
            # each tile's rows as runs of side * c values (a view of a C-ordered
            # row), against its first pixel repeated along the run
            block = row[:, x0:x1].reshape(h, n, side * c)
            first = np.tile(block[0, :, :c], (1, side))
            out[x0 // tile : x0 // tile + n] = (block == first).all(axis=(0, 2))
    return out


def changed(a: Mapping[Key, np.ndarray], b: Mapping[Key, np.ndarray]) -> set[Key]:
    """The positions whose tiles differ between two tables: not the same object
    (the symmetric difference of their items)."""
    out = {k for k, t in a.items() if b.get(k) is not t}
    out.update(k for k in b if k not in a)
    return out


class _Reading:
    """What a layer and its snapshots read alike (``shape``, ``dtype``, ``tile``
    (the side of a tile) and ``_table``)."""

    shape: tuple[int, ...]
    dtype: np.dtype
    tile_size: int
    _table: dict

    def box(self, key: Key) -> Box:
        """The pixels of the tile at ``key``."""
        return tile_box(self.shape, key, self.tile_size)

    def _tile_shape(self, key: Key) -> tuple[int, ...]:
        y0, y1, x0, x1 = self.box(key)
        return (y1 - y0, x1 - x0, *self.shape[2:])

    def tile(self, key: Key) -> np.ndarray:
        """The pixels of tile ``key``, read-only: the shared empty tile where there
        is none. (Of a :class:`Layer`, read them at once: the layer may write its
        own tiles later.)"""
        tile = self._table.get(key)
        if tile is None:
            return _empty(self._tile_shape(key), self.dtype)
        view = tile.view()
        view.flags.writeable = False
        return view

    def keys(self):
        """The positions of the tiles that are not empty."""
        return self._table.keys()

    def __len__(self) -> int:
        return len(self._table)

    @property
    def nbytes(self) -> int:
        """Bytes of the tiles held (the empty ones cost nothing; a tile shared by
        several positions, once)."""
        return unique_bytes(self._table.values())

    def read(self, box: Box) -> np.ndarray:
        """The pixels of ``box`` as a new array."""
        y0, y1, x0, x1 = box
        out = np.zeros((y1 - y0, x1 - x0, *self.shape[2:]), self.dtype)
        if y0 >= y1 or x0 >= x1:
            return out
        for key in tiles_of(box, self.tile_size):
            tile = self._table.get(key)
            if tile is None:
                continue
            ty0, ty1, tx0, tx1 = self.box(key)
            a0, a1, b0, b1 = max(ty0, y0), min(ty1, y1), max(tx0, x0), min(tx1, x1)
            out[a0 - y0 : a1 - y0, b0 - x0 : b1 - x0] = tile[
                a0 - ty0 : a1 - ty0, b0 - tx0 : b1 - tx0
            ]
        return out

    def array(self) -> np.ndarray:
        """The whole layer as a new array (the empty tiles' pages are never written)."""
        out = np.zeros(self.shape, self.dtype)
        for key, tile in self._table.items():
            y0, y1, x0, x1 = self.box(key)
            out[y0:y1, x0:x1] = tile
        return out

    def __array__(self, dtype=None, copy=None):
        out = self.array()
        return out if dtype is None else out.astype(dtype, copy=False)


class Tiles(_Reading):
    """A layer at one moment: its shape, dtype and tile table, never changed.

    Examples
    --------
    >>> layer = Layer((300, 200), bool)
    >>> replaced = layer.write((10, 20, 10, 20), np.ones((10, 10), bool))
    >>> frozen = layer.snapshot()
    >>> replaced = layer.write((10, 20, 10, 20), np.zeros((10, 10), bool))
    >>> int(frozen.array().sum()), int(layer.array().sum())
    (100, 0)
    """

    __slots__ = ("shape", "dtype", "tile_size", "_table")

    def __init__(
        self, shape: tuple[int, ...], dtype, table: Mapping[Key, np.ndarray] = (), tile: int = TILE
    ):
        self.shape = tuple(shape)
        self.dtype = np.dtype(dtype)
        self.tile_size = tile
        self._table = dict(table)

    @classmethod
    def from_array(cls, array: np.ndarray, tile: int = TILE) -> Tiles:
        """The tiles of ``array`` (see :meth:`from_rows`)."""
        rows = ((y0, array[y0 : y0 + tile]) for y0 in range(0, array.shape[0], tile))
        return cls.from_rows(array.shape, array.dtype, rows, tile)

    @classmethod
    def from_rows(
        cls,
        shape: tuple[int, ...],
        dtype,
        rows: Iterable[tuple[int, np.ndarray]],
        tile: int = TILE,
    ) -> Tiles:
        """The layer of the rows of tiles ``rows`` gives, (y0, its pixels: the
        layer's rows from ``y0``, a multiple of ``tile``, to the next or the
        layer's end, its whole width), each tile copied (the row may be reused
        once the next is asked for): all-zero tiles are left empty, and tiles of
        one value throughout (:func:`one_valued`) share one array (a constant
        layer holds a tile or two). Rows not given are empty; a layer made a row
        at a time never has its pixels whole."""
        table, shared = {}, {}
        for y0, row in rows:
            row = np.asarray(row, dtype)
            for tx, uniform in enumerate(one_valued(row, tile)):
                part = row[:, tx * tile : (tx + 1) * tile]
                if not uniform:
                    table[y0 // tile, tx] = part.copy()
                elif (first := part[0, 0]).any():
                    kind = (part.shape, np.asarray(first).tobytes())
                    if kind not in shared:
                        shared[kind] = part.copy()
                    table[y0 // tile, tx] = shared[kind]
        return cls(shape, dtype, table, tile)

    @property
    def table(self) -> Mapping[Key, np.ndarray]:
        """Position -> tile (arrays nothing writes)."""
        return self._table

    def changed(self, other: Tiles) -> set[Key]:
        """The positions whose tiles differ from ``other``'s (:func:`changed`)."""
        return changed(self._table, other._table)


class Layer(_Reading):
    """A layer being edited, on one thread.

    Parameters
    ----------
    shape : tuple
        (H, W) or (H, W, C).
    dtype
        Of its pixels.
    tiles : Tiles, optional
        What it starts as (shared, never written); empty by default.
    tile : int
        Side of its tiles (that of ``tiles`` if given).
    """

    def __init__(
        self, shape: tuple[int, ...], dtype, tiles: Tiles | None = None, *, tile: int = TILE
    ) -> None:
        self.shape = tuple(shape)
        self.dtype = np.dtype(dtype)
        self.tile_size = tile if tiles is None else tiles.tile_size
        if tiles is not None and (tiles.shape, tiles.dtype) != (self.shape, self.dtype):
            raise ValueError(f"tiles of {tiles.shape} {tiles.dtype} for a layer of {self.shape}")
        self._table = {} if tiles is None else dict(tiles._table)
        self._own: set[Key] = set()  # tiles copied since the table was last handed out

    @classmethod
    def from_array(cls, array: np.ndarray, tile: int = TILE) -> Layer:
        """A layer holding a copy of ``array``."""
        return cls(array.shape, array.dtype, Tiles.from_array(array, tile))

    def snapshot(self) -> Tiles:
        """The layer as it is now, never changed: a copy of the table, after which
        every tile is shared (the layer copies one before it writes it)."""
        self._own = set()
        return Tiles(self.shape, self.dtype, self._table, self.tile_size)

    def copy(self) -> Tiles:
        """A copy of the layer as it is now: its :meth:`snapshot` (no pixel copied)."""
        return self.snapshot()

    def get(self, key: Key) -> np.ndarray | None:
        """The tile at ``key`` (None where empty), to keep: from now on it is shared."""
        self._own.discard(key)
        return self._table.get(key)

    def writable(self, key: Key) -> np.ndarray:
        """The tile at ``key`` to write in place now: the layer's own, copied first
        if it is shared (or made, zeros, where empty). Do not keep it."""
        if key not in self._own:
            tile = self._table.get(key)
            self._table[key] = (
                np.zeros(self._tile_shape(key), self.dtype) if tile is None else (tile.copy())
            )
            self._own.add(key)
        return self._table[key]

    def swap(self, tiles: Mapping[Key, np.ndarray | None]) -> dict[Key, np.ndarray | None]:
        """Put ``tiles`` in (None: empty) and return those they replace: an undo
        swaps back what an edit replaced. The tiles put in are shared."""
        old = {}
        for key, tile in tiles.items():
            old[key] = self._table.pop(key, None) if tile is None else self._table.get(key)
            if tile is not None:
                self._table[key] = tile
            self._own.discard(key)
        return old

    def write(self, box: Box, values: np.ndarray) -> dict[Key, np.ndarray | None]:
        """Write ``values`` into ``box``; returns the tiles replaced (for
        :meth:`swap`). Tiles left all zero become empty."""
        y0, y1, x0, x1 = box
        new = {}
        for key in tiles_of(box, self.tile_size):
            ty0, ty1, tx0, tx1 = self.box(key)
            a0, a1, b0, b1 = max(ty0, y0), min(ty1, y1), max(tx0, x0), min(tx1, x1)
            tile = np.array(self.tile(key))
            tile[a0 - ty0 : a1 - ty0, b0 - tx0 : b1 - tx0] = values[
                a0 - y0 : a1 - y0, b0 - x0 : b1 - x0
            ]
            new[key] = tile if tile.any() else None
        return self.swap(new)


class Assembly:
    """A whole array kept equal to the newest :class:`Tiles` given, by copying in
    only the tiles that changed (a render's source, on the render's thread).

    Examples
    --------
    >>> layer, assembly = Layer((300, 200, 2), np.float32), Assembly()
    >>> layer.write((0, 10, 0, 10), np.ones((10, 10, 2), np.float32))
    {(0, 0): None}
    >>> assembly.update(layer.snapshot())  # (from an empty layer)
    {(0, 0)}
    >>> replaced = layer.write((200, 210, 0, 10), np.ones((10, 10, 2), np.float32))
    >>> assembly.update(layer.snapshot())
    {(1, 0)}
    >>> float(assembly.array.sum())
    400.0
    """

    def __init__(self) -> None:
        self.array: np.ndarray | None = None
        self.tiles: Tiles | None = None

    def update(self, tiles: Tiles) -> set[Key] | None:
        """Bring :attr:`array` up to ``tiles``; returns the positions that changed
        since the last tiles (the first time: since an empty layer), or None when
        the array is made anew for another shape, dtype or tile size."""
        old, self.tiles = self.tiles, tiles
        if old is None:
            self.array = tiles.array()
            return set(tiles.keys())
        if (old.shape, old.dtype, old.tile_size) != (tiles.shape, tiles.dtype, tiles.tile_size):
            self.array = tiles.array()
            return None
        keys = tiles.changed(old)
        for key in keys:
            tile = tiles.table.get(key)
            y0, y1, x0, x1 = tiles.box(key)
            self.array[y0:y1, x0:x1] = 0 if tile is None else tile
        return keys


class Derived:
    """A layer worked out tile by tile from other layers' tiles (the object labels
    from the masks), each tile again only where the tiles it comes from changed.

    Parameters
    ----------
    func : callable
        ``func(pairs, shape, dtype)``: the tile at one position from ``pairs``, the
        (input index, tile) of the inputs whose tile there is not empty, for a
        tile of ``shape`` and ``dtype``; None for an empty tile. It is called only
        where some input tile is not empty.
    shape, dtype
        Of the layer it makes.
    """

    def __init__(self, func: Callable, shape: tuple[int, ...], dtype, tile: int = TILE) -> None:
        self.func = func
        self.shape = tuple(shape)
        self.dtype = np.dtype(dtype)
        self.tile_size = tile
        self.tiles = Tiles(self.shape, self.dtype, tile=tile)
        self._made: dict[Key, tuple] = {}  # position -> the pairs its tile was made from
        self.changed: set[Key] = set()  # the positions the last update worked out again

    def update(self, inputs: Sequence[Tiles]) -> set[Key]:
        """Work out the tiles whose inputs changed; returns their positions (the new
        layer is :attr:`tiles`)."""
        pairs: dict[Key, list] = {}
        for i, layer in enumerate(inputs):
            for key, tile in layer.table.items():
                pairs.setdefault(key, []).append((i, tile))
        table, made, keys = dict(self.tiles.table), {}, set()
        for key in self._made.keys() | pairs.keys():
            now = tuple(pairs.get(key, ()))
            before = self._made.get(key)
            if now:
                made[key] = now
            if (
                before is not None
                and len(before) == len(now)
                and all(i == j and a is b for (i, a), (j, b) in zip(before, now, strict=True))
            ):
                continue
            tile = self.func(now, self._tile_shape(key), self.dtype) if now else None
            if tile is None:
                table.pop(key, None)
            else:
                table[key] = tile
            keys.add(key)
        self._made, self.changed = made, keys
        self.tiles = Tiles(self.shape, self.dtype, table, self.tile_size)
        return keys

    def _tile_shape(self, key: Key) -> tuple[int, ...]:
        y0, y1, x0, x1 = tile_box(self.shape, key, self.tile_size)
        return (y1 - y0, x1 - x0, *self.shape[2:])
