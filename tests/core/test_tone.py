import math

import cv2
import numpy as np
import pytest

from pencilstudio.core import tone
from pencilstudio.core.params import KAPPA_MAX
from pencilstudio.core.tone import (
    curve_coefficients,
    lightness_curve,
    map_lightness,
    map_photo_lightness,
    slope_at_white,
)
from pencilstudio.errors import PencilError

KAPPAS = [0.01, 0.05, 0.15, 0.3, 0.5]
L = np.linspace(0, 1, 10001)


@pytest.mark.parametrize("kappa", KAPPAS)
def test_curve_properties(kappa):
    a, b = curve_coefficients(kappa)
    assert 0 < a <= 1 and 0 < b <= 1
    f = lightness_curve(L, a, b)
    assert f[0] == pytest.approx(0, abs=1e-12)
    assert f[-1] == pytest.approx(1, abs=1e-12)
    assert np.all(f[1:-1] > L[1:-1])  # additivity
    df = np.gradient(f, L)
    assert np.all(np.diff(df[5:-5]) < 0)  # f' decreasing
    assert df[-1] == pytest.approx(kappa, rel=2e-3)  # f'(1) = kappa
    assert float(slope_at_white(a, b)) == pytest.approx(kappa, rel=1e-9)
    assert df.min() >= kappa * (1 - 2e-3)  # Proposition 1 (iii)


@pytest.mark.parametrize("kappa", [0.05, 0.15, 0.3])
def test_coefficients_maximise_gain(kappa):
    """Eq. 3: no other curve of slope kappa at white lifts any lightness more. Each
    a of a grid gets its b from a root finder of its own (scipy's), each curve's
    gain is measured on its samples."""
    from scipy.optimize import brentq

    def gain(a, b):
        return float(np.max(lightness_curve(L, a, b) - L))

    def b_for(a):  # (f'(1) increases with b: one root, where there is one)
        return brentq(lambda b: slope_at_white(a, b) - kappa, 1e-9, 1.0, xtol=1e-14)

    grid = [a for a in np.linspace(0.001, 1, 400) if slope_at_white(a, 1.0) >= kappa]
    with np.errstate(over="ignore"):  # (a tiny a + b: the slope underflows to 0)
        others = max(gain(a, b_for(a)) for a in grid)
    assert len(grid) > 50
    assert gain(*curve_coefficients(kappa)) >= others - 1e-6


def test_slope_increases_with_b():
    b = np.linspace(1e-3, 1, 500)
    for a in (0.01, 0.3, 1.0):
        assert np.all(np.diff(slope_at_white(a, b)) > 0)


def test_smaller_kappa_is_lighter():
    gains = [np.trapezoid(lightness_curve(L, *curve_coefficients(k)) - L, L) for k in KAPPAS]
    assert all(g1 > g2 for g1, g2 in zip(gains, gains[1:], strict=False))


@pytest.mark.parametrize("kappa", [0.0, -0.1, KAPPA_MAX, 0.6, 1.0])
def test_unreachable_kappa_is_refused(kappa):
    with pytest.raises(PencilError, match="kappa"):
        curve_coefficients(kappa)


def test_reachable_range_edge():
    assert KAPPA_MAX == pytest.approx(1 / (math.e - 1))
    a, b = curve_coefficients(0.58)
    assert float(slope_at_white(a, b)) == pytest.approx(0.58, rel=1e-6)


def test_map_lightness_float32_and_bounds():
    l = np.random.default_rng(0).random((20, 30), dtype=np.float32)
    out = map_lightness(l, 0.15)
    assert out.dtype == np.float32
    assert np.all(out >= l - 1e-6) and out.max() <= 1


@pytest.mark.parametrize("lookup", ["as found", "numpy"])
@pytest.mark.parametrize("kappa", [*KAPPAS, 0.1113, KAPPA_MAX * 0.999])
def test_the_mapped_lightness_of_a_photo_is_its_lightness_mapped(kappa, lookup, monkeypatch):
    """Straight from an 8-bit photo (a table of every pair of its channels'
    extremes, in any order of the channels, in boxes of any size), a 16-bit and a
    float one: the bits of the curve over the photo's lightness, looked up by
    OpenCV (where it takes 16-bit codes) or by numpy."""
    from pencilstudio.core.color import lightness

    if lookup == "numpy":
        monkeypatch.setattr(tone, "_looks_up_sixteen_bits", lambda: False)

    v = np.arange(256, dtype=np.uint8)
    high, low = np.meshgrid(v, v, indexing="ij")
    pairs = np.stack([low, high, np.minimum(high, low)], axis=-1)  # max in any channel
    rng = np.random.default_rng(4)
    photos = [pairs, pairs[:, ::-1, ::-1], pairs[5:6, 7:8], pairs[:4, 9:10], pairs[:0]]
    photos += [rng.integers(0, 65536, (37, 91, 3), dtype=np.uint16)]
    photos += [rng.random((37, 91, 3), dtype=np.float32)]
    for photo in photos:
        photo = np.ascontiguousarray(photo)
        expect = map_lightness(lightness(photo), kappa)
        got = map_photo_lightness(photo, kappa)
        assert got.dtype == np.float32 and got.shape == photo.shape[:2]
        assert np.array_equal(got.view(np.uint32), expect.view(np.uint32))


@pytest.mark.skipif(
    not tone._looks_up_sixteen_bits(),
    reason="this OpenCV looks up 8-bit codes only: numpy's take widens them",
)
def test_an_8_bit_photo_s_mapped_lightness_makes_no_wide_index_per_pixel():
    """The look-up reads the photo's 16-bit codes as they are: numpy's take made
    a 64-bit index of each first (8 bytes a pixel, with the codes and the result
    14 bytes a pixel at its peak; now 6)."""
    import tracemalloc

    rng = np.random.default_rng(5)
    photo = rng.integers(0, 256, (256, 256, 3), dtype=np.uint8)
    expect = map_photo_lightness(photo, 0.2)  # (the curve's table, made and kept)
    tracemalloc.start()
    try:
        got = map_photo_lightness(photo, 0.2)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert np.array_equal(got, expect)
    assert peak < 8 * photo.shape[0] * photo.shape[1]


def test_saturation_mapping_eq6(reference):
    rng = np.random.default_rng(1)
    s = rng.random((50, 50), dtype=np.float32)
    l = rng.random((50, 50), dtype=np.float32)
    lm = map_lightness(l, 0.15)
    out = reference.map_saturation(s, l, lm)
    assert out.dtype == np.float32
    assert np.all(out <= s + 1e-7) and np.all(out >= 0)
    np.testing.assert_allclose(out, (1 - lm) / (1 - l) * s, rtol=1e-4, atol=1e-6)


def test_saturation_zero_over_zero_is_one(reference):
    s = np.array([[0.7]], np.float32)
    one = np.ones((1, 1), np.float32)
    assert reference.map_saturation(s, one, one)[0, 0] == pytest.approx(0.7)


def test_tone_map_equals_the_hsl_round_trip(reference):
    from pencilstudio.core.color import lightness
    from pencilstudio.core.tone import tone_map

    rgb_to_hsl, hsl_to_rgb = reference.rgb_to_hsl, reference.hsl_to_rgb

    rng = np.random.default_rng(2)
    img = rng.random((60, 80, 3), dtype=np.float32)
    img[:4] = 0.0  # black, white and grey rows: the 0/0 cases of Eq. 6
    img[4:8] = 1.0
    img[8:12] = 0.5
    h, s, l = rgb_to_hsl(img)
    lm = map_lightness(l, 0.15)
    textured = np.clip(lm * rng.uniform(0.6, 1.0, lm.shape), 0, 1).astype(np.float32)
    expect = hsl_to_rgb(h, reference.map_saturation(s, l, lm), textured)
    got = tone_map(img, lightness(img), lm, textured)
    assert got.dtype == np.float32
    np.testing.assert_allclose(got, expect, atol=2e-6)
    h2, s2, l2 = rgb_to_hsl(got)
    np.testing.assert_allclose(l2, textured, atol=2e-6)
    chromatic = s > 0.05
    diff = np.abs(h2 - h)[chromatic]
    assert np.minimum(diff, 360 - diff).max() < 0.1  # hue unchanged
    assert np.all(s2[chromatic] <= s[chromatic] + 1e-5)  # s' <= s


# -- the perceptual saturation mode ----------------------------------------------------


def _hsl_ramp(lo, hi, saturation):
    """Every hue (columns, 3 degrees apart) at 20 HSL lightnesses from lo to hi (rows)."""
    h = np.tile(np.arange(0, 360, 3, dtype=np.float32), (20, 1))
    l = np.repeat(np.linspace(lo, hi, 20, dtype=np.float32)[:, None], h.shape[1], axis=1)
    hls = cv2.merge([h, l, np.full_like(h, saturation)])
    return np.clip(cv2.cvtColor(hls, cv2.COLOR_HLS2RGB), 0.0, 1.0)


RAMPS = {
    "dark saturated": _hsl_ramp(0.05, 0.3, 0.9),
    "bright saturated": _hsl_ramp(0.45, 0.85, 1.0),
    "mid": _hsl_ramp(0.3, 0.6, 0.6),
}


def _perceptual(img, kappa=0.15, textured=None):
    from pencilstudio.core.color import lightness
    from pencilstudio.core.tone import tone_map

    l = lightness(img)
    lm = map_lightness(l, kappa)
    lt = lm if textured is None else textured(lm)
    return tone_map(img, l, lm, lt, saturation="perceptual"), l, lm, lt


def _chroma_hue(rgb):
    from pencilstudio.core.color import rgb_to_oklab

    lab = rgb_to_oklab(rgb).astype(np.float64)
    return np.hypot(lab[..., 1], lab[..., 2]), np.degrees(np.arctan2(lab[..., 2], lab[..., 1]))


@pytest.mark.parametrize("name", RAMPS)
def test_perceptual_lightness_equals_the_papers(name):
    from pencilstudio.core.color import lightness
    from pencilstudio.core.tone import tone_map

    rng = np.random.default_rng(4)
    img = RAMPS[name]
    out, l, lm, lt = _perceptual(img, textured=lambda lm: lm * rng.uniform(0.5, 1, lm.shape))
    paper = tone_map(img, l, lm, lt)
    assert out.dtype == np.float32 and out.min() >= 0 and out.max() <= 1
    np.testing.assert_allclose(lightness(out), lt, atol=1e-6)  # T_L, textured
    np.testing.assert_allclose(lightness(out), lightness(paper), atol=1e-6)


@pytest.mark.parametrize("name", RAMPS)
@pytest.mark.parametrize(("kappa", "degrees"), [(0.05, 1.5), (0.15, 3.5), (0.3, 6.0)])
def test_perceptual_hue_unchanged(name, kappa, degrees):
    img = RAMPS[name]
    out, l, lm, _ = _perceptual(img, kappa)
    c0, h0 = _chroma_hue(img)
    c1, h1 = _chroma_hue(out)
    seen = c1 > 0.02  # (a hue without chroma means nothing)
    assert seen.mean() > 0.2
    turn = np.abs(h1 - h0)
    turn = np.minimum(turn, 360 - turn)[seen]
    # exact to first order in the offset: a larger kappa keeps more chroma, and turns
    # the hue a little more (a few degrees of a pale colour are below what one sees)
    assert turn.max() < degrees


@pytest.mark.parametrize("name", RAMPS)
def test_perceptual_chroma_follows_eq6_and_stays_in_gamut(name):
    img = RAMPS[name]
    out, l, lm, _ = _perceptual(img)
    c0, _ = _chroma_hue(img)
    c1, _ = _chroma_hue(out)
    target = (1 - lm) / (1 - l) * c0  # Eq. 6's factor
    edge = (out.max(axis=2) > 1 - 1e-5) | (out.min(axis=2) < 1e-5)  # gamut-mapped
    assert np.all(c1 <= c0 + 1e-3)  # never more colourful than the photo
    assert np.all(c1[~edge] == pytest.approx(target[~edge], rel=0.08, abs=2e-3))
    assert np.all(c1[edge] <= target[edge] * 1.08 + 2e-3)  # reduced, not clipped up


def _chroma_both_modes(img):
    """OKLab chroma of the photo, its paper tone map and its perceptual one."""
    from pencilstudio.core.color import lightness
    from pencilstudio.core.tone import tone_map

    l = lightness(img)
    lm = map_lightness(l, 0.15)
    paper = tone_map(img, l, lm, lm)
    return _chroma_hue(img)[0], _chroma_hue(paper)[0], _chroma_hue(_perceptual(img)[0])[0]


def test_paper_mode_makes_dark_saturated_colours_more_colourful():
    """What the perceptual mode fixes (issue 11): lifted dark colours gain chroma in HSL."""
    photo, paper, perceptual = _chroma_both_modes(RAMPS["dark saturated"])
    assert np.mean(paper > photo + 0.01) > 0.3
    assert np.mean(perceptual > photo + 0.01) == 0


def test_perceptual_keeps_more_of_bright_colours_than_paper():
    photo, paper, perceptual = _chroma_both_modes(RAMPS["bright saturated"])
    assert perceptual.sum() > 2 * paper.sum()


def test_perceptual_greys_stay_grey():
    levels = np.linspace(0, 1, 101, dtype=np.float32)
    img = np.repeat(levels[None, :, None], 3, axis=2)
    out, _, lm, _ = _perceptual(img)
    np.testing.assert_allclose(out, np.repeat(lm[..., None], 3, axis=2), atol=1e-6)


def test_a_curve_asked_for_on_several_threads_at_once_is_solved_once(monkeypatch):
    """A kappa edit's strips (and the curve's plot) ask for its curve at the same
    moment: one thread solves Eq. 3, the others wait for its answer (the solve is
    Python on 41-point arrays: solved on three threads at once it took three times
    as long for each)."""
    import sys
    import threading
    import time

    from pencilstudio.core import tone

    solve = tone._b_for_kappa
    entered: list[int] = []
    inside, release = threading.Event(), threading.Event()

    def watched(a, kappa):
        entered.append(threading.get_ident())
        inside.set()
        release.wait(30)
        return solve(a, kappa)

    monkeypatch.setattr(tone, "_b_for_kappa", watched)
    kappa = 0.1234567  # (asked for by no other test)
    answers = {}

    def ask(name: str) -> None:
        answers[name] = curve_coefficients(kappa)

    first = threading.Thread(target=ask, args=("first",))
    first.start()
    assert inside.wait(30)
    second = threading.Thread(target=ask, args=("second",))
    second.start()

    def waiting() -> bool:  # the second thread blocked in curve_coefficients, at its lock
        frame = sys._current_frames().get(second.ident)
        return frame is not None and frame.f_code is getattr(curve_coefficients, "__code__", None)

    deadline = time.monotonic() + 30
    while second.ident not in entered and not waiting():
        assert time.monotonic() < deadline, "the second thread neither solved nor waited"
        time.sleep(0.001)
    release.set()
    first.join()
    second.join()
    assert set(entered) == {first.ident}
    assert answers["first"] == answers["second"] == tone._coefficients(kappa)
