"""The texture grid, and resampling between the picture and smaller grids.

The texture, the stroke field and the saliency are worked out on grids far
smaller than a photo (:func:`texture_grid`); the picture's pixels reach them and
they come back to the picture through the resampling here. Two kinds:

- :func:`resample`: a whole array to another size (OpenCV), for arrays already
  at a grid's scale.
- Between the picture's own pixels and a grid, resampling that computes any part
  of its result and gives a pixel the same bits whichever part it was computed
  in, so that a region of a drawing is the same crop of the whole drawing
  (:mod:`pencilstudio.core.pipeline`): :class:`Shrink` area-averages a picture
  read in bands of rows onto a grid, as ``cv2.resize(INTER_AREA)`` of the whole
  picture does; :func:`shrink_box`, :func:`linear_box` and :func:`cubic_box`
  compute a box of an area average, a bilinear and a bicubic interpolation.

Exactness: OpenCV's area average (its own code, not Intel's IPP) is reproduced
operation for operation: weights from its ``computeResizeAreaTab``, float32 sums
in its order. ``cv2.resize(INTER_LINEAR)`` of float images runs IPP's resize,
whose rows are ``a + (b - a) t`` with one rounding (a fused multiply-add, as
``cv2.accumulateProduct`` computes it), horizontal pass first, coordinates in
double: reproduced the same way. IPP's bicubic resize cannot be reproduced (its
weights are its own, and it offers no part of its result); :func:`cubic_box`
uses the same kernel (Keys', a = -0.75) with weights rounded from double and
plain float32 sums: within 5e-7 of IPP's on values near 1.
"""

from __future__ import annotations

import functools
import math
from typing import NamedTuple

import cv2
import numpy as np

#: Long side of the texture grid, px. A texture tile is laid over the picture at
#: its own scale on a grid this size, so its strokes are a fixed fraction of the
#: picture: a 512 px tile spans half the long side, at 12 MP as at 4 MP.
REFERENCE = 1024
#: A picture smaller than REFERENCE is its own grid, and the tile is shrunk to the
#: same fraction of it (:func:`tile_scale`), down to MIN_SCALE: strokes keep at
#: least this fraction of their drawn width in pixels.
MIN_SCALE = 0.58

#: Boxes of up to this many pixels :func:`cubic_box` grows down from four rows
#: gathered at once (the same sums); larger ones run by run of rows reading the
#: same four (the gathered copies of a band's rows cost more than the calls)
CUBIC_GATHER_PIXELS = 1 << 17
#: Grid rows :class:`Shrink` averages down at a time as the picture's rows come
FOLD_ROWS = 64
#: OpenCV's bicubic kernel parameter (Keys' a)
_CUBIC_A = -0.75


class Region(NamedTuple):
    """Where a crop lies in a picture: rows ``y0 .. y1 - 1`` and columns
    ``x0 .. x1 - 1`` of a ``height`` x ``width`` picture."""

    y0: int
    y1: int
    x0: int
    x1: int
    height: int
    width: int

    @classmethod
    def whole(cls, shape: tuple[int, ...]) -> Region:
        """The whole of a picture of ``shape`` (h, w, ...)."""
        return cls(0, int(shape[0]), 0, int(shape[1]), int(shape[0]), int(shape[1]))

    @property
    def box(self) -> tuple[int, int, int, int]:
        """(y0, y1, x0, x1)."""
        return self.y0, self.y1, self.x0, self.x1

    @property
    def shape(self) -> tuple[int, int]:
        """The picture's (height, width)."""
        return self.height, self.width


def texture_grid(shape: tuple[int, ...]) -> tuple[int, int]:
    """(gh, gw) of the texture grid of a picture of ``shape`` (h, w, ...): its long
    side :data:`REFERENCE`, or the picture itself if it is smaller (its cost then
    follows the picture's pixels), but at least 2 px a side (a solve needs
    neighbours).

    Examples
    --------
    >>> texture_grid((2829, 4243)), texture_grid((4000, 3000)), texture_grid((400, 600))
    ((683, 1024), (1024, 768), (400, 600))
    >>> texture_grid((1, 1)), texture_grid((50, 10000))
    ((2, 2), (5, 1024))
    """
    h, w = int(shape[0]), int(shape[1])
    scale = max(max(h, w) / REFERENCE, 1.0)  # picture pixels per grid pixel
    return max(2, round(h / scale)), max(2, round(w / scale))


def tile_scale(grid: tuple[int, ...]) -> float:
    """Grid pixels per texel of a texture tile laid over a grid of ``grid`` (gh, gw):
    1 on a grid of REFERENCE px, for which the tiles are drawn; a smaller
    picture's grid (the picture) shrinks the tile to the same fraction of it,
    but to MIN_SCALE at most.

    Examples
    --------
    >>> tile_scale((683, 1024)), tile_scale((400, 600)), tile_scale((100, 50))
    (1.0, 0.5859375, 0.58)
    """
    return max(max(int(grid[0]), int(grid[1])) / REFERENCE, MIN_SCALE)


def resample(image: np.ndarray, shape: tuple[int, int], *, sharp: bool = False) -> np.ndarray:
    """``image`` at ``shape`` (h, w): area-averaged when shrinking; when growing,
    bilinear, or bicubic if ``sharp`` (grown and shrunk back, it blurs less)."""
    h, w = image.shape[:2]
    if (h, w) == tuple(shape):
        return image
    if shape[0] * shape[1] < h * w:
        interpolation = cv2.INTER_AREA
    else:
        interpolation = cv2.INTER_CUBIC if sharp else cv2.INTER_LINEAR
    return cv2.resize(image, (shape[1], shape[0]), interpolation=interpolation)


# --------------------------------------------------------------------------- area


def _is_area(source: tuple[int, int], grid: tuple[int, int]) -> bool:
    """Whether :func:`resample` area-averages ``source`` onto ``grid`` (else it
    interpolates, which OpenCV also does for INTER_AREA when a side grows)."""
    (h, w), (gh, gw) = source, grid
    return gh * gw < h * w and gh <= h and gw <= w


def _integral(scale: float) -> bool:
    """OpenCV's test for an area average over whole cells (its fast path)."""
    return abs(scale - round(scale)) < np.finfo(np.float64).eps


@functools.lru_cache(maxsize=32)
def _area_taps(size: int, dsize: int) -> tuple[np.ndarray, np.ndarray]:
    """OpenCV's area-average table along one axis, ``size`` -> ``dsize``.

    Returns ``(index, weight)``, both (taps, dsize): output ``d`` sums
    ``in[index[k, d]] * weight[k, d]`` for k = 0, 1, ... in order; unused taps
    have weight 0 (adding ``0 * x`` leaves a float sum as it is).
    """
    scale = 1.0 / (dsize / size)  # as OpenCV: 1 / inv_scale
    # in doubles, as OpenCV (and Python's floats) compute them: the same bits
    start = np.arange(dsize) * scale
    end = start + scale
    cell = np.minimum(scale, size - start)
    last = np.minimum(np.floor(end), size - 1)
    first = np.minimum(np.ceil(start), last)
    # a cell reads the inputs first - 1 (its part, if any), first .. last - 1 (whole)
    # and last (its part, if any): consecutive ones
    lead = first - start > 1e-3
    trail = end - last > 1e-3
    count = (last - first).astype(np.intp) + lead + trail
    k, cells = np.arange(count.max())[:, None], np.arange(dsize)
    index = (first - lead).astype(np.intp) + np.minimum(k, count - 1)  # (unused: weight 0)
    weight = np.where(k < count, 1.0 / cell, 0.0)
    weight[0, lead] = ((first - start) / cell)[lead]
    tail = np.minimum(np.minimum(end - last, 1.0), cell) / cell
    weight[count[trail] - 1, cells[trail]] = tail[trail]
    weight = weight.astype(np.float32)
    index.flags.writeable = weight.flags.writeable = False
    return index, weight


@functools.lru_cache(maxsize=32)
def _last_taps(size: int, dsize: int) -> np.ndarray:
    """Per output of :func:`_area_taps` (``size`` -> ``dsize``), the last input it
    reads (non-decreasing)."""
    last = _area_taps(size, dsize)[0].max(axis=0)
    last.flags.writeable = False
    return last


def _area_rows(
    image: np.ndarray, index: np.ndarray, weight: np.ndarray, offset: int = 0
) -> np.ndarray:
    """The area sums along axis 0: ``sum_k image[index[k] - offset] * weight[k]``
    in OpenCV's order (its first term is a product, not ``0 + product``)."""
    shape = (-1,) + (1,) * (image.ndim - 1)
    out = image[index[0] - offset] * weight[0].reshape(shape)
    for k in range(1, index.shape[0]):
        out += image[index[k] - offset] * weight[k].reshape(shape)
    return out


def _area_columns(image: np.ndarray, index: np.ndarray, weight: np.ndarray, offset: int = 0):
    """The area sums along axis 1, as OpenCV's horizontal pass: ``0 + ...`` in order."""
    shape = (-1,) + (1,) * (image.ndim - 2)
    out = np.zeros((image.shape[0], index.shape[1], *image.shape[2:]), np.float32)
    for k in range(index.shape[0]):
        out += np.take(image, index[k] - offset, axis=1) * weight[k].reshape(shape)
    return out


def shrink_box(
    crop: np.ndarray,
    origin: tuple[int, int],
    source: tuple[int, int],
    grid: tuple[int, int],
    box: tuple[int, int, int, int],
) -> np.ndarray:
    """A box of the area average of a picture onto a grid (OpenCV's INTER_AREA
    where neither scale is a whole number; see :class:`Shrink` for those).

    Parameters
    ----------
    crop : (h, w[, c]) float32 ndarray
        The part of the picture at ``origin`` (y, x) holding every pixel the
        box's cells touch.
    origin : (int, int)
    source : (H, W)
        The picture's size.
    grid : (gh, gw)
        The grid's size.
    box : (y0, y1, x0, x1)
        On the grid.

    Returns
    -------
    (y1 - y0, x1 - x0[, c]) float32 ndarray
    """
    y0, y1, x0, x1 = box
    yi, yw = _area_taps(source[0], grid[0])
    xi, xw = _area_taps(source[1], grid[1])
    rows = _area_columns(crop, xi[:, x0:x1], xw[:, x0:x1], origin[1])
    return _area_rows(rows, yi[:, y0:y1], yw[:, y0:y1], origin[0])


class Shrink:
    """A picture area-averaged onto a grid, from bands of its rows: the same
    bits as :func:`resample` (``cv2.resize``) of the whole picture.

    Parameters
    ----------
    source : (H, W)
        The picture's size.
    grid : (gh, gw)
        The grid's size.
    area : bool
        Average as ``cv2.resize(INTER_AREA)`` even where the grid grows a side
        (OpenCV's own interpolation then), instead of :func:`resample`'s choice.

    Notes
    -----
    OpenCV averages over whole cells when both scales are whole numbers (its
    fast path): whole rows of cells are resized as they come. Otherwise each
    band's rows are averaged across (OpenCV itself when the across-scale is not
    a whole number, this module's copy of it when it is), and the rows are
    averaged down at the grid's width as the rows each grid row reads have come
    (the rows no later one reads let go). A picture the grid does not shrink (it
    grows it on a side) is kept whole and resized at the end; such pictures are
    smaller than a grid.
    """

    def __init__(
        self, source: tuple[int, int], grid: tuple[int, int], *, area: bool = False
    ) -> None:
        self.source, self.grid = (int(source[0]), int(source[1])), (int(grid[0]), int(grid[1]))
        h, w = self.source
        gh, gw = self.grid
        self._area = area
        grows = gh > h or gw > w
        self._whole = grows if area else not _is_area(self.source, self.grid)
        sy, sx = 1.0 / (gh / h), 1.0 / (gw / w)
        self._cells = not self._whole and _integral(sx) and _integral(sy)
        self._cell = (round(sy), round(sx))
        self._by_opencv = not _integral(sx)  # OpenCV's own generic pass across
        self._parts: list[np.ndarray] = []
        self._pending: np.ndarray | None = None  # rows of a cell row not yet complete
        self._next = 0
        self._down: np.ndarray | None = None  # the grid, its first _done rows averaged down
        self._done = 0
        self._first = 0  # the picture row of the first row _parts hold

    @property
    def unit(self) -> int:
        """Rows :meth:`across` takes at a time (a multiple of it, from a multiple of
        it): the height of a cell where cells are averaged whole, else 1."""
        return self._cell[0] if self._cells else 1

    def across(self, rows: np.ndarray) -> np.ndarray:
        """What :meth:`add` keeps of full-width rows (a multiple of :attr:`unit`):
        each row, or row of cells, on its own, so rows may be taken apart and on
        any thread, then given to :meth:`add_across` in order."""
        if rows.shape[1] != self.source[1]:
            raise ValueError(f"rows of width {rows.shape[1]}, not {self.source[1]}")
        if self._whole:
            return np.array(rows, np.float32)
        if self._cells:
            size = (self.grid[1], rows.shape[0] // self._cell[0])
            return cv2.resize(rows, size, interpolation=cv2.INTER_AREA)
        if self._by_opencv:
            return cv2.resize(rows, (self.grid[1], rows.shape[0]), interpolation=cv2.INTER_AREA)
        xi, xw = _area_taps(self.source[1], self.grid[1])
        return _area_columns(rows, xi, xw)

    def add_across(self, count: int, part: np.ndarray) -> None:
        """The next ``count`` rows of the picture, as :meth:`across` gave them."""
        if self._pending is not None:
            raise ValueError("rows of a cell are pending")
        self._next += count
        self._parts.append(part)
        self._fold()

    def add(self, rows: np.ndarray) -> None:
        """The next full-width rows of the picture (in order, top to bottom)."""
        if rows.shape[1] != self.source[1]:
            raise ValueError(f"rows of width {rows.shape[1]}, not {self.source[1]}")
        self._next += rows.shape[0]
        if self._cells:
            if self._pending is not None:
                rows = np.concatenate([self._pending, rows])
            whole = rows.shape[0] // self._cell[0] * self._cell[0]
            self._pending = rows[whole:].copy() if whole < rows.shape[0] else None
            rows = rows[:whole]
        if rows.shape[0]:
            self._parts.append(self.across(rows))
            self._fold()

    def _fold(self, *, last: bool = False) -> None:
        """Average down the grid rows all of whose picture rows have come, once
        there are FOLD_ROWS of them (or ``last``), and let go of the rows no later
        grid row reads (the same sums as averaging down the whole at the end)."""
        if self._whole or self._cells:
            return
        yi, yw = _area_taps(self.source[0], self.grid[0])
        ready = int(np.searchsorted(_last_taps(self.source[0], self.grid[0]), self._next))
        if ready - self._done < (1 if last else FOLD_ROWS):
            return
        held = np.concatenate(self._parts) if len(self._parts) > 1 else self._parts[0]
        if self._down is None:
            self._down = np.empty((self.grid[0], *held.shape[1:]), np.float32)
        d0, d1 = self._done, ready
        self._down[d0:d1] = _area_rows(held, yi[:, d0:d1], yw[:, d0:d1], self._first)
        keep = int(yi[0, d1]) if d1 < self.grid[0] else self._next  # (where row d1 starts)
        rest = held[keep - self._first :]
        self._parts = [rest] if len(rest) else []
        self._first, self._done = keep, d1

    def result(self) -> np.ndarray:
        """The grid; every row must have been added."""
        if self._next != self.source[0]:
            raise ValueError(f"{self._next} rows of {self.source[0]} were added")
        if not (self._whole or self._cells):
            self._fold(last=True)
            return self._down
        parts = np.concatenate(self._parts) if len(self._parts) > 1 else self._parts[0]
        if self._whole:
            if self._area:
                return cv2.resize(parts, self.grid[::-1], interpolation=cv2.INTER_AREA)
            return resample(parts, self.grid)
        return parts


def shrink(image: np.ndarray, grid: tuple[int, int], *, band: int = 256) -> np.ndarray:
    """:class:`Shrink` of a whole array, in bands of ``band`` rows (for tests)."""
    s = Shrink(image.shape[:2], grid)
    for y in range(0, image.shape[0], band):
        s.add(image[y : y + band])
    return s.result()


# --------------------------------------------------------------------------- growing


def lerp_taps(start: int, stop: int, dsize: int, size: int):
    """IPP's bilinear taps along one axis: output ``d`` in [start, stop) of
    ``dsize`` reads ``in[i0]`` and ``in[i1]`` with weight ``t`` (float32) on the
    second; coordinates in double, the border replicated."""
    x = (np.arange(start, stop, dtype=np.float64) + 0.5) * (size / dsize) - 0.5
    x0 = np.floor(x)
    t = (x - x0).astype(np.float32)
    x0 = x0.astype(np.intp)
    return np.clip(x0, 0, size - 1), np.clip(x0 + 1, 0, size - 1), t


def _fused_lerp(a: np.ndarray, b: np.ndarray, t: np.ndarray) -> np.ndarray:
    """``a + (b - a) t`` rounded once (in place over ``a``); ``t`` of a's shape."""
    d = np.subtract(b, a)
    cv2.accumulateProduct(d, t, a)
    return a


def linear_box(
    crop: np.ndarray,
    origin: tuple[int, int],
    source: tuple[int, int],
    shape: tuple[int, int],
    box: tuple[int, int, int, int],
) -> np.ndarray:
    """A box of the bilinear interpolation of a small array to ``shape``, as
    ``cv2.resize(INTER_LINEAR)`` of the whole array computes it.

    Parameters
    ----------
    crop : (h, w) float32 ndarray
        The part of the small array at ``origin`` (y, x) holding every pixel the
        box reads (taps beyond it read its edge: those results are wrong).
    origin : (int, int)
    source : (sh, sw)
        The small array's size.
    shape : (H, W)
        The size it is interpolated to.
    box : (y0, y1, x0, x1)
        On ``shape``.

    Returns
    -------
    (y1 - y0, x1 - x0) float32 ndarray
    """
    y0, y1, x0, x1 = box
    oy, ox = origin
    i0, i1, tx = lerp_taps(x0, x1, shape[1], source[1])
    j0, j1, ty = lerp_taps(y0, y1, shape[0], source[0])
    h, w = crop.shape[:2]
    i0, i1 = np.clip(i0 - ox, 0, w - 1), np.clip(i1 - ox, 0, w - 1)
    j0, j1 = np.clip(j0 - oy, 0, h - 1), np.clip(j1 - oy, 0, h - 1)
    first, last = int(j0.min()), int(j1.max()) + 1
    rows = np.ascontiguousarray(crop[first:last], np.float32)
    a, b = np.take(rows, i0, axis=1), np.take(rows, i1, axis=1)
    across = _fused_lerp(a, b, np.tile(tx, (last - first, 1)))
    down = np.repeat(ty[:, None], x1 - x0, axis=1)
    return _fused_lerp(across[j0 - first], across[j1 - first], down)


def _cubic_weights(t: np.ndarray) -> np.ndarray:
    """Bicubic weights (4, n) of the taps at -1, 0, 1, 2 for fractions ``t``: Keys'
    kernel (a = -0.75, OpenCV's) in double at each tap's distance, in float32."""
    a = _CUBIC_A
    d = np.abs(t.astype(np.float64)[None, :] - np.arange(-1, 3)[:, None])
    near = ((a + 2) * d - (a + 3)) * d * d + 1
    far = ((a * d - 5 * a) * d + 8 * a) * d - 4 * a
    return np.where(d < 1, near, far).astype(np.float32)


@functools.lru_cache(maxsize=64)
def _cubic_taps(start: int, stop: int, dsize: int, size: int):
    """Bicubic taps along one axis: indices (4, n) (border replicated) and
    float32 weights (4, n) of outputs [start, stop) of ``dsize`` (read-only: the
    tiles of a view ask for the same ones after every edit)."""
    x = (np.arange(start, stop, dtype=np.float64) + 0.5) * (size / dsize) - 0.5
    x0 = np.floor(x)
    t = (x - x0).astype(np.float32)
    x0 = x0.astype(np.intp)
    index = np.clip(x0[None, :] + np.arange(-1, 3)[:, None], 0, size - 1)
    weights = _cubic_weights(t)
    index.flags.writeable = weights.flags.writeable = False
    return index, weights


#: output rows of a step of :func:`cubic_box`'s pass down (its temporaries' height)
_CUBIC_ROWS = 64


def cubic_box(
    image: np.ndarray, shape: tuple[int, int], box: tuple[int, int, int, int]
) -> np.ndarray:
    """A box of a small array grown to ``shape`` by bicubic interpolation.

    Separable: across (``sum_k in[x_k] w_k``, float32 sums in tap order), then
    down the same way; any box of the result has the bits of the same crop of
    the whole (each pixel's arithmetic depends on its position only).

    Parameters
    ----------
    image : (sh, sw) float32 ndarray
    shape : (H, W)
    box : (y0, y1, x0, x1)

    Returns
    -------
    (y1 - y0, x1 - x0) float32 ndarray
    """
    y0, y1, x0, x1 = box
    xi, xw = _cubic_taps(x0, x1, shape[1], image.shape[1])
    yi, yw = _cubic_taps(y0, y1, shape[0], image.shape[0])
    first, last = int(yi.min()), int(yi.max()) + 1
    rows = image[first:last]
    across = np.take(rows, xi[0], axis=1) * xw[0]
    for k in (1, 2, 3):
        across += np.take(rows, xi[k], axis=1) * xw[k]
    yi = yi - first
    if (y1 - y0) * (x1 - x0) <= CUBIC_GATHER_PIXELS:  # (a tile: 2.5x faster so)
        out = yw[0, :, None] * across[yi[0]]
        for k in (1, 2, 3):
            out += yw[k, :, None] * across[yi[k]]
        return out
    out = np.empty((y1 - y0, x1 - x0), np.float32)
    # down, _CUBIC_ROWS rows at a time: a few whole-array calls, which let go of the
    # GIL (a call per run of rows held it, and so the GUI thread, most of the time)
    for a in range(0, y1 - y0, _CUBIC_ROWS):
        b = min(a + _CUBIC_ROWS, y1 - y0)
        part = out[a:b]
        np.multiply(yw[0, a:b, None], across[yi[0, a:b]], out=part)
        for k in (1, 2, 3):
            part += yw[k, a:b, None] * across[yi[k, a:b]]
    return out


_EIGHT_BITS = np.arange(256, dtype=np.float32) / np.float32(255)


def image_box(image: np.ndarray, box: tuple[int, int, int, int]) -> np.ndarray:
    """A box of the photograph as float32 in [0, 1] (an integer photo converted
    here, at the edge: a 100 MP photo is 300 MB as decoded, 1.2 GB in floats)."""
    y0, y1, x0, x1 = box
    crop = image[y0:y1, x0:x1]
    if image.dtype == np.uint8:  # (a table of the 256 quotients: the same numbers, faster)
        return cv2.LUT(crop, _EIGHT_BITS)
    if image.dtype == np.uint16:
        return np.divide(crop, np.float32(65535), dtype=np.float32)
    return crop


def shrink_image(image: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """The photograph area-averaged to ``shape`` (h, w), float32: for an integer
    photo the same numbers as ``cv2.resize(INTER_AREA)`` of its floats
    (:func:`image_box`), converted a band at a time where the two grids' pixel
    edges meet often enough (whole bands of an axis; else all at once).
    """
    h, w = image.shape[:2]
    sh, sw = shape
    if image.dtype == np.float32 or (sh, sw) == (h, w):
        whole = image_box(image, (0, h, 0, w))
        return (
            whole
            if (sh, sw) == (h, w)
            else cv2.resize(whole, (sw, sh), interpolation=cv2.INTER_AREA)
        )
    out = np.empty((sh, sw, *image.shape[2:]), np.float32)
    shrink_into(out, (0, sh, 0, sw), (h, w), lambda box: image_box(image, box))
    return out


#: rows of the strips a large band is read in (:func:`shrink_into`)
_STRIP = 256
#: the largest band read whole (float bytes, all channels); past it, in strips of
#: rows (where the edges meet nowhere inside, one band: a 100 MP photo is 1.2 GB
#: in floats, 400 MB a channel)
_BAND_BYTES = 32 << 20


def shrink_into(out: np.ndarray, box, full: tuple[int, int], read) -> None:
    """Write into ``out[box]`` (small pixels, ending where the grids' edges meet:
    :func:`area_bands`) the area-average of a ``full`` (h, w) picture, whose float
    pixels ``read(full box)`` gives: band by band, and a band of more than
    :data:`_BAND_BYTES`, or the one band where the edges meet nowhere inside, from
    strips of :data:`_STRIP` rows (:class:`Shrink`). The same numbers
    as ``cv2.resize(INTER_AREA)`` of the whole (the channels' sums are
    independent)."""
    bands = list(area_bands(full, out.shape[:2], box))
    for (p0, p1, q0, q1), (y0, y1, x0, x1) in bands:
        size = (q1 - q0, p1 - p0)
        floats = (y1 - y0) * (x1 - x0) * out[:1, :1].size * 4
        if len(bands) > 1 and floats <= _BAND_BYTES:
            part = read((y0, y1, x0, x1))
            out[p0:p1, q0:q1] = cv2.resize(part, size, interpolation=cv2.INTER_AREA)
            continue
        shrink = Shrink((y1 - y0, x1 - x0), size[::-1], area=True)
        for r in range(y0, y1, _STRIP):
            shrink.add(read((r, min(r + _STRIP, y1), x0, x1)))
        out[p0:p1, q0:q1] = shrink.result()


def area_bands(full: tuple[int, int], small: tuple[int, int], box: tuple[int, int, int, int]):
    """Bands of ``box`` of a ``full`` (h, w) picture's area-average to ``small``,
    each as (small box, full box), that ``cv2.resize(INTER_AREA)`` shrinks to the
    same numbers as the whole: cut along the axis whose pixel edges meet most often
    (every ``m / gcd(n, m)`` small pixels), about an eighth of it a band. ``box``
    (in small pixels) must start and end where the edges meet on both axes (the
    picture's end counts); one band where they meet nowhere inside it.
    """
    (h, w), (sh, sw) = full, small
    p0, p1, q0, q1 = box
    rows = math.gcd(h, sh) >= math.gcd(w, sw)
    n, m, a, b = (h, sh, p0, p1) if rows else (w, sw, q0, q1)
    step = m // math.gcd(n, m)
    per = step * max(1, (m // 8) // step)
    for c0 in range(a, b, per):
        c1 = min(b, c0 + per)
        f0, f1 = c0 * n // m, c1 * n // m  # (where the edges meet: exact quotients)
        if rows:
            yield (c0, c1, q0, q1), (f0, f1, q0 * w // sw, q1 * w // sw)
        else:
            yield (p0, p1, c0, c1), (p0 * h // sh, p1 * h // sh, f0, f1)
