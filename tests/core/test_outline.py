import cv2
import numpy as np
import pytest

from pencilstudio.core.fusion import fuse
from pencilstudio.core.outline import (
    color_outline,
    gray,
    max_difference,
    min_difference,
    outline_strength,
    window,
)


def test_gray_is_rec601():
    rgb = np.random.default_rng(0).random((9, 7, 3), dtype=np.float32)
    expect = rgb @ np.array([0.299, 0.587, 0.114], np.float32)
    np.testing.assert_allclose(gray(rgb), expect, atol=1e-5)


def brute(g, n, op):
    r = n // 2
    pad = np.pad(g, r, mode="edge")
    win = np.lib.stride_tricks.sliding_window_view(pad, (n, n))
    return op(win, axis=(2, 3))


@pytest.mark.parametrize("n", [3, 5, 7])
def test_operators_match_equations_8_and_9(n):
    g = np.random.default_rng(n).random((23, 31), dtype=np.float32)
    np.testing.assert_allclose(max_difference(g, n), brute(g, n, np.max) - g, atol=1e-7)
    np.testing.assert_allclose(min_difference(g, n), g - brute(g, n, np.min), atol=1e-7)


def test_even_window_refused():
    with pytest.raises(ValueError, match="odd"):
        max_difference(np.zeros((5, 5), np.float32), 4)


def test_strength_in_unit_range_and_mix():
    g = np.random.default_rng(2).random((40, 40), dtype=np.float32)
    dM, dm = max_difference(g, 5), min_difference(g, 5)
    rho = np.random.default_rng(3).random((40, 40), dtype=np.float32)
    d = outline_strength(dM, dm, rho)
    assert d.min() >= 0 and d.max() <= 1
    np.testing.assert_allclose(d, rho * dM + (1 - rho) * dm, atol=1e-6)
    np.testing.assert_array_equal(outline_strength(dM, dm, None), dM)


def test_color_outline_eq11():
    rng = np.random.default_rng(4)
    img = rng.random((10, 12, 3), dtype=np.float32)
    d = rng.random((10, 12), dtype=np.float32)
    c = color_outline(d, img)
    np.testing.assert_allclose(c, (1 - d[..., None]) + d[..., None] * img, atol=1e-6)
    np.testing.assert_array_equal(color_outline(np.zeros_like(d), img), np.ones_like(img))


def test_fusion_eq12():
    rng = np.random.default_rng(5)
    c = rng.random((8, 8, 3), dtype=np.float32)
    t = rng.random((8, 8, 3), dtype=np.float32)
    np.testing.assert_allclose(fuse(c, t, 2.0), c**2 * t, rtol=1e-6)
    np.testing.assert_allclose(fuse(c, t, 1.5), c**1.5 * t, rtol=1e-5)
    np.testing.assert_array_equal(fuse(c, t, 0.0), t)


def test_dark_line_gets_outline_on_its_pixels():
    g = np.ones((21, 21), np.float32)
    g[:, 10] = 0.2  # a dark feature line
    d = outline_strength(max_difference(g, 5), min_difference(g, 5), None)
    assert d[:, 10].min() == pytest.approx(0.8)
    assert d[:, :8].max() == 0 and d[:, 13:].max() == 0
    assert cv2.countNonZero((d > 0).astype(np.uint8)) == 21


def test_round_window_is_the_disc_of_the_same_diameter():
    np.testing.assert_array_equal(window(3, "round"), np.ones((3, 3), np.uint8))
    disc = window(5, "round")
    assert disc.sum() == 21 and disc[0, 0] == 0 and disc[0, 1] == 1
    big = window(11, "round")
    np.testing.assert_array_equal(big, big.T)
    np.testing.assert_array_equal(big, big[::-1])
    y, x = np.nonzero(big)
    assert np.hypot(x - 5, y - 5).max() <= 5.5
    with pytest.raises(ValueError, match="square or round"):
        window(5, "hexagon")


@pytest.mark.parametrize("n", [5, 9])
def test_round_operators_take_extrema_over_the_disc(n):
    g = np.random.default_rng(n).random((23, 31), dtype=np.float32)
    r = n // 2
    win = np.lib.stride_tricks.sliding_window_view(np.pad(g, r, mode="edge"), (n, n))
    disc = window(n, "round").astype(bool)
    np.testing.assert_allclose(
        max_difference(g, n, "round"), win[..., disc].max(axis=-1) - g, atol=1e-7
    )
    np.testing.assert_allclose(
        min_difference(g, n, "round"), g - win[..., disc].min(axis=-1), atol=1e-7
    )


def test_a_speck_gets_a_round_mark_not_a_square_one():
    g = np.ones((21, 21), np.float32)
    g[10, 10] = 0.0  # dust on a clean photo
    # D_m marks every pixel whose window reaches the speck: the window's shape
    square = min_difference(g, 9) > 0
    disc = min_difference(g, 9, "round") > 0
    assert square.sum() == 80 and square[6:15, 6:15].sum() == 80
    expect = np.zeros_like(disc)
    expect[6:15, 6:15] = window(9, "round")
    expect[10, 10] = False
    np.testing.assert_array_equal(disc, expect)
