"""Depth-ordered objects: the fix for the paper's Fig. 20 limitation.

A document holds an ordered list of :class:`SceneObject` masks, the last nearest
the viewer. :func:`labels_from_masks` turns them into the depth labels that
:func:`pencilstudio.core.mask.rho_from_labels` reads, and :func:`contour_coherence`
measures how much of the outline lies on the nearer side of each boundary.

Each object keeps its own mask whole, as a layer does: masks may overlap, and
where they do the nearest visible object wins the pixel (:func:`labels_from_masks`),
so hiding, removing or moving the front object gives its area back to the ones
behind it. An edit of an object changes its own mask only, in place:
:class:`ObjectStroke` (the object brush) and :func:`set_mask` (a cut-out; a job
works one out ahead with :func:`cut_out_change`); each returns a
:class:`~pencilstudio.core.brush.Patch` of the touched tiles that undoes and redoes it.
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


def set_mask(mask: Layer, new: np.ndarray) -> Patch | None:
    """Make the object's ``mask`` exactly ``new``, in place (the other objects'
    masks are left as they are: where they overlap, the nearest visible wins).

    Returns the patch that undoes it, None if nothing changed.
    """
    change = mask_change(mask.snapshot(), new)
    if change is None:
        return None
    patch = Patch(change[0], [(mask, change[1])])
    patch.swap()
    return patch


def mask_change(mask: Tiles, new: np.ndarray) -> tuple[Box, dict[Key, np.ndarray | None]] | None:
    """What :func:`set_mask` changes, worked out without writing the mask (a job
    may do it): the box of the pixels it changes and the mask's new tiles (None
    for a tile left empty); None if nothing would change.
    """
    box, tiles = None, {}
    for key in all_tiles(mask.shape, mask.tile_size):
        y0, y1, x0, x1 = mask.box(key)
        part = new[y0:y1, x0:x1].astype(bool, copy=False)
        now = mask.tile(key)
        if not np.array_equal(now, part):
            tiles[key] = part.copy() if part.any() else None
            box = union(box, _offset(bounding_box(now != part), y0, x0))
    return None if box is None else (box, tiles)


@dataclass
class CutOut:
    """A cut-out worked out against a list of objects, not yet made.

    Attributes
    ----------
    index : int
        The object it goes into; -1: a new one, whose mask is ``mask``.
    patch : Patch or None
        The new tiles (:meth:`Patch.swap` makes the change, and then undoes it);
        None: nothing changes.
    mask : Layer or None
        The new object's (empty) mask, that the patch fills.
    """

    index: int
    patch: Patch | None
    mask: Layer | None = None


def cut_out_change(
    objects: Sequence[SceneObject], frozen: Sequence[Tiles], new: np.ndarray, target
) -> CutOut | None:
    """What a cut-out of ``new`` into the object whose mask is ``target`` changes
    (into a new object if none is), worked out without writing a mask (a job may
    do it while the user edits): only that object's mask changes.

    Parameters
    ----------
    objects : sequence of SceneObject
        The objects as they were when ``frozen`` was taken.
    frozen : sequence of Tiles
        Their masks' snapshots (:meth:`Layer.snapshot`), read only.
    new : (H, W) bool ndarray
        The cut-out.
    target : Layer or None
        The mask of the object it goes into, by identity.

    Returns
    -------
    CutOut or None
        None if it would make a new object of an empty cut-out.
    """
    index = next((i for i, o in enumerate(objects) if o.mask is target), -1)
    if index >= 0:
        layer, tiles, made = objects[index].mask, frozen[index], None
    else:
        if not new.any():
            return None
        layer = made = Layer(new.shape, bool)
        tiles = layer.snapshot()
    change = mask_change(tiles, new)
    patch = None if change is None else Patch(change[0], [(layer, change[1])])
    return CutOut(index, patch, made)


def _offset(box: Box | None, y: int, x: int) -> Box | None:
    return None if box is None else (box[0] + y, box[1] + y, box[2] + x, box[3] + x)


class ObjectStroke(TiledStroke):
    """A brush stroke on one object's ``mask`` (the object brush): dabs joined by
    capsules (:func:`pencilstudio.core.brush.capsule_weights`); a pixel is in
    (out, erasing) where the soft coverage exceeds one half. Only this mask
    changes: painting over an object behind leaves its mask as it was, and
    erasing shows it again. The mask is painted in place, tile by tile, from the
    same queue as a rho stroke's (:class:`~pencilstudio.core.brush.TiledStroke`):
    the first dab whole, then each segment's front only (painting a mask is
    idempotent, so the start caps, inside the end caps before, need no repainting);
    :meth:`~pencilstudio.core.brush.TiledStroke.to` paints at once, ``queue`` and
    ``run`` in slices.

    Examples
    --------
    >>> mask = Layer((64, 64), bool)
    >>> stroke = ObjectStroke(mask, radius=4, hardness=1.0, erase=False)
    >>> stroke.to((10, 10))
    (6, 15, 6, 15)
    >>> patch = stroke.finish()
    >>> bool(mask.tile((0, 0))[10, 10])
    True
    >>> _ = patch.swap()  # undo
    >>> len(mask)
    0
    """

    def __init__(self, mask: Layer, radius: float, hardness: float, erase: bool) -> None:
        super().__init__(mask.shape, radius, mask.tile_size)
        self.mask = mask
        self.hardness = hardness
        self.erase = erase
        self._old: dict[Key, np.ndarray | None] = {}  # the tiles replaced
        self._full: set[Key] = set()  # tiles painted (or erased) throughout

    def _paint_tile(self, key: Key, work: list[Work]) -> Box | None:
        """Paint the queued segments' regions on one tile; a tile painted throughout
        already is skipped (painting it again changes nothing), and so is an empty
        tile an erasing stroke meets."""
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
                self._old[key] = self.mask.get(key)
            if self.erase and self._old[key] is None:
                return None  # (nothing to erase here)
            y0, y1, x0, x1 = sub
            local = (slice(y0 - ty0, y1 - ty0), slice(x0 - tx0, x1 - tx0))
            # (a masked copy: no index of the pixels is made, as ``tile[region] = 1`` would)
            np.copyto(self.mask.writable(key)[local], not self.erase, where=region)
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
        olds = {}
        for key, old in self._old.items():
            now = self.mask.tile(key)
            if not now.any() if old is None else np.array_equal(now, old):
                self.mask.swap({key: old})  # (unchanged: the tile it was)
                continue
            if not now.any():
                self.mask.swap({key: None})
            olds[key] = old
        self._old = {}
        return Patch(self.box, [(self.mask, olds)]) if olds else None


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
