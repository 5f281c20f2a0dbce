import cv2
import numpy as np
import pytest

from pencilstudio.core import noise
from pencilstudio.core.fusion import fuse
from pencilstudio.core.outline import (
    color_outline,
    gray,
    max_difference,
    min_difference,
    outline_strength,
)
from pencilstudio.core.params import Params
from pencilstudio.core.pipeline import Pipeline, Sources
from pencilstudio.io.images import load_image
from pencilstudio.paths import resources_dir


@pytest.fixture(scope="module")
def sample_photo():
    return load_image(resources_dir() / "sample.jpg")


def scene(size=160, radius=50, dark=0.2, light=0.85):
    """A clean photo: a dark disc on a light, gently shaded background."""
    y, x = np.mgrid[:size, :size] - size / 2 + 0.5
    g = light - 0.1 * (y + size / 2) / size
    g = np.where(np.hypot(x, y) <= radius, dark, g).astype(np.float32)
    return np.repeat(g[..., None], 3, axis=2), np.hypot(x, y)


def noisy(image, sigma, seed=0):
    grain = np.random.default_rng(seed).normal(0, sigma, image.shape).astype(np.float32)
    return np.clip(image + grain, 0, 1)


def strength(image, denoise="auto", shape="square"):
    params = Params(texture="none", denoise=denoise, neighborhood_shape=shape)
    return Pipeline(cache_bytes=0).run(Sources(image), params, ("outline_strength",))[
        "outline_strength"
    ]


@pytest.mark.parametrize("sigma", [0.01, 0.03, 0.1])
def test_estimate_finds_the_noise_of_a_photo_with_edges(sigma):
    image, _ = scene()
    g = gray(noisy(image, sigma))
    expect = sigma * np.linalg.norm([0.299, 0.587, 0.114])  # grey of independent channels
    assert noise.estimate_noise(g) == pytest.approx(expect, rel=0.1)


def test_estimate_of_clean_pictures_is_below_the_clean_level():
    image, _ = scene()
    assert noise.estimate_noise(gray(image)) < 0.1 * noise.CLEAN_NOISE
    assert noise.estimate_noise(np.full((50, 50), 0.3, np.float32)) < 1e-6
    assert noise.estimate_noise(np.zeros((2, 9), np.float32)) == 0.0
    assert noise.estimate_noise(np.zeros((50, 50), np.float32)) == 0.0  # clipped black


def test_estimate_sees_camera_noise_through_jpeg():
    """Demosaicking and JPEG leave noise that is correlated over a few pixels: a
    fine-scale high-pass misses most of it, the flattest blocks do not."""
    image, _ = scene(size=256, radius=70)
    grain = cv2.GaussianBlur(np.random.default_rng(3).normal(0, 1, image.shape), (0, 0), 0.8)
    rough = np.clip(image + 0.04 * grain / grain.std(), 0, 1)
    ok, jpeg = cv2.imencode(
        ".jpg", (rough * 255 + 0.5).astype(np.uint8), [cv2.IMWRITE_JPEG_QUALITY, 85]
    )
    g = gray(cv2.imdecode(jpeg, cv2.IMREAD_COLOR).astype(np.float32) / 255)
    assert noise.estimate_noise(g) > 2 * noise.CLEAN_NOISE


def test_estimate_of_a_large_photo_samples_rows_of_blocks(monkeypatch):
    g = np.random.default_rng(1).normal(0.5, 0.04, (800, 600)).astype(np.float32)
    monkeypatch.setattr(noise, "SAMPLES", 500)
    assert noise.estimate_noise(g) == pytest.approx(0.04, rel=0.08)


@pytest.mark.parametrize("width", [8, 9, 16])
def test_estimate_of_a_photo_a_block_wide_leaves_the_gray_map_alone(width):
    """8 px wide, a row of blocks is the gray map's own memory: it was changed in
    place, or, read-only as the pipeline holds it, "output array is read-only"."""
    g = np.random.default_rng(2).normal(0.5, 0.04, (400, width)).astype(np.float32)
    kept = g.copy()
    g.flags.writeable = False
    assert noise.estimate_noise(g) == pytest.approx(0.04, rel=0.15)
    g.flags.writeable = True
    noise.estimate_noise(g)
    assert np.array_equal(g, kept)


def test_level_follows_the_setting():
    assert noise.noise_level(0.05, denoise="off") is None
    assert noise.noise_level(0.05, denoise="auto") == 0.05
    assert noise.noise_level(0.5 * noise.CLEAN_NOISE, denoise="auto") is None
    assert noise.noise_level(0.0, denoise=0.03) == 0.03


def test_denoising_smooths_grain_and_keeps_the_step():
    g = np.full((64, 64), 0.8, np.float32)
    g[:, 32:] = 0.3
    rough = noisy(g, 0.05)
    smooth = noise.denoise_gray(rough, 0.05)
    assert smooth[:, 4:26].std() < 0.6 * rough[:, 4:26].std()
    step = smooth[:, 4:30].mean() - smooth[:, 34:60].mean()
    assert step == pytest.approx(0.5, abs=0.02)
    assert noise.denoise_gray(rough, None) is rough


def test_gate_opens_on_edges_only():
    g = np.full((64, 64), 0.8, np.float32)
    g[:, 32:] = 0.5
    gate = noise.contour_gate(noisy(g, 0.03), 0.03, neighborhood=5)
    assert gate[:, 30:34].min() == 1.0
    flat = gate[:, :20]
    assert flat.mean() < 0.02 and (flat > 0.5).mean() < 0.005
    assert noise.contour_gate(g, None, neighborhood=5) is None


def test_the_gate_unit_is_the_measured_gradient_noise():
    # the constant the gate scales by is what measuring it gives, bit for bit
    # (a drawing made with the constant is the one made with the measurement)
    assert noise.GRADIENT_NOISE == noise.measure_gradient_noise()


def test_without_a_gate_strength_is_equation_10():
    rng = np.random.default_rng(2)
    dmax, dmin, rho = (rng.random((20, 30), dtype=np.float32) for _ in range(3))
    expect = outline_strength(dmax, dmin, rho)
    np.testing.assert_array_equal(noise.contour_strength(dmax, dmin, rho, None, None), expect)


@pytest.mark.parametrize("shape", ["square", "round"])
def test_noise_does_not_draw(shape):
    """The paper's Fig. 18: with sigma 0.1 noise, D fills with specks; here it stays
    on the disc's contour (2 px either side)."""
    image, r = scene()
    band = np.abs(r - 50) <= 2.5
    bare = strength(noisy(image, 0.1), denoise="off", shape=shape)
    robust = strength(noisy(image, 0.1), shape=shape)
    assert bare[band].sum() / bare.sum() < 0.3
    assert robust[band].sum() / robust.sum() > 0.8
    clean = strength(image, shape=shape)
    ring = np.abs(r - 49.5) <= 1  # the dark side, where D_M draws the contour
    assert robust[ring].mean() > 0.85 * clean[ring].mean()


def test_clean_photos_get_the_papers_outline_bit_for_bit(sample_photo):
    """An untextured render of a clean photo equals Eq. 8-12 composed by hand."""
    synthetic, _ = scene()
    for image in (sample_photo, synthetic):
        params = Params(texture="none")
        out = Pipeline(cache_bytes=0).run(Sources(image), params)
        d = max_difference(gray(image), params.neighborhood)
        np.testing.assert_array_equal(out["outline_strength"], d)
        c = color_outline(d, image)
        np.testing.assert_array_equal(out["outline"], c)
        np.testing.assert_array_equal(out["drawing"], fuse(c, out["tone"], params.gamma))
        off = Pipeline(cache_bytes=0).run(Sources(image), params.replace(denoise="off"))
        np.testing.assert_array_equal(out["drawing"], off["drawing"])


def test_clean_photos_with_a_mask_keep_equation_10(sample_photo):
    labels = np.zeros(sample_photo.shape[:2], np.uint8)
    labels[100:300, 150:450] = 1
    out = Pipeline(cache_bytes=0).run(Sources(sample_photo, labels=labels), Params())
    g = gray(sample_photo)
    expect = outline_strength(max_difference(g, 5), min_difference(g, 5), out["rho"])
    np.testing.assert_array_equal(out["outline_strength"], expect)


def test_the_estimate_is_a_pipeline_output_cached_with_the_photo():
    image, _ = scene()
    rough = noisy(image, 0.05)
    pipe = Pipeline()
    first = pipe.run(Sources(rough), Params(), ("noise",))["noise"]
    assert first == pytest.approx(noise.estimate_noise(gray(rough)))
    pipe.run(Sources(rough), Params(denoise="off", neighborhood=7), ("noise",))
    assert pipe.last_computed == []


def test_the_denoised_gray_map_is_cached_on_photo_and_setting():
    image, _ = scene()
    src = Sources(noisy(image, 0.05), keys={"image": "photo"})
    pipe = Pipeline()
    pipe.run(src, Params(texture="none"))
    pipe.run(src, Params(texture="none", neighborhood=7))
    assert "denoised" not in pipe.last_computed and "dmax" in pipe.last_computed
    pipe.run(src, Params(texture="none", denoise=0.02))
    assert "denoised" in pipe.last_computed and "noise" not in pipe.last_computed


def test_noisy_renders_repeat_exactly():
    image, _ = scene()
    rough = noisy(image, 0.08)
    a, b = strength(rough), strength(rough.copy())
    np.testing.assert_array_equal(a, b)
