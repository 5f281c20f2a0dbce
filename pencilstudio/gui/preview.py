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

from pencilstudio.core.brush import Box
from pencilstudio.core.params import Params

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


def sync_region(full: np.ndarray, small: np.ndarray, box: Box) -> Box:
    """Bring ``small`` up to date with ``full`` inside the full-resolution ``box``.

    Returns the preview box that was rewritten.
    """
    sy, sx = small.shape[0] / full.shape[0], small.shape[1] / full.shape[1]
    py0, py1, px0, px1 = scale_box(box, sy, sx, small.shape[:2])
    fy0, fy1 = math.floor(py0 / sy), min(full.shape[0], math.ceil(py1 / sy))
    fx0, fx1 = math.floor(px0 / sx), min(full.shape[1], math.ceil(px1 / sx))
    small[py0:py1, px0:px1] = cv2.resize(
        full[fy0:fy1, fx0:fx1], (px1 - px0, py1 - py0), interpolation=cv2.INTER_AREA
    )
    return (py0, py1, px0, px1)
