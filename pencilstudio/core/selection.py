"""Quick selection of an object with GrabCut, for the Objects panel."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np

from pencilstudio.core.grid import image_box, lerp_taps, linear_box, shrink_image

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
    image : (H, W, 3) uint8, uint16 or float32 ndarray
        The photo as decoded (floats in [0, 1]): shrunk to the working copies
        and read a square at a time along the border, converted there.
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
        # (as bytes: UNKNOWN is 255; no copy of the photo's size)
        marks = np.asarray(scribbles, np.int8).view(np.uint8)
        marks = cv2.resize(marks, size, interpolation=cv2.INTER_NEAREST).view(np.int8)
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
    # the guided border is good to a few refinement pixels: decided again at full
    # size within three of them (the soft mask brought up there only)
    return refine_border(image, soft, band=math.ceil(3 * w / rsize[0]) + 1)


#: side of the squares :func:`refine_border` works in (only those the band crosses)
_TILE = 192
#: how much the colours' spread counts against their difference (texture: fur, wood)
_SPREAD = 4.0
#: smoothing of the colour share and of the border it gives, pixels (Gaussian sigma)
_SHARE_SIGMA, _BORDER_SIGMA = 1.5, 2.0
#: rows of the bands a full-size mask is made and read in
_ROWS = 256
#: how far from 1/2 a soft mask's pixels must be for every bilinear value between
#: them to be on their side (far above the interpolation's rounding)
_MARGIN = 1e-3
_SQUARE = np.ones((3, 3), np.uint8)


def _sums(a: np.ndarray, radius: int) -> np.ndarray:
    size = (2 * radius + 1, 2 * radius + 1)
    return cv2.boxFilter(a, -1, size, normalize=False, borderType=cv2.BORDER_CONSTANT)


@dataclasses.dataclass
class _Square:
    """A square of :func:`refine_border`'s band: its cut, where the colours decided
    it, and its sure object and sure background."""

    result: np.ndarray
    decided: np.ndarray
    fg: np.ndarray
    bg: np.ndarray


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
    image : (H, W, 3) uint8, uint16 or float32 ndarray
        The photograph (floats in [0, 1]); read a square at a time.
    soft : (h, w) float32 ndarray
        The object's share of each pixel, in [0, 1], at the photo's size or
        smaller (a mask of a smaller copy): then brought up to the photo's size
        bilinearly, as ``cv2.resize(INTER_LINEAR)`` does, where it is read.
    band : int
        How far (pixels) the border of ``soft`` may lie from the edge: a whole
        number, under 68.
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
    decides. The work is done in squares the band crosses only, and besides the
    result nothing of the photo's size is made: the soft mask is brought up
    where the band is, the smoothing of the border runs in strips of rows, and
    the pieces of the band (no island or hole of its own) are joined across
    the squares. The result is the one of the whole band's box at once.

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
    shape = image.shape[:2]
    out = _inside(soft, shape)
    box = _border_box(out)
    if box is None:
        return out
    m = band + window + 1
    y0, y1 = max(0, box[0] - m), min(shape[0], box[1] + m)
    x0, x1 = max(0, box[2] - m), min(shape[1], box[3] + m)
    part = out[y0:y1, x0:x1]  # (read as it is until the squares are written back)
    height, width = part.shape
    pad = window + 2 + math.ceil(3 * _SHARE_SIGMA)  # (sums and smoothing whole inside)
    # a pixel within a chamfer distance (0.955 a step at least) of ``band`` of the
    # other side lies within this many rows and columns of it; thresholded at a
    # whole ``band``, the distance is the same in any crop holding that reach (its
    # sums of 0.955 and 1.3693 lie 1e-4 or more from a whole number below 68, far
    # above their rounding)
    reach = math.floor(band / 0.955) + 2
    squares: dict[tuple[int, int], _Square] = {}
    for ty in range(0, height, _TILE):
        for tx in range(0, width, _TILE):
            sy1, sx1 = min(height, ty + _TILE), min(width, tx + _TILE)
            near = part[max(0, ty - reach) : sy1 + reach, max(0, tx - reach) : sx1 + reach]
            if near.all() or not near.any():
                continue  # (no border near: sure object or background throughout)
            py0, px0 = max(0, ty - pad), max(0, tx - pad)
            py1, px1 = min(height, ty + _TILE + pad), min(width, tx + _TILE + pad)
            qy0, qx0 = max(0, py0 - reach), max(0, px0 - reach)
            crop = part[qy0 : py1 + reach, qx0 : px1 + reach].view(np.uint8)
            padded = slice(py0 - qy0, py1 - qy0), slice(px0 - qx0, px1 - qx0)
            fg = (cv2.distanceTransform(crop, cv2.DIST_L2, 3) > band)[padded]
            bg = (cv2.distanceTransform(1 - crop, cv2.DIST_L2, 3) > band)[padded]
            inner = slice(ty - py0, sy1 - py0), slice(tx - px0, sx1 - px0)
            todo = ~(fg[inner] | bg[inner])
            if not todo.any():
                continue
            whole = (y0 + py0, y0 + py1, x0 + px0, x0 + px1)
            share, trusted = _colour_share(
                image_box(image, whole),  # (floats here)
                _soft_box(soft, shape, whole),
                fg,
                bg,
                window,
                min_contrast,
            )
            result = part[ty:sy1, tx:sx1].copy()
            result[todo] = share[inner][todo] > 0.5
            squares[ty, tx] = _Square(result, trusted[inner] & todo, fg[inner], bg[inner])
    _smooth_border(part, squares)
    for side in (True, False):  # no island or hole of its own
        _keep_anchored(part, squares, side)
    for (ty, tx), square in squares.items():
        part[ty : ty + square.result.shape[0], tx : tx + square.result.shape[1]] = square.result
    return out


def _soft_box(soft: np.ndarray, shape: tuple[int, int], box) -> np.ndarray:
    """A box of ``soft`` brought up to ``shape`` (H, W) bilinearly (``cv2.resize``'s
    numbers)."""
    y0, y1, x0, x1 = box
    if soft.shape == tuple(shape):
        return soft[y0:y1, x0:x1]
    return linear_box(soft, (0, 0), soft.shape, shape, box)


def _inside(soft: np.ndarray, shape: tuple[int, int]) -> np.ndarray:
    """``soft`` brought up to ``shape`` (H, W) bilinearly, above 1/2: worked out
    bilinearly only near the border, where a pixel's four neighbours in ``soft``
    are not all clearly on one side (any value between them is on that side)."""
    if soft.shape == tuple(shape):
        return soft > 0.5
    h, w = shape
    sure_in = cv2.erode((soft > 0.5 + _MARGIN).astype(np.uint8), _SQUARE).astype(bool)
    sure_out = cv2.erode((soft < 0.5 - _MARGIN).astype(np.uint8), _SQUARE).astype(bool)
    unsure = ~(sure_in | sure_out)
    rows, cols = lerp_taps(0, h, h, soft.shape[0])[0], lerp_taps(0, w, w, soft.shape[1])[0]
    out = np.empty(shape, bool)
    for y0 in range(0, h, _ROWS):
        y1 = min(h, y0 + _ROWS)
        out[y0:y1] = sure_in[rows[y0:y1]][:, cols]  # (the first neighbour's side)
        near = unsure[rows[y0] : rows[y1 - 1] + 1]
        for x0 in range(0, w, _ROWS):
            x1 = min(w, x0 + _ROWS)
            if near[:, cols[x0] : cols[x1 - 1] + 1].any():
                out[y0:y1, x0:x1] = _soft_box(soft, shape, (y0, y1, x0, x1)) > 0.5
    return out


def _border_box(mask: np.ndarray) -> tuple[int, int, int, int] | None:
    """(y0, y1, x0, x1) round the pixels of ``mask`` with both sides in their 3 x 3
    neighbourhood (None: there are none), read in bands of rows."""
    h = mask.shape[0]
    rows, cols = np.zeros(h, bool), np.zeros(mask.shape[1], bool)
    for y0 in range(0, h, _ROWS):
        y1 = min(h, y0 + _ROWS)
        a = max(0, y0 - 1)
        part = mask[a : y1 + 1].view(np.uint8)
        edge = (cv2.dilate(part, _SQUARE) != cv2.erode(part, _SQUARE))[y0 - a : y1 - a]
        rows[y0:y1] = edge.any(axis=1)
        cols |= edge.any(axis=0)
    if not rows.any():
        return None
    ys, xs = np.flatnonzero(rows), np.flatnonzero(cols)
    return int(ys[0]), int(ys[-1]) + 1, int(xs[0]), int(xs[-1]) + 1


def _gather(part: np.ndarray, squares: dict, box, name: str) -> np.ndarray:
    """The squares' ``name`` ("result", "fg" or "bg") over ``box`` of the band's
    box; a square not worked is on one side throughout (its object pixels are sure
    object, the others sure background)."""
    y0, y1, x0, x1 = box
    base = part[y0:y1, x0:x1]
    out = ~base if name == "bg" else base.copy()
    for ty in range(y0 // _TILE * _TILE, y1, _TILE):
        for tx in range(x0 // _TILE * _TILE, x1, _TILE):
            square = squares.get((ty, tx))
            if square is None:
                continue
            values = getattr(square, name)
            a0, a1 = max(ty, y0), min(ty + values.shape[0], y1)
            b0, b1 = max(tx, x0), min(tx + values.shape[1], x1)
            out[a0 - y0 : a1 - y0, b0 - x0 : b1 - x0] = values[a0 - ty : a1 - ty, b0 - tx : b1 - tx]
    return out


def _smooth_border(part: np.ndarray, squares: dict) -> None:
    """Where the colours decided, the border smoothed over ``_BORDER_SIGMA``: in
    strips of the band box's full width (a Gaussian's numbers at a column depend on
    the row's length), the squares' cuts as they were before any is smoothed."""
    height, width = part.shape
    reach = math.ceil(4 * _BORDER_SIGMA) + 1  # (OpenCV's kernel: 4 sigma a side)
    smoothed = {}
    for ty in sorted({ty for (ty, _), s in squares.items() if s.decided.any()}):
        a, b = max(0, ty - reach), min(height, ty + _TILE + reach)
        strip = _gather(part, squares, (a, b, 0, width), "result").astype(np.float32)
        smooth = cv2.GaussianBlur(strip, (0, 0), _BORDER_SIGMA)
        for (sy, sx), square in squares.items():
            if sy == ty and square.decided.any():
                result, decided = square.result.copy(), square.decided
                here = smooth[ty - a : ty - a + result.shape[0], sx : sx + result.shape[1]]
                result[decided] = here[decided] > 0.5
                smoothed[sy, sx] = result
    for key, result in smoothed.items():
        squares[key].result = result


def _keep_anchored(part: np.ndarray, squares: dict, side: bool) -> None:
    """Give the pieces of the band on ``side`` that touch no pixel sure of that
    side (an island or a hole of its own) to the other side: pieces (8-connected)
    of each square, joined across the squares' edges."""
    height, width = part.shape
    labels, total = {}, 1
    for key, square in squares.items():
        piece = ~(square.fg | square.bg) & (square.result == side)
        count, lab = cv2.connectedComponents(piece.view(np.uint8), connectivity=8)
        if count > 1:
            lab[piece] += total - 1  # (numbered across all squares)
            labels[key], total = lab, total + count - 1
    if total == 1:
        return
    anchored = np.zeros(total, bool)
    pairs = []
    for (ty, tx), lab in labels.items():
        h, w = lab.shape
        a, b = max(0, ty - 1), max(0, tx - 1)
        box = (a, min(height, ty + h + 1), b, min(width, tx + w + 1))
        sure = _gather(part, squares, box, "fg" if side else "bg").view(np.uint8)
        touching = cv2.dilate(sure, _SQUARE)[ty - a : ty - a + h, tx - b : tx - b + w] > 0
        anchored[lab[touching]] = True
        right, below = labels.get((ty, tx + _TILE)), labels.get((ty + _TILE, tx))
        if right is not None:  # (8-connected: a pixel meets three across an edge)
            edge, other = lab[:, -1], right[:, 0]
            pairs += [(edge, other), (edge[1:], other[:-1]), (edge[:-1], other[1:])]
        if below is not None:
            edge, other = lab[-1], below[0]
            pairs += [(edge, other), (edge[1:], other[:-1]), (edge[:-1], other[1:])]
        corner = labels.get((ty + _TILE, tx + _TILE))
        if corner is not None:
            pairs.append((lab[-1:, -1], corner[0, :1]))
        corner = labels.get((ty + _TILE, tx - _TILE))
        if corner is not None:
            pairs.append((lab[-1:, 0], corner[0, -1:]))
    root = _joined(total, pairs)
    anchored[0] = True  # (not a piece)
    held = np.zeros(total, bool)
    np.logical_or.at(held, root, anchored)
    for key, lab in labels.items():
        squares[key].result[~held[root[lab]]] = not side


def _joined(count: int, pairs) -> np.ndarray:
    """The smallest label joined with each of ``count`` labels by ``pairs`` of
    label arrays (0: no piece, joined with none)."""
    edges = [np.stack([a, b], axis=1) for a, b in pairs]
    edges = np.concatenate(edges) if edges else np.zeros((0, 2), np.int32)
    edges = np.unique(edges[(edges > 0).all(axis=1)], axis=0)
    parent = list(range(count))

    def find(k: int) -> int:
        while parent[k] != k:
            parent[k] = parent[parent[k]]
            k = parent[k]
        return k

    for a, b in edges.tolist():
        ra, rb = find(a), find(b)
        if ra != rb:
            parent[max(ra, rb)] = min(ra, rb)
    return np.array([find(k) for k in range(count)], np.intp)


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
    canvas = np.full(shape, UNKNOWN, np.int8).view(np.uint8)  # (drawn as bytes)
    for kind, points in marks:
        value = FOREGROUND if kind == "fg" else BACKGROUND
        pts = np.round(np.asarray(points, np.float64)).astype(np.int32).reshape(-1, 1, 2)
        cv2.polylines(canvas, [pts], False, value, width)
        if len(points) == 1:
            cv2.circle(canvas, tuple(int(v) for v in pts[0, 0]), width, value, -1)
    return canvas.view(np.int8)
