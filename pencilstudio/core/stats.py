"""Statistics of arrays, as numpy computes them, without what numpy imports for them
(or spends on them).

``np.quantile`` finds the order statistics it interpolates between with
``np.unique``, whose first call imports ``numpy.ma`` (20 ms, a tenth of a small
photo's render). ``np.mod`` of floats divides beside each remainder it takes
(8-14 ms over a 0.3 MP grid, against 1 ms for :func:`wrap`).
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


def wrap(a: np.ndarray, period: float) -> np.ndarray:
    """``np.mod(a, period)`` of a float array, the same bits: the exact remainder
    in ``[0, period)``, rounded once to ``a``'s type (numpy takes C's exact
    ``fmod``, then adds ``period`` where that is negative, and makes a zero +0).

    For a whole ``period`` and values under ``2^(mantissa bits - 1)`` (angles,
    texel coordinates) the remainder is ``a - floor(a / period) period``: the
    product is a whole number, exact, and so is the difference unless it is
    rounded once; a quotient rounded up to the next whole number leaves a
    difference just below 0, exact, which ``period`` then brings into place,
    rounded once. Vectorised, this is 3-5x faster than ``fmod``'s loop (over a
    0.3 MP grid, 1 ms against 4 ms). Anything else takes ``fmod``.

    Parameters
    ----------
    a : float ndarray
    period : float
        Positive.

    Examples
    --------
    >>> a = np.array([-190.0, -0.0, -1e-20, 0.5, 180.0, 365.0], np.float32)
    >>> bool(np.array_equal(wrap(a, 180.0).view(np.uint32), np.mod(a, 180.0).view(np.uint32)))
    True
    """
    p = a.dtype.type(period)
    limit = 2.0 ** (np.finfo(a.dtype).nmant - 1)
    if a.size and float(period).is_integer() and 0 < period < limit:
        if -limit < a.min() and a.max() < limit:  # (False for a NaN)
            q = np.floor(np.divide(a, p))
            q *= p
            out = np.subtract(a, q, out=q)
            out += np.multiply(out < 0, p)  # (-0 + 0 is +0)
            return out
    out = np.fmod(a, p)
    out += np.where(out < 0, p, a.dtype.type(0.0))  # (-0 + 0 is +0)
    return out
