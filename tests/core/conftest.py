"""Reference implementations the core tests measure the engine against."""

from types import SimpleNamespace

import numpy as np
import pytest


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
    """Eq. 6 written out step by step, as the paper has it: the closed-form tone map
    must equal the HSL round trip with it."""
    return SimpleNamespace(map_saturation=map_saturation)
