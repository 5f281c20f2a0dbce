"""The preview: the document's sources downscaled to the canvas' resolution.

The preview runs the same pipeline on smaller arrays. So that it looks like a
downscaled full-resolution render, whatever is measured in pixels is scaled
too: the outline window (neighborhood). The texture needs nothing: the engine
lays it over a grid of a fixed size for any picture
(:func:`pencilstudio.core.grid.texture_grid`), so the preview shows the
texture the full-size drawing has, seen at the preview's size.
"""

from __future__ import annotations

import math

import cv2
import numpy as np

from pencilstudio.core.brush import Box, union
from pencilstudio.core.grid import shrink_into
from pencilstudio.core.params import Params
from pencilstudio.core.tiles import Tiles

#: Preview long sides are rounded up to a multiple of this, so that small
#: window resizes do not re-render.
SIZE_STEP = 256


def preview_shape(image_shape: tuple[int, ...], view_size: tuple[int, int]) -> tuple[int, int]:
    """(h, w) of the preview of an image shown in a ``view_size`` (w, h) canvas.

    The image fitted into the view, its long side rounded up to a multiple of
    :data:`SIZE_STEP`, never larger than the image.
    """
    h, w = image_shape[:2]
    vw, vh = max(view_size[0], 1), max(view_size[1], 1)
    fit = min(vw / w, vh / h)
    long_side = max(h, w) * fit
    long_side = SIZE_STEP * math.ceil(long_side / SIZE_STEP)
    scale = min(1.0, long_side / max(h, w))
    return max(1, round(h * scale)), max(1, round(w * scale))


def scaled_neighborhood(n: int, scale: float) -> int:
    """The odd window side at ``scale`` that reaches as far as ``n`` does at 1.

    The radius ``(n - 1) / 2`` is scaled and rounded, but stays at least 1 when
    it was, so that outlines never vanish from the preview.
    """
    radius = (n - 1) // 2
    if radius == 0:
        return 1
    return 2 * max(1, round(radius * scale)) + 1


def preview_params(params: Params, scale: float) -> Params:
    """The parameters for a preview rendered at ``scale`` of the full size.

    The neighborhood reaches as far in the photo. A given denoising level scales
    with ``scale``, as downscaling averages white noise down ("auto" measures the
    preview itself). The texture needs nothing (see the module's docstring).
    """
    if scale >= 1.0:
        return params
    denoise = params.denoise
    return params.replace(
        neighborhood=scaled_neighborhood(params.neighborhood, scale),
        denoise=denoise if isinstance(denoise, str) else denoise * scale,
    )


def downscale(array: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """Area-average ``array`` to ``shape`` (h, w)."""
    if array.shape[:2] == tuple(shape):
        return array
    return cv2.resize(array, (shape[1], shape[0]), interpolation=cv2.INTER_AREA)


def scale_box(box: Box, sy: float, sx: float, shape: tuple[int, int]) -> Box:
    """A full-resolution box on the preview grid (grown to whole preview pixels)."""
    y0, y1, x0, x1 = box
    return (
        max(0, math.floor(y0 * sy)),
        min(shape[0], math.ceil(y1 * sy)),
        max(0, math.floor(x0 * sx)),
        min(shape[1], math.ceil(x1 * sx)),
    )


def sync_region(full: np.ndarray | Tiles, small: np.ndarray, box: Box) -> Box:
    """Bring ``small`` (a :func:`downscale` of ``full``, an array or a layer's
    tiles) up to date with ``full`` inside the full-resolution ``box``: the same
    pixels as a whole downscale, as the region is grown to where the two grids'
    pixel edges meet.

    Returns the preview box that was rewritten.
    """
    region = _aligned_region(full.shape, small.shape, box)
    _shrink(full, small, region)
    return region


def sync_regions(full: np.ndarray | Tiles, small: np.ndarray, boxes) -> Box | None:
    """:func:`sync_region` of each of ``boxes``, with a preview pixel rewritten once
    where their grown regions overlap, if shrinking the box around two costs no
    more than shrinking both: where the grids' edges meet seldom (every preview
    pixel of a side of prime length), the region of every box of a stroke grows to
    the whole layer. Returns the box around the preview boxes rewritten (None:
    none)."""
    regions: list[Box] = []
    for box in boxes:
        region = _aligned_region(full.shape, small.shape, box)
        if region[0] >= region[1] or region[2] >= region[3]:
            continue
        merged = True
        while merged:  # (a merged region may now pay to merge with one before)
            merged = False
            for other in regions:
                around = union(region, other)
                if _area(around) <= _area(region) + _area(other):
                    regions.remove(other)
                    region, merged = around, True
                    break
        regions.append(region)
    out = None
    for region in regions:
        _shrink(full, small, region)
        out = union(out, region)
    return out


def _area(box: Box) -> int:
    return max(0, box[1] - box[0]) * max(0, box[3] - box[2])


def _aligned_region(full: tuple[int, ...], small: tuple[int, ...], box: Box) -> Box:
    """The preview box :func:`sync_region` rewrites for the full-resolution ``box``."""
    (h, w), (sh, sw) = full[:2], small[:2]
    py0, py1, px0, px1 = scale_box(box, sh / h, sw / w, (sh, sw))
    py0, py1, _, _ = _aligned(h, sh, py0, py1)
    px0, px1, _, _ = _aligned(w, sw, px0, px1)
    return (py0, py1, px0, px1)


def _shrink(full: np.ndarray | Tiles, small: np.ndarray, region: Box) -> None:
    """Shrink the pixels of ``full`` under the preview box ``region`` (its edges where
    the grids' meet) into it."""
    py0, py1, px0, px1 = region
    if py0 < py1 and px0 < px1:  # (in bands: a whole paint layer is 8 bytes a pixel)

        def read(part):
            y0, y1, x0, x1 = part
            return full.read(part) if isinstance(full, Tiles) else full[y0:y1, x0:x1]

        shrink_into(small, region, full.shape[:2], read)


def _aligned(n: int, m: int, p0: int, p1: int) -> tuple[int, int, int, int]:
    """Preview pixels [p0, p1) of an axis of ``n`` pixels shrunk to ``m`` grown to
    where the pixel edges of both meet (every m / gcd preview pixels), and the
    full-size pixels they cover: (p0, p1, f0, f1)."""
    g = math.gcd(n, m)
    step, full = m // g, n // g
    p0, p1 = p0 // step * step, min(-(-p1 // step) * step, m)
    return p0, p1, p0 // step * full, (p1 // step * full if p1 < m else n)


#: tint opacity inside an object, and on its outline
TINT_FILL, TINT_EDGE = 0.45, 1.0


def nearest(labels: np.ndarray, shape: tuple[int, int], box: Box | None = None) -> np.ndarray:
    """``labels`` resized to ``shape`` by picking the nearest pixel (never averaged);
    with ``box`` (in the resized pixels), only that part of the result.

    Output pixel ``(i, j)`` is input pixel ``(floor(i H / h), floor(j W / w))``, so
    a box of the result equals that box of the whole result.
    """
    y0, y1, x0, x1 = (0, shape[0], 0, shape[1]) if box is None else box
    rows = (np.arange(y0, y1) * labels.shape[0]) // shape[0]
    cols = (np.arange(x0, x1) * labels.shape[1]) // shape[1]
    # whole rows first, then the columns of the few rows kept: 4x faster than one
    # gather of (rows, cols) pairs (2.1 -> 0.5 ms at 4 MP), and the same pixels;
    # take keeps rows in memory order, where [:, cols] gives column order, which
    # OpenCV copies and the tint walks across (its tint 3.8 -> 1.3 ms at 0.8 MP)
    return labels[rows].take(cols, axis=1)


def preview_region(full: tuple[int, ...], shape: tuple[int, int], box: Box) -> Box:
    """The preview pixels (of a ``shape`` preview of a ``full`` photo) whose nearest
    full-size pixel (:func:`nearest`) lies in ``box``."""
    (h, w), (sh, sw) = full[:2], shape
    y0, y1, x0, x1 = box
    # the i with y0 <= floor(i h / sh) < y1 are ceil(y0 sh / h) <= i < ceil(y1 sh / h)
    return -(-y0 * sh // h), -(-y1 * sh // h), -(-x0 * sw // w), -(-x1 * sw // w)


def object_tint(
    labels: np.ndarray,
    colours,
    box: Box | None = None,
    into: np.ndarray | None = None,
    *,
    in_place: bool = False,
) -> np.ndarray:
    """Premultiplied BGRA: each depth label in its object's colour, stronger on
    the outlines so that touching objects stay apart; clear on the background.

    ``colours[k - 1]`` is the (r, g, b) of label ``k``. With ``box`` and ``into``
    (the tint of the labels before they changed inside ``box`` only), a copy of
    ``into`` (``in_place``: ``into`` itself) redone around the box: the same as
    the whole tint.
    """
    if box is None or into is None:
        return _tint(labels, colours)
    h, w = labels.shape

    def grown(by):  # the outline test looks one pixel around
        return max(box[0] - by, 0), min(box[1] + by, h), max(box[2] - by, 0), min(box[3] + by, w)

    (y0, y1, x0, x1), (py0, py1, px0, px1) = grown(1), grown(2)
    out = into if in_place else into.copy()
    if y0 < y1 and x0 < x1:
        part = _tint(labels[py0:py1, px0:px1], colours)
        out[y0:y1, x0:x1] = part[y0 - py0 : y1 - py0, x0 - px0 : x1 - px0]
    return out


def tint_box(labels: Tiles, colours, box: Box) -> np.ndarray:
    """:func:`object_tint` of the whole ``labels`` (a layer of tiles) over ``box``
    only, from the labels one pixel around it (what its outline test reads)."""
    h, w = labels.shape[:2]
    y0, y1, x0, x1 = box
    around = max(y0 - 1, 0), min(y1 + 1, h), max(x0 - 1, 0), min(x1 + 1, w)
    part = _tint(labels.read(around), colours)
    return np.ascontiguousarray(
        part[y0 - around[0] : y1 - around[0], x0 - around[2] : x1 - around[2]]
    )


def _tint(labels: np.ndarray, colours) -> np.ndarray:
    colour = np.zeros((len(colours) + 1, 4), np.float32)
    for k, (r, g, b) in enumerate(colours, start=1):
        colour[k] = (b, g, r, 255)
    # one premultiplied uint8 table: labels 0..n filled, n+1..2n+1 on an outline
    table = np.concatenate([colour * np.float32(TINT_FILL), colour * np.float32(TINT_EDGE)])
    table = (table + np.float32(0.5)).astype(np.uint8).view(np.uint32)[:, 0]  # a pixel a row
    kernel = np.ones((3, 3), np.uint8)
    edge = cv2.dilate(labels, kernel) != cv2.erode(labels, kernel)
    index = labels.astype(np.uint16)
    index[edge] += len(colours) + 1  # (label 0 is clear either way)
    return np.take(table, index).view(np.uint8).reshape(*labels.shape, 4)
