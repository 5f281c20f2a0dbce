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

import cv2
import numpy as np

from pencilstudio.core.grid import Region, _area_taps, _integral, linear_box, shrink_box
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


def noise_rows(shape: tuple[int, ...]) -> range:
    """The first rows of the rows of 8 x 8 blocks :func:`estimate_noise` reads
    (every ``step``-th, so that at most about SAMPLES blocks are read)."""
    blocks = (shape[0] // BLOCK) * (shape[1] // BLOCK)
    if blocks == 0:
        return range(0)
    step = max(1, blocks // SAMPLES)
    return range(0, shape[0] // BLOCK * BLOCK, BLOCK * step)


def _noise_floor(mean: np.ndarray, dev: np.ndarray) -> float:
    """The 10th percentile of the unclipped blocks' deviations, as white noise's."""
    dev = dev[(mean > CLIPPED) & (mean < 1 - CLIPPED)]
    if dev.size < 16:
        return 0.0
    k = dev.size // 10
    return float(np.partition(dev, k)[k]) / FLOOR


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
    starts = noise_rows(g.shape)
    if not starts:
        return 0.0
    return _noise_floor(*_block_deviations(g, starts.step // BLOCK))


def estimate_noise_of_rows(rows: np.ndarray) -> float:
    """:func:`estimate_noise` of a gray map from the rows it reads only: the 8-row
    groups at :func:`noise_rows`, stacked (the same blocks, the same number)."""
    if rows.shape[0] == 0 or rows.shape[1] < BLOCK:
        return 0.0
    return _noise_floor(*_block_deviations(rows, 1))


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


def gate_margin(neighborhood: int, shape: tuple[int, ...]) -> int:
    """Pixels of G beyond a box that :func:`contour_gate` reads for it: its
    smoothing at half size, the spread over the window and the way back up; an
    odd-sized photo's half-size cells do not fall on even pixels, and its half
    size box is narrowed to the rows' SIMD alignment."""
    half_radius = ((neighborhood - 1) // 2 + 1) // 2
    odd = shape[0] % 2 or shape[1] % 2
    return 2 * half_radius + 16 + (64 if odd else 0)


def _half_box(region: Region, half: tuple[int, int]) -> tuple[int, int, int, int]:
    """The box of G's half-size copy whose cells lie inside ``region`` (x from a
    multiple of 32, the rows' SIMD alignment, as OpenCV's filters see the whole)."""
    ends = []
    for lo, hi, size, dsize in (
        (region.y0, region.y1, region.height, half[0]),
        (region.x0, region.x1, region.width, half[1]),
    ):
        index, _ = _area_taps(size, dsize)
        inside = (index.min(axis=0) >= lo) & (index.max(axis=0) < hi)
        cells = np.flatnonzero(inside)
        ends.append((int(cells[0]), int(cells[-1]) + 1) if cells.size else (0, 0))
    (hy0, hy1), (hx0, hx1) = ends
    if hx0 > 0:
        hx0 = -(-hx0 // 32) * 32
    if hx1 < half[1]:
        hx1 = hx1 // 32 * 32
    return hy0, hy1, hx0, max(hx0, hx1)


def _gradient(g: np.ndarray, region: Region) -> tuple[np.ndarray, np.ndarray, tuple]:
    """The gate's gradient of G (x and y, per pixel of half size) over the half-size
    box of ``region`` (its edges, within the smoothing's reach, are not G's).

    G smoothed at :data:`GATE_SCALE` px varies slowly, so it is taken on a
    half-size copy: a quarter of the work, and of the memory.
    """
    h, w = region.shape
    half = ((h + 1) // 2, (w + 1) // 2)
    hy0, hy1, hx0, hx1 = box = _half_box(region, half)
    if _integral(1.0 / (half[0] / h)) and _integral(1.0 / (half[1] / w)):
        # whole cells of 2 x 2: OpenCV's own, on the cells of the box
        cells = g[
            2 * hy0 - region.y0 : 2 * hy1 - region.y0, 2 * hx0 - region.x0 : 2 * hx1 - region.x0
        ]
        small = cv2.resize(cells, (hx1 - hx0, hy1 - hy0), interpolation=cv2.INTER_AREA)
    else:
        small = shrink_box(g, (region.y0, region.x0), region.shape, half, box)
    smooth = cv2.GaussianBlur(small, (0, 0), GATE_SCALE / 2)
    return (
        cv2.Sobel(smooth, cv2.CV_32F, 1, 0, scale=1 / 8),
        cv2.Sobel(smooth, cv2.CV_32F, 0, 1, scale=1 / 8),
        box,
    )


#: Standard deviation of one component of :func:`_gradient` for white noise of
#: deviation 1: :func:`measure_gradient_noise`, kept here rather than measured on
#: a megapixel of noise in every process (38 ms of a small photo's render); a test
#: measures it again.
GRADIENT_NOISE = 0.071434937749765


def measure_gradient_noise() -> float:
    """:data:`GRADIENT_NOISE`, measured on seeded white noise of deviation 1."""
    white = np.random.default_rng(0).standard_normal((1024, 1024), dtype=np.float32)
    gx, gy, _ = _gradient(white, Region.whole(white.shape))
    inner = (slice(16, -16), slice(16, -16))
    return float(np.sqrt((np.var(gx[inner], dtype=np.float64) + np.var(gy[inner])) / 2))


def contour_gate(
    g: np.ndarray,
    level: float | None,
    *,
    neighborhood: int,
    neighborhood_shape: str = "square",
    region: Region | None = None,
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
    region : Region, optional
        Where ``g`` lies in the photo (the whole by default): the gate is the
        whole photo's, within :func:`gate_margin` of the box's inner edges.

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
    region = Region.whole(g.shape) if region is None else region
    gx, gy, (hy0, _, hx0, _) = _gradient(g, region)
    # |grad| by numpy: cv2.magnitude rounds differently with the arrays' alignment
    z = np.sqrt(np.multiply(gx, gx, out=gx) + np.multiply(gy, gy, out=gy), out=gx)
    unit = level * GRADIENT_NOISE
    z -= GATE_LOW * unit
    z *= 1.0 / ((GATE_HIGH - GATE_LOW) * unit)
    np.clip(z, 0.0, 1.0, out=z)
    # spread over the window, at half size too: its radius halved, rounded up
    half_radius = ((neighborhood - 1) // 2 + 1) // 2
    z = cv2.dilate(z, window(2 * half_radius + 1, neighborhood_shape), dst=z)
    half = ((region.height + 1) // 2, (region.width + 1) // 2)
    return linear_box(z, (hy0, hx0), half, region.shape, region.box)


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
