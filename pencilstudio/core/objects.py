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
    TILE,
    Box,
    Patch,
    TiledStroke,
    Work,
    bounding_box,
    capsule_weights,
    tile_box,
    union,
)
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
    mask : (H, W) bool ndarray
        (uint8 0/1 is accepted and saved as bool.)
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
        if not isinstance(m, np.ndarray) or m.ndim != 2 or m.dtype not in (np.bool_, np.uint8):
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


def set_mask(masks: Sequence[np.ndarray], index: int, new: np.ndarray) -> Patch | None:
    """Make object ``index`` exactly ``new``, in place: what it gains is taken from
    the objects behind, what it loses goes back to the background.

    Returns the patch that undoes it, None if nothing changed.
    """
    patch = mask_change(masks, index, new)
    if patch is not None:
        patch.swap()
    return patch


def mask_change(masks: Sequence[np.ndarray], index: int, new: np.ndarray) -> Patch | None:
    """What :func:`set_mask` changes, worked out without writing a mask (a job may
    do it): a patch holding the new values of the masks it changes inside its box,
    whose :meth:`~pencilstudio.core.brush.Patch.swap` makes the change and leaves
    it holding the old values (the undo); None if nothing would change.
    """
    box = bounding_box(masks[index] != new)
    if box is None:
        return None
    # the pixels of ``new`` that objects behind hold (taken from them) lie in its box;
    # the objects behind that hold none are left alone (no copy, no pass)
    inside = bounding_box(new) if index else None
    losing = []
    if inside is not None:
        y0, y1, x0, x1 = inside
        part = new[y0:y1, x0:x1]
        for behind in masks[:index]:
            taken = bounding_box(behind[y0:y1, x0:x1] & part)
            if taken is not None:
                losing.append(behind)
                box = union(box, (y0 + taken[0], y0 + taken[1], x0 + taken[2], x0 + taken[3]))
    y0, y1, x0, x1 = box
    part = new[y0:y1, x0:x1]
    tiles = [(behind, box, behind[y0:y1, x0:x1] & ~part) for behind in losing]
    return Patch(box, [*tiles, (masks[index], box, part.copy())])


def labels_without(
    labels: np.ndarray, masks: Sequence[np.ndarray], rank: int, gone: np.ndarray
) -> np.ndarray | None:
    """The labels once the visible object of ``rank`` (1-based; its mask ``gone``)
    is removed or hidden, as a new array: ``masks`` are the visible ones left, in
    order. The ranks in front of it drop by one; where it was nearest, the
    objects behind it decide. None for uint16 labels (made again whole).
    """
    if labels.dtype != np.uint8:
        return None
    lut = np.arange(256, dtype=np.uint8)
    lut[rank + 1 :] -= 1
    out = cv2.LUT(labels, lut)
    box = bounding_box(gone)
    if box is not None:
        y0, y1, x0, x1 = box
        was = labels[y0:y1, x0:x1] == rank
        behind = labels_from_masks([m[y0:y1, x0:x1] for m in masks[: rank - 1]])
        np.copyto(out[y0:y1, x0:x1], 0 if behind is None else behind, where=was)
    return out


def labels_moved(
    labels: np.ndarray, shown: Sequence[np.ndarray], ranks: Sequence[int], moved: np.ndarray
) -> np.ndarray | None:
    """The labels once one visible object (its mask ``moved``) is moved in depth,
    as a new array: ``shown`` are the visible masks in their new order, and the
    object of rank r before has rank ``ranks[r]`` now (``ranks[0]`` is 0). Only
    where ``moved`` lies can the nearest object change: outside its bounding box
    the ranks are mapped, inside it the labels are made again. None for uint16
    labels (made again whole).
    """
    if labels.dtype != np.uint8:
        return None
    lut = np.arange(256, dtype=np.uint8)
    lut[: len(ranks)] = ranks
    out = cv2.LUT(labels, lut)
    box = bounding_box(moved)
    if box is not None:
        y0, y1, x0, x1 = box
        out[y0:y1, x0:x1] = labels_from_masks([m[y0:y1, x0:x1] for m in shown])
    return out


def labels_in_box(
    masks: Sequence[np.ndarray],
    visible: Sequence[bool],
    labels: np.ndarray,
    box: Box,
    parts: dict[int, np.ndarray] | None = None,
) -> np.ndarray:
    """``labels`` (of these masks but inside ``box``) made again inside ``box``,
    as a new array (a render may still read ``labels``).

    ``parts`` (by ``id`` of a mask) stand for masks' values inside ``box``: the
    labels of a change worked out ahead (:func:`mask_change`) before it is made.
    """
    y0, y1, x0, x1 = box
    parts = parts or {}
    boxed = [parts.get(id(m), m[y0:y1, x0:x1]) for m in masks]
    part = labels_from_masks(boxed, visible)
    out = labels.astype(part.dtype)  # (a copy)
    out[y0:y1, x0:x1] = part
    return out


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
    >>> masks = [np.zeros((64, 64), bool), np.zeros((64, 64), bool)]
    >>> stroke = ObjectStroke(masks, 1, radius=4, hardness=1.0, erase=False)
    >>> stroke.to((10, 10))
    (6, 15, 6, 15)
    >>> patch = stroke.finish()
    >>> bool(masks[1][10, 10])
    True
    >>> _ = patch.swap()  # undo
    >>> bool(masks[1].any())
    False
    """

    def __init__(
        self,
        masks: Sequence[np.ndarray],
        index: int,
        radius: float,
        hardness: float,
        erase: bool,
        *,
        tile: int = TILE,
    ) -> None:
        self.masks = list(masks)
        super().__init__(self.masks[0].shape, radius, tile)
        self.index = index
        self.hardness = hardness
        self.erase = erase
        self._old: dict[tuple[int, int], list[np.ndarray]] = {}
        self._full: set[tuple[int, int]] = set()  # tiles painted (or erased) throughout

    def _paint_tile(self, key: tuple[int, int], work: list[Work]) -> Box | None:
        """Paint the queued segments' regions on one tile; a tile painted throughout
        already is skipped (painting it again changes nothing)."""
        if key in self._full:
            return None
        tb = ty0, ty1, tx0, tx1 = tile_box(self.shape, key, self.tile)
        changed = None
        for sub, p0, p1, first in work:
            region = capsule_weights(sub, p0, p1, self.radius, self.hardness, start_cap=first)
            region = region > 0.5
            if not region.any():
                continue
            if key not in self._old:
                # (an object behind empty here stays empty: painting only takes pixels
                # from them; no copy kept, nothing to compare when the stroke ends)
                target = self.masks[self.index]
                self._old[key] = [
                    tile.copy() if m is target or tile.any() else None
                    for m in affected(self.masks, self.index, self.erase)
                    for tile in [m[ty0:ty1, tx0:tx1]]
                ]
            y0, y1, x0, x1 = sub
            crops = [m[y0:y1, x0:x1] for m in self.masks]
            paint_object(crops, self.index, region, erase=self.erase)
            changed = union(changed, sub)
            if sub == tb and region.all():
                self._full.add(key)
                break
        return changed

    def finish(self) -> Patch | None:
        """The patch that undoes the stroke, None if it changed nothing. Work still
        queued is done first."""
        self.run()
        if self.box is None:
            return None
        masks = affected(self.masks, self.index, self.erase)
        tiles = []
        for key, olds in self._old.items():
            tb = tile_box(self.shape, key, self.tile)
            for mask, old in zip(masks, olds, strict=True):
                if old is not None and not np.array_equal(mask[tb[0] : tb[1], tb[2] : tb[3]], old):
                    tiles.append((mask, tb, old))
        self._old = {}
        return Patch(self.box, tiles) if tiles else None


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
