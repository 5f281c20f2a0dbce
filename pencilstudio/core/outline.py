"""Coherent outline map (Section 3.3): gray-difference operators and colour outline."""

from __future__ import annotations

import cv2
import numpy as np


def gray(rgb: np.ndarray) -> np.ndarray:
    """Gray map G of the photograph: Rec. 601 luma, as OpenCV's RGB2GRAY.

    Parameters
    ----------
    rgb : (H, W, 3) float32 ndarray

    Returns
    -------
    (H, W) float32 ndarray
        ``0.299 R + 0.587 G + 0.114 B``.
    """
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY, dst=np.empty(rgb.shape[:2], np.float32))


def window(n: int, shape: str = "square") -> np.ndarray:
    """The neighbourhood N(p) of Eq. 8, 9 as a structuring element.

    Parameters
    ----------
    n : int
        Odd diameter.
    shape : {"square", "round"}
        The n x n square (the paper's example), or the disc of diameter n: the
        offsets (x, y) with ``x^2 + y^2 <= r^2 + r``, r = (n - 1) / 2, which is the
        square without its corners (for n = 3, the square itself).

    Returns
    -------
    (n, n) uint8 ndarray of 0 and 1
    """
    if n < 1 or n % 2 == 0:
        raise ValueError(f"the neighborhood must be odd and positive, not {n}")
    if shape == "square":
        return np.ones((n, n), np.uint8)
    if shape != "round":
        raise ValueError(f"the neighborhood shape must be square or round, not {shape!r}")
    r = (n - 1) // 2
    y, x = np.ogrid[-r : r + 1, -r : r + 1]
    return (x * x + y * y <= r * r + r).astype(np.uint8)


def max_difference(
    g: np.ndarray, neighborhood: int, neighborhood_shape: str = "square"
) -> np.ndarray:
    """Maximal gray difference operator, Eq. 8.

    ``D_M(p) = max{G(q), q in N(p)} - G(p)`` over the window N(p); pixels
    outside the image are ignored.

    Parameters
    ----------
    g : (H, W) float32 ndarray
        Gray map in [0, 1].
    neighborhood : int
        Odd window diameter n.
    neighborhood_shape : {"square", "round"}
        N(p) is the n x n square or the disc of diameter n (:func:`window`).

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]
    """
    out = cv2.dilate(g, window(neighborhood, neighborhood_shape), dst=np.empty_like(g))
    return np.subtract(out, g, out=out)


def min_difference(
    g: np.ndarray, neighborhood: int, neighborhood_shape: str = "square"
) -> np.ndarray:
    """Minimal gray difference operator, Eq. 9: ``D_m(p) = G(p) - min{G(q), q in N(p)}``.

    Parameters and returns as :func:`max_difference`.
    """
    out = cv2.erode(g, window(neighborhood, neighborhood_shape), dst=np.empty_like(g))
    return np.subtract(g, out, out=out)


def outline_strength(dmax: np.ndarray, dmin: np.ndarray, rho: np.ndarray | None) -> np.ndarray:
    """Combined gray difference operator, Eq. 10: ``D = rho D_M + (1 - rho) D_m``.

    Parameters
    ----------
    dmax, dmin : (H, W) float32 ndarrays
        D_M and D_m.
    rho : (H, W) float32 ndarray or None
        Operator mask in [0, 1]; 1 selects D_M. None means all ones (the paper's default).

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]
    """
    if rho is None:
        return dmax.copy()
    # rho * (D_M - D_m) + D_m
    out = np.subtract(dmax, dmin)
    out *= rho
    out += dmin
    return out


def color_outline(strength: np.ndarray, image: np.ndarray) -> np.ndarray:
    """Coherent colour outline map, Eq. 11: ``C = (1 - D) I^w + D I``.

    With a white image I^w this is ``C = 1 - D (1 - I)``.

    Parameters
    ----------
    strength : (H, W) float32 ndarray
        Outline strength D in [0, 1].
    image : (H, W, 3) float32 ndarray
        The photograph I.

    Returns
    -------
    (H, W, 3) float32 ndarray in [0, 1]
    """
    # OpenCV allocates slowly: give it every output
    out, d3 = np.empty_like(image), np.empty_like(image)
    cv2.merge([strength, strength, strength], d3)
    np.subtract(1.0, image, out=out)
    cv2.multiply(out, d3, dst=out)
    return np.subtract(1.0, out, out=out)
