import numpy as np
import pytest

from pencilstudio.core.color import lightness


def test_lightness_is_the_mean_of_the_largest_and_smallest_channel():
    rgb = np.random.default_rng(0).random((37, 53, 3), dtype=np.float32)
    expect = (rgb.max(axis=2) + rgb.min(axis=2)) / 2
    np.testing.assert_allclose(lightness(rgb), expect, atol=1e-6)


def test_rejects_wrong_dtype():
    with pytest.raises(ValueError, match="float32"):
        lightness(np.zeros((4, 4, 3), np.float64))


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
def test_an_integer_photos_lightness_is_its_floats(dtype):
    """From the integers' extremes, number for number what OpenCV gives the floats."""
    top = np.iinfo(dtype).max
    photo = np.random.default_rng(0).integers(0, top + 1, (61, 203, 3), dtype=dtype)
    floats = np.divide(photo, np.float32(top), dtype=np.float32)
    assert np.array_equal(lightness(photo), lightness(floats))


def test_every_8_bit_pair_of_extremes_has_the_lightness_of_its_floats():
    """All 256 x 256 pairs (max, min), in any order of the channels and in boxes of
    any size (a single pixel, a column)."""
    v = np.arange(256, dtype=np.uint8)
    high, low = np.meshgrid(v, v, indexing="ij")
    pairs = np.stack([high, low, np.minimum(high, low)], axis=-1)
    for photo in (pairs, pairs[:, ::-1, ::-1], pairs[5:6, 7:8], pairs[:4, 9:10]):
        photo = np.ascontiguousarray(photo)
        expect = np.divide(photo, np.float32(255), dtype=np.float32)
        got = lightness(photo)
        assert got.dtype == np.float32 and got.shape == photo.shape[:2]
        assert np.array_equal(got, lightness(expect))
    assert lightness(pairs[:0]).shape == (0, 256)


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
