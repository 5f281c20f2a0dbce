"""The bundled textures' generator, ``resources/textures/generate.py`` (the
``generate_texture`` and ``generator`` fixtures of ``tests/conftest.py``)."""

import numpy as np
import pytest
from PIL import Image

from pencilstudio.core import texture
from pencilstudio.core.texture import TEXTURE_KINDS, tile_angle
from pencilstudio.io.textures import bundled_textures


@pytest.fixture(scope="module")
def bundled(generate_texture):
    return {kind: generate_texture(kind) for kind in TEXTURE_KINDS}


@pytest.mark.parametrize("kind", TEXTURE_KINDS)
def test_generated_texture_is_a_positive_light_float32_tile(bundled, kind):
    tex = bundled[kind]
    assert tex.shape == (512, 512) and tex.dtype == np.float32
    assert tex.min() > 0 and tex.max() <= texture.PAPER + 1e-6  # ln H < 0 everywhere
    assert 0.7 <= tex.mean() <= 0.88
    assert tex.std() > 0.02  # strokes, not a flat grey


@pytest.mark.parametrize("kind", TEXTURE_KINDS)
def test_generated_texture_is_deterministic(kind, generate_texture):
    assert np.array_equal(generate_texture(kind, 128), generate_texture(kind, 128))
    assert not np.array_equal(generate_texture(kind, 128), generate_texture(kind, 128, seed=1))


def test_kinds_differ(bundled):
    tiles = list(bundled.values())
    for i, a in enumerate(tiles):
        for b in tiles[i + 1 :]:
            assert np.abs(a - b).mean() > 0.02


def seam_and_interior(tex, axis):
    """Mean jump across the wrap-around seam, and the largest mean jump between
    neighbouring columns (axis=1) or rows (axis=0) inside the texture."""
    t = tex.astype(np.float64)
    steps = np.abs(np.diff(t, axis=axis)).mean(axis=1 - axis)
    seam = np.abs(np.take(t, 0, axis=axis) - np.take(t, -1, axis=axis)).mean()
    return seam, steps.max()


@pytest.mark.parametrize("kind", TEXTURE_KINDS)
@pytest.mark.parametrize("axis", [0, 1])
def test_generated_texture_is_seamless(kind, axis, generate_texture):
    tex = generate_texture(kind, 256)
    seam, interior = seam_and_interior(tex, axis)
    assert seam <= interior
    # The check does see a seam: the same texture cut off-period has one.
    seam, interior = seam_and_interior(tex[:200, :200], axis)
    assert seam > interior


def diagonal_steps(tex):
    """Mean change one step along "/" (up and right) and along "\\"."""
    t = tex.astype(np.float64)
    rising = np.abs(t - np.roll(t, (1, -1), axis=(0, 1))).mean()
    falling = np.abs(t - np.roll(t, (1, 1), axis=(0, 1))).mean()
    return rising, falling


def test_hatching_strokes_rise_to_the_right(bundled):
    rising, falling = diagonal_steps(bundled["hatching"])
    assert rising < 0.4 * falling  # as a right hand hatches
    assert tile_angle(np.log(bundled["hatching"])) == pytest.approx(45, abs=2)


def test_crosshatch_has_two_directions_the_first_stronger(bundled):
    rising, falling = diagonal_steps(bundled["crosshatch"])
    assert 0.6 < rising / falling < 1.0
    assert tile_angle(np.log(bundled["crosshatch"])) == pytest.approx(45, abs=3)


@pytest.mark.parametrize(
    ("kind", "size", "message"),
    [("charcoal", 64, "unknown texture kind"), ("grain", 8, "size"), ("grain", 20.5, "size")],
)
def test_generate_texture_rejects_bad_arguments(kind, size, message, generate_texture):
    with pytest.raises(ValueError, match=message):
        generate_texture(kind, size)


@pytest.mark.parametrize("kind", TEXTURE_KINDS)
def test_shipped_png_is_the_generator_output_in_8_bits(kind, generate_texture):
    with Image.open(bundled_textures()[kind]) as image:
        assert image.mode == "L" and image.size == (512, 512)
        shipped = np.asarray(image)
    expected = np.round(generate_texture(kind) * 255.0).astype(np.uint8)
    assert np.array_equal(shipped, expected)


def test_generator_script_reproduces_the_files(tmp_path, generator):
    for kind in TEXTURE_KINDS:
        written = generator.write(kind, tmp_path)
        assert written.read_bytes() == bundled_textures()[kind].read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(f"{k}.png" for k in TEXTURE_KINDS)
