"""The full-resolution tiles on screen: the drawing past the preview's scale.

Zoomed in past the preview's scale, the canvas shows the drawing in tiles rendered
at full resolution (as darktable's darkroom renders the visible region, and Krita
and GIMP cache the canvas by tiles): a tile of level ``k`` covers ``TILE << k``
photo pixels on a side and holds them shrunk ``2**k`` times, so that a tile is
never drawn much smaller than it is (the level follows the zoom,
:func:`level_for`).

A :class:`Board` holds the tiles made (the view, the rho overlay, the objects'
tint and the photo, for the before/after split), each stamped with the newest
generation of the document it shows: an edit restamps the tiles it leaves
alone (:meth:`Board.advance`), so after a stroke only the tiles it touched are
rendered again, and a pan back to tiles made earlier shows them at once. The
renderer fills it; the canvas draws from it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QImage

from pencilstudio.core.brush import Box

#: Photo pixels on a side of a tile of level 0 (a tile of level k: TILE << k).
TILE = 256

Key = tuple[int, int, int]  # (level, row, column)


def level_for(scale: float) -> int:
    """The level of tiles for a view of ``scale`` screen pixels per photo pixel: the
    coarsest whose pixels are not larger than the screen's.

    Examples
    --------
    >>> level_for(1.0), level_for(0.5), level_for(0.3), level_for(0.12), level_for(4.0)
    (0, 1, 1, 3, 0)
    """
    return max(0, math.floor(-math.log2(max(scale, 1e-6) * 0.98)))


def tile_box(shape: tuple[int, ...], key: Key) -> Box:
    """The photo pixels (y0, y1, x0, x1) of the tile ``key``, clipped to ``shape``."""
    level, ty, tx = key
    side = TILE << level
    h, w = shape[:2]
    return ty * side, min((ty + 1) * side, h), tx * side, min((tx + 1) * side, w)


def keys_in(shape: tuple[int, ...], box: Box, level: int) -> list[Key]:
    """The tiles of ``level`` that meet ``box`` (photo pixels), nearest its centre
    first (the order to render them in)."""
    h, w = shape[:2]
    y0, y1, x0, x1 = max(0, box[0]), min(h, box[1]), max(0, box[2]), min(w, box[3])
    if y0 >= y1 or x0 >= x1:
        return []
    side = TILE << level
    cy, cx = (y0 + y1) / 2, (x0 + x1) / 2
    keys = [
        (level, ty, tx)
        for ty in range(y0 // side, (y1 - 1) // side + 1)
        for tx in range(x0 // side, (x1 - 1) // side + 1)
    ]

    def far(k: Key) -> float:
        return ((k[1] + 0.5) * side - cy) ** 2 + ((k[2] + 0.5) * side - cx) ** 2

    return sorted(keys, key=far)


def meets(a: Box, b: Box | None) -> bool:
    """Whether two boxes overlap (None: everything)."""
    return b is None or (a[0] < b[1] and b[0] < a[1] and a[2] < b[3] and b[2] < a[3])


def _qimage(array: np.ndarray | None, fmt: QImage.Format) -> QImage | None:
    if array is None:
        return None
    h, w = array.shape[:2]
    return QImage(array.data, w, h, array.strides[0], fmt)


@dataclass
class Tile:
    """One tile as shown: its ``key`` and ``box`` (photo pixels), the ``generation``
    it is current for, and BGRX / premultiplied BGRA images at its level (``tint``
    None without objects)."""

    key: Key
    box: Box
    generation: int
    image: np.ndarray
    overlay: np.ndarray
    tint: np.ndarray | None
    before: np.ndarray
    images: dict = field(init=False, repr=False)  # QImages wrapping them (no copy)

    def __post_init__(self) -> None:
        for name in ("image", "overlay", "tint", "before"):
            value = getattr(self, name)
            if value is not None:
                setattr(self, name, np.ascontiguousarray(value))
        rgb, argb = QImage.Format.Format_RGB32, QImage.Format.Format_ARGB32_Premultiplied
        self.images = {
            "image": _qimage(self.image, rgb),
            "overlay": _qimage(self.overlay, argb),
            "tint": _qimage(self.tint, argb),
            "before": _qimage(self.before, rgb),
        }

    @cached_property
    def nbytes(self) -> int:
        arrays = (self.image, self.overlay, self.tint, self.before)
        return sum(a.nbytes for a in arrays if a is not None)


class Board(QObject):
    """The tiles made for the canvas, within ``budget`` bytes.

    Attributes
    ----------
    level : int or None
        The level the view wants (None: none, the preview suffices); the canvas
        draws tiles of this level only.
    nbytes : int
        What the tiles held take, kept as they come and go (a put walks no tile).

    Signals
    -------
    changed(box or None)   the tiles over this box (photo pixels) changed; None: any
    """

    changed = Signal(object)

    def __init__(self, budget: int = 0, parent=None) -> None:
        super().__init__(parent)
        self.budget = budget
        self.level: int | None = None
        self.tiles: dict[Key, Tile] = {}
        self.nbytes = 0

    def _drop(self, key: Key) -> None:
        self.nbytes -= self.tiles.pop(key).nbytes

    def clear(self) -> None:
        self.tiles.clear()
        self.nbytes = 0
        self.changed.emit(None)

    def set_level(self, level: int | None) -> None:
        """The view's level: tiles of the others go."""
        if level == self.level:
            return
        self.level = level
        for key in [k for k in self.tiles if k[0] != level]:
            self._drop(key)
        self.changed.emit(None)

    def current(self, key: Key, generation: int) -> bool:
        """Whether the tile ``key`` is here, current for ``generation``."""
        tile = self.tiles.get(key)
        return tile is not None and tile.generation >= generation

    def put(self, tile: Tile, keep=()) -> None:
        """Hold ``tile``; past the budget, the tiles farthest from those of ``keep``
        (the view's) go first, and never those."""
        if tile.key in self.tiles:
            self._drop(tile.key)
        self.tiles[tile.key] = tile
        self.nbytes += tile.nbytes
        self.changed.emit(tile.box)
        if self.nbytes <= self.budget:
            return
        keep = set(keep)
        near = [k for k in keep if k[0] == tile.key[0]] or [tile.key]
        cy = sum(k[1] for k in near) / len(near)
        cx = sum(k[2] for k in near) / len(near)
        far = sorted(
            (k for k in self.tiles if k not in keep),
            key=lambda k: (k[0] == tile.key[0], -((k[1] - cy) ** 2 + (k[2] - cx) ** 2)),
        )
        for key in far:
            if self.nbytes <= self.budget:
                break
            self._drop(key)

    def advance(self, generation: int, region: Box | None) -> None:
        """An edit made ``generation`` (the one after the last), changing the drawing
        within ``region`` (None: anywhere): the tiles current until now that it
        leaves alone are current for it too. A tile an earlier edit made stale
        stays stale, whatever this edit touches."""
        for tile in self.tiles.values():
            if tile.generation >= generation - 1 and not meets(tile.box, region):
                tile.generation = generation

    def drop_before(self, generation: int) -> None:
        """Tiles older than ``generation`` (the preview on screen) are never shown
        again: let go of them."""
        old = [k for k, t in self.tiles.items() if t.generation < generation]
        for key in old:
            self._drop(key)

    def shown(self, generation: int, box: Box) -> list[Tile]:
        """The tiles to draw over ``box`` (photo pixels): of the view's level and at
        least as new as ``generation`` (the preview on screen)."""
        return [
            t
            for k, t in self.tiles.items()
            if k[0] == self.level and t.generation >= generation and meets(t.box, box)
        ]
