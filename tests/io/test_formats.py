"""The input-format matrix: every kind of colour profile in every container, every
TIFF compression with every orientation, every sample type, alpha in every form;
read by the API (:func:`pencilstudio.load_image`, :func:`pencilstudio.render`) and
drawn by the command line, against what Pillow (LittleCMS) and tifffile make of
the same file."""

from __future__ import annotations

import io
import struct

import cv2
import numpy as np
import pytest
import tifffile
from PIL import Image, ImageCms, ImageOps

import pencilstudio
from pencilstudio import cli
from pencilstudio.io.images import load_image, quantize

from .conftest import SRGB, rgb_profile

#: the profile kinds of conftest.profile_kinds; "srgb*" are sRGB under other names
PROFILES = (
    "srgb",
    "srgb_littlecms",
    "srgb_lut",
    "linear_srgb",
    "esrgb",
    "adobe_rgb",
    "prophoto",
    "rec2020",
    "grey_srgb",
    "grey_gamma22",
    "grey_linear",
    "cmyk",
)
#: the containers each mode is written in
CONTAINERS = {
    "RGB": ("png8", "png16", "jpeg", "tiff8", "tiff16"),
    "L": ("png8", "png16", "jpeg", "tiff8", "tiff16"),
    "CMYK": ("jpeg", "tiff8", "tiff16"),
}
#: the same settings for every drawing: the tone and outline, no texture to wait for
DRAW = ["--texture", "none", "-q"]
NO_TEXTURE = pencilstudio.Params(texture="none")


def drawn(*paths) -> list[np.ndarray]:
    """The command line's 8-bit drawings of the files."""
    out = []
    for path in paths:
        target = path.with_name(path.name + ".png")
        assert cli.main(["render", str(path), "-o", str(target), *DRAW]) == 0
        out.append(np.asarray(Image.open(target)).astype(int))
    return out


def test_the_matrix_holds_every_profile_kind(profiles):
    assert tuple(profiles) == PROFILES


def pixels(mode: str, seed: int = 0) -> np.ndarray:
    """(24, 32, C) uint8: a ramp of every level and random colours."""
    channels = {"L": 1, "RGB": 3, "CMYK": 4}[mode]
    rng = np.random.default_rng(seed)
    a = rng.integers(0, 256, (24, 32, channels), dtype=np.uint8)
    a[:8] = np.linspace(0, 255, 32).astype(np.uint8)[None, :, None]
    return a


def pil_image(a: np.ndarray, mode: str) -> Image.Image:
    return Image.fromarray(a[..., 0] if mode == "L" else a, mode)


def write(path, a8: np.ndarray, mode: str, container: str, profile: bytes, helpers) -> None:
    """The 8-bit pixels (or them times 257) tagged with the profile."""
    if container == "png8":
        pil_image(a8, mode).save(path, icc_profile=profile)
    elif container == "png16":
        a16 = a8.astype(np.uint16) * 257
        png = cv2.imencode(".png", a16[..., 0] if mode == "L" else a16[..., ::-1])[1]
        chunk = b"profile\0\0" + __import__("zlib").compress(profile)
        path.write_bytes(helpers.with_png_chunk(png.tobytes(), b"iCCP", chunk))
    elif container == "jpeg":
        pil_image(a8, mode).save(path, quality=100, subsampling=0, icc_profile=profile)
    else:
        a = a8 if container == "tiff8" else a8.astype(np.uint16) * 257
        photometric = {"L": "minisblack", "RGB": "rgb", "CMYK": "separated"}[mode]
        tifffile.imwrite(
            path, a[..., 0] if mode == "L" else a, photometric=photometric, iccprofile=profile
        )


def stored(path, mode: str, container: str) -> np.ndarray:
    """The file's 8-bit values as Pillow or tifffile decodes them, unconverted."""
    if container == "png16":
        return np.round(load_raw16(path) / 257).astype(np.uint8)
    if container.startswith("tiff"):
        a = tifffile.imread(path)
        a = np.round(a / 257).astype(np.uint8) if a.dtype == np.uint16 else a
    else:
        a = np.asarray(Image.open(path))
    return a.reshape(*a.shape[:2], -1)


def load_raw16(path) -> np.ndarray:
    a = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    return a[..., None] if a.ndim == 2 else a[..., ::-1]


def grey_as_rgb(profile: bytes) -> bytes:
    """The RGB profile whose greys are the grey profile's: sRGB's primaries, its
    kTRC on each channel. (LittleCMS's 8-bit grey path takes the darkest levels
    of a linear curve in steps: 1/255 gives 6/255, not 12.7.)"""
    (count,) = struct.unpack_from(">I", profile, 128)
    for i in range(count):
        sig, offset, size = struct.unpack_from(">4sII", profile, 132 + 12 * i)
        if sig == b"kTRC":
            return rgb_profile("twin", SRGB, profile[offset : offset + size])
    raise ValueError("no kTRC")


def littlecms(a8: np.ndarray, mode: str, profile: bytes) -> np.ndarray:
    """What LittleCMS makes of the values in the profile: sRGB floats."""
    if mode == "L":
        a8 = np.repeat(a8.reshape(*a8.shape[:2], 1), 3, 2)
        mode, profile = "RGB", grey_as_rgb(profile)
    srgb = ImageCms.createProfile("sRGB")
    out = ImageCms.profileToProfile(
        pil_image(a8, mode), io.BytesIO(profile), srgb, outputMode="RGB"
    )
    return np.asarray(out).astype(np.float32) / 255


def srgb_kind(name: str) -> bool:
    return name in ("srgb", "srgb_littlecms", "srgb_lut", "grey_srgb")


def matrix_cases():
    for name in PROFILES:
        mode = "CMYK" if name == "cmyk" else "L" if name.startswith("grey") else "RGB"
        for container in CONTAINERS[mode]:
            yield name, mode, container


@pytest.mark.parametrize(("name", "mode", "container"), list(matrix_cases()))
def test_each_profile_in_each_container_reads_as_littlecms_converts_it(
    tmp_path, profiles, helpers, name, mode, container
):
    profile = profiles[name][1]
    a8 = pixels(mode)
    path = tmp_path / f"p.{container.rstrip('816')}"
    write(path, a8, mode, container, profile, helpers)
    raw = stored(path, mode, container)
    image = load_image(path)
    expected = littlecms(raw, mode, profile)
    assert image.shape == (24, 32, 3)
    # within LittleCMS's 8-bit rounding (and a JPEG decoder's)
    assert np.abs(image - expected).max() <= (3 if container == "jpeg" else 2) / 255
    plain = np.repeat(raw, 3, 2) if mode == "L" else raw
    if srgb_kind(name):  # the numbers as they are, to the bit
        tolerance = 0 if container != "jpeg" else 1
        if mode != "CMYK":
            assert np.abs(image - plain / np.float32(255)).max() <= tolerance / 255
    elif mode != "CMYK":  # a profile that is not sRGB changes the numbers
        assert np.abs(image - plain / np.float32(255)).max() > 4 / 255


@pytest.mark.parametrize("name", PROFILES)
def test_the_command_line_draws_a_tagged_photo_as_its_srgb_conversion(tmp_path, profiles, name):
    """The same drawing from the tagged TIFF as from an sRGB PNG of what LittleCMS
    converts it to (a linear-sRGB photo drew dark and over-saturated)."""
    mode, profile = profiles[name]
    a8 = pixels(mode, seed=1)
    tifffile.imwrite(
        tmp_path / "tagged.tif",
        a8[..., 0] if mode == "L" else a8,
        photometric={"L": "minisblack", "RGB": "rgb", "CMYK": "separated"}[mode],
        iccprofile=profile,
    )
    reference = np.round(littlecms(a8, mode, profile) * 255).astype(np.uint8)
    Image.fromarray(reference).save(tmp_path / "srgb.png")
    tagged, converted = drawn(tmp_path / "tagged.tif", tmp_path / "srgb.png")
    assert np.abs(tagged - converted).max() <= 3
    # and the API draws what the command line does
    api = pencilstudio.render(load_image(tmp_path / "tagged.tif"), NO_TEXTURE)
    assert np.array_equal(quantize(api.drawing, 8), tagged)


# ---------------------------------------------------------------------------
# TIFF: every compression, every orientation

#: (writer, compression): Pillow's libtiff and tifffile
COMPRESSIONS = [
    ("pillow", None),
    ("pillow", "tiff_lzw"),
    ("pillow", "jpeg"),
    ("pillow", "packbits"),
    ("pillow", "tiff_adobe_deflate"),
    ("tifffile", None),
    ("tifffile", "zlib"),
    ("tifffile", "lzma"),
]


def write_tiff(path, a: np.ndarray, writer: str, compression: str | None, orientation: int):
    if writer == "pillow":
        options = {"tiffinfo": {274: orientation}}
        if compression:
            options["compression"] = compression
        Image.fromarray(a).save(path, **options)
    else:
        tifffile.imwrite(
            path, a, compression=compression, extratags=[(274, 3, 1, orientation, True)]
        )


@pytest.mark.parametrize("orientation", range(1, 9))
@pytest.mark.parametrize(("writer", "compression"), COMPRESSIONS, ids=str)
def test_each_tiff_compression_is_turned_once_as_pillow_turns_it(
    tmp_path, writer, compression, orientation
):
    """LZW and JPEG TIFFs were turned twice: OpenCV's decoder turns them itself."""
    a = pixels("RGB", seed=2)
    write_tiff(tmp_path / "o.tif", a, writer, compression, orientation)
    expected = np.asarray(ImageOps.exif_transpose(Image.open(tmp_path / "o.tif")))
    image = load_image(tmp_path / "o.tif")
    assert image.shape[:2] == expected.shape[:2]
    tolerance = 4 if compression == "jpeg" else 0  # (two JPEG decoders)
    assert np.abs(image - expected / np.float32(255)).max() <= tolerance / 255


@pytest.mark.parametrize("orientation", range(1, 9))
@pytest.mark.parametrize("kind", ["lzw-grey16", "zlib-rgb16", "lzw-rgba8"])
def test_16_bit_and_alpha_tiffs_are_turned_once(tmp_path, kind, orientation):
    rng = np.random.default_rng(orientation)
    path = tmp_path / "o.tif"
    if kind == "lzw-grey16":
        a = rng.integers(0, 65536, (24, 32), dtype=np.uint16)
        Image.fromarray(a).save(path, compression="tiff_lzw", tiffinfo={274: orientation})
        expected = np.asarray(ImageOps.exif_transpose(Image.open(path))) / 65535
        expected = np.repeat(expected[..., None], 3, 2)
    elif kind == "zlib-rgb16":
        a = rng.integers(0, 65536, (24, 32, 3), dtype=np.uint16)
        write_tiff(path, a, "tifffile", "zlib", orientation)
        expected = orient(tifffile.imread(path), orientation) / 65535  # (Pillow: no 16-bit RGB)
    else:
        a = rng.integers(0, 256, (24, 32, 4), dtype=np.uint8)
        Image.fromarray(a, "RGBA").save(path, compression="tiff_lzw", tiffinfo={274: orientation})
        upright = np.asarray(ImageOps.exif_transpose(Image.open(path))) / 255
        expected = upright[..., :3] * upright[..., 3:] + 1 - upright[..., 3:]
    assert np.abs(load_image(path) - expected).max() <= 1e-4 + (kind == "lzw-rgba8") / 255


def orient(a: np.ndarray, orientation: int) -> np.ndarray:
    """EXIF orientations by numpy: how the stored rows are to be shown."""
    return {
        1: lambda x: x,
        2: lambda x: x[:, ::-1],
        3: lambda x: x[::-1, ::-1],
        4: lambda x: x[::-1],
        5: lambda x: x.swapaxes(0, 1),
        6: lambda x: x.swapaxes(0, 1)[:, ::-1],
        7: lambda x: x.swapaxes(0, 1)[::-1, ::-1],
        8: lambda x: x.swapaxes(0, 1)[::-1],
    }[orientation](a)


@pytest.mark.parametrize(("writer", "compression"), COMPRESSIONS, ids=str)
def test_the_command_line_draws_a_turned_tiff_upright(tmp_path, writer, compression):
    a = pixels("RGB", seed=3)
    write_tiff(tmp_path / "o.tif", a, writer, compression, 6)
    upright = np.asarray(ImageOps.exif_transpose(Image.open(tmp_path / "o.tif")))
    Image.fromarray(upright).save(tmp_path / "upright.png")
    turned, reference = drawn(tmp_path / "o.tif", tmp_path / "upright.png")
    assert turned.shape == (32, 24, 3)
    assert np.abs(turned - reference).max() <= (6 if compression == "jpeg" else 0)


# ---------------------------------------------------------------------------
# sample types

DTYPES = ["uint8", "uint16", "uint32", "int8", "int16", "int32", "float16", "float32", "float64"]


def intensities(shape, seed=4) -> np.ndarray:
    return np.random.default_rng(seed).random(shape)


def as_type(x: np.ndarray, dtype: str) -> np.ndarray:
    dtype = np.dtype(dtype)
    if dtype.kind == "f":
        return x.astype(dtype)
    return np.round(x * np.iinfo(dtype).max).astype(dtype)


def fraction(a: np.ndarray) -> np.ndarray:
    """The documented reading: integers as a fraction of their type's largest value."""
    if a.dtype.kind == "f":
        return np.clip(a.astype(np.float64), 0, 1)
    return np.clip(a / np.iinfo(a.dtype).max, 0, 1)


@pytest.mark.parametrize("channels", [1, 3])
@pytest.mark.parametrize("compression", [None, "zlib"])
@pytest.mark.parametrize("dtype", DTYPES)
def test_each_sample_type_reads_as_a_fraction_of_its_range(tmp_path, dtype, compression, channels):
    """uint32 and int16 TIFFs were misread (136 and 41 levels off on average), float16
    and float64 ones refused with a traceback."""
    shape = (20, 30) if channels == 1 else (20, 30, 3)
    photometric = "minisblack" if channels == 1 else "rgb"
    tifffile.imwrite(
        tmp_path / "s.tif",
        as_type(intensities(shape), dtype),
        compression=compression,
        photometric=photometric,
    )
    expected = fraction(tifffile.imread(tmp_path / "s.tif"))
    expected = np.repeat(expected[..., None], 3, 2) if channels == 1 else expected
    assert np.abs(load_image(tmp_path / "s.tif") - expected).max() < 1e-3


@pytest.mark.parametrize(("mode", "dtype"), [("I;16", "uint16"), ("I", "int32"), ("F", "float32")])
def test_lzw_integer_and_float_tiffs(tmp_path, mode, dtype):
    """LZW-compressed 16 and 32-bit samples (written by Pillow's libtiff)."""
    a = as_type(intensities((20, 30)), dtype)
    Image.fromarray(a).save(tmp_path / "s.tif", compression="tiff_lzw")
    expected = np.repeat(fraction(a)[..., None], 3, 2)
    assert np.abs(load_image(tmp_path / "s.tif") - expected).max() < 1e-3


@pytest.mark.parametrize("dtype", ["int16", "uint32", "float64"])
def test_the_command_line_draws_each_sample_type(tmp_path, dtype):
    x = intensities((24, 32, 3), seed=5)
    tifffile.imwrite(tmp_path / "s.tif", as_type(x, dtype), photometric="rgb")
    Image.fromarray(np.round(fraction(as_type(x, dtype)) * 255).astype(np.uint8)).save(
        tmp_path / "eight.png"
    )
    a, b = drawn(tmp_path / "s.tif", tmp_path / "eight.png")
    assert np.abs(a - b).max() <= 3  # (the 8-bit copy rounds)


# ---------------------------------------------------------------------------
# alpha


def white_paper(rgba: np.ndarray) -> np.ndarray:
    """Straight alpha over white, in floats: the reference of every alpha form."""
    rgba = rgba.astype(np.float64) / np.iinfo(rgba.dtype).max
    colour, alpha = rgba[..., :-1], rgba[..., -1:]
    colour = colour * alpha + 1 - alpha
    return np.repeat(colour, 3, 2) if colour.shape[2] == 1 else colour


def alpha_file(tmp_path, form: str):
    """A file with transparency in ``form``, and its pixels with alpha as Pillow
    (or tifffile, for 16 bits) reads them."""
    rng = np.random.default_rng(6)
    rgba = rng.integers(0, 256, (24, 32, 4), dtype=np.uint8)
    rgba[:6, :, 3] = 0
    rgba[6:12, :, 3] = 255
    path = tmp_path / {
        "webp": "a.webp",
        "tiff-rgba": "a.tif",
        "tiff-premultiplied": "a.tif",
        "tiff-la16": "a.tif",
    }.get(form, "a.png")
    if form == "rgba8":
        Image.fromarray(rgba, "RGBA").save(path)
    elif form == "la8":
        Image.fromarray(rgba[..., [0, 3]], "LA").save(path)
    elif form == "palette":
        Image.fromarray(rgba, "RGBA").quantize(64, method=Image.Quantize.FASTOCTREE).save(path)
    elif form == "grey-key":
        Image.fromarray(rgba[..., 0]).save(path, transparency=int(rgba[0, 0, 0]))
    elif form == "rgb-key":
        key = tuple(int(v) for v in rgba[0, 0, :3])
        Image.fromarray(rgba[..., :3]).save(path, transparency=key)
    elif form == "webp":
        Image.fromarray(rgba, "RGBA").save(path, lossless=True)
    elif form == "rgba16":
        rgba16 = rng.integers(0, 65536, (24, 32, 4), dtype=np.uint16)
        cv2.imwrite(str(path), rgba16[..., [2, 1, 0, 3]])
        return path, rgba16
    elif form in ("tiff-rgba", "tiff-premultiplied", "tiff-la16"):
        if form == "tiff-la16":
            la = rng.integers(0, 65536, (24, 32, 2), dtype=np.uint16)
            tifffile.imwrite(path, la, photometric="minisblack", extrasamples=["unassalpha"])
            return path, la
        extra = "unassalpha" if form == "tiff-rgba" else "assocalpha"
        stored = rgba.copy()
        if form == "tiff-premultiplied":  # colour times alpha, as a premultiplied file holds it
            stored[..., :3] = np.round(rgba[..., :3] * (rgba[..., 3:] / 255)).astype(np.uint8)
        tifffile.imwrite(path, stored, photometric="rgb", extrasamples=[extra])
        if form == "tiff-premultiplied":
            return path, None
        return path, rgba
    grey = form in ("la8", "grey-key")
    return path, np.asarray(Image.open(path).convert("LA" if grey else "RGBA"))


ALPHA_FORMS = [
    "rgba8",
    "rgba16",
    "la8",
    "palette",
    "grey-key",
    "rgb-key",
    "webp",
    "tiff-rgba",
    "tiff-premultiplied",
    "tiff-la16",
]


@pytest.mark.parametrize("form", ALPHA_FORMS)
def test_every_form_of_alpha_is_drawn_on_white_paper_by_the_api_and_the_command_line(
    tmp_path, form
):
    """pencilstudio.render(rgba) dropped alpha where the command line composited over
    white (0.81 against 1.0 in transparent areas): one rule for both."""
    path, with_alpha = alpha_file(tmp_path, form)
    image = load_image(path)
    if with_alpha is not None:
        assert np.abs(image - white_paper(with_alpha)).max() <= 1e-5
        # the API takes the array with its alpha, and draws it on the same paper
        array = pencilstudio.render(with_alpha, NO_TEXTURE).drawing
    else:  # premultiplied: the paper shows through what the colour leaves
        stored = tifffile.imread(path).astype(np.float64) / 255
        assert np.abs(image - (stored[..., :3] + 1 - stored[..., 3:])).max() <= 1e-5
        array = pencilstudio.render(image, NO_TEXTURE).drawing
    if with_alpha is not None:  # the transparent pixels are paper
        assert (image[with_alpha[..., -1] == 0] == 1.0).all()
    out = tmp_path / "drawn.png"
    assert cli.main(["render", str(path), "-o", str(out), "--bit-depth", "16", *DRAW]) == 0
    drawn = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)[..., ::-1]
    assert np.array_equal(drawn, quantize(array, 16))
