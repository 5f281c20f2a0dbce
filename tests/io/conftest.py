"""Fixtures for the image I/O tests: small photos, files written by other libraries,
hand-built ICC profiles and crafted headers."""

from __future__ import annotations

import struct
import zlib
from types import SimpleNamespace

import numpy as np
import pytest

D50 = (0.9642, 1.0, 0.8249)

#: D50-adapted colorants (the rXYZ, gXYZ, bXYZ tags) of well-known RGB spaces
ADOBE_RGB = ((0.60974, 0.31111, 0.01947), (0.20528, 0.62567, 0.06087), (0.14919, 0.06322, 0.74457))
DISPLAY_P3 = (
    (0.515121, 0.241196, -0.001053),
    (0.291977, 0.692245, 0.041885),
    (0.157104, 0.066574, 0.784073),
)
#: the sRGB tone curve as an ICC parametric curve of type 3
SRGB_PARA = (2.4, 1 / 1.055, 0.055 / 1.055, 1 / 12.92, 0.04045)


def _s15(v: float) -> bytes:
    return struct.pack(">i", round(v * 65536))


def xyz_tag(x: float, y: float, z: float) -> bytes:
    return b"XYZ \0\0\0\0" + _s15(x) + _s15(y) + _s15(z)


def gamma_curve(gamma: float) -> bytes:
    return b"curv\0\0\0\0" + struct.pack(">IH", 1, round(gamma * 256)) + b"\0\0"


def table_curve(values: np.ndarray) -> bytes:
    """A sampled 'curv' tag from values in [0, 1]."""
    codes = np.round(np.asarray(values) * 65535).astype(">u2")
    data = b"curv\0\0\0\0" + struct.pack(">I", codes.size) + codes.tobytes()
    return data + b"\0" * (-len(data) % 4)


def para_curve(ftype: int, *params: float) -> bytes:
    return b"para\0\0\0\0" + struct.pack(">HH", ftype, 0) + b"".join(_s15(p) for p in params)


def description(text: str) -> bytes:
    """An ICC v2 textDescriptionType."""
    ascii_ = text.encode("ascii") + b"\0"
    return b"desc\0\0\0\0" + struct.pack(">I", len(ascii_)) + ascii_ + b"\0" * (4 + 4 + 2 + 1 + 67)


def build_icc(
    space: bytes, tags: dict[bytes, bytes], *, pcs: bytes = b"XYZ ", kind: bytes = b"mntr"
) -> bytes:
    """An ICC v2.1 profile (display class by default) from tag signatures and their data."""
    table, body = b"", b""
    offset = 128 + 4 + 12 * len(tags)
    for sig, data in tags.items():
        data += b"\0" * (-len(data) % 4)
        table += struct.pack(">4sII", sig, offset + len(body), len(data))
        body += data
    size = offset + len(body)
    header = (
        struct.pack(">I4sI4s4s4s", size, b"\0\0\0\0", 0x02100000, kind, space, pcs)
        + b"\0" * 12
        + b"acsp"
        + b"\0" * 24
        + struct.pack(">I", 0)
        + _s15(D50[0])
        + _s15(D50[1])
        + _s15(D50[2])
        + b"\0" * 48
    )
    assert len(header) == 128
    return header + struct.pack(">I", len(tags)) + table + body


def rgb_profile(name: str, colorants, curve: bytes) -> bytes:
    tags = {b"desc": description(name), b"wtpt": xyz_tag(*D50)}
    for sig, xyz in zip((b"rXYZ", b"gXYZ", b"bXYZ"), colorants, strict=True):
        tags[sig] = xyz_tag(*xyz)
    for sig in (b"rTRC", b"gTRC", b"bTRC"):
        tags[sig] = curve
    return build_icc(b"RGB ", tags)


#: D50-adapted colorants of sRGB (Bradford), of ProPhoto (ROMM RGB, D50 itself) and
#: of Rec. 2020 (Bradford)
SRGB = (
    (0.436075, 0.222504, 0.013932),
    (0.385065, 0.716879, 0.097105),
    (0.143080, 0.060617, 0.714173),
)
PROPHOTO = ((0.797760, 0.288040, 0.0), (0.135190, 0.711874, 0.0), (0.031349, 0.000086, 0.825104))
REC2020 = (
    (0.673459, 0.279033, -0.001931),
    (0.165661, 0.675338, 0.029979),
    (0.125100, 0.045629, 0.797050),
)
#: the BT.709 / BT.2020 transfer (inverse OETF) as a parametric curve of type 3
BT709_PARA = (1 / 0.45, 1 / 1.099, 0.099 / 1.099, 1 / 4.5, 0.081)


def srgb_decode(x):
    x = np.asarray(x, np.float64)
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def lab_of_srgb(rgb: np.ndarray) -> np.ndarray:
    """CIELAB (D50) of sRGB signal values, (N, 3) in [0, 1]."""
    xyz = srgb_decode(rgb) @ np.array(SRGB)
    t = xyz / np.array(D50)
    f = np.where(t > (6 / 29) ** 3, np.cbrt(t), t / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[:, 1] - 16, 500 * (f[:, 0] - f[:, 1]), 200 * (f[:, 1] - f[:, 2])], 1)


def lut_profile(name: str, space: bytes, channels: int, grid: int, to_srgb) -> bytes:
    """A LUT-based profile: one A2B0 'mft2' (lut16) from the device's values to Lab,
    sampled on a ``grid``-point lattice; ``to_srgb`` maps (N, channels) device values
    in [0, 1] to the sRGB signal values they look like."""
    axes = np.meshgrid(*[np.linspace(0, 1, grid)] * channels, indexing="ij")
    lattice = np.stack([a.ravel() for a in axes], 1)  # first channel slowest, as ICC
    lab = lab_of_srgb(np.clip(to_srgb(lattice), 0, 1))
    # the lut16 (v2) Lab encoding: L 0..100 -> 0..0xFF00, a and b (value + 128) * 256
    codes = np.stack([lab[:, 0] * 652.8, (lab[:, 1] + 128) * 256, (lab[:, 2] + 128) * 256], 1)
    clut = np.clip(np.round(codes), 0, 65535).astype(">u2")
    identity = np.array([0, 65535], ">u2")
    matrix = b"".join(_s15(v) for v in (1, 0, 0, 0, 1, 0, 0, 0, 1))
    lut = (
        b"mft2\0\0\0\0"
        + struct.pack(">BBBB", channels, 3, grid, 0)
        + matrix
        + struct.pack(">HH", 2, 2)
        + identity.tobytes() * channels
        + clut.tobytes()
        + identity.tobytes() * 3
    )
    tags = {b"desc": description(name), b"wtpt": xyz_tag(*D50), b"A2B0": lut}
    return build_icc(space, tags, pcs=b"Lab ", kind=b"mntr" if space != b"CMYK" else b"prtr")


def esrgb_signal(x: np.ndarray) -> np.ndarray:
    """e-sRGB-like 16-bit code values (an offset and a scale past sRGB's range, as
    PIMA 7667 stores them) to the sRGB signal."""
    return (65535 * x - 24576) / 32640


def cmyk_signal(cmyk: np.ndarray) -> np.ndarray:
    """A plain ink model: each ink takes away its complement, black all three."""
    return (1 - cmyk[:, :3]) * (1 - cmyk[:, 3:])


def grey_profile(name: str, curve: bytes) -> bytes:
    return build_icc(b"GRAY", {b"desc": description(name), b"wtpt": xyz_tag(*D50), b"kTRC": curve})


@pytest.fixture(scope="session")
def profiles() -> dict[str, tuple[str, bytes]]:
    """Every kind of embedded profile, by name: (mode, profile bytes)."""
    from PIL import ImageCms

    from pencilstudio.io import icc

    lattice_srgb = lut_profile("sRGB (as a LUT)", b"RGB ", 3, 33, lambda x: x)
    return {
        "srgb": ("RGB", icc.SRGB_PROFILE),
        "srgb_littlecms": (
            "RGB",
            ImageCms.ImageCmsProfile(ImageCms.createProfile("sRGB")).tobytes(),
        ),
        "srgb_lut": ("RGB", lattice_srgb),
        "linear_srgb": ("RGB", rgb_profile("sRGB-elle-V2-g10 sRGB_g100", SRGB, gamma_curve(1.0))),
        "esrgb": ("RGB", lut_profile("esRGB", b"RGB ", 3, 33, esrgb_signal)),
        "adobe_rgb": ("RGB", rgb_profile("Adobe RGB (1998)", ADOBE_RGB, gamma_curve(563 / 256))),
        "prophoto": ("RGB", rgb_profile("ProPhoto RGB", PROPHOTO, gamma_curve(1.8))),
        "rec2020": ("RGB", rgb_profile("Rec. 2020", REC2020, para_curve(3, *BT709_PARA))),
        "grey_srgb": ("L", icc.GREY_PROFILE),
        "grey_gamma22": ("L", grey_profile("Dot Gain 20% sGray", gamma_curve(2.2))),
        "grey_linear": ("L", grey_profile("sGrey linear", gamma_curve(1.0))),
        "cmyk": ("CMYK", lut_profile("CMYK (plain inks)", b"CMYK", 4, 9, cmyk_signal)),
    }


@pytest.fixture
def adobe_icc() -> bytes:
    """An Adobe-RGB-(1998)-like profile: wide primaries, gamma 563/256."""
    return rgb_profile("Adobe-like RGB", ADOBE_RGB, gamma_curve(563 / 256))


@pytest.fixture
def p3_icc() -> bytes:
    """A Display-P3-like profile: P3 primaries, the sRGB curve as a 'para' tag."""
    return rgb_profile("P3-like RGB", DISPLAY_P3, para_curve(3, *SRGB_PARA))


@pytest.fixture
def table_icc() -> bytes:
    """Adobe primaries with a sampled (1024-entry) gamma 1.8 curve."""
    return rgb_profile("Table RGB", ADOBE_RGB, table_curve(np.linspace(0, 1, 1024) ** 1.8))


@pytest.fixture
def linear_grey_icc() -> bytes:
    """A grey profile whose values are linear light."""
    tags = {b"desc": description("Linear grey"), b"wtpt": xyz_tag(*D50)}
    tags[b"kTRC"] = gamma_curve(1.0)
    return build_icc(b"GRAY", tags)


@pytest.fixture
def photo() -> np.ndarray:
    """A smooth, asymmetric (48, 64, 3) uint8 picture with a red top-left corner."""
    y, x = np.mgrid[0:48, 0:64]
    rgb = np.stack([x * 4, y * 5, 255 - (x + y) * 2], axis=-1)
    rgb[:6, :6] = (255, 0, 0)
    return np.clip(rgb, 0, 255).astype(np.uint8)


@pytest.fixture
def noise16() -> np.ndarray:
    """(48, 64, 3) uint16 noise: thousands of levels no 8-bit reader can keep."""
    return np.random.default_rng(1).integers(0, 65536, (48, 64, 3)).astype(np.uint16)


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


def png_bomb(width: int, height: int) -> bytes:
    """A valid-looking RGB PNG of a few hundred bytes that declares width x height:
    its one IDAT holds the first rows only."""
    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    rows = zlib.compress(b"\0" * (3 * width + 1) * 4, 9)
    return (
        b"\x89PNG\r\n\x1a\n" + _chunk(b"IHDR", ihdr) + _chunk(b"IDAT", rows) + _chunk(b"IEND", b"")
    )


def with_png_chunk(png: bytes, kind: bytes, data: bytes) -> bytes:
    """Insert a chunk right after IHDR (e.g. iCCP into a PNG that OpenCV wrote)."""
    at = 8 + 8 + 13 + 4
    return png[:at] + _chunk(kind, data) + png[at:]


def jpeg_declaring(jpeg: bytes, width: int, height: int) -> bytes:
    """A JPEG whose frame header (SOF0) claims another size."""
    at = jpeg.index(b"\xff\xc0")
    return jpeg[: at + 5] + struct.pack(">HH", height, width) + jpeg[at + 9 :]


def tiff_declaring(tiff: bytes, width: int, height: int) -> bytes:
    """A little-endian TIFF whose first IFD claims another size."""
    data = bytearray(tiff)
    (ifd,) = struct.unpack_from("<I", data, 4)
    (count,) = struct.unpack_from("<H", data, ifd)
    for i in range(count):
        entry = ifd + 2 + 12 * i
        tag, kind = struct.unpack_from("<HH", data, entry)
        if tag in (256, 257):
            value = width if tag == 256 else height
            struct.pack_into("<HII", data, entry + 2, 4, 1, value)  # as one LONG
    return bytes(data)


@pytest.fixture
def helpers() -> SimpleNamespace:
    """The builders above, for tests (conftest modules are not importable)."""
    return SimpleNamespace(
        lut_profile=lut_profile,
        png_bomb=png_bomb,
        with_png_chunk=with_png_chunk,
        jpeg_declaring=jpeg_declaring,
        tiff_declaring=tiff_declaring,
    )
