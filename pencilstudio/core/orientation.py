"""Which way the pencil strokes run, and where the photo is calm.

Lu et al. (NPAR 2012) draw strokes in eight directions chosen from the photo's
local gradients; here the direction comes from the orientation of a heavily
smoothed structure tensor of the photo's lightness, so strokes run along forms
(along the isophotes, across the gradient) and vary slowly. Where the photo has
little structure the tensor is dominated by a prior for the calm direction
``texture_angle``, so flat regions keep one consistent direction.

Everything is computed on the texture grid (:func:`~pencilstudio.core.grid.texture_grid`),
from the photo's lightness area-averaged onto it, so the stroke field is the same
fraction of the picture at any resolution, in a preview or a full-size render.
"""

from __future__ import annotations

from typing import NamedTuple

import cv2
import numpy as np

from pencilstudio.core.grid import resample
from pencilstudio.core.stats import quantile, wrap

#: Side of the grid the structure tensor is computed on (long side, px).
COARSE = 256
#: Deviation of the tensor smoothing, as a fraction of the long side.
SIGMA = 0.04
#: Deviation of the smoothing of the gradient energy that weighs the tensor's
#: direction against the prior, as a fraction of the long side.
LOCAL = 0.012
#: Weight of the calm direction's prior, relative to the mean gradient energy.
PRIOR = 0.1
#: Calm areas: lightness std (over 1.5 % of the long side) under CALM_RATIO of the
#: picture's structured parts (its 90th percentile), in a picture whose structured
#: parts reach CALM_STD.
CALM_RATIO = 0.15
CALM_STD = 0.02


class StrokeField(NamedTuple):
    """The stroke field on the texture grid.

    angle : (gh, gw) float32
        Stroke direction in degrees in [0, 180), counter-clockwise from the x axis
        (a "/" stroke is 45).
    calm : (gh, gw) float32
        In [0, 1]: 1 where the photo is smooth over a large area, 0 where it has
        structure.
    base : float
        The calm direction (``texture_angle``), the first of the directions the
        texture is drawn in.
    """

    angle: np.ndarray
    calm: np.ndarray
    base: float


def _stroke_angle(lightness: np.ndarray, base: float) -> np.ndarray:
    """Stroke angles (degrees) at COARSE resolution from the smoothed structure tensor."""
    h, w = lightness.shape
    scale = min(1.0, COARSE / max(h, w))
    small = resample(lightness, (max(1, round(h * scale)), max(1, round(w * scale))))
    small = cv2.GaussianBlur(small, (0, 0), 1.0)
    gx = cv2.Sobel(small, cv2.CV_32F, 1, 0, ksize=3, borderType=cv2.BORDER_REPLICATE)
    gy = cv2.Sobel(small, cv2.CV_32F, 0, 1, ksize=3, borderType=cv2.BORDER_REPLICATE)
    side = max(small.shape)
    tensor = [cv2.GaussianBlur(p, (0, 0), SIGMA * side) for p in (gx * gx, gx * gy, gy * gy)]
    # The direction comes from the wide tensor, its weight from the energy nearby:
    # a tower's direction does not spread into the calm sky around it.
    local = cv2.GaussianBlur(gx * gx + gy * gy, (0, 0), LOCAL * side)
    weight = local / np.maximum(tensor[0] + tensor[2], np.float32(1e-12))
    # The calm direction's prior: a tensor whose gradient is across the base strokes.
    # Strokes at angle t (y up) run along (cos t, -sin t) in image axes (y down);
    # their normal is n = (sin t, cos t).
    t = np.radians(base)
    energy = PRIOR * max(float(np.mean(local)), 1e-8)
    nx, ny = np.sin(t), np.cos(t)
    jxx = tensor[0] * weight + energy * nx * nx
    jxy = tensor[1] * weight + energy * nx * ny
    jyy = tensor[2] * weight + energy * ny * ny
    gradient = 0.5 * np.arctan2(2.0 * jxy, jxx - jyy)  # the dominant gradient, image axes
    # strokes run across it: image angle gradient + 90 degrees, then y up
    return wrap(-np.degrees(gradient) - 90.0, 180.0).astype(np.float32)


def _calm(lightness: np.ndarray) -> np.ndarray:
    """1 where the lightness is smooth over a large area compared with the picture's
    structured parts (a blurred background behind a sharp subject), 0 elsewhere and
    everywhere on a picture that is flat all over."""
    side = max(lightness.shape)
    window = max(3, int(round(0.015 * side)) | 1)
    mean = cv2.blur(lightness, (window, window), borderType=cv2.BORDER_REFLECT)
    square = cv2.blur(lightness * lightness, (window, window), borderType=cv2.BORDER_REFLECT)
    std = np.sqrt(np.maximum(square - mean * mean, 0.0))
    step = max(1, window // 2)  # work at the window's scale from here on
    std = std[::step, ::step]
    structured = quantile(std, 0.9)  # the picture's structured parts
    if structured < CALM_STD:  # flat all over: nothing stands out as calm
        return np.zeros(lightness.shape, np.float32)
    # "large": calm only where the whole neighbourhood is (the largest std nearby)
    std = cv2.dilate(std, np.ones((5, 5), np.uint8), borderType=cv2.BORDER_REFLECT)
    calm = np.exp(-np.square(std / (CALM_RATIO * structured))).astype(np.float32)
    calm = cv2.GaussianBlur(calm, (0, 0), 1.5)
    return resample(calm, lightness.shape)


def stroke_field(small: np.ndarray, *, texture_direction: str, texture_angle: float) -> StrokeField:
    """The direction of the pencil strokes and the photo's calm areas, on the texture grid.

    Parameters
    ----------
    small : (gh, gw) float32 ndarray
        The photograph's lightness I_L in [0, 1] on its texture grid (area-averaged
        onto it: :class:`~pencilstudio.core.grid.Shrink`, or
        ``resample(l, texture_grid(l.shape))`` of a whole lightness ``l``).
    texture_direction : {"follow", "fixed"}
        "follow": strokes run along the photo's local structure, and at
        ``texture_angle`` where it has none; "fixed": all at ``texture_angle``.
    texture_angle : float
        Degrees, counter-clockwise from the x axis.

    Returns
    -------
    StrokeField
        On the grid of ``small``.

    Notes
    -----
    The structure tensor ``J = G_sigma * (grad I grad I^T)`` (Sobel gradients of
    the lightness on a grid of COARSE px, sigma = SIGMA of its long side), scaled
    to the gradient energy nearby, ``E = G_s * |grad I|^2`` (s = LOCAL of the long
    side), plus the prior ``PRIOR <E> n n^T``, n the normal of the calm direction:
    ``J' = E J / tr J + PRIOR <E> n n^T``; the strokes
    run along the eigenvector of its smaller eigenvalue,
    ``theta = atan2(2 J'_xy, J'_xx - J'_yy) / 2 + 90 degrees`` in image axes.

    Examples
    --------
    A flat photo: every stroke at the calm direction, and nothing calm, since
    nothing stands out from a photo that is flat all over.

    >>> field = stroke_field(np.full((69, 103), 0.5, np.float32),
    ...                      texture_direction="follow", texture_angle=30.0)
    >>> field.angle.shape, round(float(field.angle.mean()), 3), float(field.calm.max())
    ((69, 103), 30.0, 0.0)
    """
    if small.ndim != 2:
        raise ValueError(f"lightness must be 2-D, not shape {small.shape}")
    grid = small.shape
    small = small.astype(np.float32, copy=False)
    base = float(texture_angle) % 180.0
    calm = _calm(small)
    if texture_direction == "fixed":
        angle = np.full(grid, base, np.float32)
    else:
        coarse = _stroke_angle(small, base)
        # interpolate the doubled angle (0 and 180 degrees are the same direction),
        # pulled to the calm direction where the photo is calm
        doubled = np.radians(2.0 * coarse)
        pull = 1.0 - calm
        c = resample(np.cos(doubled).astype(np.float32), grid) * pull
        s = resample(np.sin(doubled).astype(np.float32), grid) * pull
        c += calm * np.float32(np.cos(np.radians(2.0 * base)))
        s += calm * np.float32(np.sin(np.radians(2.0 * base)))
        angle = wrap(np.degrees(np.arctan2(s, c)) / 2.0, 180.0).astype(np.float32)
    return StrokeField(angle, calm, base)
