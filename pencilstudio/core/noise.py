"""Outlines that survive noise: the paper's outline map is "sensitive to noise"
(Section 4.4, Fig. 18), since the gray differences of Eq. 8-9 fire on every grain.

Everything here follows one number, the standard deviation of the noise of the gray
map G, estimated once per photo (:func:`estimate_noise`) or given by the user:

1. :func:`denoise_gray` smooths G with an edge-preserving (bilateral) filter before
   the operators D_M and D_m see it;
2. :func:`contour_gate` and :func:`contour_strength` keep the responses of Eq. 10
   that stand out from the noise: strong by themselves, and near an edge whose
   smoothed gradient is significant against the noise.

Below :data:`CLEAN_NOISE`, the level of an ordinary clean photo, "auto" does nothing:
the outline is the paper's, bit for bit. The tone map, the colour of C and the texture
always use the photo as it is.
"""

from __future__ import annotations

from functools import cache

import cv2
import numpy as np

from pencilstudio.core.outline import outline_strength, window

#: gray-map noise (standard deviation in [0, 1]) below which "auto" leaves the
#: outline alone: clean photos measure 0.001-0.009, grain of sigma 0.02 per RGB channel 0.014
CLEAN_NOISE = 0.01
#: the estimate's blocks (px), how many it samples at most (rows of blocks spread
#: over the photo), the mean gray of a block clipped at black or white, and the 10th
#: percentile of a block's deviation for white noise of deviation 1 (Notes of
#: :func:`estimate_noise`)
BLOCK, SAMPLES, CLIPPED, FLOOR = 8, 20_000, 0.04, 0.8600673549
#: bilateral filter: window diameter, range sigma (in noise levels), spatial sigma (px)
BILATERAL_DIAMETER, BILATERAL_RANGE, BILATERAL_SPACE = 5, 1.2, 2.0
#: the gate's gradient scale (px) and its ramp, in standard deviations of the
#: gradient noise: pure noise exceeds 3 of them at 1 % of pixels, 5 at 4 in a million
GATE_SCALE, GATE_LOW, GATE_HIGH = 2.0, 3.0, 5.0
#: strength ramp, in noise levels: D below LOW is dropped, above HIGH kept whole
#: (D of denoised pure noise: median 1.0, 90th percentile 2.0 noise levels)
STRENGTH_LOW, STRENGTH_HIGH = 1.2, 2.4


def _block_deviations(g: np.ndarray, step: int) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation about its least-squares plane of each 8 x 8 block
    of every ``step``-th row of blocks."""
    b = BLOCK
    h, w = g.shape[0] // b * b, g.shape[1] // b * b
    blocks = g[:h, :w].reshape(h // b, b, w // b, b)[::step]
    blocks = blocks.transpose(0, 2, 1, 3).reshape(-1, b * b)  # one block a row
    if np.shares_memory(blocks, g):  # a view where the blocks were rows already (8 px wide)
        blocks = blocks.copy()
    mean = blocks.mean(axis=1)
    blocks -= mean[:, None]
    # the plane's slopes: x and y are centred and orthogonal on the block's grid
    t = np.arange(b, dtype=np.float32) - (b - 1) / 2
    x, y = np.tile(t, b), np.repeat(t, b)
    slopes = np.square(blocks @ x) + np.square(blocks @ y)
    var = np.einsum("ij,ij->i", blocks, blocks) - slopes / ((t * t).sum() * b)
    return mean, np.sqrt(np.maximum(var, 0.0) / (b * b))


def estimate_noise(g: np.ndarray) -> float:
    """Standard deviation of the noise of a gray map: its floor in the flattest blocks.

    Each 8 x 8 block's deviation about its least-squares plane is measured (a smooth
    shading gradient is no noise); the 10th percentile of the deviations over blocks
    that are not clipped at black or white, scaled by the same percentile for white
    noise, is the estimate. Any photo has flat patches somewhere, where the deviation
    is noise only; unlike a fine-scale high-pass (the median absolute Laplacian, or
    the finest wavelet band), it also sees the spatially correlated noise of
    demosaicked, denoised and JPEG-compressed camera photos.

    Parameters
    ----------
    g : (H, W) float32 ndarray
        Gray map G in [0, 1].

    Returns
    -------
    float
        sigma: 0 for a flat image or one with fewer than 16 unclipped blocks;
        clean photos measure 0.001-0.009, grain of sigma 0.02 per RGB channel 0.014.

    Notes
    -----
    The residual of a block of white noise of deviation sigma about its plane has
    61 degrees of freedom, so its deviation is ``sigma sqrt(chi2_61 / 64)``, whose
    10th percentile is :data:`FLOOR` sigma. Photos made of texture alone (grass,
    gravel) measure their texture.

    Examples
    --------
    >>> g = np.random.default_rng(0).normal(0.5, 0.05, (256, 256)).astype(np.float32)
    >>> round(estimate_noise(g), 3)
    0.05
    """
    blocks = (g.shape[0] // BLOCK) * (g.shape[1] // BLOCK)
    if blocks == 0:
        return 0.0
    step = max(1, blocks // SAMPLES)
    mean, dev = _block_deviations(g, step)
    dev = dev[(mean > CLIPPED) & (mean < 1 - CLIPPED)]
    if dev.size < 16:
        return 0.0
    k = dev.size // 10
    return float(np.partition(dev, k)[k]) / FLOOR


def noise_level(sigma: float, *, denoise: str | float) -> float | None:
    """The noise level the outline is made robust to, from ``Params.denoise``.

    Parameters
    ----------
    sigma : float
        The photo's estimated noise (:func:`estimate_noise`).
    denoise : "auto", "off" or float
        "auto": ``sigma`` when it is at least :data:`CLEAN_NOISE`; "off": none;
        a number: that level, whatever was measured.

    Returns
    -------
    float or None
        None means the paper's outline.
    """
    if denoise == "off":
        return None
    if denoise == "auto":
        return sigma if sigma >= CLEAN_NOISE else None
    return float(denoise)


def denoise_gray(g: np.ndarray, level: float | None) -> np.ndarray:
    """The gray map the operators of Eq. 8-9 see: G itself, or G denoised.

    A bilateral filter (5 px, spatial sigma 2 px, range sigma 1.2 noise levels)
    averages the grain away while edges, whose steps exceed the range, stay
    sharp. Against guided, domain-transform, total-variation and non-local means
    filters (bench/noise.py) it kept the strongest contours best but for non-local
    means, which keeps 4 % more at sigma 0.05 and 6 % less at 0.1 for a hundred
    times the time (3-6 s at 12 MP; the bilateral filter takes 20-50 ms).

    Parameters
    ----------
    g : (H, W) float32 ndarray
        Gray map G.
    level : float or None
        Noise level (:func:`noise_level`); None returns ``g`` unchanged.

    Returns
    -------
    (H, W) float32 ndarray
    """
    if level is None:
        return g
    return cv2.bilateralFilter(
        g,
        BILATERAL_DIAMETER,
        BILATERAL_RANGE * level,
        BILATERAL_SPACE,
        dst=np.empty_like(g),
    )


def _gradient(g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The gate's gradient of G (x and y, per pixel of half size).

    G smoothed at :data:`GATE_SCALE` px varies slowly, so it is taken on a
    half-size copy: a quarter of the work, and of the memory.
    """
    h, w = g.shape
    half = cv2.resize(g, ((w + 1) // 2, (h + 1) // 2), interpolation=cv2.INTER_AREA)
    smooth = cv2.GaussianBlur(half, (0, 0), GATE_SCALE / 2)
    return (
        cv2.Sobel(smooth, cv2.CV_32F, 1, 0, scale=1 / 8),
        cv2.Sobel(smooth, cv2.CV_32F, 0, 1, scale=1 / 8),
    )


@cache
def _gradient_noise() -> float:
    """Standard deviation of one component of :func:`_gradient` for white noise of
    deviation 1, measured on seeded noise."""
    white = np.random.default_rng(0).standard_normal((1024, 1024), dtype=np.float32)
    gx, gy = _gradient(white)
    inner = (slice(16, -16), slice(16, -16))
    return float(np.sqrt((np.var(gx[inner], dtype=np.float64) + np.var(gy[inner])) / 2))


def contour_gate(
    g: np.ndarray,
    level: float | None,
    *,
    neighborhood: int,
    neighborhood_shape: str = "square",
) -> np.ndarray | None:
    """Where an outline may be drawn: near an edge that noise alone would not make.

    The gradient of G smoothed at 2 px, in standard deviations of the same
    gradient of pure noise, ramps from 0 (3 deviations) to 1 (5 deviations);
    the ramp is spread over the operators' window, so that it covers all of D's band.

    Parameters
    ----------
    g : (H, W) float32 ndarray
        Gray map G (as photographed: its noise statistics are known).
    level : float or None
        Noise level; None returns None (no gate).
    neighborhood, neighborhood_shape
        The window of Eq. 8-9.

    Returns
    -------
    (H, W) float32 ndarray in [0, 1], or None

    Notes
    -----
    For noise alone the two components are independent and Gaussian, so the
    magnitude is Rayleigh: it exceeds t deviations with probability exp(-t^2 / 2).
    """
    if level is None:
        return None
    gx, gy = _gradient(g)
    # |grad| by numpy: cv2.magnitude rounds differently with the arrays' alignment
    z = np.sqrt(np.multiply(gx, gx, out=gx) + np.multiply(gy, gy, out=gy), out=gx)
    unit = level * _gradient_noise()
    z -= GATE_LOW * unit
    z *= 1.0 / ((GATE_HIGH - GATE_LOW) * unit)
    np.clip(z, 0.0, 1.0, out=z)
    # spread over the window, at half size too: its radius halved, rounded up
    half_radius = ((neighborhood - 1) // 2 + 1) // 2
    z = cv2.dilate(z, window(2 * half_radius + 1, neighborhood_shape), dst=z)
    h, w = g.shape
    return cv2.resize(z, (w, h), interpolation=cv2.INTER_LINEAR)


def contour_strength(
    dmax: np.ndarray,
    dmin: np.ndarray,
    rho: np.ndarray | None,
    gate: np.ndarray | None,
    level: float | None,
) -> np.ndarray:
    """Outline strength D of Eq. 10, without the responses that noise makes.

    Parameters
    ----------
    dmax, dmin, rho
        As :func:`~pencilstudio.core.outline.outline_strength`.
    gate : (H, W) float32 ndarray or None
        :func:`contour_gate`; None gives Eq. 10 exactly.
    level : float or None
        Noise level.

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]

    Notes
    -----
    ``D' = D w s``, with w the gate and s the strength ramp
    ``s = clip((D - a L) / ((b - a) L), 0, 1)`` from a = 1.2 to b = 2.4 noise
    levels L (:data:`STRENGTH_LOW`, :data:`STRENGTH_HIGH`).
    """
    d = outline_strength(dmax, dmin, rho)
    if gate is None or level is None:
        return d
    s = d - STRENGTH_LOW * level
    s *= 1.0 / ((STRENGTH_HIGH - STRENGTH_LOW) * level)
    np.clip(s, 0.0, 1.0, out=s)
    s *= gate
    d *= s
    return d
