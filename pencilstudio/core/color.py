"""Colour spaces, vectorised: HSL (the paper's, Section 3.2) and OKLab (for the
perceptual saturation mode)."""

from __future__ import annotations

import cv2
import numpy as np

from pencilstudio.core import lanes

#: OKLab (B. Ottosson, "A perceptual color space for image processing", 2020): linear
#: sRGB -> LMS, then the cube root of LMS -> (L, a, b)
OKLAB_LMS = np.array(
    [
        [0.4122214708, 0.5363325363, 0.0514459929],
        [0.2119034982, 0.6806995451, 0.1073969566],
        [0.0883024619, 0.2817188376, 0.6299787005],
    ]
)
OKLAB_LAB = np.array(
    [
        [0.2104542553, 0.7936177850, -0.0040720468],
        [1.9779984951, -2.4285922050, 0.4505937099],
        [0.0259040371, 0.7827717662, -0.8086757660],
    ]
)
_OKLAB_LMS32 = OKLAB_LMS.astype(np.float32)
_OKLAB_LAB32 = OKLAB_LAB.astype(np.float32)
_KNEE = 0.04045  # where the sRGB curve's straight toe meets its power law


#: v / 255 / 2 for v = 0 .. 255: (max + min) * 0.5 of an 8-bit photo's quotients is
#: max / 255 / 2 + min / 255 / 2 (halving is exact, so the sum rounds alike)
_HALF_EIGHTHS = np.arange(256, dtype=np.float32) / np.float32(255) * np.float32(0.5)


def _check_rgb(rgb: np.ndarray) -> None:
    if rgb.dtype != np.float32 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"expected a float32 (H, W, 3) image, got {rgb.dtype} {rgb.shape}")


def lightness(rgb: np.ndarray) -> np.ndarray:
    """The HSL lightness I_L = (max(R, G, B) + min(R, G, B)) / 2.

    Parameters
    ----------
    rgb : (H, W, 3) float32, uint8 or uint16 ndarray
        In [0, 1], or as decoded: then I_L is that of ``rgb / 255`` (``/ 65535``),
        number for number, from the integer channels' extremes (dividing keeps
        their order), without the whole photo in floats.

    Returns
    -------
    (H, W) float32 ndarray
    """
    if rgb.dtype in (np.uint8, np.uint16) and rgb.ndim == 3 and rgb.shape[2] == 3:
        if rgb.size == 0:
            return np.empty(rgb.shape[:2], np.float32)
        high, low = extremes(rgb)
        if rgb.dtype == np.uint8:  # halves of the 256 quotients: the same numbers
            return cv2.add(cv2.LUT(high, _HALF_EIGHTHS), cv2.LUT(low, _HALF_EIGHTHS))
        top = np.float32(65535)
        out = np.divide(high, top, dtype=np.float32)
        out += np.divide(low, top, dtype=np.float32)
        out *= np.float32(0.5)  # (max + min) * 0.5, as OpenCV's float conversion has it
        return out
    _check_rgb(rgb)
    hls = cv2.cvtColor(rgb, cv2.COLOR_RGB2HLS, dst=np.empty_like(rgb))
    out = np.empty(rgb.shape[:2], np.float32)
    cv2.extractChannel(hls, 1, out)
    return out


def extremes(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """max(R, G, B) and min(R, G, B) of a non-empty (H, W, 3) image, each (H, W) of
    its type (from OpenCV's planes: numpy's strided extremes take three times as
    long)."""
    r, g, b = cv2.split(rgb)
    high = cv2.max(r, g)
    low = cv2.min(r, g, dst=r)
    return cv2.max(high, b, dst=high), cv2.min(low, b, dst=low)


def srgb_to_linear(rgb: np.ndarray) -> np.ndarray:
    """Linear light from sRGB values: the sRGB transfer curve (IEC 61966-2-1) inverted.

    Parameters
    ----------
    rgb : float32 ndarray
        sRGB values in [0, 1].

    Returns
    -------
    float32 ndarray
        ``x / 12.92`` up to 0.04045, ``((x + 0.055) / 1.055)^2.4`` above.
    """
    out = lanes.affine(rgb, 1.0 / 1.055, 0.055 / 1.055)
    cv2.log(out, dst=out)  # u^2.4 as exp(2.4 ln u): 3x faster than cv2.pow
    out *= np.float32(2.4)
    cv2.exp(out, dst=out)
    np.copyto(out, rgb * np.float32(1.0 / 12.92), where=rgb <= _KNEE)
    return out


def oklab_lms(rgb: np.ndarray) -> np.ndarray:
    """The cube root of OKLab's LMS: OKLab is ``OKLAB_LAB`` times it.

    Parameters
    ----------
    rgb : (H, W, 3) float32 ndarray
        sRGB in [0, 1].

    Returns
    -------
    (H, W, 3) float32 ndarray
    """
    _check_rgb(rgb)
    lin = srgb_to_linear(rgb)
    lms = lanes.transform(lin, _OKLAB_LMS32)
    # lms >= 0 (the matrix is positive); cv2.pow is 7x faster than np.cbrt here
    return lanes.power(lms, 1.0 / 3.0)


def rgb_to_oklab(rgb: np.ndarray) -> np.ndarray:
    """OKLab (L, a, b) of an sRGB image; chroma is ``hypot(a, b)``, hue ``atan2(b, a)``.

    Parameters
    ----------
    rgb : (H, W, 3) float32 ndarray
        sRGB in [0, 1].

    Returns
    -------
    (H, W, 3) float32 ndarray
        L in [0, 1] (1 for white), a and b about in [-0.4, 0.4].

    Examples
    --------
    >>> lab = rgb_to_oklab(np.ones((1, 1, 3), np.float32))
    >>> [round(float(v), 4) for v in lab[0, 0]]
    [1.0, 0.0, 0.0]
    """
    lms = oklab_lms(rgb)
    return lanes.transform(lms, _OKLAB_LAB32)
