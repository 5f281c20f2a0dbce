"""Reference implementations the core tests measure the engine against."""

from types import SimpleNamespace

import cv2
import numpy as np
import pytest


def rgb_to_hsl(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Hue (degrees), saturation and lightness of an RGB image, the (I_H, I_S, I_L) of
    Section 3.1, by OpenCV's HLS."""
    h, l, s = cv2.split(cv2.cvtColor(rgb, cv2.COLOR_RGB2HLS))
    return h, s, l


def hsl_to_rgb(h: np.ndarray, s: np.ndarray, l: np.ndarray) -> np.ndarray:
    """RGB in [0, 1] from hue (degrees), saturation and lightness."""
    rgb = cv2.cvtColor(cv2.merge([h, l, s]), cv2.COLOR_HLS2RGB)
    return np.clip(rgb, 0.0, 1.0)


def map_saturation(s: np.ndarray, l: np.ndarray, l_mapped: np.ndarray) -> np.ndarray:
    """Eq. 6, ``s' = (1 - l') / (1 - l) * s`` with 0/0 taken as 1 (the paper's Eq. 7
    writes ``g(I_S, I_H, T_L)``; the mapping means ``g(I_S, I_L, T_L*)``)."""
    dark = 1.0 - l
    ratio = np.subtract(1.0, l_mapped, dtype=np.float32)
    np.divide(ratio, dark, out=ratio, where=dark > 1e-6)
    ratio[dark <= 1e-6] = 1.0
    np.clip(ratio, 0.0, 1.0, out=ratio)
    ratio *= s
    return ratio


@pytest.fixture
def reference():
    """HSL and Eq. 6 written out step by step, as the paper has them: the closed-form
    tone map must equal the HSL round trip with them."""
    return SimpleNamespace(
        map_saturation=map_saturation, rgb_to_hsl=rgb_to_hsl, hsl_to_rgb=hsl_to_rgb
    )
