"""The preview looks like the full-resolution render, downscaled."""

import numpy as np
import pytest
from skimage import data

from pencilstudio.core.params import Params
from pencilstudio.core.pipeline import Pipeline, Sources
from pencilstudio.core.texture import generate_texture
from pencilstudio.gui import preview


def test_preview_shape_fits_the_view_in_steps_and_never_upscales():
    assert preview.preview_shape((3000, 4000, 3), (1000, 700)) == (768, 1024)
    assert preview.preview_shape((3000, 4000, 3), (1010, 700)) == (768, 1024)
    assert preview.preview_shape((3000, 4000, 3), (1100, 900)) == (960, 1280)
    assert preview.preview_shape((400, 600, 3), (1000, 700)) == (400, 600)


@pytest.mark.parametrize(
    "n, scale, expected",
    [(1, 0.5, 1), (3, 0.1, 3), (5, 0.5, 3), (9, 0.5, 5), (9, 0.25, 3), (15, 0.5, 9), (5, 1.0, 5)],
)
def test_scaled_neighborhood_reaches_as_far_and_keeps_outlines(n, scale, expected):
    assert preview.scaled_neighborhood(n, scale) == expected


def test_preview_params_scale_what_is_measured_in_pixels():
    p = Params(neighborhood=9, smoothness=0.2)
    q = preview.preview_params(p, 0.5)
    assert q.neighborhood == 5 and q.smoothness == pytest.approx(0.05)
    assert (q.kappa, q.gamma, q.texture) == (p.kappa, p.gamma, p.texture)
    assert preview.preview_params(p, 1.0) is p
    assert preview.preview_params(p.replace(denoise=0.04), 0.5).denoise == pytest.approx(0.02)
    assert preview.preview_params(p, 0.5).denoise == "auto"


def test_sync_region_matches_a_whole_downscale():
    rng = np.random.default_rng(0)
    full = rng.random((300, 400, 2), dtype=np.float32)
    small = preview.downscale(full, (150, 200)).copy()
    full[100:140, 50:90] = 0.25
    box = preview.sync_region(full, small, (100, 140, 50, 90))
    assert box == (50, 70, 25, 45)
    np.testing.assert_allclose(small, preview.downscale(full, (150, 200)), atol=1e-6)


@pytest.mark.parametrize("scale", [0.5, 0.25])
def test_preview_is_close_to_the_downscaled_full_render(scale):
    image = data.astronaut().astype(np.float32) / 255  # 512 x 512
    texture = generate_texture("hatching", 256)
    params = Params(neighborhood=9)
    full = Pipeline(0).run(Sources(image, texture), params)
    shape = (round(512 * scale),) * 2
    small = preview.downscale(image, shape)
    scaled = Pipeline(0).run(
        Sources(small, preview.scale_texture(texture, scale)),
        preview.preview_params(params, scale),
    )
    naive = Pipeline(0).run(Sources(small, texture), params)

    def error(result, layer):
        return np.abs(result[layer] - preview.downscale(np.asarray(full[layer]), shape)).mean()

    for layer in ("drawing", "outline_strength", "tone"):
        assert error(scaled, layer) < 0.5 * error(naive, layer), layer
    assert error(scaled, "drawing") < 0.035
