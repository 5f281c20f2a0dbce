"""What a render worker renders from: the document's snapshots made into sources,
at full size or the preview's, on the worker's thread.

A :class:`Feed` keeps what it made between requests and brings it up to date
where the snapshot's tiles changed since the last one (by identity, see
:func:`pencilstudio.core.tiles.changed`), never on the GUI thread. It says which
region changed (the box a render may update alone) and works out the object
labels tile by tile from the masks (:func:`~pencilstudio.core.objects.tiled_labels`).
At full size the layers stay tiles (the pipeline reads a box of them at a time);
at the preview's size the photo, the paint and the labels are shrunk, and the
objects' tint for the canvas made.
"""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QObject, Signal

from pencilstudio.core.brush import Box, union
from pencilstudio.core.grid import shrink_image
from pencilstudio.core.objects import tiled_labels
from pencilstudio.core.pipeline import Sources
from pencilstudio.core.tiles import Tiles, box_of
from pencilstudio.gui import preview

ALL = "all"  # everything changed


class Feed(QObject):
    """The sources of one worker's requests (``RenderRequest.state`` at
    ``RenderRequest.shape``, or at full size).

    Signals (from the worker's thread)
    ----------------------------------
    shrunk(tuple)   (generation, the photo at the preview's size): made for a new
                    photo or size
    tinted(tuple)   (generation, premultiplied BGRA or None): the visible objects
                    in their colours at this size, once they changed
    """

    shrunk = Signal(object)
    tinted = Signal(object)

    def __init__(self, parent=None, *, tint: bool = True) -> None:
        super().__init__(parent)
        self.tint = tint  # (the tile worker tints its tiles itself)
        self._image = self._shape = self._small = None
        self._reset()

    def _reset(self) -> None:
        self._keys: dict = {}  # the last state's cache keys: a revision unchanged, nothing to do
        self._paint: Tiles | None = None  # the paint (at a smaller size: what it is shrunk from)
        self._small_paint: np.ndarray | None = None
        self._derived = None  # the labels, as tiles (core.objects.tiled_labels)
        self._labels: Tiles | np.ndarray | None = None  # (the tiles at full size)
        self._colours = None
        self._tint: np.ndarray | None = None

    def sources(self, state, shape=None, generation: int = 0) -> tuple[Sources, Box | str | None]:
        """The sources of ``state`` (a :class:`~pencilstudio.gui.document.Snapshot`)
        at ``shape`` (None: full size), and what changed since the last call: a
        box (in their pixels), :data:`ALL`, or None (nothing)."""
        image = state.image
        full = image.shape[:2]
        shape = full if shape is None else tuple(shape)
        changed = None
        if image is not self._image or shape != self._shape:
            self._image, self._shape, changed = image, shape, ALL
            # (at full size the photo as it is: the engine converts it box by box)
            self._small = image if shape == full else shrink_image(image, shape)
            self._reset()
            if shape != full:
                self.shrunk.emit((generation, self._small))
        keys, self._keys = self._keys, state.keys
        if state.keys["rho_paint"] != keys.get("rho_paint"):
            changed = _fold(changed, self._paint_of(state.paint, shape))
        colours = [o.colour for o in state.scene if o.visible]
        if state.keys["labels"] != keys.get("labels") or colours != self._colours:
            if self._labels_of(state, shape, generation):
                changed = ALL
        scaled = shape != full
        keys = {
            name: (key if key is None or not scaled else (*key, shape))
            for name, key in state.keys.items()
        }
        paint = self._small_paint if scaled else self._paint
        sources = Sources(self._small, state.texture, self._labels, paint, keys=keys)
        return sources, changed

    # -- the paint ------------------------------------------------------------------------
    def _paint_of(self, tiles: Tiles | None, shape) -> Box | str | None:
        """Bring the paint at ``shape`` up to ``tiles``; what changed."""
        before = self._paint
        if tiles is None:  # (no paint layer: rho as with an empty one)
            self._paint = self._small_paint = None
            return None if before is None else ALL
        if shape == tiles.shape[:2]:
            self._paint = tiles
            keys = set(tiles.keys()) if before is None else tiles.changed(before)
            return box_of(tiles.shape, keys, tiles.tile_size)
        if before is None:  # (none before: all zeros, as none paints)
            keys = set(tiles.keys())
            self._small_paint = np.zeros((*shape, 2), np.float32)
        else:
            keys = tiles.changed(before)
        self._paint = tiles
        # (a row of tiles at a time: no full-size array)
        return preview.sync_regions(tiles, self._small_paint, _runs(tiles, keys))

    # -- the labels and the tint ------------------------------------------------------------
    def _labels_of(self, state, shape, generation: int) -> bool:
        """Bring the labels (and the tint) up to ``state``'s visible masks; whether
        the labels changed."""
        shown = state.shown
        if not shown:
            was = self._derived is not None
            self._derived = self._labels = self._tint = self._colours = None
            if was and self.tint:
                self.tinted.emit((generation, None))
            return was
        colours = [o.colour for o in state.scene if o.visible]
        derived = tiled_labels(shown, self._derived)
        new, self._derived = derived is not self._derived, derived
        keys, full = derived.changed, derived.shape
        box = box_of(full, keys, derived.tile_size)
        if shape == full:
            self._labels, region = derived.tiles, box
            labels = derived.tiles.array() if self.tint else None  # (a small photo's)
        elif new or self._labels is None:
            labels = self._labels = _nearest(derived.tiles, shape, (0, shape[0], 0, shape[1]))
            region = None
        else:
            region = None if box is None else preview.preview_region(full, shape, box)
            if region is not None and region[0] < region[1] and region[2] < region[3]:
                y0, y1, x0, x1 = region
                self._labels[y0:y1, x0:x1] = _nearest(derived.tiles, shape, region)
            labels = self._labels
        changed = new or bool(keys)
        if self.tint:
            if colours != self._colours or self._tint is None or new:
                self._tint = preview.object_tint(labels, colours)
            elif region is not None and keys:
                self._tint = preview.object_tint(labels, colours, region, into=self._tint)
            else:
                return changed
            self.tinted.emit((generation, self._tint))
        self._colours = colours
        return changed


def _fold(changed, box):
    if changed == ALL or box == ALL:
        return ALL
    return union(changed, box)


def _runs(tiles: Tiles, keys, rows: int = 8) -> list[Box]:
    """The boxes of ``keys``: in each row of tiles, one for each run of
    neighbouring columns, and those of one span in up to ``rows`` rows together
    (an Invert's: bands of the whole width, never the whole layer at once)."""
    spans: dict[tuple[int, int], list[int]] = {}  # (first, last column) -> rows
    for row in sorted({k[0] for k in keys}):
        cols = sorted(k[1] for k in keys if k[0] == row)
        start = prev = cols[0]
        for c in [*cols[1:], None]:
            if c is not None and c == prev + 1:
                prev = c
                continue
            spans.setdefault((start, prev), []).append(row)
            if c is not None:
                start = prev = c
    boxes = []
    for (c0, c1), found in spans.items():
        band = [found[0]]
        for row in [*found[1:], None]:
            if row is not None and row == band[-1] + 1 and len(band) < rows:
                band.append(row)
                continue
            boxes.append(box_of(tiles.shape, [(band[0], c0), (band[-1], c1)], tiles.tile_size))
            if row is not None:
                band = [row]
    return boxes


def _nearest(tiles: Tiles, shape: tuple[int, int], region: Box) -> np.ndarray:
    """The labels ``tiles`` (full size) at ``shape`` inside ``region`` of it, each
    pixel the nearest full-size one (:func:`~pencilstudio.gui.preview.nearest`)."""
    (h, w), (sh, sw) = tiles.shape[:2], shape
    y0, y1, x0, x1 = region
    rows, cols = (np.arange(y0, y1) * h) // sh, (np.arange(x0, x1) * w) // sw
    part = tiles.read((int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1))
    return part[rows - rows[0]].take(cols - cols[0], axis=1)
