"""Quick selection of an object with GrabCut, for the Objects panel."""

from __future__ import annotations

import cv2
import numpy as np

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
    iteration at full size); the soft result is brought up to a refinement size,
    snapped to the photograph's edges with a guided filter, and thresholded at
    full size.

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
    small = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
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
    guide = cv2.resize(image, rsize, interpolation=cv2.INTER_AREA)
    soft = cv2.resize(fg, rsize, interpolation=cv2.INTER_LINEAR)
    radius = max(2, round(2 * rsize[0] / size[0]))
    soft = cv2.ximgproc.guidedFilter(guide, soft, radius, 1e-3)
    if rsize != (w, h):
        soft = cv2.resize(soft, (w, h), interpolation=cv2.INTER_LINEAR)
    return soft > 0.5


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
