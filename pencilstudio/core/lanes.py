"""OpenCV's elementwise functions with a pixel's bits set by its column alone.

OpenCV computes the elements of an array in vectors, of several widths, and the
last few of a run (its tail) one by one; for ``cv2.pow``, ``cv2.addWeighted`` and
``cv2.transform`` these round differently, so an element's result depends on its
place in the run (a run is a whole contiguous array, rows merged). The functions
here lay an image's rows out at a whole number of :data:`LANES` elements each
(padded, and one row more for the last run's tail), so that every element is
computed in full vectors, at an offset set by its column: a box of a drawing
whose columns start at a multiple of LANES then has the bits of the same crop of
the whole drawing (:mod:`pencilstudio.core.pipeline`). The other elementwise
functions the method uses round the same wherever an element lies.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

#: Elements OpenCV's vector code computes together, at most: a multiple of every
#: vector width (and unrolling) it uses.
LANES = 64


def _in_rows(op: Callable[[np.ndarray, np.ndarray], None], x: np.ndarray, cn: int) -> np.ndarray:
    """``op(src, dst)`` over an image laid out in rows of whole vectors, and one
    row more for the tail: ``cn`` channels make an element of ``op``
    (``cv2.transform``'s pixels), else each value is one."""
    rows = x.shape[0] if x.ndim > 1 else 1
    line = x.reshape(rows, -1, cn) if cn > 1 else x.reshape(rows, -1)
    n = line.shape[1]
    padded = -(-n // LANES) * LANES
    src = np.empty((rows + 1, padded, *line.shape[2:]), x.dtype)
    src[:rows, :n] = line
    # the padding: each row's last element (OpenCV's pow computes a run with a
    # zero apart), the tail's row the last row's
    src[:rows, n:] = line[:, -1:]
    src[rows] = src[rows - 1]
    dst = np.empty_like(src)
    op(src, dst)
    return dst[:rows, :n].reshape(x.shape)


def power(x: np.ndarray, p: float) -> np.ndarray:
    """``cv2.pow(x, p)``, each element's bits independent of its position."""
    return _in_rows(lambda src, dst: cv2.pow(src, p, dst=dst), x, 1)


def affine(x: np.ndarray, scale: float, shift: float) -> np.ndarray:
    """``x scale + shift`` as ``cv2.addWeighted(x, scale, x, 0, shift)`` computes it,
    each element's bits independent of its position."""
    return _in_rows(lambda src, dst: cv2.addWeighted(src, scale, src, 0.0, shift, dst=dst), x, 1)


def transform(x: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """``cv2.transform`` of a three-channel image, each pixel's bits independent of
    its position.

    Parameters
    ----------
    x : (..., 3) float32 ndarray
    matrix : (3, 3) float32 ndarray

    Returns
    -------
    (..., 3) float32 ndarray
    """
    return _in_rows(lambda src, dst: cv2.transform(src, matrix, dst=dst), x, 3)
