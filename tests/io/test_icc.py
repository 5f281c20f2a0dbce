"""The profiles we embed: valid ICC that LittleCMS reads as sRGB, and PNG tagging."""

import hashlib
import io
import struct

import cv2
import numpy as np
import pytest
from PIL import Image, ImageCms

from pencilstudio.io import icc
from pencilstudio.io.images import load_image


def littlecms(profile: bytes) -> ImageCms.ImageCmsProfile:
    return ImageCms.ImageCmsProfile(io.BytesIO(profile))


@pytest.mark.parametrize(
    ("profile", "space", "name"),
    [
        (icc.SRGB_PROFILE, "RGB ", "sRGB IEC61966-2.1"),
        (icc.GREY_PROFILE, "GRAY", "Grey, sRGB tone curve"),
    ],
)
def test_profiles_are_valid_icc_v2(profile, space, name):
    size, version, kind = struct.unpack_from(">I4xI4s", profile)
    assert size == len(profile) and version == 0x02100000 and kind == b"mntr"
    assert profile[36:40] == b"acsp"
    (count,) = struct.unpack_from(">I", profile, 128)
    for i in range(count):
        _, offset, length = struct.unpack_from(">4sII", profile, 132 + 12 * i)
        assert offset % 4 == 0 and offset + length <= size
    parsed = littlecms(profile).profile
    assert parsed.xcolor_space == space and parsed.version == 2.1
    assert ImageCms.getProfileDescription(littlecms(profile)).startswith(name)


def test_profiles_are_the_same_bytes_every_run():
    """Every PNG, JPEG and TIFF we write embeds one of them: no date of the run, no
    order that varies, or the same drawing would be other bytes each time. (Pinned:
    a change to a profile changes every file written, and must be meant.)"""
    digests = [hashlib.sha256(p).hexdigest()[:16] for p in (icc.SRGB_PROFILE, icc.GREY_PROFILE)]
    assert digests == ["fdcee35553e2f34f", "3af14cea68edbd33"]


def test_littlecms_finds_our_srgb_is_its_srgb():
    """Converting from our profile to LittleCMS's own sRGB changes no 8-bit value."""
    rgb = np.random.default_rng(0).integers(0, 256, (64, 64, 3), np.uint8)
    srgb = ImageCms.createProfile("sRGB")
    out = ImageCms.profileToProfile(Image.fromarray(rgb), io.BytesIO(icc.SRGB_PROFILE), srgb)
    assert np.array_equal(np.asarray(out), rgb)
    grey = np.arange(256, dtype=np.uint8).reshape(16, 16)
    out = ImageCms.profileToProfile(
        Image.fromarray(grey), io.BytesIO(icc.GREY_PROFILE), srgb, outputMode="RGB"
    )
    assert np.array_equal(np.asarray(out), np.repeat(grey[..., None], 3, axis=2))


@pytest.mark.parametrize(
    ("image", "profile"),
    [
        (np.random.default_rng(1).integers(0, 65536, (20, 30, 3), np.uint16), icc.SRGB_PROFILE),
        (np.random.default_rng(2).integers(0, 256, (20, 30), np.uint8), icc.GREY_PROFILE),
        (np.random.default_rng(3).integers(0, 256, (20, 30, 4), np.uint8), icc.SRGB_PROFILE),
    ],
)
def test_tagged_png_keeps_its_pixels_and_carries_the_profile(image, profile):
    ok, png = cv2.imencode(".png", image)
    tagged = icc.tag_png(png.tobytes())
    with Image.open(io.BytesIO(tagged)) as im:
        im.load()  # checks every chunk's CRC
        assert im.info["icc_profile"] == profile
    assert np.array_equal(
        cv2.imdecode(np.frombuffer(tagged, np.uint8), cv2.IMREAD_UNCHANGED), image
    )


def test_tag_png_refuses_other_data():
    with pytest.raises(ValueError, match="not a PNG"):
        icc.tag_png(b"GIF89a" + b"\0" * 40)


def test_our_tagged_files_read_as_srgb_unchanged(tmp_path):
    """load_image takes our sRGB and grey profiles as sRGB: no conversion, no rounding."""
    rgb = np.random.default_rng(4).integers(0, 65536, (20, 30, 3), np.uint16)
    grey = np.random.default_rng(5).integers(0, 65536, (20, 30), np.uint16)
    for name, pixels in (("rgb.png", rgb), ("grey.png", grey)):
        ok, png = cv2.imencode(".png", pixels)
        (tmp_path / name).write_bytes(icc.tag_png(png.tobytes()))
        (tmp_path / f"plain-{name}").write_bytes(png.tobytes())
        assert np.array_equal(load_image(tmp_path / name), load_image(tmp_path / f"plain-{name}"))
