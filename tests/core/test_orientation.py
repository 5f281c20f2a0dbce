import cv2
import numpy as np
import pytest

from pencilstudio.core import orientation
from pencilstudio.core.grid import resample, texture_grid


def stroke_field(lightness, **settings):
    """The stroke field of a whole picture's lightness (area-averaged onto its grid)."""
    return orientation.stroke_field(resample(lightness, texture_grid(lightness.shape)), **settings)


def rings(shape=(512, 768), period=24.0):
    """Concentric rings about the centre: the isophotes are circles."""
    yy, xx = np.mgrid[: shape[0], : shape[1]].astype(np.float32)
    r = np.hypot(yy - shape[0] / 2, xx - shape[1] / 2)
    return (0.5 + 0.3 * np.cos(2 * np.pi * r / period)).astype(np.float32)


def angular_distance(a, b):
    d = np.abs(np.mod(a - b, 180.0))
    return np.minimum(d, 180.0 - d)


def test_the_field_lies_on_the_texture_grid():
    for shape in [(2829, 4243), (300, 450), (1, 30)]:
        photo = np.zeros(shape, np.float32)
        field = stroke_field(photo, texture_direction="follow", texture_angle=45)
        assert field.angle.shape == field.calm.shape == texture_grid(shape)
        assert field.angle.dtype == field.calm.dtype == np.float32


@pytest.mark.parametrize("direction", ["follow", "fixed"])
def test_a_flat_photo_keeps_the_calm_direction(direction):
    field = stroke_field(
        np.full((400, 600), 0.4, np.float32), texture_direction=direction, texture_angle=30.0
    )
    np.testing.assert_allclose(field.angle, 30.0, atol=1e-3)
    assert field.base == 30.0
    assert field.calm.max() == 0.0  # nothing stands out as calm on a flat picture


def test_strokes_run_along_the_rings():
    field = stroke_field(rings(), texture_direction="follow", texture_angle=45.0)
    h, w = field.angle.shape
    # right of the centre the rings run up and down, above it across
    assert angular_distance(field.angle[h // 2, int(w * 0.8)], 90.0) < 10
    assert angular_distance(field.angle[int(h * 0.15), w // 2], 0.0) < 10
    # up and to the right the tangent falls to the right: -45 degrees
    assert angular_distance(field.angle[int(h * 0.25), int(w * 0.68)], 135.0) < 15


def test_fixed_ignores_the_photo():
    field = stroke_field(rings(), texture_direction="fixed", texture_angle=100.0)
    np.testing.assert_allclose(field.angle, 100.0)


def test_the_angle_wraps_at_180_degrees():
    field = stroke_field(rings(), texture_direction="follow", texture_angle=190.0)
    assert field.base == pytest.approx(10.0)
    assert field.angle.min() >= 0.0 and field.angle.max() < 180.0


def test_a_blurred_background_behind_a_sharp_subject_is_calm():
    rng = np.random.default_rng(0)
    photo = 0.3 + 0.004 * rng.standard_normal((400, 600)).astype(np.float32)  # sensor noise
    subject = 0.3 + 0.2 * rng.standard_normal((400, 300)).astype(np.float32)
    photo[:, :300] = cv2.GaussianBlur(subject, (0, 0), 1.0)
    field = stroke_field(photo, texture_direction="follow", texture_angle=45.0)
    h, w = field.calm.shape
    assert field.calm[:, : w // 3].max() < 0.05
    assert field.calm[:, int(w * 0.7) :].min() > 0.7  # (the photo its own grid: its noise)
    # and the calm background's strokes keep the calm direction
    background = field.angle[:, int(w * 0.75) :]
    assert angular_distance(background, 45.0).max() < 5


def test_noise_all_over_is_not_calm():
    rng = np.random.default_rng(1)
    photo = np.clip(0.5 + 0.05 * rng.standard_normal((300, 450)), 0, 1).astype(np.float32)
    field = stroke_field(photo, texture_direction="follow", texture_angle=45.0)
    assert field.calm.max() < 0.05


def test_rejects_colour():
    with pytest.raises(ValueError, match="2-D"):
        stroke_field(np.zeros((8, 8, 3), np.float32), texture_direction="follow", texture_angle=0)


def test_a_lattice_tower_does_not_turn_the_sky_around_it():
    """A grainy dusk sky (too grainy to count as calm) between two lattice towers:
    strokes run up the towers, but the sky a few tower widths away keeps the calm
    direction (the towers' direction spread 40 degrees into it before)."""
    h, w = 600, 900
    sky = np.linspace(0.2, 0.5, h, dtype=np.float32)[:, None].repeat(w, axis=1)
    yy, xx = np.mgrid[:h, :w]
    for x in (250, 650):
        band = (np.abs(xx - x) < 30) & (yy > 80)
        bars = (
            ((xx - x + yy) % 40 < 4) | ((x - xx + yy) % 40 < 4) | (np.abs(np.abs(xx - x) - 28) < 3)
        )
        sky[band & bars] = 0.05
    sky += 0.03 * np.random.default_rng(0).standard_normal((h, w)).astype(np.float32)
    field = stroke_field(sky, texture_direction="follow", texture_angle=45.0)
    gh, gw = field.angle.shape
    assert angular_distance(field.angle[gh // 2, round(250 * gw / w)], 90.0) < 10
    between = field.angle[gh // 3 :, round(330 * gw / w) : round(570 * gw / w)]
    assert np.median(field.calm[gh // 3 :, round(330 * gw / w) : round(570 * gw / w)]) < 0.2
    assert angular_distance(between, 45.0).max() < 10
