import os
import threading

import cv2
import numpy as np
import pytest
from PIL import Image

from pencilstudio.core.texture import TEXTURE_FLOOR, TEXTURE_KINDS
from pencilstudio.errors import PencilError
from pencilstudio.io import textures
from pencilstudio.io.images import load_image, load_resource
from pencilstudio.io.textures import TileCache, bundled_textures, load_texture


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


@pytest.mark.parametrize("kind", TEXTURE_KINDS)
def test_a_bundled_texture_reads_as_any_image_file_does(kind):
    """OpenCV alone decodes the PNGs we ship to load_image's floats (were one
    tagged with a profile, or 16-bit, this would fail)."""
    path = bundled_textures()[kind]
    fast, full = load_resource(path), load_image(path)
    assert fast.dtype == full.dtype == np.float32
    assert np.array_equal(fast, full)


@pytest.mark.parametrize("kind", TEXTURE_KINDS)
def test_a_bundled_textures_levels_are_its_image_made_grey(kind):
    """Looked up by its 8-bit levels, a bundled tile has the bits of its image made
    grey (three channels of floats and back, as a user's texture file is read)."""
    path = bundled_textures()[kind]
    looked_up = textures._read.__wrapped__(str(path), 0, 0, True)
    made = textures._tile_values(load_resource(path))
    assert looked_up.dtype == np.float32 and not looked_up.flags.writeable
    assert np.array_equal(looked_up.view(np.uint32), made.view(np.uint32))


@pytest.mark.parametrize("width", [64, 320, 1024, 100, 7])
def test_a_grey_png_of_any_width_reads_as_its_image_made_grey(tmp_path, width):
    """Rows of whole vectors are looked up; others (OpenCV rounds a row's last few
    pixels otherwise) are made grey as any image is."""
    levels = np.random.default_rng(width).integers(0, 256, (37, width), np.uint8)
    cv2.imwrite(str(tmp_path / "t.png"), levels)
    looked_up = textures._read.__wrapped__(str(tmp_path / "t.png"), 0, 0, True)
    made = textures._tile_values(load_resource(tmp_path / "t.png"))
    assert np.array_equal(looked_up.view(np.uint32), made.view(np.uint32))
    assert (textures._bundled(str(tmp_path / "t.png")) is None) == bool(width % 64)


@pytest.mark.parametrize("depth", [16, "rgba"])
def test_a_resource_that_is_not_a_plain_png_is_read_as_any_image(tmp_path, depth):
    rng = np.random.default_rng(3)
    if depth == 16:
        pixels = rng.integers(0, 65535, (6, 5), np.uint16)
        Image.fromarray(pixels).save(tmp_path / "t.png")
    else:
        Image.fromarray(rng.integers(0, 255, (6, 5, 4), np.uint8)).save(tmp_path / "t.png")
    assert np.array_equal(load_resource(tmp_path / "t.png"), load_image(tmp_path / "t.png"))


# ------------------------------------------------------------------ prepared tiles kept on disk


def test_the_tile_cache_gives_back_what_it_was_given(tmp_path):
    cache = TileCache(tmp_path / "tiles")
    assert cache.get("a" * 32) is None  # no folder yet
    cache.put("a" * 32, b"tile bytes")
    assert cache.get("a" * 32) == b"tile bytes"
    assert cache.get("b" * 32) is None
    assert [p.name for p in (tmp_path / "tiles").iterdir()] == ["a" * 32 + ".tile"]


def test_the_tile_cache_is_in_the_users_cache_folder(cache_dir):
    TileCache().put("k", b"x")
    assert (cache_dir / "tiles" / "k.tile").is_file()


@pytest.mark.parametrize(
    "damage",
    [
        lambda b: b[:-1],
        lambda b: b[:3],
        lambda b: b"",
        lambda b: b[:5] + bytes([b[5] ^ 1]) + b[6:],
        lambda b: b + b"!",
    ],
    ids=["short", "cut", "empty", "one-bit", "long"],
)
def test_a_damaged_cache_file_reads_as_missing(tmp_path, damage):
    cache = TileCache(tmp_path)
    cache.put("key", b"0123456789" * 10)
    path = tmp_path / "key.tile"
    path.write_bytes(damage(path.read_bytes()))
    assert cache.get("key") is None
    cache.put("key", b"0123456789" * 10)  # made again
    assert cache.get("key") == b"0123456789" * 10


def test_a_cache_file_under_another_name_reads_as_missing(tmp_path):
    cache = TileCache(tmp_path)
    cache.put("one", b"the tile of one")
    os.replace(tmp_path / "one.tile", tmp_path / "two.tile")
    assert cache.get("two") is None


def test_a_cache_folder_that_cannot_be_written_costs_nothing_but_the_tile(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_bytes(b"")
    cache = TileCache(blocker / "tiles")  # a file where the folder would be
    cache.put("key", b"data")
    assert cache.get("key") is None
    (tmp_path / "tiles" / "key.tile").mkdir(parents=True)  # a folder where the file would be
    cache = TileCache(tmp_path / "tiles")
    cache.put("key", b"data")
    assert cache.get("key") is None
    assert [p.name for p in (tmp_path / "tiles").iterdir()] == ["key.tile"]  # no temporary left


def test_the_cache_keeps_the_most_recently_used_tiles(tmp_path, monkeypatch):
    monkeypatch.setattr(textures, "CACHED_TILES", 3)
    cache = TileCache(tmp_path)
    for i, key in enumerate("abcd"):
        cache.put(key, key.encode())
        os.utime(tmp_path / f"{key}.tile", (1000 + i, 1000 + i))
    cache.put("e", b"e")  # over the limit: the two used longest ago go
    assert sorted(p.stem for p in tmp_path.glob("*.tile")) == ["c", "d", "e"]
    os.utime(tmp_path / "c.tile", (1000, 1000))
    assert cache.get("c") == b"c"  # reading it makes it recent
    cache.put("f", b"f")
    assert sorted(p.stem for p in tmp_path.glob("*.tile")) == ["c", "e", "f"]


def test_the_cache_keeps_to_its_bytes(tmp_path, monkeypatch):
    monkeypatch.setattr(textures, "CACHED_BYTES", 2500)
    cache = TileCache(tmp_path)
    for i, key in enumerate("abc"):
        cache.put(key, bytes(1000))  # (and a digest of 16)
        os.utime(tmp_path / f"{key}.tile", (1000 + i, 1000 + i))
    cache.put("d", bytes(3000))  # alone over the limit: nothing else fits beside it
    assert [p.stem for p in tmp_path.glob("*.tile")] == []
    cache.put("e", bytes(1000))
    assert [p.stem for p in tmp_path.glob("*.tile")] == ["e"]


def test_the_cache_removes_what_killed_writes_left_long_ago(tmp_path):
    old, new = tmp_path / ".k.0000.tmp", tmp_path / ".k.1111.tmp"
    old.write_bytes(b"half")
    new.write_bytes(b"half")
    os.utime(old, (1000, 1000))
    TileCache(tmp_path).put("k", b"whole")
    assert not old.exists() and new.exists()  # (that one may be another process's write)


def test_processes_sharing_the_cache_read_whole_tiles_or_none(tmp_path):
    """Writers of the same tile (render --jobs workers) replace it whole: a reader
    never sees part of one."""
    data = bytes(range(256)) * 4096  # 1 MB
    seen, errors = [], []

    def work(n):
        cache = TileCache(tmp_path)
        try:
            for _ in range(15):
                cache.put("shared", data)
                seen.append(cache.get("shared"))
        except Exception as e:
            errors.append(e)

    threads = [threading.Thread(target=work, args=(n,)) for n in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert not errors
    assert len(seen) == 60 and all(got == data for got in seen)
    assert [p.name for p in tmp_path.iterdir()] == ["shared.tile"]
