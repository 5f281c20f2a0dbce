import numpy as np
import pytest

from pencilstudio.core.color import hsl_to_rgb, rgb_to_hsl


def random_rgb(shape=(37, 53), seed=0):
    return np.random.default_rng(seed).random((*shape, 3), dtype=np.float32)


def test_round_trip():
    rgb = random_rgb()
    back = hsl_to_rgb(*rgb_to_hsl(rgb))
    assert back.dtype == np.float32
    np.testing.assert_allclose(back, rgb, atol=2e-6)


def test_known_values():
    rgb = np.array([[[1, 0, 0], [0, 0.5, 0], [0.5, 0.5, 0.5], [1, 1, 1]]], np.float32)
    h, s, l = rgb_to_hsl(rgb)
    np.testing.assert_allclose(h[0, :2], [0, 120], atol=1e-4)
    np.testing.assert_allclose(l[0], [0.5, 0.25, 0.5, 1.0], atol=1e-6)
    np.testing.assert_allclose(s[0], [1, 1, 0, 0], atol=1e-6)


def test_lightness_change_keeps_hue():
    rgb = random_rgb(seed=1)
    h, s, l = rgb_to_hsl(rgb)
    lighter = hsl_to_rgb(h, s * 0.5, np.sqrt(l))
    h2, _, _ = rgb_to_hsl(lighter)
    chromatic = (s > 0.2) & (l > 0.1) & (l < 0.9)
    diff = np.abs(h2 - h)[chromatic]
    assert np.minimum(diff, 360 - diff).max() < 0.5


def test_rejects_wrong_dtype():
    with pytest.raises(ValueError, match="float32"):
        rgb_to_hsl(np.zeros((4, 4, 3), np.uint8))


def test_srgb_to_linear_is_the_srgb_curve():
    from pencilstudio.core.color import srgb_to_linear

    x = np.concatenate([np.linspace(0, 1, 2001), [0.04045, 0.0404, 0.0405]]).astype(np.float32)
    x64 = x.astype(np.float64)
    expect = np.where(x64 <= 0.04045, x64 / 12.92, ((x64 + 0.055) / 1.055) ** 2.4)
    got = srgb_to_linear(x.reshape(1, -1, 1).repeat(3, axis=2))
    assert got.dtype == np.float32
    np.testing.assert_allclose(got[0, :, 1], expect, rtol=2e-6, atol=1e-9)


def test_oklab_known_values():
    from pencilstudio.core.color import rgb_to_oklab

    # white, black, and the sRGB primaries as published with OKLab
    rgb = np.array([[[1, 1, 1], [0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]]], np.float32)
    expect = [
        [1.0, 0.0, 0.0],
        [0.0, 0.0, 0.0],
        [0.627955, 0.224863, 0.125846],
        [0.866440, -0.233888, 0.179498],
        [0.452014, -0.032457, -0.311528],
    ]
    np.testing.assert_allclose(rgb_to_oklab(rgb)[0], expect, atol=2e-6)
