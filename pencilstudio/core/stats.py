"""Statistics of arrays, as numpy computes them, without what numpy imports for them.

``np.quantile`` finds the order statistics it interpolates between with
``np.unique``, whose first call imports ``numpy.ma`` (20 ms, a tenth of a small
photo's render).
"""

from __future__ import annotations

import math

import numpy as np


def quantile(a: np.ndarray, q: float) -> float:
    """``float(np.quantile(a, q))``, the same number: the linear interpolation
    between the order statistics about ``(n - 1) q``, computed in ``a``'s type.

    Parameters
    ----------
    a : ndarray
        Real values, any shape (read flattened; not changed), at least one.
    q : float
        In [0, 1] (an int, 0 or 1, as numpy takes it: the smallest or largest value).

    Returns
    -------
    float
        NaN when ``a`` holds a NaN.

    Examples
    --------
    >>> quantile(np.array([4.0, 1.0, 3.0, 2.0], np.float32), 0.5)
    2.5
    """
    flat = np.array(a).ravel()
    if flat.size == 0:
        raise ValueError("the quantile of an empty array is not defined")
    if not 0.0 <= q <= 1.0:
        raise ValueError(f"a quantile is in [0, 1], not {q!r}")
    last = flat.size - 1
    if isinstance(q, int):  # 0 or 1: an order statistic itself, as numpy takes it
        flat.partition((0, last))
        return float(flat[last] if np.isnan(flat[last]) else flat[last * q])
    index = last * float(q)
    if index >= last:  # the largest value, as numpy reaches it (index -1, weight index + 1)
        lower = upper = last
        t = index + 1
    else:
        lower = math.floor(index)
        upper, t = lower + 1, index - lower
    flat.partition(sorted({0, lower, upper, last}))
    if np.isnan(flat[last]):  # a NaN sorts last
        return math.nan
    below, above = flat[lower], flat[upper]
    step = above - below
    # numpy's lerp: from the nearer end, in the values' type
    return float(below + step * t if t < 0.5 else above - step * (1 - t))
