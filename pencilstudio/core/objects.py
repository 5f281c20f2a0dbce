"""Depth-ordered objects: the fix for the paper's Fig. 20 limitation.

A document holds an ordered list of :class:`SceneObject` masks, the last nearest
the viewer. :func:`labels_from_masks` turns them into the depth labels that
:func:`pencilstudio.core.mask.rho_from_labels` reads, and :func:`contour_coherence`
measures how much of the outline lies on the nearer side of each boundary.

Masks are edited in place: :func:`paint_object` (the rule: painting takes pixels
from the objects behind), :class:`ObjectStroke` (the object brush) and
:func:`set_mask` (a cut-out); each edit returns a :class:`~pencilstudio.core.brush.Patch`
of the touched tiles that undoes and redoes it.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np

from pencilstudio.core.brush import (
    Box,
    Patch,
    TiledStroke,
    Work,
    bounding_box,
    capsule_weights,
    tile_box,
    union,
)
from pencilstudio.core.tiles import Derived, Key, Layer, Tiles, all_tiles
from pencilstudio.errors import PencilError


@dataclass(frozen=True, eq=False)
class SceneObject:
    """One object of the depth-ordered object list.

    Parameters
    ----------
    name : str
    colour : (r, g, b) ints in 0..255
        Its overlay colour in the editor.
    visible : bool
        Hidden objects are left out of the labels (``labels_from_masks``).
    mask : (H, W) bool ndarray, or a Layer or Tiles of one
        (uint8 0/1 is accepted and saved as bool.) The editor's objects hold
        layers of tiles (:mod:`pencilstudio.core.tiles`).
    """

    name: str
    colour: tuple[int, int, int]
    visible: bool
    mask: np.ndarray

    def __post_init__(self) -> None:
        if not isinstance(self.name, str):
            raise PencilError(f"an object's name must be text, not {self.name!r}")
        c = self.colour
        if (
            not isinstance(c, Sequence)
            or len(c) != 3
            or not all(isinstance(v, int) and not isinstance(v, bool) and 0 <= v <= 255 for v in c)
        ):
            raise PencilError(f"object {self.name!r}: colour must be three whole numbers 0-255")
        object.__setattr__(self, "colour", tuple(c))
        if not isinstance(self.visible, bool):
            raise PencilError(f"object {self.name!r}: visible must be true or false")
        m = self.mask
        if (
            not isinstance(m, np.ndarray | Layer | Tiles)
            or len(m.shape) != 2
            or m.dtype not in (np.bool_, np.uint8)
        ):
            raise PencilError(f"object {self.name!r}: its mask must be an (H, W) bool array")


def labels_from_masks(
    masks: Sequence[np.ndarray], visible: Sequence[bool] | None = None
) -> np.ndarray | None:
    """Depth labels from ordered object masks.

    Parameters
    ----------
    masks : sequence of (H, W) bool or uint8 ndarrays
        Object masks ordered by depth, the last nearest the viewer.
    visible : sequence of bool, optional
        Hidden objects are left out.

    Returns
    -------
    (H, W) uint8 or uint16 ndarray, or None when there are no visible objects
        0 for background, otherwise the 1-based depth rank of the nearest object
        covering the pixel.
    """
    visible = [True] * len(masks) if visible is None else list(visible)
    shown = [m for m, v in zip(masks, visible, strict=True) if v]
    if not shown:
        return None
    labels = np.zeros(shown[0].shape, np.uint8 if len(shown) < 256 else np.uint16)
    for rank, m in enumerate(shown, start=1):
        # (a masked copy: no index of the pixels is made, 1.8x faster than labels[m])
        np.copyto(labels, labels.dtype.type(rank), where=m.astype(bool, copy=False))
    return labels


def paint_object(masks: list[np.ndarray], index: int, region: np.ndarray, *, erase=False) -> None:
    """Paint (or erase) ``region`` into object ``index`` in place.

    Painting takes the pixels away from the objects behind it (lower indices);
    erasing gives them back to the background.
    """
    # (masked copies: no index of the pixels is made, as ``mask[region] = 1`` would)
    if erase:
        np.copyto(masks[index], False, where=region)
        return
    np.copyto(masks[index], True, where=region)
    for behind in masks[:index]:
        np.copyto(behind, False, where=region)


def affected(masks: Sequence[np.ndarray], index: int, erase: bool) -> list[np.ndarray]:
    """The masks an edit of object ``index`` may change (:func:`paint_object`'s rule)."""
    return [masks[index]] if erase else list(masks[: index + 1])


def tiled_labels(masks: Sequence[Tiles], before: Derived | None = None) -> Derived | None:
    """The depth labels of the visible masks (farthest first) as tiles
    (:func:`labels_from_masks`, tile by tile): ``before``, the labels of earlier
    masks, brought up to date where their tiles changed (a stroke's tiles, those
    of an object hidden, moved or removed, and of the objects in front of it).

    Returns
    -------
    Derived or None
        ``.tiles`` holds the labels; None when there are no visible masks.
    """
    if not masks:
        return None
    kind = np.dtype(np.uint8 if len(masks) < 256 else np.uint16)
    first = masks[0]
    if before is None or (before.shape, before.dtype, before.tile_size) != (
        first.shape,
        kind,
        first.tile_size,
    ):
        before = Derived(_labels_tile, first.shape, kind, first.tile_size)
    before.update(masks)
    return before


def _labels_tile(pairs, shape, dtype) -> np.ndarray | None:
    """One tile of the labels: the rank of the nearest mask holding each pixel, of
    the (index, tile) of the visible masks not empty there."""
    out = np.zeros(shape, dtype)
    for i, tile in pairs:
        np.copyto(out, out.dtype.type(i + 1), where=tile.astype(bool, copy=False))
    return out if out.any() else None


def set_mask(masks: Sequence[Layer], index: int, new: np.ndarray) -> Patch | None:
    """Make object ``index`` exactly ``new``, in place: what it gains is taken from
    the objects behind, what it loses goes back to the background.

    Returns the patch that undoes it, None if nothing changed.
    """
    change = mask_change([m.snapshot() for m in masks], index, new)
    if change is None:
        return None
    box, tiles = change
    patch = Patch(box, [(masks[i], t) for i, t in tiles.items()])
    patch.swap()
    return patch


def mask_change(
    masks: Sequence[Tiles], index: int, new: np.ndarray
) -> tuple[Box, dict[int, dict[Key, np.ndarray | None]]] | None:
    """What :func:`set_mask` changes, worked out without writing a mask (a job may
    do it): the box of the pixels it changes, and the new tiles of each mask it
    changes (by index; None for a tile left empty); None if nothing would change.
    """
    target = masks[index]
    box, tiles = None, {}
    for key in all_tiles(target.shape, target.tile_size):
        y0, y1, x0, x1 = target.box(key)
        part = new[y0:y1, x0:x1].astype(bool, copy=False)
        now = target.tile(key)
        if not np.array_equal(now, part):
            tiles.setdefault(index, {})[key] = part.copy() if part.any() else None
            box = union(box, _offset(bounding_box(now != part), y0, x0))
        if index == 0 or not part.any():
            continue
        for i, behind in enumerate(masks[:index]):  # (the pixels taken from those behind)
            was = behind.table.get(key)
            if was is None:
                continue
            taken = was & part
            if taken.any():
                kept = was & ~part
                tiles.setdefault(i, {})[key] = kept if kept.any() else None
                box = union(box, _offset(bounding_box(taken), y0, x0))
    return None if box is None else (box, tiles)


def _offset(box: Box | None, y: int, x: int) -> Box | None:
    return None if box is None else (box[0] + y, box[1] + y, box[2] + x, box[3] + x)


class ObjectStroke(TiledStroke):
    """A brush stroke on object ``index`` (the object brush): dabs joined by
    capsules (:func:`pencilstudio.core.brush.capsule_weights`); a pixel is in where
    the soft coverage exceeds one half. The masks are painted in place, tile by
    tile, from the same queue as a rho stroke's (:class:`~pencilstudio.core.brush.TiledStroke`):
    the first dab whole, then each segment's front only (painting a mask is
    idempotent, so the start caps, inside the end caps before, need no repainting);
    :meth:`~pencilstudio.core.brush.TiledStroke.to` paints at once, ``queue`` and
    ``run`` in slices.

    Examples
    --------
    >>> masks = [Layer((64, 64), bool), Layer((64, 64), bool)]
    >>> stroke = ObjectStroke(masks, 1, radius=4, hardness=1.0, erase=False)
    >>> stroke.to((10, 10))
    (6, 15, 6, 15)
    >>> patch = stroke.finish()
    >>> bool(masks[1].tile((0, 0))[10, 10])
    True
    >>> _ = patch.swap()  # undo
    >>> len(masks[1])
    0
    """

    def __init__(
        self,
        masks: Sequence[Layer],
        index: int,
        radius: float,
        hardness: float,
        erase: bool,
    ) -> None:
        self.masks = list(masks)
        super().__init__(self.masks[0].shape, radius, self.masks[0].tile_size)
        self.index = index
        self.hardness = hardness
        self.erase = erase
        self._old: dict[Key, list[tuple[Layer, np.ndarray | None]]] = {}  # the tiles replaced
        self._full: set[Key] = set()  # tiles painted (or erased) throughout

    def _paint_tile(self, key: Key, work: list[Work]) -> Box | None:
        """Paint the queued segments' regions on one tile; a tile painted throughout
        already is skipped (painting it again changes nothing)."""
        if key in self._full:
            return None
        tb = ty0, _, tx0, _ = tile_box(self.shape, key, self.tile)
        changed = None
        for sub, p0, p1, first in work:
            region = capsule_weights(sub, p0, p1, self.radius, self.hardness, start_cap=first)
            region = region > 0.5
            if not region.any():
                continue
            if key not in self._old:
                # (a mask empty here stays so: erasing or being painted over only
                # takes pixels from it; nothing to copy, nothing to compare at the end)
                target = self.masks[self.index]
                self._old[key] = [
                    (m, tile)
                    for m in affected(self.masks, self.index, self.erase)
                    for tile in [m.get(key)]
                    if tile is not None or (m is target and not self.erase)
                ]
            written = self._old[key]
            if not written:
                return None
            y0, y1, x0, x1 = sub
            local = (slice(y0 - ty0, y1 - ty0), slice(x0 - tx0, x1 - tx0))
            crops = [m.writable(key)[local] for m, _ in written]  # (the target last)
            paint_object(crops, len(crops) - 1, region, erase=self.erase)
            changed = union(changed, sub)
            if sub == tb and region.all():
                self._full.add(key)
                break
        return changed

    def finish(self) -> Patch | None:
        """The patch that undoes the stroke, None if it changed nothing. Work still
        queued is done first. Tiles it left as they were keep their old tile, and
        tiles left empty become empty."""
        self.run()
        if self.box is None:
            return None
        olds: dict[int, tuple[Layer, dict]] = {}
        for key, written in self._old.items():
            for mask, old in written:
                now = mask.tile(key)
                if not now.any() if old is None else np.array_equal(now, old):
                    mask.swap({key: old})  # (unchanged: the tile it was)
                    continue
                if not now.any():
                    mask.swap({key: None})
                olds.setdefault(id(mask), (mask, {}))[1][key] = old
        self._old = {}
        return Patch(self.box, list(olds.values())) if olds else None


def contour_coherence(strength: np.ndarray, labels: np.ndarray, neighborhood: int) -> float:
    """Share of the outline strength in the boundary bands that lies on the nearer side.

    The band holds the pixels whose n x n window meets exactly two regions; a
    pixel is on the nearer side when its own region is the nearer of the two.
    Junctions of three or more regions have no single nearer side and are left out.

    Parameters
    ----------
    strength : (H, W) float32 ndarray
        Outline strength D of Eq. 10.
    labels : (H, W) integer ndarray
        Depth labels (0 background, larger nearer).
    neighborhood : int
        Window side n.

    Returns
    -------
    float
        In [0, 1]: 1 when every contour lies on the nearer object and takes its
        colour; about 0.5 for a symmetric gradient operator.
    """
    kernel = np.ones((neighborhood, neighborhood), np.uint8)
    top = cv2.dilate(labels, kernel)
    count = sum(cv2.dilate((labels == v).astype(np.uint8), kernel) for v in np.unique(labels))
    band = count == 2
    total = float(strength[band].sum())
    if total == 0:
        return 1.0
    return float(strength[band & (labels == top)].sum()) / total
