import os

import numpy as np
import pytest
from PIL import Image

from pencilstudio.core.texture import TEXTURE_FLOOR, TEXTURE_KINDS
from pencilstudio.errors import PencilError
from pencilstudio.io.textures import bundled_textures, load_texture


def test_every_kind_is_bundled():
    bundled = bundled_textures()
    assert set(TEXTURE_KINDS) <= set(bundled)
    assert all(path.is_file() and path.suffix == ".png" for path in bundled.values())


@pytest.mark.parametrize("spec", ["none", "None", "NONE", " none "])
def test_none_means_no_texture(spec):
    assert load_texture(spec) is None


@pytest.mark.parametrize("kind", TEXTURE_KINDS)
def test_bundled_name_loads_the_png(kind):
    tex = load_texture(kind)
    assert tex.dtype == np.float32 and tex.shape == (512, 512)
    with Image.open(bundled_textures()[kind]) as image:
        expected = np.maximum(np.asarray(image, np.float32) / 255.0, TEXTURE_FLOOR)
    np.testing.assert_allclose(tex, expected, atol=1e-6)
    assert load_texture(kind.upper()) is tex  # case-insensitive, and cached


def test_loaded_texture_is_read_only():
    tex = load_texture("grain")
    with pytest.raises(ValueError, match="read-only"):
        tex[0, 0] = 0.5


def test_grey_file_is_loaded_and_clamped(tmp_path):
    pixels = np.tile(np.arange(0, 256, 17, dtype=np.uint8), (8, 1))
    path = tmp_path / "paper.png"
    Image.fromarray(pixels).save(path)
    tex = load_texture(str(path))
    assert tex.shape == pixels.shape and tex.dtype == np.float32
    assert tex.min() == pytest.approx(TEXTURE_FLOOR)  # black clamped so ln H is finite
    np.testing.assert_allclose(tex[:, 1:], pixels[:, 1:] / 255.0, atol=1e-6)
    assert load_texture(path) is tex  # a Path works too


def test_colour_file_becomes_luma(tmp_path):
    rgb = np.zeros((4, 6, 3), np.uint8)
    rgb[..., 0], rgb[..., 1], rgb[..., 2] = 200, 100, 50
    path = tmp_path / "colour.png"
    Image.fromarray(rgb).save(path)
    tex = load_texture(str(path))
    assert tex.shape == (4, 6)
    np.testing.assert_allclose(tex, (0.299 * 200 + 0.587 * 100 + 0.114 * 50) / 255, atol=2e-3)


def test_edited_file_is_read_again(tmp_path):
    path = tmp_path / "mine.png"
    Image.fromarray(np.full((4, 4), 100, np.uint8)).save(path)
    first = load_texture(str(path))
    Image.fromarray(np.full((4, 4), 200, np.uint8)).save(path)
    stat = path.stat()
    os.utime(path, ns=(stat.st_atime_ns, stat.st_mtime_ns + 1_000_000_000))
    second = load_texture(str(path))
    assert first[0, 0] == pytest.approx(100 / 255) and second[0, 0] == pytest.approx(200 / 255)


def test_unknown_name_lists_the_bundled_textures():
    with pytest.raises(PencilError, match="'charcoal'") as caught:
        load_texture("charcoal")
    for kind in TEXTURE_KINDS:
        assert kind in str(caught.value)
    assert "\n" not in str(caught.value)


def test_empty_spec_is_refused():
    with pytest.raises(PencilError, match="neither a bundled texture"):
        load_texture("  ")


def test_folder_is_refused(tmp_path):
    with pytest.raises(PencilError, match="folder"):
        load_texture(str(tmp_path))


def test_unreadable_file_is_refused(tmp_path):
    path = tmp_path / "broken.png"
    path.write_bytes(b"this is not a PNG")
    with pytest.raises(PencilError, match="broken.png"):
        load_texture(str(path))
