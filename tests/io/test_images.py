"""pencilstudio.io.images: every readable kind of file in, PNG/JPEG/TIFF out, refusals."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import zlib
from pathlib import Path

import cv2
import numpy as np
import pytest
import tifffile
from PIL import Image, ImageCms, ImageOps

from pencilstudio.errors import PencilError, TooLarge
from pencilstudio.io import images
from pencilstudio.io.images import (
    decode_image,
    load_image,
    load_labels,
    load_mask,
    load_photo,
    save_image,
)

# linear RGB -> XYZ (D65) of Adobe RGB (1998) and sRGB, for expectations computed
# without LittleCMS
ADOBE_TO_XYZ = np.array(
    [
        [0.5767309, 0.1855540, 0.1881852],
        [0.2973769, 0.6273491, 0.0752741],
        [0.0270343, 0.0706872, 0.9911085],
    ]
)
SRGB_TO_XYZ = np.array(
    [
        [0.4124564, 0.3575761, 0.1804375],
        [0.2126729, 0.7151522, 0.0721750],
        [0.0193339, 0.1191920, 0.9503041],
    ]
)


def srgb_encode(linear):
    x = np.clip(linear, 0, 1)
    return np.where(x > 0.0031308, 1.055 * x ** (1 / 2.4) - 0.055, 12.92 * x)


def adobe_to_srgb(rgb):
    """Adobe RGB code values in [0, 1] -> sRGB, the textbook way."""
    linear = np.asarray(rgb, np.float64) ** (563 / 256)
    return srgb_encode(linear @ (np.linalg.inv(SRGB_TO_XYZ) @ ADOBE_TO_XYZ).T)


def pil_save(path, array_or_image, **kwargs):
    im = (
        array_or_image
        if isinstance(array_or_image, Image.Image)
        else Image.fromarray(array_or_image)
    )
    im.save(path, **kwargs)
    return path


def as_float(a):
    return a.astype(np.float32) / np.float32(np.iinfo(a.dtype).max)


# ---------------------------------------------------------------------------
# formats and bit depths


@pytest.mark.parametrize(
    ("name", "kwargs", "tolerance"),
    [
        ("p.png", {}, 0),
        ("p.bmp", {}, 0),
        ("p.tif", {}, 0),
        ("p.webp", {"lossless": True}, 0),
        ("p.jpg", {"quality": 98}, 0.01),
    ],
)
def test_8bit_rgb_formats(tmp_path, photo, name, kwargs, tolerance):
    img = load_image(pil_save(tmp_path / name, photo, **kwargs))
    assert img.dtype == np.float32 and img.shape == (48, 64, 3) and img.flags.c_contiguous
    assert np.abs(img - as_float(photo)).mean() <= tolerance


def test_jpeg_matches_pillow_decoder(tmp_path, photo):
    """OpenCV's fast JPEG path gives Pillow's pixels (the same libjpeg-turbo)."""
    path = pil_save(tmp_path / "p.jpg", photo, quality=90)
    reference = as_float(np.asarray(Image.open(path).convert("RGB")))
    assert np.abs(load_image(path) - reference).max() <= 2 / 255


def _jpegs(folder, photo, adobe_icc) -> dict:
    """JPEGs of every kind the reader tells apart: plain ones (colour, grey, 4:4:4,
    progressive, with restart markers, a comment), ones with metadata (EXIF and XMP
    orientations, ICC profiles), CMYK and a multi-picture file."""
    im, grey = Image.fromarray(photo), Image.fromarray(photo).convert("L")
    xmp = b'<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:Description tiff:Orientation="8"/>'
    xmp += b"</x:xmpmeta>"
    kinds = {
        "plain": (im, {}),
        "grey": (grey, {}),
        "444": (im, {"subsampling": 0}),
        "progressive": (im, {"progressive": True}),
        "comment": (im, {"comment": b"a comment"}),
        "exif6": (im, {"exif": _exif(6)}),
        "grey-exif3": (grey, {"exif": _exif(3)}),
        "xmp8": (im, {"xmp": xmp}),
        "adobe-rgb": (im, {"icc_profile": adobe_icc}),
        "cmyk": (im.convert("CMYK"), {}),
        "mpo": (im, {"format": "MPO", "save_all": True, "append_images": [im.rotate(90)]}),
    }
    paths = {kind: pil_save(folder / f"{kind}.jpg", pic, **kw) for kind, (pic, kw) in kinds.items()}
    ok, restart = cv2.imencode(".jpg", photo[..., ::-1], [cv2.IMWRITE_JPEG_RST_INTERVAL, 2])
    paths["restart"] = folder / "restart.jpg"
    paths["restart"].write_bytes(restart.tobytes())
    return paths


def test_jpegs_read_without_pillow_are_read_as_with_it(tmp_path, photo, adobe_icc, monkeypatch):
    """A JPEG without metadata is decoded without Pillow, one with metadata by the
    same call, Pillow reading its header; each has the numbers, orientation and
    colours it had when Pillow read every JPEG's header first."""
    paths = _jpegs(tmp_path, photo, adobe_icc)
    ours = {kind: load_photo(path) for kind, path in paths.items()}
    from_bytes = {kind: images.decode_photo(p.read_bytes(), p.name) for kind, p in paths.items()}
    monkeypatch.setattr(images, "_plain_jpeg", lambda data, path, max_pixels: (None, False))
    for kind, path in paths.items():
        expected = load_photo(path)
        assert ours[kind].dtype == expected.dtype and np.array_equal(ours[kind], expected), kind
        assert np.array_equal(from_bytes[kind], expected), kind
    assert ours["exif6"].shape == (64, 48, 3) and ours["grey-exif3"].shape == (48, 64, 3)
    assert ours["adobe-rgb"].dtype == np.float32  # converted to sRGB


def test_a_jpeg_without_metadata_is_read_without_pillow(tmp_path, photo, adobe_icc):
    """Pillow's imports are a tenth of a small photo's fresh process: a JPEG that
    holds no EXIF, XMP or profile needs none of it, one that does still has it read."""
    paths = _jpegs(tmp_path, photo, adobe_icc)
    code = (
        "import sys\n"
        "from pencilstudio.io.images import load_photo\n"
        "for path in sys.argv[1:]:\n"
        "    load_photo(path)\n"
        "    print('PIL.Image' in sys.modules)\n"
    )
    kinds = ["plain", "grey", "progressive", "restart", "exif6"]
    env = {**os.environ, "PYTHONPATH": str(Path(images.__file__).parents[2])}
    out = subprocess.run(
        [sys.executable, "-c", code, *(str(paths[kind]) for kind in kinds)],
        capture_output=True,
        text=True,
        env=env,
    )
    assert out.stdout.split() == ["False"] * 4 + ["True"], out.stderr


def test_a_huge_jpeg_is_refused_before_decoding(tmp_path, photo):
    """The header's size is checked before any pixel is decoded, with or without Pillow."""
    path = pil_save(tmp_path / "p.jpg", photo)
    with pytest.raises(TooLarge, match=r"declares 64 x 48 = 3,072 pixels, over the limit"):
        load_photo(path, max_pixels=3071)


@pytest.mark.parametrize("writer", ["png-cv2", "tif-tifffile", "tif-planar", "tif-lzw-cv2"])
def test_16bit_rgb_keeps_16_bits(tmp_path, noise16, writer):
    path = tmp_path / ("p.png" if writer.startswith("png") else "p.tif")
    if writer == "tif-tifffile":
        tifffile.imwrite(path, noise16)
    elif writer == "tif-planar":
        planes = np.moveaxis(noise16, -1, 0)
        tifffile.imwrite(path, planes, photometric="rgb", planarconfig="separate")
    else:  # OpenCV writes BGR, PNG or LZW-compressed TIFF
        assert cv2.imwrite(str(path), noise16[..., ::-1])
    img = load_image(path)
    assert np.array_equal(np.round(img * 65535).astype(np.uint16), noise16)


@pytest.mark.parametrize("depth", [8, 16])
@pytest.mark.parametrize("ext", [".png", ".tif"])
def test_grey_becomes_three_equal_channels(tmp_path, depth, ext):
    rng = np.random.default_rng(2)
    grey = rng.integers(0, 2**depth, (20, 30)).astype(np.uint8 if depth == 8 else np.uint16)
    path = tmp_path / f"g{ext}"
    if ext == ".png":
        pil_save(path, grey)
    else:
        tifffile.imwrite(path, grey)
    img = load_image(path)
    assert img.shape == (20, 30, 3)
    for c in range(3):
        assert np.array_equal(img[..., c], as_float(grey))


def test_grey_jpeg_and_one_bit_png(tmp_path):
    grey = np.tile(np.linspace(0, 255, 40).astype(np.uint8), (10, 1))
    img = load_image(pil_save(tmp_path / "g.jpg", grey, quality=98))
    assert np.abs(img[..., 1] - as_float(grey)).max() < 0.03
    assert np.array_equal(img[..., 0], img[..., 2])
    bits = Image.fromarray(grey > 128).convert("1")
    img = load_image(pil_save(tmp_path / "b.png", bits))
    assert set(np.unique(img)) == {0.0, 1.0}
    assert np.array_equal(img[..., 0] == 1.0, grey > 128)


def test_minisblack_and_miniswhite_tiff(tmp_path):
    grey = np.arange(200, dtype=np.uint8).reshape(10, 20)
    tifffile.imwrite(tmp_path / "w.tif", grey, photometric="miniswhite")
    assert np.array_equal(load_image(tmp_path / "w.tif")[..., 0], as_float(255 - grey))


def test_float_tiff_is_clipped(tmp_path):
    values = np.array([[-1.0, 0.25, 2.0, np.nan]], np.float32)
    tifffile.imwrite(tmp_path / "f.tif", values)
    assert load_image(tmp_path / "f.tif")[0, :, 0].tolist() == [0.0, 0.25, 1.0, 0.0]


@pytest.mark.parametrize("ext", [".png", ".bmp", ".tif"])
def test_palette_images(tmp_path, photo, ext):
    pal = Image.fromarray(photo).quantize(colors=32)
    expected = as_float(np.asarray(pal.convert("RGB")))
    assert np.array_equal(load_image(pil_save(tmp_path / f"p{ext}", pal)), expected)


def test_palette_tiff_by_tifffile(tmp_path):
    indices = np.arange(12, dtype=np.uint8).reshape(3, 4)
    colormap = np.zeros((3, 256), np.uint16)
    colormap[0, :12] = np.arange(12) * 5000  # red ramp, 16-bit palette entries
    tifffile.imwrite(tmp_path / "p.tif", indices, photometric="palette", colormap=colormap)
    img = load_image(tmp_path / "p.tif")
    assert np.allclose(img[..., 0], indices * 5000.0 / 65535, atol=1e-6)
    assert not img[..., 1:].any()


@pytest.mark.parametrize("ext", [".jpg", ".tif"])
def test_cmyk_without_profile(tmp_path, ext):
    # flat patches: paper, cyan ink, full black, half black
    cmyk = np.zeros((16, 64, 4), np.uint8)
    cmyk[:, 16:32, 0] = 255
    cmyk[:, 32:48, 3] = 255
    cmyk[:, 48:, 3] = 128
    img = load_image(pil_save(tmp_path / f"c{ext}", Image.fromarray(cmyk, "CMYK"), quality=100))
    centre = img[8, [8, 24, 40, 56]]
    expected = [[1, 1, 1], [0, 1, 1], [0, 0, 0], [127 / 255] * 3]
    assert np.allclose(centre, expected, atol=3 / 255)


def test_cmyk_tiff_by_tifffile(tmp_path):
    cmyk = np.array([[[0, 0, 0, 0], [65535, 0, 0, 0], [0, 0, 0, 32768]]], np.uint16)
    tifffile.imwrite(tmp_path / "c.tif", cmyk, photometric="separated")
    assert np.allclose(
        load_image(tmp_path / "c.tif")[0], [[1, 1, 1], [0, 1, 1], [0.5] * 3], atol=1e-4
    )


# ---------------------------------------------------------------------------
# alpha on white paper

ALPHAS = np.array([0, 64, 128, 255], np.uint8)


def _rgba(colour=(0, 0, 255)):
    rgba = np.zeros((4, 4, 4), np.uint8)
    rgba[..., :3] = colour
    rgba[..., 3] = ALPHAS[:, None]
    return rgba


def _over_white(colour):
    a = ALPHAS[:, None, None] / 255.0
    return np.broadcast_to(np.asarray(colour) / 255.0 * a + (1 - a), (4, 4, 3))


@pytest.mark.parametrize("ext", [".png", ".webp", ".tif"])
def test_alpha_composited_over_white(tmp_path, ext):
    path = pil_save(tmp_path / f"a{ext}", _rgba(), **({"lossless": True} if ext == ".webp" else {}))
    assert np.allclose(load_image(path), _over_white((0, 0, 255)), atol=1e-6)


def test_16bit_alpha_png(tmp_path):
    bgra = np.zeros((4, 4, 4), np.uint16)
    bgra[..., 0] = 65535  # blue
    bgra[..., 3] = (ALPHAS.astype(np.uint16) * 257)[:, None]
    assert cv2.imwrite(str(tmp_path / "a.png"), bgra)
    assert np.allclose(load_image(tmp_path / "a.png"), _over_white((0, 0, 255)), atol=1e-6)


def test_grey_alpha_and_transparent_keys(tmp_path):
    la = np.zeros((4, 4, 2), np.uint8)
    la[..., 1] = ALPHAS[:, None]
    assert np.allclose(load_image(pil_save(tmp_path / "la.png", la)), _over_white((0, 0, 0)))
    grey = np.array([[10, 20], [20, 10]], np.uint8)  # a tRNS key: grey 20 is transparent
    img = load_image(pil_save(tmp_path / "key.png", grey, transparency=20))
    assert np.allclose(img[..., 0], [[10 / 255, 1], [1, 10 / 255]])
    rgb = np.zeros((2, 2, 3), np.uint8)
    rgb[0, 0] = (1, 2, 3)
    img = load_image(pil_save(tmp_path / "rgbkey.png", rgb, transparency=(1, 2, 3)))
    assert img[0, 0].tolist() == [1, 1, 1] and img[1, 1].tolist() == [0, 0, 0]


def test_palette_with_transparency(tmp_path):
    pal = Image.new("P", (2, 1))
    pal.putpalette([255, 0, 0, 0, 0, 255])
    pal.putpixel((1, 0), 1)
    img = load_image(pil_save(tmp_path / "p.png", pal, transparency=0))
    assert img[0].tolist() == [[1, 1, 1], [0, 0, 1]]


def test_tiff_premultiplied_and_unspecified_extra_samples(tmp_path):
    rgba = np.array([[[0, 0, 128, 128], [0, 0, 255, 255]]], np.uint8)  # premultiplied blue
    tifffile.imwrite(tmp_path / "pre.tif", rgba, extrasamples=["assocalpha"])
    img = load_image(tmp_path / "pre.tif")
    assert np.allclose(img[0], [[127 / 255, 127 / 255, 1], [0, 0, 1]], atol=1e-6)
    # an extra channel of unknown meaning is not transparency
    tifffile.imwrite(tmp_path / "x.tif", rgba, extrasamples=["unspecified"])
    assert np.allclose(load_image(tmp_path / "x.tif")[0, 0], [0, 0, 128 / 255])


# ---------------------------------------------------------------------------
# EXIF orientation


def _exif(orientation):
    exif = Image.Exif()
    exif[0x0112] = orientation
    return exif


@pytest.mark.parametrize("orientation", range(1, 9))
@pytest.mark.parametrize("ext", [".png", ".webp", ".tif"])
def test_orientation_matches_pillow_exif_transpose(tmp_path, photo, orientation, ext):
    kwargs = {"exif": _exif(orientation)} | ({"lossless": True} if ext == ".webp" else {})
    path = pil_save(tmp_path / f"o{ext}", photo, **kwargs)
    expected = as_float(np.asarray(ImageOps.exif_transpose(Image.open(path))))
    assert np.array_equal(load_image(path), expected)


def test_orientation_6_turns_the_picture_clockwise(tmp_path, photo):
    """A camera held on its side: EXIF 6 means the stored top row is shown on the right."""
    path = pil_save(tmp_path / "o.jpg", photo, exif=_exif(6), quality=98)
    img = load_image(path)
    assert img.shape == (64, 48, 3)
    assert np.allclose(img[1, -2], (1, 0, 0), atol=0.05)  # red corner: top-left -> top-right
    assert np.allclose(img[-2, 1], as_float(photo[-2, -2]), atol=0.05)


def test_orientation_16bit_tiff_tag(tmp_path, noise16):
    tifffile.imwrite(tmp_path / "o.tif", noise16, extratags=[(274, 3, 1, 8, True)])
    img = load_image(tmp_path / "o.tif")
    assert np.array_equal(np.round(img * 65535).astype(np.uint16), np.rot90(noise16))


# ---------------------------------------------------------------------------
# ICC profiles

PATCHES = np.array(
    [[0, 0, 0], [255, 255, 255], [128, 128, 128], [0, 200, 0], [200, 30, 30], [60, 90, 200]],
    np.uint8,
)[None]


def test_adobe_rgb_png_converted_to_srgb(tmp_path, adobe_icc):
    img = load_image(pil_save(tmp_path / "a.png", PATCHES, icc_profile=adobe_icc))
    expected = adobe_to_srgb(PATCHES / 255.0)
    assert np.abs(img - expected).max() <= 2.5 / 255
    # saturated colours change, greys stay grey
    assert np.abs(img[0, 4] - PATCHES[0, 4] / 255).max() > 0.1
    assert np.ptp(img[0, 2]) < 1 / 255


def test_adobe_rgb_jpeg_converted_to_srgb(tmp_path, adobe_icc):
    flat = np.repeat(np.repeat(PATCHES, 16, axis=0), 16, axis=1)
    img = load_image(pil_save(tmp_path / "a.jpg", flat, icc_profile=adobe_icc, quality=100))
    expected = adobe_to_srgb(PATCHES[0] / 255.0)
    assert np.abs(img[8, 8::16] - expected).max() <= 4 / 255


@pytest.mark.parametrize("profile", ["adobe_icc", "p3_icc", "table_icc"])
def test_matrix_profiles_agree_with_littlecms(tmp_path, request, profile):
    """Matrix/curve profiles are applied by our own float code; LittleCMS (through
    Pillow) must find the same colours, for gamma, parametric and sampled curves."""
    icc = request.getfixturevalue(profile)
    eight = np.random.default_rng(5).integers(0, 256, (48, 64, 3)).astype(np.uint8)
    srgb = ImageCms.createProfile("sRGB")
    reference = ImageCms.profileToProfile(Image.fromarray(eight), io.BytesIO(icc), srgb)
    tifffile.imwrite(tmp_path / "8.tif", eight, iccprofile=icc)
    tifffile.imwrite(tmp_path / "16.tif", eight.astype(np.uint16) * 257, iccprofile=icc)
    img = load_image(tmp_path / "8.tif")
    assert np.abs(img - as_float(np.asarray(reference))).max() <= 2 / 255
    assert np.abs(img - as_float(eight)).max() > 0.05  # the profile did something
    assert np.allclose(load_image(tmp_path / "16.tif"), img, atol=1e-5)


def test_16bit_float_path_keeps_16_bits(tmp_path, adobe_icc, noise16):
    tifffile.imwrite(tmp_path / "16.tif", noise16, iccprofile=adobe_icc)
    img = load_image(tmp_path / "16.tif")
    assert np.abs(img - adobe_to_srgb(noise16 / 65535.0)).max() < 1e-3
    assert len(np.unique(img[..., 1])) > 1000


@pytest.mark.parametrize("depth", [8, 16])
def test_other_profiles_go_through_littlecms(tmp_path, helpers, depth):
    """Profiles our float code cannot apply (LUT-based ones, here Adobe RGB as a
    33-point lattice) are converted by LittleCMS at 8 bits."""
    adobe_lut = helpers.lut_profile("Adobe-like RGB (a LUT)", b"RGB ", 3, 33, adobe_to_srgb)
    values = PATCHES.astype(np.uint16) * 257 if depth == 16 else PATCHES
    tifffile.imwrite(tmp_path / "a.tif", values, iccprofile=adobe_lut)
    img = load_image(tmp_path / "a.tif")
    assert np.abs(img - adobe_to_srgb(PATCHES / 255.0)).max() <= 2.5 / 255


def test_16bit_png_with_icc_chunk(tmp_path, adobe_icc, noise16, helpers):
    ok, png = cv2.imencode(".png", noise16[..., ::-1])
    iccp = b"Adobe-like\0\0" + zlib.compress(adobe_icc)
    (tmp_path / "a.png").write_bytes(helpers.with_png_chunk(png.tobytes(), b"iCCP", iccp))
    img = load_image(tmp_path / "a.png")
    assert np.abs(img - adobe_to_srgb(noise16 / 65535.0)).max() < 1e-3


@pytest.mark.parametrize("depth", [8, 16])
def test_grey_profile(tmp_path, linear_grey_icc, depth):
    value = np.full((2, 2), 0.5 * (2**depth - 1), np.uint8 if depth == 8 else np.uint16)
    tifffile.imwrite(tmp_path / "g.tif", value, iccprofile=linear_grey_icc)
    img = load_image(tmp_path / "g.tif")
    assert np.allclose(img, srgb_encode(0.5), atol=2 / 255)


def test_srgb_and_broken_profiles_leave_pixels_alone(tmp_path, photo):
    srgb = ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes()
    for name, profile in (("s.png", srgb), ("broken.png", b"\0" * 16 + b"RGB " + b"junk" * 40)):
        assert np.array_equal(
            load_image(pil_save(tmp_path / name, photo, icc_profile=profile)), as_float(photo)
        )


# ---------------------------------------------------------------------------
# refusals


def test_missing_file():
    with pytest.raises(PencilError, match=r"nowhere\.jpg: no such file"):
        load_image("nowhere.jpg")


def test_folder(tmp_path):
    with pytest.raises(PencilError, match="is a folder"):
        load_image(tmp_path)


def test_permission_denied(tmp_path, photo, monkeypatch):
    # root reads anything, so the refusal of the operating system is simulated
    path = pil_save(tmp_path / "p.png", photo)

    def denied(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(images, "open", denied, raising=False)
    with pytest.raises(PencilError, match=r"p\.png: permission denied"):
        load_image(path)


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        (b"", "the file is empty"),
        (b"hello, this is text\n" * 10, "not an image PencilStudio can read"),
        (b"\x89PNG\r\n\x1a\n" + b"\0" * 30, "the file is truncated or damaged"),
        (b"BM" + b"\xff" * 60, "the file is truncated or damaged"),
    ],
)
def test_not_an_image(tmp_path, content, reason):
    (tmp_path / "x.png").write_bytes(content)
    with pytest.raises(PencilError, match=rf"x\.png: ({reason})"):
        load_image(tmp_path / "x.png")


@pytest.mark.parametrize(
    "writer", ["pillow-jpg", "pillow-png", "pillow-tif", "pillow-webp", "cv2-tif"]
)
@pytest.mark.parametrize("keep", [0.3, 0.7, 0.97])
def test_truncated(tmp_path, writer, keep):
    """Every cut is refused in one line, with no warning from Pillow (pytest makes
    warnings errors): an LZW TIFF cut in half makes Pillow warn "Corrupt EXIF data"."""
    noise = np.random.default_rng(3).integers(0, 256, (120, 160, 3), dtype=np.uint8)
    library, ext = writer.split("-")
    if library == "cv2":
        whole = cv2.imencode(f".{ext}", noise)[1].tobytes()
    else:
        kind = {"jpg": "jpeg", "tif": "tiff"}.get(ext, ext)
        whole = pil_save(io.BytesIO(), noise, format=kind).getvalue()
    (tmp_path / f"t.{ext}").write_bytes(whole[: int(len(whole) * keep)])
    with pytest.raises(PencilError, match=rf"t\.{ext}: the file is truncated or damaged$"):
        load_image(tmp_path / f"t.{ext}")


def test_over_the_pixel_limit(tmp_path, photo):
    path = pil_save(tmp_path / "p.png", photo)
    with pytest.raises(
        PencilError, match=r"p\.png: .*64 x 48 = 3,072 pixels, over the limit of 3,000$"
    ):
        load_image(path, max_pixels=3000)
    assert load_image(path, max_pixels=64 * 48).shape == (48, 64, 3)


@pytest.mark.parametrize("kind", ["png", "jpg", "tif"])
def test_small_file_declaring_a_huge_image_is_refused_at_once(
    tmp_path, helpers, photo, kind, monkeypatch
):
    if kind == "png":
        data = helpers.png_bomb(30000, 30000)
    elif kind == "jpg":
        small = pil_save(io.BytesIO(), photo, format="JPEG").getvalue()
        data = helpers.jpeg_declaring(small, 30000, 30000)
    else:
        small = io.BytesIO()
        tifffile.imwrite(small, photo)
        data = helpers.tiff_declaring(small.getvalue(), 30000, 30000)
    assert len(data) < 20_000
    (tmp_path / f"bomb.{kind}").write_bytes(data)

    def no_decoding(*args, **kwargs):
        raise AssertionError("pixels decoded before the size was checked")

    # (what decodes pixels: OpenCV, Pillow, tifffile; their headers may be read)
    monkeypatch.setattr(cv2, "imdecode", no_decoding)
    monkeypatch.setattr(Image.Image, "load", no_decoding)
    monkeypatch.setattr(tifffile.TiffPage, "asarray", no_decoding)
    with pytest.raises(
        PencilError, match=r"30000 x 30000 = 900,000,000 pixels, over the limit of 100,000,000$"
    ):
        load_image(tmp_path / f"bomb.{kind}")


@pytest.mark.parametrize("ext", [".png", ".webp", ".bmp", ".tif"])
@pytest.mark.parametrize("pillow_limit", [2000, 1000])
def test_pillow_bomb_guard_does_not_interfere(tmp_path, photo, monkeypatch, ext, pillow_limit):
    """Our max_pixels decides, not Pillow's MAX_IMAGE_PIXELS: a 64 x 48 image over
    Pillow's warning level (2000) or its error level (2 x 1000) loads without a
    warning (pytest turns warnings into errors) or a DecompressionBombError."""
    monkeypatch.setattr(Image, "MAX_IMAGE_PIXELS", pillow_limit)
    path = pil_save(tmp_path / f"p{ext}", photo, **({"lossless": True} if ext == ".webp" else {}))
    assert np.array_equal(load_image(path), as_float(photo))
    assert Image.MAX_IMAGE_PIXELS == pillow_limit  # restored for everyone else


def test_png_with_missing_image_data(tmp_path, helpers):
    (tmp_path / "short.png").write_bytes(helpers.png_bomb(50, 40))
    with pytest.raises(PencilError, match=r"short\.png: the file is truncated or damaged"):
        load_image(tmp_path / "short.png")


@pytest.mark.parametrize("ext", [".jpg", ".png", ".tif"])
def test_decode_image_from_memory(tmp_path, photo, ext):
    path = pil_save(tmp_path / f"p{ext}", photo, exif=_exif(8))
    data = path.read_bytes()
    assert np.array_equal(decode_image(data, "photo" + ext), load_image(path))
    with pytest.raises(PencilError, match=rf"photo\{ext}: the image declares 64 x 48"):
        decode_image(data, "photo" + ext, max_pixels=100)
    with pytest.raises(PencilError, match="cut.png: the file is truncated"):
        png = pil_save(io.BytesIO(), photo, format="PNG").getvalue()
        decode_image(png[: len(png) // 2], "cut.png")
    with pytest.raises(PencilError, match="empty.png: the file is empty"):
        decode_image(b"", "empty.png")


# ---------------------------------------------------------------------------
# masks and labels


def test_mask_grey_colour_and_alpha(tmp_path):
    grey = np.array([[0, 64, 255]], np.uint8)
    assert np.array_equal(load_mask(pil_save(tmp_path / "g.png", grey), (1, 3)), as_float(grey))
    colour = np.array([[[255, 0, 0], [0, 255, 0], [255, 255, 255]]], np.uint8)
    luma = load_mask(pil_save(tmp_path / "c.png", colour), (1, 3))
    assert np.allclose(luma, [0.299, 0.587, 1.0], atol=1e-3)
    white = np.full((1, 3, 4), 255, np.uint8)
    white[..., 3] = [0, 128, 255]  # a cut-out: transparent counts as black
    assert np.allclose(load_mask(pil_save(tmp_path / "a.png", white), (1, 3)), [0, 128 / 255, 1])


def test_mask_16bit_and_oriented(tmp_path):
    mask = np.arange(6, dtype=np.uint16).reshape(2, 3) * 10000
    tifffile.imwrite(tmp_path / "m.tif", mask, extratags=[(274, 3, 1, 6, True)])
    loaded = load_mask(tmp_path / "m.tif", (3, 2))
    assert loaded.dtype == np.float32 and loaded.shape == (3, 2)
    assert np.allclose(loaded, np.rot90(mask, -1) / 65535)


def test_mask_of_the_wrong_size(tmp_path):
    path = pil_save(tmp_path / "m.png", np.zeros((30, 40), np.uint8))
    with pytest.raises(
        PencilError, match=r"m\.png: the mask is 40 x 30 pixels but the photo is 64 x 48"
    ):
        load_mask(path, (48, 64))


def test_labels_grey_16bit_and_palette(tmp_path):
    labels = np.array([[0, 1, 2], [3, 2, 1]], np.uint8)
    got = load_labels(pil_save(tmp_path / "l.png", labels), (2, 3))
    assert got.dtype == np.uint8 and np.array_equal(got, labels)
    deep = labels.astype(np.uint16) * 300
    assert cv2.imwrite(str(tmp_path / "l16.png"), deep)
    got = load_labels(tmp_path / "l16.png", (2, 3))
    assert got.dtype == np.uint16 and np.array_equal(got, deep)
    pal = Image.fromarray(labels, "P")
    pal.putpalette([0, 0, 0, 200, 0, 0, 0, 200, 0, 0, 0, 200])
    assert np.array_equal(load_labels(pil_save(tmp_path / "p.png", pal), (2, 3)), labels)
    rgb = np.repeat(labels[..., None], 3, axis=2)
    assert np.array_equal(load_labels(pil_save(tmp_path / "rgb.png", rgb), (2, 3)), labels)


@pytest.mark.parametrize(
    ("name", "write", "reason"),
    [
        (
            "c.png",
            lambda p: pil_save(p, np.eye(3, dtype=np.uint8)[None] * 255),
            "not a colour image",
        ),
        ("j.jpg", lambda p: pil_save(p, np.zeros((3, 3), np.uint8)), "JPEG compression"),
        ("f.tif", lambda p: tifffile.imwrite(p, np.zeros((1, 3), np.float32)), "floating-point"),
    ],
)
def test_labels_refused(tmp_path, name, write, reason):
    write(tmp_path / name)
    with pytest.raises(PencilError, match=rf"{name}: labels must be a grey image.*{reason}"):
        load_labels(tmp_path / name, (1, 3) if name != "j.jpg" else (3, 3))


def test_labels_of_the_wrong_size(tmp_path):
    path = pil_save(tmp_path / "l.png", np.zeros((2, 3), np.uint8))
    with pytest.raises(PencilError, match="label image is 3 x 2 pixels but the photo is 4 x 5"):
        load_labels(path, (5, 4))


# ---------------------------------------------------------------------------
# saving


@pytest.mark.parametrize("ext", [".png", ".tif", ".tiff"])
@pytest.mark.parametrize("depth", [8, 16])
def test_lossless_round_trip(tmp_path, ext, depth):
    levels = 2**depth - 1
    rng = np.random.default_rng(4)
    img = (rng.integers(0, levels + 1, (30, 40, 3)) / levels).astype(np.float32)
    save_image(tmp_path / f"o{ext}", img, bit_depth=depth)
    assert np.array_equal(load_image(tmp_path / f"o{ext}"), img)
    stored = cv2.imread(str(tmp_path / f"o{ext}"), cv2.IMREAD_UNCHANGED)
    assert stored.dtype == (np.uint8 if depth == 8 else np.uint16)
    assert np.array_equal(stored[..., ::-1], np.round(img * levels))  # RGB order on disk


@pytest.mark.parametrize("ext", [".jpg", ".jpeg", ".JPG"])
def test_jpeg_round_trip(tmp_path, photo, ext):
    save_image(tmp_path / f"o{ext}", as_float(photo), quality=97)
    assert np.abs(load_image(tmp_path / f"o{ext}") - as_float(photo)).mean() < 0.01


def test_grey_save_clips_and_rounds(tmp_path):
    grey = np.array([[-0.5, 0.0, 0.4 / 255, 0.6 / 255, 1.0, 7.0]], np.float32)
    save_image(tmp_path / "g.png", grey)
    stored = cv2.imread(str(tmp_path / "g.png"), cv2.IMREAD_UNCHANGED)
    assert stored.ndim == 2 and stored.tolist() == [[0, 0, 0, 1, 255, 255]]


def test_save_refusals(tmp_path):
    img = np.zeros((4, 4, 3), np.float32)
    with pytest.raises(PencilError, match=r"cannot save '\.bmp' files; use one of \.png, \.jpg"):
        save_image(tmp_path / "o.bmp", img)
    with pytest.raises(PencilError, match="without extension"):
        save_image(tmp_path / "o", img)
    with pytest.raises(PencilError, match="JPEG holds only 8 bits"):
        save_image(tmp_path / "o.jpg", img, bit_depth=16)
    with pytest.raises(PencilError, match="bit depth must be 8 or 16, not 12"):
        save_image(tmp_path / "o.png", img, bit_depth=12)
    with pytest.raises(PencilError, match="quality must be a whole number from 1 to 100, not 0"):
        save_image(tmp_path / "o.jpg", img, quality=0)
    with pytest.raises(PencilError, match=r"the folder .*missing does not exist"):
        save_image(tmp_path / "missing" / "o.png", img)
    with pytest.raises(PencilError, match="is a folder"):
        save_image(tmp_path, img)
    with pytest.raises(TypeError, match="float images"):
        save_image(tmp_path / "o.png", np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match=r"\(4, 4, 2\)"):
        save_image(tmp_path / "o.png", np.zeros((4, 4, 2), np.float32))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("failing", ["write", "replace", "encode"])
def test_failed_save_leaves_nothing_behind(tmp_path, monkeypatch, failing):
    target = tmp_path / "drawing.png"
    target.write_bytes(b"the previous drawing")
    if failing == "write":

        def full(*args, **kwargs):
            raise OSError(28, "No space left on device")

        monkeypatch.setattr(os, "fsync", full)
    elif failing == "replace":

        def denied(*args, **kwargs):
            raise PermissionError(13, "Permission denied")

        monkeypatch.setattr(os, "replace", denied)
    else:
        monkeypatch.setattr(cv2, "imencode", lambda *args, **kwargs: (False, None))
    reason = {"write": "No space left", "replace": "permission denied", "encode": "encoder failed"}
    with pytest.raises(PencilError, match=rf"drawing\.png: .*{reason[failing]}"):
        save_image(target, np.zeros((4, 4, 3), np.float32))
    assert [p.name for p in tmp_path.iterdir()] == ["drawing.png"]
    assert target.read_bytes() == b"the previous drawing"


def test_interrupted_save_removes_its_temporary(tmp_path, monkeypatch):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(os, "replace", interrupted)
    with pytest.raises(KeyboardInterrupt):
        save_image(tmp_path / "o.png", np.zeros((4, 4), np.float32))
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize(
    ("name", "bit_depth"),
    [("d.png", 8), ("d.png", 16), ("d.jpg", 8), ("d.tif", 8), ("d.tif", 16)],
)
@pytest.mark.parametrize("channels", [3, 1], ids=["rgb", "grey"])
def test_saved_drawings_are_tagged_srgb(tmp_path, name, bit_depth, channels):
    """Colour-managed readers take the numbers as sRGB (untagged 16 bits reads as linear)."""
    from pencilstudio.io.icc import GREY_PROFILE, SRGB_PROFILE

    y, x = np.mgrid[0:24, 0:32].astype(np.float32)
    rgb = np.stack([x / 31, y / 23, (x + y) / 54], axis=-1)
    image = rgb if channels == 3 else rgb[..., 0]
    save_image(tmp_path / name, image, bit_depth=bit_depth)
    with Image.open(tmp_path / name) as im:
        assert im.info.get("icc_profile") == (SRGB_PROFILE if channels == 3 else GREY_PROFILE)
    back = load_image(tmp_path / name)
    want = np.repeat(image[..., None], 3, axis=2) if channels == 1 else image
    tolerance = 0.02 if name.endswith(".jpg") else 0.51 / (255 if bit_depth == 8 else 65535)
    assert np.abs(back - want).mean() < tolerance


# ---------------------------------------------------------------------------
# load_photo: the photo as decoded, where its floats are only a scaling of it


@pytest.mark.parametrize(("ext", "depth"), [(".png", 8), (".png", 16), (".jpg", 8), (".tif", 16)])
def test_load_photo_keeps_the_decoded_integers(tmp_path, photo, noise16, ext, depth):
    pixels = photo if depth == 8 else noise16
    path = tmp_path / f"p{ext}"
    if ext == ".tif":
        tifffile.imwrite(path, pixels)
    else:
        cv2.imwrite(str(path), cv2.cvtColor(pixels, cv2.COLOR_RGB2BGR))
    kept = images.load_photo(path)
    assert kept.dtype == (np.uint8 if depth == 8 else np.uint16)
    assert kept.shape == (*pixels.shape[:2], 3) and kept.flags.c_contiguous
    assert np.array_equal(as_float(kept), load_image(path))  # the same floats, number for number
    # a project's photo, from its bytes: the same integers (not the floats)
    decoded = images.decode_photo(path.read_bytes(), path.name)
    assert decoded.dtype == kept.dtype and np.array_equal(decoded, kept)


def test_load_photo_of_a_grey_file_is_rgb(tmp_path, photo):
    path = tmp_path / "g.png"
    cv2.imwrite(str(path), photo[..., 0])
    kept = images.load_photo(path)
    assert kept.dtype == np.uint8 and kept.shape == (*photo.shape[:2], 3)
    assert np.array_equal(as_float(kept), load_image(path))


def test_load_photo_converts_what_needs_more_than_scaling(tmp_path, photo, adobe_icc):
    """Transparency over white, or a profile that converts: the floats, as load_image."""
    rgba = np.dstack([photo, np.full(photo.shape[:2], 128, np.uint8)])
    transparent = pil_save(tmp_path / "t.png", rgba)
    adobe = pil_save(tmp_path / "a.png", photo, icc_profile=adobe_icc)
    for path in (transparent, adobe):
        got = images.load_photo(path)
        assert got.dtype == np.float32
        assert np.array_equal(got, load_image(path))
