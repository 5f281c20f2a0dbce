"""ICC colour profiles: the sRGB profiles every written file carries, and the
conversion of a photograph's embedded profile to sRGB.

Writing: :data:`SRGB_PROFILE` (RGB) and :data:`GREY_PROFILE` (grey with the sRGB tone
curve) are minimal ICC v2.1 display profiles built here, byte for byte the same on
every run: header, ``desc``, ``cprt``, ``wtpt``, the D50-adapted colorants
``rXYZ``/``gXYZ``/``bXYZ`` and a sampled tone curve (``rTRC``/``gTRC``/``bTRC``, or
``kTRC`` for grey). Version 2 because every reader takes it. :func:`tag_png` puts the
right one into a PNG's ``iCCP`` chunk. Without a profile, Krita reads a 16-bit file as
linear light and asks which profile to assume.

Reading: :func:`to_srgb` applies matrix/curve profiles (most RGB and grey ones) in
floats, at full precision and on every core, and hands other profiles (LUT-based, CMYK)
to LittleCMS through Pillow at 8 bits.
"""

from __future__ import annotations

import io
import struct
import zlib
from collections.abc import Callable
from functools import lru_cache

import cv2
import numpy as np

__all__ = ["GREY_PROFILE", "SRGB_PROFILE", "tag_jpeg", "tag_png", "to_srgb"]

# --- writing --------------------------------------------------------------------------

#: the ICC connection space's white (D50), as the header and wtpt store it
_D50 = (0.9642, 1.0, 0.8249)
_CURVE_POINTS = 1024  # as the usual sRGB profiles; linear interpolation errs by < 1e-6


def _srgb_colorants() -> np.ndarray:
    """Columns: XYZ of the sRGB red, green and blue primaries, adapted to D50.

    IEC 61966-2-1 chromaticities and D65 white, Bradford adaptation to D50, as
    ICC.1:2010 Annex E and LittleCMS do.
    """
    xy = np.array([[0.64, 0.33], [0.30, 0.60], [0.15, 0.06]])
    primaries = np.stack([xy[:, 0] / xy[:, 1], np.ones(3), (1 - xy.sum(1)) / xy[:, 1]])
    d65 = np.array([0.3127 / 0.3290, 1.0, (1 - 0.3127 - 0.3290) / 0.3290])
    to_d65 = primaries * np.linalg.solve(primaries, d65)  # each primary scaled to sum to white
    bradford = np.array(
        [[0.8951, 0.2664, -0.1614], [-0.7502, 1.7135, 0.0367], [0.0389, -0.0685, 1.0296]]
    )
    cone = (bradford @ np.array(_D50)) / (bradford @ d65)
    adapt = np.linalg.inv(bradford) @ np.diag(cone) @ bradford
    return adapt @ to_d65


def _srgb_decode(x: np.ndarray) -> np.ndarray:
    """sRGB code values to linear light (IEC 61966-2-1)."""
    return np.where(x <= 0.04045, x / 12.92, ((x + 0.055) / 1.055) ** 2.4)


def _s15(values) -> bytes:
    return b"".join(struct.pack(">i", round(float(v) * 65536)) for v in values)


def _xyz_tag(xyz) -> bytes:
    return b"XYZ \0\0\0\0" + _s15(xyz)


def _text_tag(text: str) -> bytes:
    return b"text\0\0\0\0" + text.encode("ascii") + b"\0"


def _desc_tag(text: str) -> bytes:
    """A v2 textDescriptionType: the ASCII name, no Unicode or ScriptCode name."""
    name = text.encode("ascii") + b"\0"
    return b"desc\0\0\0\0" + struct.pack(">I", len(name)) + name + b"\0" * (4 + 4 + 2 + 1 + 67)


def _curve_tag() -> bytes:
    grid = np.linspace(0.0, 1.0, _CURVE_POINTS)
    codes = np.rint(_srgb_decode(grid) * 65535).astype(">u2")
    return b"curv\0\0\0\0" + struct.pack(">I", codes.size) + codes.tobytes()


def _profile(space: bytes, tags: dict[bytes, bytes]) -> bytes:
    """An ICC v2.1 display profile; tags with equal data share one copy."""
    table, body, placed = [], b"", {}
    start = 128 + 4 + 12 * len(tags)
    for sig, data in tags.items():
        if data not in placed:
            placed[data] = start + len(body)
            body += data + b"\0" * (-len(data) % 4)
        table.append(struct.pack(">4sII", sig, placed[data], len(data)))
    size = start + len(body)
    header = (
        struct.pack(">I4sI4s4s4s", size, b"\0" * 4, 0x02100000, b"mntr", space, b"XYZ ")
        + struct.pack(">6H", 2024, 1, 1, 0, 0, 0)  # a fixed date: same bytes every run
        + b"acsp"
        + b"\0" * 24  # platform, flags, manufacturer, model, attributes
        + struct.pack(">I", 0)  # perceptual intent
        + _s15(_D50)
        + b"\0" * 48  # creator, profile ID (v4 only), reserved
    )
    return header + struct.pack(">I", len(tags)) + b"".join(table) + body


def _build_profiles() -> tuple[bytes, bytes]:
    common = {
        b"cprt": _text_tag("No copyright, use freely"),
        b"wtpt": _xyz_tag(_D50),
    }
    curve = _curve_tag()
    colorants = _srgb_colorants()
    rgb = {
        b"desc": _desc_tag("sRGB IEC61966-2.1 (PencilStudio)"),
        **common,
        **{sig: _xyz_tag(colorants[:, i]) for i, sig in enumerate((b"rXYZ", b"gXYZ", b"bXYZ"))},
        **dict.fromkeys((b"rTRC", b"gTRC", b"bTRC"), curve),
    }
    grey = {b"desc": _desc_tag("Grey, sRGB tone curve (PencilStudio)"), **common, b"kTRC": curve}
    return _profile(b"RGB ", rgb), _profile(b"GRAY", grey)


#: ICC v2.1 sRGB profile (IEC 61966-2-1 primaries and tone curve)
#: and a grey profile with the sRGB tone curve, for grey images
SRGB_PROFILE, GREY_PROFILE = _build_profiles()


def _chunk(kind: bytes, data: bytes) -> bytes:
    return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))


#: PNG colour types 0 (grey) and 4 (grey + alpha) need a grey profile
_ICCP = {
    grey: _chunk(b"iCCP", name + b"\0\0" + zlib.compress(profile, 9))
    for grey, name, profile in ((False, b"sRGB", SRGB_PROFILE), (True, b"sGrey", GREY_PROFILE))
}
_IHDR_END = 8 + 8 + 13 + 4  # signature, IHDR length and type, its data, its CRC


def tag_png(png: bytes) -> bytes:
    """The PNG with an ``iCCP`` chunk after its header: sRGB, or grey for a grey PNG.

    Parameters
    ----------
    png : bytes
        A PNG without colour information (as OpenCV writes it).

    Returns
    -------
    bytes
    """
    if png[12:16] != b"IHDR":
        raise ValueError("not a PNG: it does not start with a header chunk")
    grey = png[25] in (0, 4)  # IHDR colour type
    return png[:_IHDR_END] + _ICCP[grey] + png[_IHDR_END:]


def tag_jpeg(jpeg: bytes, *, grey: bool = False) -> bytes:
    """The JPEG with the sRGB (or grey) profile in an ``APP2 ICC_PROFILE`` segment.

    The segment goes after the start of image and a JFIF ``APP0``, as ICC.1
    Annex B places it; our profiles fit one segment.

    Parameters
    ----------
    jpeg : bytes
        A JPEG without colour information (as OpenCV writes it).
    grey : bool
        Tag with the grey profile (a one-channel JPEG).

    Returns
    -------
    bytes
    """
    if jpeg[:2] != b"\xff\xd8":
        raise ValueError("not a JPEG: it does not start with SOI")
    at = 2
    if jpeg[2:4] == b"\xff\xe0":  # JFIF APP0 first
        at = 4 + struct.unpack(">H", jpeg[4:6])[0]
    payload = b"ICC_PROFILE\0" + bytes((1, 1)) + (GREY_PROFILE if grey else SRGB_PROFILE)
    segment = b"\xff\xe2" + struct.pack(">H", len(payload) + 2) + payload
    return jpeg[:at] + segment + jpeg[at:]


# --- reading ---------------------------------------------------------------------------

_PROFILE_SPACE = {"L": b"GRAY", "RGB": b"RGB ", "CMYK": b"CMYK"}


def to_srgb(colour: np.ndarray, mode: str, icc: bytes) -> np.ndarray | None:
    """Colour in an embedded profile's space converted to sRGB.

    Parameters
    ----------
    colour : (H, W, C) uint8, uint16 or float32 ndarray
        The stored values (floats in [0, 1]); C = len(mode).
    mode : {"L", "RGB", "CMYK"}
    icc : bytes
        The embedded profile.

    Returns
    -------
    (H, W, 3) float32 ndarray, or None
        None when the profile is sRGB (or grey with the sRGB curve), broken, or for
        another colour space: then the numbers are sRGB as they are, as viewers take them.

    Notes
    -----
    A profile is taken for sRGB by what it does, never by its name (a linear
    "sRGB_g100" is not sRGB): its conversion of the colours of :func:`_probe` (every
    grey, and a 9-level cube) to sRGB must leave each within half an 8-bit level
    (a level through LittleCMS, which rounds to 8 bits).
    """
    profile = _source_profile(icc, mode)
    if profile is None:
        return None
    shaper = _matrix_shaper(icc)
    if shaper is not None:
        return shaper(colour)
    return np.divide(_cms_to_srgb(_to_uint8(colour), mode, profile), np.float32(255))


def _probe(mode: str) -> np.ndarray:
    """(1, N, C) uint8: every grey, and for RGB the colours of a 9-level cube."""
    grey = np.arange(256, dtype=np.uint8)
    if mode == "L":
        return grey[None, :, None]
    levels = np.minimum(np.arange(9) * 32, 255).astype(np.uint8)
    cube = np.stack(np.meshgrid(levels, levels, levels, indexing="ij"), -1).reshape(-1, 3)
    return np.concatenate([np.repeat(grey[:, None], 3, 1), cube])[None]


@lru_cache(maxsize=8)
def _source_profile(icc: bytes, mode: str):
    """The embedded profile, or None when it is sRGB, broken or for another colour space."""
    from PIL import ImageCms

    if icc[16:20] != _PROFILE_SPACE[mode]:
        return None
    try:
        profile = ImageCms.ImageCmsProfile(io.BytesIO(icc))
    except (ImageCms.PyCMSError, OSError, ValueError, TypeError):
        return None  # viewers ignore a broken profile too
    if mode == "CMYK":
        return profile
    probe = _probe(mode)
    shaper = _matrix_shaper(icc)
    if shaper is not None:
        srgb, tolerance = shaper(probe), 0.5
    else:
        srgb, tolerance = _cms_to_srgb(probe, mode, profile).astype(np.float32) / 255, 1.0
    grey = probe if mode == "RGB" else np.repeat(probe, 3, axis=2)
    if np.abs(srgb - grey / np.float32(255)).max() <= tolerance / 255:
        return None  # sRGB, whatever its name
    return profile


def _to_uint8(a: np.ndarray) -> np.ndarray:
    """uint8, uint16 or float [0, 1] to uint8, rounded (LittleCMS works at 8 bits here)."""
    if a.dtype == np.uint8:
        return a
    gain = 255 / 65535 if a.dtype == np.uint16 else 255.0
    return cv2.convertScaleAbs(np.ascontiguousarray(a), alpha=gain).reshape(a.shape)


@lru_cache(maxsize=8)
def _cms_transform(profile, mode: str):
    from PIL import ImageCms

    srgb = ImageCms.createProfile("sRGB")
    return ImageCms.buildTransform(
        profile, srgb, mode, "RGB", ImageCms.Intent.PERCEPTUAL, flags=ImageCms.Flags.NOCACHE
    )


def _cms_to_srgb(colour: np.ndarray, mode: str, profile) -> np.ndarray:
    """8-bit colour through LittleCMS to 8-bit sRGB."""
    from PIL import Image, ImageCms

    im = Image.fromarray(colour[..., 0] if mode == "L" else colour, mode)
    try:
        out = ImageCms.applyTransform(im, _cms_transform(profile, mode))
    except ImageCms.PyCMSError:  # the profile cannot be used after all: take the numbers as sRGB
        return colour if mode == "RGB" else np.asarray(im.convert("RGB"))
    return np.asarray(out)


def _icc_tags(icc: bytes) -> dict[bytes, bytes]:
    (count,) = struct.unpack_from(">I", icc, 128)
    tags = {}
    for i in range(count):
        sig, offset, size = struct.unpack_from(">4sII", icc, 132 + 12 * i)
        tags[sig] = icc[offset : offset + size]
    return tags


def _xyz(tag: bytes) -> np.ndarray:
    if tag[:4] != b"XYZ ":
        raise ValueError("not an XYZ tag")
    return np.array(struct.unpack_from(">3i", tag, 8), np.float64) / 65536.0


def _tone_curve(tag: bytes) -> Callable[[np.ndarray], np.ndarray]:
    """An ICC 'curv' or 'para' tag as a function on [0, 1]."""
    kind = tag[:4]
    if kind == b"curv":
        (n,) = struct.unpack_from(">I", tag, 8)
        if n == 0:
            return lambda x: x
        if n == 1:
            gamma = np.float32(struct.unpack_from(">H", tag, 12)[0] / 256.0)
            return lambda x: np.power(x, gamma)
        table = np.frombuffer(tag, ">u2", n, 12).astype(np.float32) / 65535.0
        grid = np.linspace(0.0, 1.0, n, dtype=np.float32)
        return lambda x: np.interp(x, grid, table).astype(np.float32)
    if kind == b"para":
        (ftype,) = struct.unpack_from(">H", tag, 8)
        count = {0: 1, 1: 3, 2: 4, 3: 5, 4: 7}[ftype]
        p = [v / 65536.0 for v in struct.unpack_from(f">{count}i", tag, 12)]
        # every type as Y = (aX + b)^g + e for X >= d, else cX + f (ICC.1:2010, 10.18)
        g, a, b, c, d, e, f = {
            0: lambda g: (g, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0),
            1: lambda g, a, b: (g, a, b, 0.0, -b / a, 0.0, 0.0),
            2: lambda g, a, b, c: (g, a, b, 0.0, -b / a, c, c),
            3: lambda g, a, b, c, d: (g, a, b, c, d, 0.0, 0.0),
            4: lambda g, a, b, c, d, e, f: (g, a, b, c, d, e, f),
        }[ftype](*p)

        def curve(x: np.ndarray) -> np.ndarray:
            high = np.power(np.maximum(a * x + b, 0.0), np.float32(g)) + e
            return np.where(x >= d, high, c * x + f).astype(np.float32)

        return curve
    raise ValueError(f"unknown curve type {kind!r}")


def _srgb_encode(linear: np.ndarray) -> np.ndarray:
    """Linear light to sRGB code values (IEC 61966-2-1), clipping out-of-gamut colours.

    In OpenCV, whose element-wise operations use every core, on one channel view
    (its scalar arguments apply to the first channel only).
    """
    flat = np.ascontiguousarray(linear).reshape(linear.shape[0], -1)
    x = cv2.min(cv2.max(flat, 0.0), 1.0)
    out = cv2.addWeighted(cv2.pow(x, 1 / 2.4), 1.055, x, 0.0, -0.055)
    cv2.copyTo(cv2.multiply(x, 12.92), cv2.compare(x, 0.0031308, cv2.CMP_LE), out)
    return out.reshape(linear.shape)


@lru_cache(maxsize=1)
def _srgb_matrix() -> np.ndarray:
    """Linear sRGB -> PCS XYZ (D50): the colorants of the profile we write."""
    tags = _icc_tags(SRGB_PROFILE)
    return np.stack([_xyz(tags[t]) for t in (b"rXYZ", b"gXYZ", b"bXYZ")], axis=1)


class _MatrixShaper:
    """A matrix/TRC profile (most RGB and grey ones) applied in floats.

    Relative colorimetric, as LittleCMS does for such profiles: tone curves to
    linear light, a 3 x 3 matrix through the D50 connection space into linear
    sRGB, clipping, the sRGB curve. Integer data goes through the curves by table.
    """

    def __init__(self, curves: list[Callable], matrix: np.ndarray | None) -> None:
        self.curves = curves
        self.matrix = matrix  # None for grey: Y maps to R = G = B
        self._tables: dict[np.dtype, np.ndarray] = {}

    def _table(self, dtype: np.dtype) -> np.ndarray:
        if dtype not in self._tables:
            grid = np.linspace(0.0, 1.0, np.iinfo(dtype).max + 1, dtype=np.float32)
            self._tables[dtype] = np.stack([curve(grid) for curve in self.curves], axis=-1)
        return self._tables[dtype]

    def __call__(self, colour: np.ndarray) -> np.ndarray:
        """(H, W, C) stored values (floats in [0, 1]) -> (H, W, 3) float32 sRGB."""
        if colour.dtype == np.uint8:
            linear = cv2.LUT(np.ascontiguousarray(colour), self._table(colour.dtype)[None])
        elif colour.dtype == np.uint16:
            table = self._table(colour.dtype)
            linear = np.stack([table[colour[..., i], i] for i in range(colour.shape[2])], -1)
        else:
            linear = np.stack([c(colour[..., i]) for i, c in enumerate(self.curves)], -1)
        linear = linear.reshape(*colour.shape[:2], -1).astype(np.float32, copy=False)
        if self.matrix is None:
            linear = cv2.cvtColor(linear[..., 0], cv2.COLOR_GRAY2RGB)
        else:
            linear = cv2.transform(linear, self.matrix)
        return _srgb_encode(linear)


@lru_cache(maxsize=8)
def _matrix_shaper(icc: bytes) -> _MatrixShaper | None:
    """The profile as a _MatrixShaper, or None for LUT-based profiles (and CMYK),
    which go through LittleCMS at 8 bits."""
    try:
        tags = _icc_tags(icc)
        if b"A2B0" in tags:
            return None
        if icc[16:20] == b"GRAY":
            return _MatrixShaper([_tone_curve(tags[b"kTRC"])], None)
        if icc[16:20] != b"RGB ":
            return None
        curves = [_tone_curve(tags[t]) for t in (b"rTRC", b"gTRC", b"bTRC")]
        to_pcs = np.stack([_xyz(tags[t]) for t in (b"rXYZ", b"gXYZ", b"bXYZ")], axis=1)
    except (KeyError, ValueError, struct.error, ZeroDivisionError):
        return None
    return _MatrixShaper(curves, (np.linalg.inv(_srgb_matrix()) @ to_pcs).astype(np.float32))
