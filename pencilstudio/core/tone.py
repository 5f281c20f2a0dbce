"""Feature-preserving tone mapping (Section 3.2): lightness and saturation.

The lightness curve is Eq. 2, ``f(l) = (1 - exp(-l / (a l + b))) / gamma`` with
``gamma = 1 - exp(-1 / (a + b))``; its coefficients solve Eq. 3 for the user's
slope ``kappa = f'(1)``. The saturation follows Eq. 6: on HSL saturation as in the
paper, or (``saturation="perceptual"``) the same factor on OKLab chroma.
"""

from __future__ import annotations

import functools
import math
import threading

import cv2
import numpy as np

from pencilstudio.core import color, lanes
from pencilstudio.core.params import KAPPA_MAX
from pencilstudio.errors import PencilError

_L = np.linspace(0.0, 1.0, 513)

# Near a grey of lightness L an sRGB offset d has OKLab (a, b) = s(L) A d: the sRGB
# curve and the cube root have one derivative for all three channels there.
# pinv(A) (a, b) is the offset of least norm with that (a, b).
_AB = color.OKLAB_LAB[1:]
_CHROMA_OFFSET = (np.linalg.pinv(_AB @ color.OKLAB_LMS) @ _AB).astype(np.float32)


def lightness_curve(l, a: float, b: float):
    """The lightness mapping f of Eq. 2.

    Parameters
    ----------
    l : float or ndarray
        Lightness in [0, 1]; a float32 array gives a float32 result.
    a, b : float
        Coefficients of sigma(l) = a l + b, both in (0, 1].

    Returns
    -------
    float or ndarray
        ``f(l) = (1 - exp(-l / (a l + b))) / (1 - exp(-1 / (a + b)))``.
    """
    norm = 1.0 - math.exp(-1.0 / (a + b))
    if isinstance(l, np.ndarray):
        dtype = l.dtype if l.dtype == np.float32 else np.float64
        x = np.asarray(l, dtype)
        # -l / (a l + b) as l / (-a l - b): negating is exact, so the same numbers
        out = x * np.asarray(-a, dtype)
        out -= np.asarray(b, dtype)
        np.divide(x, out, out=out)
        np.exp(out, out=out)
        np.subtract(1.0, out, out=out)
        out *= np.asarray(1.0 / norm, dtype)
        return out
    return (1.0 - math.exp(-l / (a * l + b))) / norm


def slope_at_white(a, b):
    """f'(1) of Eq. 2: ``b / (a + b)^2 * exp(-1/(a+b)) / (1 - exp(-1/(a+b)))``."""
    s = np.asarray(a) + np.asarray(b)
    return np.asarray(b) / s**2 / np.expm1(1.0 / s)


def _b_for_kappa(a: np.ndarray, kappa: float) -> np.ndarray:
    """For each a, the b in (0, 1] with f'(1) = kappa, or NaN if none.

    f'(1) increases with b for fixed a (checked by the tests), so bisection works.
    """
    lo = np.full_like(a, 1e-6)
    hi = np.ones_like(a)
    reachable = slope_at_white(a, hi) >= kappa
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        low_side = slope_at_white(a, mid) < kappa
        lo = np.where(low_side, mid, lo)
        hi = np.where(low_side, hi, mid)
    return np.where(reachable, 0.5 * (lo + hi), np.nan)


def _gain(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """max over l of f(l) - l, for each pair (a, b)."""
    a = a[:, None]
    b = b[:, None]
    f = -np.expm1(-_L / (a * _L + b)) / -np.expm1(-1.0 / (a + b))
    return np.max(f - _L, axis=1)


#: a kappa edit's threads (the strips of the texture grid's target, the curve's
#: plot) ask for its curve at once: one solves it, the others wait for it
_SOLVING = threading.RLock()


def curve_coefficients(kappa: float) -> tuple[float, float]:
    """Solve Eq. 3: the (a, b) of the lightness curve with f'(1) = kappa.

    Maximises the largest lightness gain ``max_l f(l) - l`` over a, b in (0, 1]
    subject to ``f'(1) = kappa``: for each a the constraint fixes b (a 1-D root),
    and the gain is maximised over a by a grid search refined twice.

    Parameters
    ----------
    kappa : float
        Slope at white, in (0, 1/(e-1)).

    Returns
    -------
    a, b : float

    Raises
    ------
    PencilError
        If no a, b in (0, 1] reach this slope.

    Examples
    --------
    >>> a, b = curve_coefficients(0.15)
    >>> round(float(slope_at_white(a, b)), 6)
    0.15
    """
    with _SOLVING:
        return _coefficients(kappa)


@functools.lru_cache(maxsize=256)
def _coefficients(kappa: float) -> tuple[float, float]:
    if not (0.0 < kappa < KAPPA_MAX):
        raise PencilError(
            f"kappa must lie strictly between 0 and {KAPPA_MAX:.3f}; "
            f"no curve of Eq. 2 with a, b in (0, 1] has slope {kappa:g} at white"
        )
    lo, hi = 1e-6, 1.0
    best = None
    for _ in range(5):
        a = np.linspace(lo, hi, 41)
        b = _b_for_kappa(a, kappa)
        ok = np.isfinite(b)
        if not ok.any():
            break
        gain = np.where(ok, _gain(a, np.where(ok, b, 1.0)), -np.inf)
        i = int(np.argmax(gain))
        best = (float(a[i]), float(b[i]))
        step = a[1] - a[0]
        lo, hi = max(1e-6, a[i] - step), min(1.0, a[i] + step)
    if best is None:
        raise PencilError(f"no lightness curve reaches kappa = {kappa:g}")
    return best


def map_lightness(l: np.ndarray, kappa: float) -> np.ndarray:
    """T_L* = f(I_L) of Eq. 7, with f from Eq. 2 and its (a, b) from Eq. 3.

    Parameters
    ----------
    l : (H, W) float32 ndarray
        Lightness I_L in [0, 1].
    kappa : float
        Slope at white.

    Returns
    -------
    (H, W) float32 ndarray
        The mapped lightness, in [0, 1] and never below ``l``.
    """
    a, b = curve_coefficients(kappa)
    out = lightness_curve(l.astype(np.float32, copy=False), a, b)
    return np.clip(out, 0.0, 1.0, out=out)


def _pair_codes(high: np.ndarray, low: np.ndarray) -> np.ndarray:
    """One uint16 per pixel for a pair of 8-bit planes (their bytes side by side)."""
    return cv2.merge([low, high]).view(np.uint16)[..., 0]


def _eight_bit_curve(kappa: float) -> np.ndarray:
    """:func:`map_lightness` of the lightness of every pair of 8-bit extremes
    (high, low), by :func:`_pair_codes` (pairs with high < low are never read)."""
    with _SOLVING:
        return _curve_table(kappa)


@functools.lru_cache(maxsize=8)
def _curve_table(kappa: float) -> np.ndarray:
    high, low = (a.astype(np.uint8) for a in np.indices((256, 256)))
    table = np.empty(1 << 16, np.float32)
    pairs = cv2.merge([high, low, low])  # max = high, min = low where high >= low
    table[_pair_codes(high, low)] = map_lightness(color.lightness(pairs), kappa)
    table.flags.writeable = False
    return table


def map_photo_lightness(rgb: np.ndarray, kappa: float) -> np.ndarray:
    """T_L* = f(I_L) of Eq. 7 straight from the photo:
    ``map_lightness(color.lightness(rgb), kappa)``, the same numbers.

    An 8-bit photo's I_L is set by the pair of its channels' extremes, so its T_L*
    is one look-up in a table of the 32,896 pairs (638 distinct lightnesses; the
    curve, elementwise, gives a value the same bits wherever it lies): one pass
    over the pixels instead of the lightness's three and the curve's seven.

    Parameters
    ----------
    rgb : (H, W, 3) float32, uint8 or uint16 ndarray
        The photograph, as :func:`pencilstudio.core.color.lightness` takes it.
    kappa : float
        Slope at white.

    Returns
    -------
    (H, W) float32 ndarray
    """
    if rgb.dtype != np.uint8 or rgb.size == 0:
        return map_lightness(color.lightness(rgb), kappa)
    return map_codes(photo_codes(rgb), kappa)


def photo_codes(rgb: np.ndarray) -> np.ndarray:
    """An 8-bit photo's pairs of channel extremes, one uint16 per pixel: what
    :func:`map_codes` maps (they hold the photo's I_L, and no kappa).

    Parameters
    ----------
    rgb : (H, W, 3) uint8 ndarray, not empty

    Returns
    -------
    (H, W) uint16 ndarray
    """
    return _pair_codes(*color.extremes(rgb))


def map_codes(codes: np.ndarray, kappa: float) -> np.ndarray:
    """:func:`map_photo_lightness` of an 8-bit photo from its :func:`photo_codes`.

    Returns
    -------
    (H, W) float32 ndarray
    """
    table = _eight_bit_curve(kappa)
    if _looks_up_sixteen_bits():
        return cv2.LUT(codes, table)
    # (mode "wrap": a code is always within the table, and numpy checks none then)
    return np.take(table, codes, mode="wrap")


@functools.cache
def _looks_up_sixteen_bits() -> bool:
    """Whether ``cv2.LUT`` takes 16-bit codes and a table of 65,536 (OpenCV's
    releases since late 2025; 4.12 takes 8-bit codes only): numpy's take first
    widens every code to a 64-bit index, 8 bytes a pixel more to write and read
    again (a strip of a 48 MP photo's 2 MB of them, past a core's cache), where
    OpenCV reads the codes as they are."""
    try:
        cv2.LUT(np.zeros((1, 1), np.uint16), np.zeros(1 << 16, np.float32))
    except cv2.error:
        return False
    return True


def _channel_max(x: np.ndarray) -> np.ndarray:
    """max over the three channels (np.max(axis=2) is 30x slower)."""
    out = np.maximum(x[..., 0], x[..., 1])
    return np.maximum(out, x[..., 2], out=out)


def _channel_min(x: np.ndarray) -> np.ndarray:
    out = np.minimum(x[..., 0], x[..., 1])
    return np.minimum(out, x[..., 2], out=out)


def perceptual_chroma(image: np.ndarray) -> np.ndarray:
    """The photo's OKLab chroma as an sRGB offset, for the perceptual saturation mode.

    Parameters
    ----------
    image : (H, W, 3) float32 ndarray
        The photograph I in [0, 1].

    Returns
    -------
    (H, W, 3) float32 ndarray
        ``D = pinv(A) (a, b)``: (a, b) are the photo's OKLab chroma coordinates, and
        ``A`` maps an sRGB offset at a grey to (a, b) up to a scalar s(L). A grey of
        lightness L plus ``t (D - mid(D)) / s(L)``, ``mid = (max + min) / 2`` over
        the channels, has the photo's OKLab hue and t times its chroma, to first order
        in the offset, and the HSL lightness L exactly (see :func:`tone_map`).
    """
    lms = color.oklab_lms(image)
    return lanes.transform(lms, _CHROMA_OFFSET)


def _offset_per_chroma(l: np.ndarray) -> np.ndarray:
    """1 / s(L): the sRGB offset at a grey of lightness L per unit of OKLab chroma.

    ``s(L) = lin'(L) / (3 lin(L)^(2/3))``, the derivative of OKLab's cube root of
    the linear light lin(L) at the grey; above the sRGB curve's toe,
    ``1 / s = 3 (1.055 / 2.4) u^0.2`` with ``u = (L + 0.055) / 1.055``.
    """
    out = lanes.affine(l, 1.0 / 1.055, 0.055 / 1.055)
    cv2.log(out, dst=out)
    out *= np.float32(0.2)
    cv2.exp(out, dst=out)
    out *= np.float32(3.0 * 1.055 / 2.4)
    toe = l <= 0.04045
    if toe.any():  # lin = L / 12.92: 1 / s = 3 12.92^(1/3) L^(2/3)
        low = np.maximum(l[toe], 0.0) ** np.float32(2.0 / 3.0)
        out[toe] = low * np.float32(3.0 * 12.92 ** (1.0 / 3.0))
    return out


def tone_map(
    image: np.ndarray,
    l: np.ndarray,
    l_mapped: np.ndarray,
    l_textured: np.ndarray,
    *,
    saturation: str = "paper",
) -> np.ndarray:
    """The tone map T of Eq. 7: HSL ``(I_H, T_S, T_L)`` back in RGB.

    With ``saturation="perceptual"`` the factor of Eq. 6 scales the OKLab chroma
    instead of the HSL saturation; with "grey", T_S = 0 (T = T_L). The lightness is
    T_L in every mode.

    ``T_H = I_H``, ``T_S = g(I_S, I_L, T_L*)`` (Eq. 6) and the textured lightness
    ``T_L``. In HSL a colour is ``L + C (f(H) - 1/2)`` per channel, with chroma
    ``C = (1 - |2L - 1|) S`` and ``f`` depending on hue alone, so keeping the hue is
    an exact scaling of ``I - I_L``:

    ``T = T_L + k (I - I_L)``,
    ``k = (1 - |2 T_L - 1|) / (1 - |2 I_L - 1|) * (1 - T_L*) / (1 - I_L)``.

    This equals converting to HSL, mapping and converting back (the tests check it
    against :mod:`pencilstudio.core.color`), in a third of the passes over the image.

    Parameters
    ----------
    image : (H, W, 3) float32 ndarray
        The photograph I.
    l : (H, W) float32 ndarray
        Its HSL lightness I_L.
    l_mapped : (H, W) float32 ndarray
        T_L* = f(I_L), which sets the saturation (Eq. 6).
    l_textured : (H, W) float32 ndarray
        T_L, the lightness after texture mapping.
    saturation : {"paper", "perceptual", "grey"}
        Eq. 6 on the HSL saturation (the paper's), its factor on the OKLab chroma,
        or no colour.

    Returns
    -------
    (H, W, 3) float32 ndarray in [0, 1]

    Notes
    -----
    The perceptual mode (not the paper's): ``T = T_L + k (D - mid(D))``, D the
    photo's :func:`perceptual_chroma`. Its HSL lightness is T_L exactly (the offset
    has mid value 0); to first order its OKLab hue is the photo's and its chroma
    ``k s(T_L)`` times the photo's, so

    ``k = min((1 - T_L*) / (1 - I_L) / s(T_L), min(T_L, 1 - T_L) / r)``,
    ``r = (max(D) - min(D)) / 2``:

    Eq. 6's factor on the chroma, reduced where the colour would leave sRGB (along
    the same offset, so the hue does not move).
    """
    if saturation == "perceptual":
        return _perceptual_tone(l, l_mapped, l_textured, perceptual_chroma(image))
    if saturation == "grey":
        return cv2.merge([l_textured, l_textured, l_textured])
    # 1 - |2x - 1| = 2 min(x, 1 - x); the factors 2 cancel
    num = np.subtract(1.0, l_textured, dtype=np.float32)
    np.minimum(num, l_textured, out=num)
    dark = np.subtract(1.0, l, dtype=np.float32)
    den = np.minimum(dark, l)
    den *= dark
    # Eq. 6: s'/s = (1 - T_L*) / (1 - I_L), with 0/0 = 1; where I_L is 0 or 1 the
    # pixel is grey (I = I_L), so k does not matter there
    np.subtract(1.0, l_mapped, out=dark)
    num *= dark
    flat = den <= 1e-7
    with np.errstate(divide="ignore", invalid="ignore"):  # (the flat pixels: 0 below)
        k = np.divide(num, den, out=num)
    k[flat] = 0.0
    # T = k I + (T_L - k I_L): one multiply and one add over three channels
    offset = np.multiply(k, l, out=den)
    np.subtract(l_textured, offset, out=offset)
    return _scaled_plus(image, k, offset)


def _perceptual_tone(l, l_mapped, l_textured, chroma):
    # Eq. 6's factor; where I_L = 1 the pixel is white (D = 0), so it does not matter
    k = np.subtract(1.0, l, dtype=np.float32)
    np.maximum(k, 1e-6, out=k)
    np.divide(_offset_per_chroma(l_textured), k, out=k)
    k *= 1.0 - l_mapped
    high, low = _channel_max(chroma), _channel_min(chroma)
    mid = np.add(high, low, out=high)
    mid *= np.float32(0.5)
    reach = np.subtract(mid, low, out=low)  # (max - min) / 2
    np.maximum(reach, 1e-7, out=reach)
    room = np.subtract(1.0, l_textured, dtype=np.float32)
    np.minimum(room, l_textured, out=room)
    np.minimum(k, np.divide(room, reach, out=room), out=k)
    # T = k D + (T_L - k mid(D))
    offset = np.multiply(k, mid, out=mid)
    np.subtract(l_textured, offset, out=offset)
    return _scaled_plus(chroma, k, offset, out=chroma)


def _scaled_plus(x, k, offset, out=None) -> np.ndarray:
    """``k x + offset`` per pixel over three channels, clipped to [0, 1]."""
    # (OpenCV allocates slowly: give it every output)
    out = np.empty_like(x) if out is None else out
    spread = np.empty_like(x)
    cv2.merge([k, k, k], spread)
    cv2.multiply(x, spread, dst=out)
    cv2.merge([offset, offset, offset], spread)
    cv2.add(out, spread, dst=out)
    return np.clip(out, 0.0, 1.0, out=out)  # rounding only: T is in [0, 1] by construction
