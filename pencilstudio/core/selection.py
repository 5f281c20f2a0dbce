"""Quick selection of an object with GrabCut, for the Objects panel."""

from __future__ import annotations

import math

import cv2
import numpy as np

from pencilstudio.core.grid import image_box, shrink_image

#: scribble values
UNKNOWN, BACKGROUND, FOREGROUND = -1, 0, 1


#: OpenCV's random state is seeded with this before every GrabCut (its GMMs start
#: from k-means++), so the same input always gives the same cut
SEED = 20230601


def grabcut(u8: np.ndarray, seeds: np.ndarray, iterations: int) -> np.ndarray:
    """GrabCut (``cv2.grabCut``) from a seed mask, deterministic.

    Parameters
    ----------
    u8 : (h, w, 3) uint8 ndarray
    seeds : (h, w) uint8 ndarray
        ``cv2.GC_BGD``, ``GC_FGD``, ``GC_PR_BGD`` or ``GC_PR_FGD`` per pixel, with
        at least one (probable) foreground pixel. Refined in place.
    iterations : int

    Returns
    -------
    (h, w) bool ndarray
        The (probable) foreground.

    Notes
    -----
    OpenCV's random state is per thread and advances with every call, so an
    unseeded GrabCut gives another cut the second time; it is seeded here before
    each call. When no pixel is left to the background (a selection covering the
    whole photo), the outermost border is taken as probable background, so the
    background model has samples and the object can still be found inside. Without
    a (probable) foreground pixel (a flat photo's saliency) nothing is foreground.
    """
    if not ((seeds == cv2.GC_FGD) | (seeds == cv2.GC_PR_FGD)).any():
        return np.zeros(seeds.shape, bool)
    if not ((seeds == cv2.GC_BGD) | (seeds == cv2.GC_PR_BGD)).any():
        b = max(1, min(seeds.shape) // 40)
        border = np.ones(seeds.shape, bool)
        border[b:-b, b:-b] = False
        seeds[border & (seeds == cv2.GC_PR_FGD)] = cv2.GC_PR_BGD
        if not ((seeds == cv2.GC_BGD) | (seeds == cv2.GC_PR_BGD)).any():
            return (seeds == cv2.GC_FGD) | (seeds == cv2.GC_PR_FGD)  # certain everywhere
    models = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
    cv2.setRNGSeed(SEED)
    cv2.grabCut(u8, seeds, None, *models, iterations, cv2.GC_INIT_WITH_MASK)
    return (seeds == cv2.GC_FGD) | (seeds == cv2.GC_PR_FGD)


def grabcut_select(
    image: np.ndarray,
    *,
    rect: tuple[int, int, int, int] | None = None,
    scribbles: np.ndarray | None = None,
    work_size: int = 320,
    iterations: int = 5,
) -> np.ndarray:
    """Cut an object out with GrabCut (``cv2.grabCut``) from a rectangle or scribbles.

    GrabCut runs on a copy whose long side is ``work_size`` (it costs seconds per
    iteration at full size); the soft result is brought up to a refinement size
    and snapped to the photograph's edges with a guided filter there, then its
    border is placed at full size by :func:`refine_border`, so that it follows
    the photo's edges to the pixel rather than in steps of the smaller copies.

    Parameters
    ----------
    image : (H, W, 3) float32 ndarray
    rect : (x, y, width, height), optional
        Everything outside is background; inside is probably the object.
    scribbles : (H, W) int8 ndarray, optional
        FOREGROUND (1) and BACKGROUND (0) strokes, UNKNOWN (-1) elsewhere.
    work_size, iterations : int

    Returns
    -------
    (H, W) bool ndarray
    """
    if rect is None and scribbles is None:
        raise ValueError("give a rectangle or scribbles")
    h, w = image.shape[:2]
    scale = min(1.0, work_size / max(h, w))
    size = (max(8, round(w * scale)), max(8, round(h * scale)))
    sx, sy = size[0] / w, size[1] / h
    small = shrink_image(image, size[::-1])
    u8 = (small * 255 + 0.5).astype(np.uint8)
    seeds = np.full(small.shape[:2], cv2.GC_PR_BGD, np.uint8)
    if rect is not None:
        x, y, rw, rh = rect
        x0, y0 = int(x * sx), int(y * sy)
        x1, y1 = max(x0 + 1, int(np.ceil((x + rw) * sx))), max(y0 + 1, int(np.ceil((y + rh) * sy)))
        seeds[:] = cv2.GC_BGD
        seeds[y0:y1, x0:x1] = cv2.GC_PR_FGD
    if scribbles is not None:
        marks = cv2.resize(scribbles.astype(np.int16), size, interpolation=cv2.INTER_NEAREST)
        if rect is None and (marks == FOREGROUND).any():
            # around the foreground strokes everything is possible
            seeds[:] = cv2.GC_PR_BGD
        seeds[marks == FOREGROUND] = cv2.GC_FGD
        seeds[marks == BACKGROUND] = cv2.GC_BGD
    fg = grabcut(u8, seeds, iterations).astype(np.float32)
    # refine along the photograph's edges at up to 4x the working size
    rscale = min(1.0, 4 * work_size / max(h, w))
    rsize = (max(8, round(w * rscale)), max(8, round(h * rscale)))
    guide = shrink_image(image, rsize[::-1])
    soft = cv2.resize(fg, rsize, interpolation=cv2.INTER_LINEAR)
    radius = max(2, round(2 * rsize[0] / size[0]))
    soft = cv2.ximgproc.guidedFilter(guide, soft, radius, 1e-3)
    if rsize != (w, h):
        soft = cv2.resize(soft, (w, h), interpolation=cv2.INTER_LINEAR)
    # the guided border is good to a few refinement pixels: decided again at full
    # size within three of them
    return refine_border(image, soft, band=math.ceil(3 * w / rsize[0]) + 1)


#: side of the squares :func:`refine_border` works in (only those the band crosses)
_TILE = 192
#: how much the colours' spread counts against their difference (texture: fur, wood)
_SPREAD = 4.0
#: smoothing of the colour share and of the border it gives, pixels (Gaussian sigma)
_SHARE_SIGMA, _BORDER_SIGMA = 1.5, 2.0


def _sums(a: np.ndarray, radius: int) -> np.ndarray:
    size = (2 * radius + 1, 2 * radius + 1)
    return cv2.boxFilter(a, -1, size, normalize=False, borderType=cv2.BORDER_CONSTANT)


def refine_border(
    image: np.ndarray,
    soft: np.ndarray,
    *,
    band: int,
    window: int | None = None,
    min_contrast: float = 0.03,
) -> np.ndarray:
    """Place the border of a soft mask on the photograph's edge, at full size.

    Pixels farther than ``band`` from the border of ``soft > 0.5`` keep their
    side. A pixel in the band is compared with the colours around it: ``F``, the
    mean colour of the sure object within ``window`` of it, and ``B``, that of
    the sure background (a local two-colour model, as in alpha matting); see
    Notes. Where the photo's colour is halfway between them lies its edge, and
    the border is put there; where the two colours are close or textured, the
    soft mask keeps its say.

    Parameters
    ----------
    image : (H, W, 3) float32 ndarray
        The photograph, in [0, 1].
    soft : (H, W) float32 ndarray
        The object's share of each pixel, in [0, 1]: a mask brought up from a
        smaller size.
    band : int
        How far (pixels) the border of ``soft`` may lie from the edge.
    window : int, optional
        Radius of the colour samples; ``2 * band`` by default.
    min_contrast : float
        The least colour difference (RGB distance) trusted.

    Returns
    -------
    (H, W) bool ndarray

    Notes
    -----
    The colour's share of the object is the projection

    .. math:: a = (I - B) \\cdot (F - B) / \\lVert F - B \\rVert^2,

    clipped to [0, 1] and trusted by ``w = |F - B|^2 / (|F - B|^2 + 4 (s_F^2 +
    s_B^2))``, where ``s^2`` are the colours' variances in the window: the
    share is ``w a + (1 - w) soft``, smoothed over 1.5 pixels and thresholded at
    1/2, and the border it gives is smoothed over 2 pixels (a wiggle of fur or
    wood grain goes, an edge stays). Where one colour has no sample (a part
    thinner than the band) or ``|F - B|`` is under ``min_contrast``, ``soft``
    decides. The work is done in squares the band crosses only.

    Examples
    --------
    >>> image = np.zeros((40, 40, 3), np.float32)
    >>> image[:, 23:] = 1.0                      # an edge between columns 22 and 23
    >>> soft = np.zeros((40, 40), np.float32)
    >>> soft[:, 20:] = 1.0                       # a border 3 pixels off
    >>> refine_border(image, soft, band=5)[0, 20:25].tolist()
    [False, False, False, True, True]
    """
    window = 2 * band if window is None else window
    h, w = soft.shape
    inside = (soft > 0.5).astype(np.uint8)
    out = inside.astype(bool)
    square = np.ones((3, 3), np.uint8)
    ys, xs = np.nonzero(cv2.dilate(inside, square) != cv2.erode(inside, square))
    if ys.size == 0:
        return out
    m = band + window + 1
    y0, y1 = max(0, ys.min() - m), min(h, ys.max() + m + 1)
    x0, x1 = max(0, xs.min() - m), min(w, xs.max() + m + 1)
    part = inside[y0:y1, x0:x1]
    fg = cv2.distanceTransform(part, cv2.DIST_L2, 3) > band
    bg = cv2.distanceTransform(1 - part, cv2.DIST_L2, 3) > band
    unknown = ~(fg | bg)
    prior, result = soft[y0:y1, x0:x1], out[y0:y1, x0:x1]
    decided = np.zeros(part.shape, bool)  # where the colours had their say
    height, width = part.shape
    pad = window + 2 + math.ceil(3 * _SHARE_SIGMA)  # (sums and smoothing whole inside)
    for ty in range(0, height, _TILE):
        for tx in range(0, width, _TILE):
            todo = unknown[ty : ty + _TILE, tx : tx + _TILE]
            if not todo.any():
                continue
            py0, px0 = max(0, ty - pad), max(0, tx - pad)
            py1, px1 = min(height, ty + _TILE + pad), min(width, tx + _TILE + pad)
            share, trusted = _colour_share(
                image_box(image, (y0 + py0, y0 + py1, x0 + px0, x0 + px1)),  # (floats here)
                prior[py0:py1, px0:px1],
                fg[py0:py1, px0:px1],
                bg[py0:py1, px0:px1],
                window,
                min_contrast,
            )
            inner = (
                slice(ty - py0, ty - py0 + todo.shape[0]),
                slice(tx - px0, tx - px0 + todo.shape[1]),
            )
            result[ty : ty + _TILE, tx : tx + _TILE][todo] = share[inner][todo] > 0.5
            decided[ty : ty + _TILE, tx : tx + _TILE] = trusted[inner] & todo
    smooth = cv2.GaussianBlur(result.astype(np.float32), (0, 0), _BORDER_SIGMA)
    result[decided] = smooth[decided] > 0.5
    for side, sure in ((True, fg), (False, bg)):  # no island or hole of its own
        _keep_anchored(result, unknown & (result == side), sure, not side)
    return out


def _keep_anchored(result: np.ndarray, part: np.ndarray, sure: np.ndarray, other: bool) -> None:
    """Give the pieces of ``part`` that touch no pixel of ``sure`` to the ``other``
    side, in ``result``."""
    count, pieces = cv2.connectedComponents(part.astype(np.uint8), connectivity=8)
    if count <= 1:
        return
    touching = cv2.dilate(sure.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    anchored = np.zeros(count, bool)
    anchored[pieces[touching & part]] = True
    anchored[0] = True  # (not part)
    result[~anchored[pieces]] = other


def _colour_share(colour, prior, fg, bg, window: int, min_contrast: float):
    """:func:`refine_border`'s smoothed share of the object in one padded square,
    and where the colours were trusted."""
    f, b = fg.astype(np.float32), bg.astype(np.float32)
    nf, nb = _sums(f, window), _sums(b, window)
    cf, cb = np.maximum(nf, 1), np.maximum(nb, 1)
    fmean = _sums(colour * f[..., None], window) / cf[..., None]
    bmean = _sums(colour * b[..., None], window) / cb[..., None]
    power = _dot(colour, colour)
    spread = (
        _sums(power * f, window) / cf
        - _dot(fmean, fmean)
        + _sums(power * b, window) / cb
        - _dot(bmean, bmean)
    )
    d = fmean - bmean
    dd = _dot(d, d)
    share = np.clip(_dot(colour - bmean, d) / np.maximum(dd, 1e-12), 0, 1)
    trusted = (nf > 0) & (nb > 0) & (dd > min_contrast**2)
    weight = np.where(trusted, dd / np.maximum(dd + _SPREAD * np.maximum(spread, 0), 1e-12), 0)
    mixed = (weight * share + (1 - weight) * prior).astype(np.float32)
    return np.where(trusted, cv2.GaussianBlur(mixed, (0, 0), _SHARE_SIGMA), prior), trusted


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Per pixel dot product of two colour images (twice as fast as a sum over axis 2)."""
    return np.einsum("ijk,ijk->ij", a, b)


def scribble_map(shape: tuple[int, int], marks, width: int) -> np.ndarray:
    """Foreground and background strokes as :func:`grabcut_select` scribbles.

    Parameters
    ----------
    shape : (H, W)
    marks : sequence of (kind, points)
        ``kind`` is "fg" or "bg"; ``points`` are (x, y) in image pixels, joined
        into a polyline (a single point is a dot).
    width : int
        Line width in pixels.

    Returns
    -------
    (H, W) int8 ndarray
        FOREGROUND, BACKGROUND, or UNKNOWN where nothing was drawn.
    """
    canvas = np.full(shape, 255, np.uint8)
    for kind, points in marks:
        value = FOREGROUND if kind == "fg" else BACKGROUND
        pts = np.round(np.asarray(points, np.float64)).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(canvas, [pts], False, value, width)
        if len(points) == 1:
            cv2.circle(canvas, tuple(int(v) for v in pts[0, 0]), width, value, -1)
    out = np.full(shape, UNKNOWN, np.int8)
    out[canvas != 255] = canvas[canvas != 255].astype(np.int8)
    return out
