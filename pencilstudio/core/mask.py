"""The operator mask rho of Eq. 10: from labels, from saliency, and hand paint.

rho = 1 selects the maximal gray-difference operator D_M, rho = 0 the minimal
operator D_m. Away from object boundaries rho is 1 (the paper's default). In a
band around each boundary, as wide as the n x n window reaches, rho is 0 where
the nearer region is brighter than the farther one: D_m then puts the contour on
the bright, nearer side, and D_M (rho = 1) does so where the nearer side is darker.
"""

from __future__ import annotations

import cv2
import numpy as np

from pencilstudio.core.grid import Region, linear_box, shrink_image
from pencilstudio.core.stats import quantile

#: Long side of the photo's copy the saliency works on, px.
SALIENCY_SIZE = 200
#: rows of the bands the foreground is brought to full size in
_ROWS = 256


def rho_from_labels(gray: np.ndarray, labels: np.ndarray, neighborhood: int) -> np.ndarray:
    """Operator mask rho from depth-ordered region labels (Section 3.3.4).

    Parameters
    ----------
    gray : (H, W) float32 ndarray
        Gray map G of the photograph.
    labels : (H, W) uint8 or uint16 ndarray
        0 is the background, 1..N are objects; a larger label is nearer the viewer.
        A foreground mask is the special case of labels in {0, 1}.
    neighborhood : int
        Odd window side n of Eq. 8 and 9; the band around a boundary is the set of
        pixels whose n x n window meets another region.

    Returns
    -------
    (H, W) float32 ndarray
        rho in {0, 1}: 0 in the band where the nearer region is locally brighter
        than the farther one (judged by mean gray over a (2n + 1)-wide window on
        each side), 1 elsewhere.
    """
    if labels.shape != gray.shape:
        raise ValueError(f"labels {labels.shape} do not match the image {gray.shape}")
    if labels.dtype not in (np.uint8, np.uint16):
        labels = labels.astype(np.uint16)
    rho = np.ones(gray.shape, np.float32)
    kernel = np.ones((neighborhood, neighborhood), np.uint8)
    top = cv2.dilate(labels, kernel)
    bottom = cv2.erode(labels, kernel)
    band = top != bottom
    rows = np.flatnonzero(band.any(axis=1))
    if not rows.size:
        return rho
    cols = np.flatnonzero(band.any(axis=0))
    size = 2 * neighborhood + 1  # window of the local mean brightness of each side
    y0, y1 = max(rows[0] - size, 0), min(rows[-1] + size + 1, gray.shape[0])
    x0, x1 = max(cols[0] - size, 0), min(cols[-1] + size + 1, gray.shape[1])
    sub = (slice(y0, y1), slice(x0, x1))
    g, lab, near, bd = gray[sub], labels[sub], top[sub], band[sub]
    # the boundary a pixel decides: with a nearer region in its window it lies on that
    # boundary's far side; otherwise it is the near side of its boundary with the farthest
    far = np.where(lab != near, lab, bottom[sub])
    mean_near = np.zeros(g.shape, np.float32)
    mean_far = np.zeros(g.shape, np.float32)
    # each side's mean gray: box sums of gray and of the region's pixels, in two
    # buffers reused for every region (a 4 MP photo's band makes them 16 MB each)
    inside, total = np.empty(g.shape, np.float32), np.empty(g.shape, np.float32)
    at = np.empty(g.shape, bool)
    for value in np.union1d(near[bd], far[bd]):
        np.equal(lab, value, out=at)
        np.copyto(inside, at)
        np.multiply(g, inside, out=total)
        cv2.boxFilter(total, -1, (size, size), dst=total, normalize=False)
        cv2.boxFilter(inside, -1, (size, size), dst=inside, normalize=False)
        np.maximum(inside, 1e-6, out=inside)
        np.divide(total, inside, out=total)  # the region's mean gray in each window
        for side, mean in ((near, mean_near), (far, mean_far)):
            np.equal(side, value, out=at)
            at &= bd
            np.copyto(mean, total, where=at)
    np.greater(mean_near, mean_far, out=at)
    at &= bd
    rho[sub][at] = 0.0
    return rho


def saliency_size(shape: tuple[int, ...], work_size: int = SALIENCY_SIZE) -> tuple[int, int]:
    """(h, w) of the copy the saliency works on: the long side ``work_size``."""
    h, w = int(shape[0]), int(shape[1])
    scale = min(1.0, work_size / max(h, w))
    return max(8, round(h * scale)), max(8, round(w * scale))


def saliency_map(small: np.ndarray) -> np.ndarray | None:
    """The salient foreground on a small copy of the photo, soft (the paper's
    saliency step, Section 3.3.4; :func:`foreground_from_saliency` in full).

    Parameters
    ----------
    small : (h, w, 3) float32 ndarray
        The photo area-averaged to :func:`saliency_size`.

    Returns
    -------
    (h, w) float32 ndarray, or None when the saliency cannot be computed
        Above 0.5 is foreground.
    """
    u8 = (small * 255 + 0.5).astype(np.uint8)
    sh, sw = small.shape[:2]
    ok, sal = cv2.saliency.StaticSaliencyFineGrained_create().computeSaliency(u8)
    if not ok:
        return None
    sal = cv2.GaussianBlur(sal.astype(np.float32), (0, 0), max(sh, sw) / 30)
    yy, xx = np.mgrid[:sh, :sw]
    sal *= np.exp(-(((yy - sh / 2) / (0.45 * sh)) ** 2 + ((xx - sw / 2) / (0.45 * sw)) ** 2))
    seeds = np.full((sh, sw), cv2.GC_PR_BGD, np.uint8)
    seeds[sal > quantile(sal, 0.7)] = cv2.GC_PR_FGD
    seeds[sal > quantile(sal, 0.95)] = cv2.GC_FGD
    b = max(2, min(sh, sw) // 40)
    seeds[:b], seeds[-b:], seeds[:, :b], seeds[:, -b:] = (cv2.GC_BGD,) * 4
    from pencilstudio.core.selection import grabcut  # (a render without saliency needs none)

    fg = grabcut(u8, seeds, 4).astype(np.uint8)
    count, comp, stats, _ = cv2.connectedComponentsWithStats(fg, connectivity=8)
    if count > 1:
        areas = stats[1:, cv2.CC_STAT_AREA]
        fg = np.isin(comp, 1 + np.flatnonzero(areas >= 0.2 * areas.max())).astype(np.uint8)
    return cv2.ximgproc.guidedFilter(small, fg.astype(np.float32), 4, 1e-3)


def foreground_box(soft: np.ndarray | None, region: Region) -> np.ndarray:
    """The foreground over a box of the photo: :func:`saliency_map` brought to full
    size (bilinear, any box the same crop of the whole) and thresholded.

    Returns
    -------
    (h, w) uint8 ndarray
        1 for foreground, 0 for background.
    """
    y0, y1, x0, x1 = region.box
    if soft is None:
        return np.zeros((y1 - y0, x1 - x0), np.uint8)
    full = linear_box(soft, (0, 0), soft.shape, region.shape, region.box)
    return (full > 0.5).astype(np.uint8)


def foreground_from_saliency(image: np.ndarray, *, work_size: int = SALIENCY_SIZE) -> np.ndarray:
    """Estimate the salient foreground (the paper's saliency step, Section 3.3.4).

    Fine-grained saliency (``cv2.saliency``) with a centre prior seeds GrabCut on a
    small copy: the most salient pixels are probable foreground, the image border
    is background. The largest components are kept, snapped to the photograph's
    edges with a guided filter and brought back to full size. The paper finds the
    boundary through a colour transfer instead; this one also puts it on the object.

    Parameters
    ----------
    image : (H, W, 3) uint8, uint16 or float32 ndarray
        The photo as decoded (floats in [0, 1]).
    work_size : int
        Long side of the working copy.

    Returns
    -------
    (H, W) uint8 ndarray
        1 for foreground, 0 for background: brought to full size in bands of
        rows (:func:`foreground_box`), nothing else of the photo's size is made.
    """
    h, w = image.shape[:2]
    sh, sw = saliency_size(image.shape, work_size)
    soft = saliency_map(shrink_image(image, (sh, sw)))
    out = np.empty((h, w), np.uint8)
    for y0 in range(0, h, _ROWS):
        y1 = min(h, y0 + _ROWS)
        out[y0:y1] = foreground_box(soft, Region(y0, y1, 0, w, h, w))
    return out


def compose_rho(auto: np.ndarray | None, paint: np.ndarray | None) -> np.ndarray | None:
    """Hand-painted rho over the automatic one: ``rho = auto (1 - alpha) + value alpha``.

    Parameters
    ----------
    auto : (H, W) float32 ndarray or None
        Automatic rho; None means all ones.
    paint : (H, W, 2) float32 ndarray or None
        The hand layer: painted value and its coverage alpha, both in [0, 1].

    Returns
    -------
    (H, W) float32 ndarray, or None when both are None (rho = 1 everywhere).
    """
    if paint is None:
        return auto
    value, alpha = paint[..., 0], paint[..., 1]
    base = np.ones(value.shape, np.float32) if auto is None else auto
    return base + alpha * (value - base)
