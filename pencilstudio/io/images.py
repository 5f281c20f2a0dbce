"""Images in and out: the one place where files become float32 arrays and back.

Every photograph leaves :func:`load_image` as (H, W, 3) float32 sRGB in [0, 1],
upright (EXIF orientation applied), on white paper (alpha composited) and
colour-managed (an embedded ICC profile converted to sRGB by :mod:`~pencilstudio.io.icc`).
Masks and label images are read as data: oriented, but never colour-managed.

Decoding picks the fastest faithful reader: OpenCV for JPEG and PNG (it keeps
16 bits where Pillow drops them), tifffile for TIFF (with imagecodecs for every
compression: the values as stored, of any type, their orientation and alpha left
to us; OpenCV's libtiff turns and premultiplies 8-bit ones itself), Pillow for
the rest and as the fallback. The header is always read first (a JPEG's by
libjpeg-turbo through simplejpeg, Pillow reading it too only when the file holds
metadata; every other file's by Pillow), so the declared size is checked before
a single pixel is decoded.

:func:`save_image` writes PNG, JPEG or TIFF atomically: the encoded bytes go to a
temporary file in the destination folder, which then replaces the target.
"""

from __future__ import annotations

import functools
import io
import os
import struct
import threading
import warnings
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path
from typing import TYPE_CHECKING, BinaryIO

import cv2
import numpy as np

from pencilstudio.errors import PencilError, TooLarge
from pencilstudio.io import icc
from pencilstudio.io.atomic import atomic_file

if TYPE_CHECKING:
    from PIL import Image

MAX_PIXELS = 100_000_000
#: extension -> bit depths it can hold
SAVE_FORMATS: dict[str, tuple[int, ...]] = {
    ".png": (8, 16),
    ".jpg": (8,),
    ".jpeg": (8,),
    ".tif": (8, 16),
    ".tiff": (8, 16),
}
_READABLE = "JPEG, PNG, TIFF, WebP or BMP"
_TIFF_MAGIC = (b"II*\x00", b"MM\x00*")
_PNG_END = b"IEND\xaeB`\x82"
_CV2_MAX_PIXELS = 1 << 30  # OpenCV's CV_IO_MAX_IMAGE_PIXELS default
#: The sRGB tag goes into a PNG's or JPEG's first bytes (after its header, or
#: OpenCV's JFIF segment); tagging that much of a file tags the file.
_TAG_WITHIN = 1 << 16
# Pillow fails in many ways on a damaged file
_DECODE_ERRORS = (OSError, SyntaxError, ValueError, EOFError, IndexError, TypeError, struct.error)


@dataclass(frozen=True)
class _Raw:
    """Decoded pixels before any conversion."""

    colour: np.ndarray  # (H, W, C) uint8, uint16 or float32; C = len(mode)
    mode: str  # "L", "RGB" or "CMYK"
    format: str  # "JPEG", "PNG", "TIFF", ...
    alpha: np.ndarray | None = None  # (H, W), same dtype as colour
    premultiplied: bool = False
    icc: bytes | None = None


# ---------------------------------------------------------------------------
# public API


def load_image(path: str | os.PathLike, *, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """Read a photograph as sRGB floats.

    Parameters
    ----------
    path : str or path-like
        A JPEG, PNG, TIFF, WebP or BMP file: 8 or 16 bits, grey, palette, RGB,
        CMYK, with or without alpha.
    max_pixels : int
        Refuse images that declare more pixels than this, before decoding them.

    Returns
    -------
    (H, W, 3) float32 ndarray
        sRGB in [0, 1], upright, composited over white.

    Raises
    ------
    PencilError
        When the file is missing, unreadable, a folder, not an image, truncated,
        corrupt or too large; the message names the file and the reason.
    """
    return _photo(_decode(Path(path), max_pixels))


def load_resource(path: str | os.PathLike) -> np.ndarray:
    """:func:`load_image` of a PNG PencilStudio ships (a bundled texture): 8-bit
    grey or colour, opaque, untagged, so OpenCV alone decodes it to the same
    floats, without Pillow's reading of its header (and the imports of Pillow's
    PNG reader: 5-10 % of a small photo's fresh process). Anything else is read
    by :func:`load_image`.
    """
    px = cv2.imread(os.fspath(path), cv2.IMREAD_UNCHANGED)
    image = None if px is None else opaque_image(px)
    return load_image(path) if image is None else image


def opaque_image(px: np.ndarray) -> np.ndarray | None:
    """:func:`load_image`'s photograph of an opaque, untagged 8-bit grey or colour
    PNG as OpenCV decodes it (``px``: B, G, R), or None for other pixels."""
    if px.dtype != np.uint8 or not (px.ndim == 2 or (px.ndim == 3 and px.shape[2] == 3)):
        return None
    return _photo(_from_cv2(px, "PNG"))


def load_photo(path: str | os.PathLike, *, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """:func:`load_image`'s photograph, in the integers it was stored in where they
    need nothing but scaling to be it.

    An 8- or 16-bit RGB or grey file without alpha and without a colour profile to
    convert comes as (H, W, 3) uint8 or uint16, whose ``value / 255`` (``/ 65535``)
    is :func:`load_image`'s float, number for number; the engine converts it box
    by box (a 100 MP photo is 300 MB as decoded, 1.2 GB in floats). Other photos
    come as :func:`load_image` returns them.

    Parameters
    ----------
    path : str or path-like
    max_pixels : int

    Returns
    -------
    (H, W, 3) uint8, uint16 or float32 ndarray

    Raises
    ------
    PencilError
        As :func:`load_image`.
    """
    return _as_decoded(_decode(Path(path), max_pixels))


def decode_photo(data: bytes, name: str, *, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """:func:`load_photo` for a file's bytes already in memory (a project's photo):
    as decoded where the floats are only a scaling of it.

    Returns
    -------
    (H, W, 3) uint8, uint16 or float32 ndarray
    """
    return _as_decoded(_decode_bytes(data, name, max_pixels))


def _as_decoded(raw: _Raw) -> np.ndarray:
    """The photo of ``raw`` in its integers where they need only scaling, else as
    :func:`load_image` gives it."""
    plain = raw.alpha is None and raw.mode in ("L", "RGB") and raw.colour.dtype.kind == "u"
    if plain and raw.icc:  # a profile that converts (to_srgb of a pixel says so)
        plain = icc.to_srgb(raw.colour[:1, :1], raw.mode, raw.icc) is None
    if not plain:
        return _photo(raw)
    if raw.mode == "L":
        return cv2.cvtColor(np.ascontiguousarray(raw.colour[..., 0]), cv2.COLOR_GRAY2RGB)
    return np.ascontiguousarray(raw.colour)


def decode_image(data: bytes, name: str, *, max_pixels: int = MAX_PIXELS) -> np.ndarray:
    """:func:`load_image` for a file's bytes already in memory (a project's photo).

    Parameters
    ----------
    data : bytes
        The whole file.
    name : str
        The file name, for messages.
    max_pixels : int

    Returns
    -------
    (H, W, 3) float32 ndarray
    """
    return _photo(_decode_bytes(data, name, max_pixels))


def _decode_bytes(data: bytes, name: str, max_pixels: int) -> _Raw:
    if not data:
        raise PencilError(f"{name}: the file is empty")
    return _decode_stream(io.BytesIO(data), name, max_pixels, False)


def _photo(raw: _Raw) -> np.ndarray:
    rgb = _to_srgb(raw)
    if raw.alpha is not None:
        rgb = composite(rgb, _to_float(raw.alpha), raw.premultiplied, paper=1.0)
    return rgb


def load_mask(
    path: str | os.PathLike, shape: tuple[int, int], *, max_pixels: int = MAX_PIXELS
) -> np.ndarray:
    """Read a grey mask (white = 1, black = 0) that must match a photo's size.

    A colour mask is reduced to its luma (Rec. 601); transparent pixels count as
    black, so a cut-out with alpha works as a foreground mask.

    Parameters
    ----------
    path : str or path-like
    shape : (H, W)
        The photograph's size.
    max_pixels : int

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]
    """
    path = Path(path)
    raw = _decode(path, max_pixels)
    _check_shape(path, raw.colour.shape[:2], shape, "mask")
    colour = _to_float(raw.colour)
    if raw.mode == "CMYK":
        colour = _cmyk_to_rgb(colour)
    grey = colour[..., 0] if colour.shape[2] == 1 else cv2.cvtColor(colour, cv2.COLOR_RGB2GRAY)
    if raw.alpha is not None:
        grey = composite(grey, _to_float(raw.alpha), raw.premultiplied, paper=0.0)
    return np.ascontiguousarray(grey)


def load_labels(
    path: str | os.PathLike, shape: tuple[int, int], *, max_pixels: int = MAX_PIXELS
) -> np.ndarray:
    """Read an object label image: 0 = background, 1..N objects (larger = nearer).

    A grey 8- or 16-bit image (PNG or TIFF) or a palette PNG, whose indices are the
    labels. An RGB image whose three channels are equal is accepted as grey.

    Parameters
    ----------
    path : str or path-like
    shape : (H, W)
        The photograph's size.
    max_pixels : int

    Returns
    -------
    (H, W) uint8 or uint16 ndarray
    """
    path = Path(path)
    raw = _decode(path, max_pixels, palette_indices=True)
    why = "labels must be a grey image of whole numbers (0 = background, 1..N objects)"
    if raw.format == "JPEG":
        raise PencilError(f"{path}: {why}; JPEG compression changes the numbers, use PNG")
    if raw.colour.dtype.kind == "f":
        raise PencilError(f"{path}: {why}, not floating-point values")
    colour = raw.colour
    if raw.mode != "L":
        if raw.mode != "RGB" or not (
            np.array_equal(colour[..., 0], colour[..., 1])
            and np.array_equal(colour[..., 0], colour[..., 2])
        ):
            raise PencilError(f"{path}: {why}, not a colour image")
    _check_shape(path, colour.shape[:2], shape, "label image")
    return np.ascontiguousarray(colour[..., 0])


def save_image(
    path: str | os.PathLike, image: np.ndarray, *, bit_depth: int = 8, quality: int = 95
) -> None:
    """Write an image atomically: a finished file or none at all.

    Parameters
    ----------
    path : str or path-like
        The extension picks the format: .png (8/16 bit), .jpg/.jpeg (8 bit),
        .tif/.tiff (8/16 bit, deflated); every file is tagged sRGB (an ICC
        profile; grey images a grey profile with the sRGB curve).
    image : (H, W, 3) or (H, W) float ndarray
        RGB or grey in [0, 1]; values outside are clipped, then rounded.
    bit_depth : {8, 16}
    quality : int
        JPEG quality, 1..100.

    Raises
    ------
    PencilError
        For an unknown extension, a depth the format cannot hold, a missing
        folder, or a failed write; no partial file is left behind.
    """
    a = np.asarray(image)
    if a.dtype.kind != "f":
        raise TypeError(f"save_image takes float images in [0, 1], not {a.dtype}")
    if a.ndim == 3 and a.shape[2] == 1:
        a = a[..., 0]
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 3)) or 0 in a.shape:
        raise ValueError(f"save_image takes (H, W, 3) or (H, W) images, not {a.shape}")
    pixels = Pixels(path, a.shape, bit_depth=bit_depth, quality=quality)
    pixels.put(0, a)
    pixels.save()


class Pixels:
    """An image file's integer pixels, filled band by band, then written atomically.

    :func:`save_image` is ``Pixels(path, image.shape, ...)``, ``put(0, image)``,
    ``save()``: a drawing rendered in bands of rows writes the same file without
    its floats ever being whole (a 100 MP drawing: 300 MB of pixels, not 1.2 GB).

    ``path``, ``bit_depth`` and ``quality`` are :func:`save_image`'s, checked here
    (a PencilError before any pixel is made); ``shape`` is (H, W, 3) or (H, W).
    ``pixels``: the file's integers already made, of ``shape`` and ``bit_depth``
    (RGB in OpenCV's B, G, R order, as :attr:`pixels` holds them), kept, not copied.
    """

    def __init__(
        self,
        path: str | os.PathLike,
        shape: tuple[int, ...],
        *,
        bit_depth: int = 8,
        quality: int = 95,
        pixels: np.ndarray | None = None,
    ) -> None:
        path = Path(path)
        ext = path.suffix.lower()
        if path.is_dir():
            raise PencilError(f"{path}: is a folder; give a file name to save to")
        if ext not in SAVE_FORMATS:
            known = ", ".join(SAVE_FORMATS)
            what = f"'{path.suffix}' files" if path.suffix else "a file without extension"
            raise PencilError(f"{path}: cannot save {what}; use one of {known}")
        if bit_depth not in (8, 16):
            raise PencilError(f"{path}: bit depth must be 8 or 16, not {bit_depth!r}")
        if bit_depth not in SAVE_FORMATS[ext]:
            raise PencilError(
                f"{path}: JPEG holds only 8 bits per channel; save 16 bits as .png or .tif"
            )
        if isinstance(quality, bool) or not isinstance(quality, int) or not 1 <= quality <= 100:
            raise PencilError(
                f"{path}: JPEG quality must be a whole number from 1 to 100, not {quality!r}"
            )
        _check_folder(path)
        self.path, self.bit_depth, self.quality = path, bit_depth, quality
        dtype = np.uint8 if bit_depth == 8 else np.uint16
        if pixels is None:
            pixels = np.empty(tuple(shape), dtype)
        elif pixels.shape != tuple(shape) or pixels.dtype != dtype:
            want = f"{np.dtype(dtype)} {tuple(shape)}"
            raise ValueError(f"pixels must be {want}, not {pixels.dtype} {pixels.shape}")
        self.pixels = pixels  # RGB as B, G, R: what OpenCV's encoders take

    def put(self, y0: int, rows: np.ndarray) -> None:
        """Rows ``y0 ..`` of the image, floats in [0, 1] (clipped, then rounded)."""
        out = self.pixels[y0 : y0 + rows.shape[0]]
        band = quantize(rows, self.bit_depth)
        if band.ndim == 3:
            cv2.cvtColor(band, cv2.COLOR_RGB2BGR, dst=out)
        else:
            out[...] = band

    def save(self, path: str | os.PathLike | None = None) -> None:
        """Encode and write the file (atomically), at its path or at ``path`` (a
        file of the same type: a staged copy of it)."""
        path, pixels = (self.path if path is None else Path(path)), self.pixels
        _check_folder(path)
        grey = pixels.ndim == 2
        ext = path.suffix.lower()
        with atomic_file(path) as f:
            if ext in (".tif", ".tiff"):
                _write_tiff(f, pixels if grey else pixels[..., ::-1], grey)
                return
            jpeg = ext in (".jpg", ".jpeg")
            params = [cv2.IMWRITE_JPEG_QUALITY, self.quality] if jpeg else []
            for part in encode_tagged(path, ext, pixels, params):
                f.write(part)


def encode_tagged(name, ext: str, pixels: np.ndarray, params: Sequence[int] = ()) -> list:
    """A PNG or JPEG of integer pixels (RGB in OpenCV's B, G, R order) tagged sRGB
    (grey ones with the grey profile), so that colour-managed readers (Krita, GIMP)
    take the numbers as sRGB: the file's first bytes, which hold the tag, and the
    rest as OpenCV encoded it (not copied: a 100 MP drawing's PNG is a few hundred
    MB).

    Raises
    ------
    PencilError
        When OpenCV's encoder fails (``name``: the file's, for the message).
    """
    ok, encoded = cv2.imencode(ext, pixels, list(params))
    if not ok:
        raise PencilError(f"{name}: the {ext[1:].upper()} encoder failed")
    grey = pixels.ndim == 2
    tag = icc.tag_png if ext == ".png" else functools.partial(icc.tag_jpeg, grey=grey)
    data = encoded.reshape(-1)
    head = min(data.size, _TAG_WITHIN)
    return [tag(data[:head].tobytes()), data[head:].data]


def _write_tiff(f: BinaryIO, pixels: np.ndarray, grey: bool) -> None:
    """A deflated, predicted TIFF of RGB (or grey) pixels with the sRGB (or grey) profile."""
    import tifffile

    tifffile.imwrite(
        f,
        pixels,
        photometric="minisblack" if grey else "rgb",
        compression="zlib",
        compressionargs={"level": 1},
        predictor=True,
        rowsperstrip=64,
        maxworkers=2,
        iccprofile=icc.GREY_PROFILE if grey else icc.SRGB_PROFILE,
        metadata=None,
        software="PencilStudio",
    )


# ---------------------------------------------------------------------------
# reading


def _decode(path: Path, max_pixels: int, *, palette_indices: bool = False) -> _Raw:
    """Pixels of the file's first image, upright, in their stored type."""
    if path.is_dir():
        raise PencilError(f"{path}: is a folder, not an image file")
    try:
        with open(path, "rb") as f:
            return _decode_stream(f, path, max_pixels, palette_indices, named=True)
    except FileNotFoundError:
        raise PencilError(f"{path}: no such file") from None
    except PermissionError:
        raise PencilError(f"{path}: permission denied") from None
    except OSError as e:
        raise PencilError(f"{path}: cannot read it ({e.strerror or e})") from None


def _decode_stream(
    f: BinaryIO, name: str | Path, max_pixels: int, palette_indices: bool, *, named: bool = False
) -> _Raw:
    """``named``: ``f`` is the file at the path ``name``."""
    if f.read(4) in _TIFF_MAGIC:
        raw, orientation = _decode_tiff(f, name, max_pixels, palette_indices)
        if raw is not None:
            return _orient(raw, orientation)
    f.seek(0)
    raw, orientation = _decode_common(f, name, max_pixels, palette_indices, named=named)
    return _orient(raw, orientation)


def _check_size(path: Path, width: int, height: int, max_pixels: int) -> None:
    if width * height > max_pixels:
        raise TooLarge(
            f"{path}: the image declares {width} x {height} = {width * height:,} pixels, "
            f"over the limit of {max_pixels:,}",
            width,
            height,
            max_pixels,
        )


def _check_shape(path: Path, got: tuple[int, ...], want: tuple[int, int], what: str) -> None:
    if tuple(got) != tuple(want):
        raise PencilError(
            f"{path}: the {what} is {got[1]} x {got[0]} pixels "
            f"but the photo is {want[1]} x {want[0]}"
        )


_PILLOW_LOCK = threading.Lock()


@contextmanager
def _pillow_quiet():
    """Pillow without its warnings and its decompression-bomb check.

    We check max_pixels ourselves, before decoding: Pillow's bomb warning would
    leak to the user and its error would refuse images the caller allowed; its
    warnings about damaged files ("Corrupt EXIF data") become our one-line
    errors or nothing. Both switches are global, so the lock serialises this
    module's Pillow calls.
    """
    from PIL import Image

    with _PILLOW_LOCK, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        saved = Image.MAX_IMAGE_PIXELS
        Image.MAX_IMAGE_PIXELS = None
        try:
            yield
        finally:
            Image.MAX_IMAGE_PIXELS = saved


def _decode_common(
    f: BinaryIO, path: Path, max_pixels: int, palette_indices: bool, *, named: bool = False
) -> tuple[_Raw, int]:
    """JPEG, PNG, WebP, BMP and the TIFFs tifffile cannot read. ``named``: ``f`` is
    the file at ``path``, which Pillow then opens by its name: it imports the reader
    its extension names first (or others if that one declines), not the five it
    imports for a stream (10-15 ms of a small photo's fresh process). A JPEG
    without metadata is read without Pillow (:func:`_plain_jpeg`)."""
    data = decoded = None
    if f.read(3) == b"\xff\xd8\xff":
        f.seek(0)
        data = f.read()
        decoded, tagged = _plain_jpeg(data, path, max_pixels)
        if decoded is not None and not tagged:
            return decoded, 1
    from PIL import Image, UnidentifiedImageError

    f.seek(0)
    with _pillow_quiet():
        try:
            im = Image.open(path if named else f)
        except UnidentifiedImageError:
            if f.seek(0, io.SEEK_END) == 0:
                raise PencilError(f"{path}: the file is empty") from None
            f.seek(0)
            if _has_image_signature(f.read(16)):
                raise PencilError(f"{path}: the file is truncated or damaged") from None
            raise PencilError(f"{path}: not an image PencilStudio can read ({_READABLE})") from None
        except _DECODE_ERRORS as e:
            if isinstance(e, OSError) and e.errno is not None:
                raise  # a real read error: reported by _decode
            raise PencilError(f"{path}: the file is truncated or damaged") from None
    with im:
        width, height = im.size
        _check_size(path, width, height, max_pixels)
        orientation = _exif_orientation(im)
        icc = im.info.get("icc_profile") or None
        raw = None
        if decoded is not None and im.format == "JPEG" and im.mode == decoded.mode:
            raw = decoded  # (the pixels _decode_cv2 would decode)
        elif _cv2_is_faithful(im, palette_indices) and width * height <= _CV2_MAX_PIXELS:
            if data is None:
                f.seek(0)
                data = f.read()
            # a PNG cut short makes libpng print to stderr: Pillow says "truncated"
            if im.format != "PNG" or _PNG_END in data[-1024:]:
                raw = _decode_cv2(data, im.mode)
                # Pillow would fill a whole PNG's missing rows with black
                if raw is None and im.format == "PNG":
                    raise PencilError(f"{path}: the file is truncated or damaged")
        if raw is not None and raw.colour.shape[:2] != (height, width):
            raw = None
        if raw is None:
            raw = _decode_pillow(im, path, palette_indices)
    return replace(raw, icc=icc), orientation


def _has_image_signature(head: bytes) -> bool:
    """Whether a file starts like one of the formats we read."""
    return head.startswith((b"\x89PNG\r\n\x1a\n", b"\xff\xd8\xff", b"BM", *_TIFF_MAGIC)) or (
        head[:4] == b"RIFF" and head[8:12] == b"WEBP"
    )


def _cv2_is_faithful(im: Image.Image, palette_indices: bool) -> bool:
    """Whether OpenCV reads this file as it is (faster than Pillow, and in 16 bits)."""
    if im.format == "JPEG":
        return im.mode in ("RGB", "L")
    if im.format == "PNG":
        # OpenCV drops a grey PNG's transparent key and expands palettes
        grey_key = im.mode in ("1", "L", "I", "I;16") and "transparency" in im.info
        return not grey_key and not (palette_indices and im.mode in ("P", "PA"))
    return False


def _plain_jpeg(data: bytes, path: Path, max_pixels: int) -> tuple[_Raw | None, bool]:
    """A grey or colour JPEG decoded as :func:`_decode_cv2` decodes it once Pillow
    has read its header, without Pillow (whose imports are a tenth of a small
    photo's fresh process): ``(raw, tagged)``, ``tagged`` when the file holds
    metadata (EXIF, XMP, an ICC profile), whose orientation and profile Pillow
    reads then. ``(None, False)`` leaves the file to Pillow: CMYK, a header
    libjpeg-turbo reads only with a warning, a file of several pictures (MPO), a
    decode that fails or disagrees with the header.

    Raises
    ------
    TooLarge
        When the header declares more than ``max_pixels``, before decoding.
    """
    import simplejpeg

    if b"MPF\x00" in data:  # (Pillow reads a multi-picture file as MPO)
        return None, False
    try:
        height, width, space, _ = simplejpeg.decode_jpeg_header(data)
    except Exception:  # (ValueError, or what a damaged header makes it raise)
        return None, False
    _check_size(path, width, height, max_pixels)
    if space not in ("Gray", "YCbCr", "RGB") or width * height > _CV2_MAX_PIXELS:
        return None, False
    mode = "L" if space == "Gray" else "RGB"
    try:
        px, kinds, _ = cv2.imdecodeWithMetadata(np.frombuffer(data, np.uint8), _jpeg_flags(mode))
    except cv2.error:
        return None, False
    if px is None or px.shape[:2] != (height, width):
        return None, False
    return _jpeg_raw(px), len(kinds) > 0


def _jpeg_flags(mode: str) -> int:
    """OpenCV's flags for a JPEG of Pillow's ``mode``: straight to RGB (or grey);
    the orientation is applied by _orient, for all formats."""
    flags = cv2.IMREAD_GRAYSCALE if mode == "L" else cv2.IMREAD_COLOR_RGB
    return flags | cv2.IMREAD_IGNORE_ORIENTATION


def _jpeg_raw(px: np.ndarray) -> _Raw:
    return _Raw(px[..., None], "L", "JPEG") if px.ndim == 2 else _Raw(px, "RGB", "JPEG")


def _decode_cv2(data: bytes, mode: str) -> _Raw | None:
    """Decode a JPEG or PNG with OpenCV; None if it fails."""
    jpeg = data[:2] == b"\xff\xd8"
    flags = _jpeg_flags(mode) if jpeg else cv2.IMREAD_UNCHANGED
    try:
        px = cv2.imdecode(np.frombuffer(data, np.uint8), flags)
    except cv2.error:
        return None
    if px is None:
        return None
    return _jpeg_raw(px) if jpeg else _from_cv2(px, "PNG")


def _from_cv2(px: np.ndarray, fmt: str) -> _Raw:
    """OpenCV's grey / BGR / BGRA as our _Raw."""
    if px.ndim == 2:
        return _Raw(px[..., None], "L", fmt)
    if px.shape[2] == 4:
        return _Raw(cv2.cvtColor(px, cv2.COLOR_BGRA2RGB), "RGB", fmt, alpha=px[..., 3])
    return _Raw(cv2.cvtColor(px, cv2.COLOR_BGR2RGB, dst=px), "RGB", fmt)  # (in place)


def _decode_pillow(im: Image.Image, path: Path, palette_indices: bool) -> _Raw:
    with _pillow_quiet():
        try:
            im.load()
        except _DECODE_ERRORS as e:
            detail = "" if "truncated" in str(e) else f" ({e})"
            raise PencilError(f"{path}: the file is truncated or damaged{detail}") from None
    fmt, mode, key = im.format or "?", im.mode, im.info.get("transparency")
    if mode in ("P", "PA") and palette_indices:
        indices = np.asarray(im)
        return _Raw(indices.reshape(*indices.shape[:2], -1)[..., :1], "L", fmt)
    if mode.startswith("I;16") or mode in ("I", "F"):
        a = np.asarray(im)
        a = a.astype(np.float32) if mode == "F" else np.clip(a, 0, 65535).astype(np.uint16)
        alpha = None if key is None else np.where(a == key, 0, 65535).astype(np.uint16)
        return _Raw(a[..., None], "L", fmt, alpha=alpha)
    try:
        if mode == "1":
            im, mode = im.convert("L"), "L"
        if mode in ("P", "PA"):
            mode = "RGBA" if mode == "PA" or key is not None else "RGB"
            im = im.convert(mode)
        elif mode in ("L", "RGB") and key is not None:
            mode = "LA" if mode == "L" else "RGBA"
            im = im.convert(mode)
        elif mode not in ("L", "LA", "RGB", "RGBA", "CMYK"):
            mode = "RGBA" if "A" in mode or "a" in mode else "RGB"
            im = im.convert(mode)
    except ValueError:
        raise PencilError(f"{path}: its colour mode {im.mode} is not supported") from None
    a = np.asarray(im)
    if a.ndim == 2:
        a = a[..., None]
    if mode in ("LA", "RGBA"):
        return _Raw(a[..., :-1], mode[:-1], fmt, alpha=a[..., -1])
    return _Raw(a, mode, fmt)


def _fraction(a: np.ndarray) -> np.ndarray:
    """Samples of any other integer or float type as float32 in [0, 1]: integers as
    a fraction of their type's largest value (negative ones are black), floats as
    they are (clipped later)."""
    if a.dtype.kind == "f":
        return a.astype(np.float32)
    out = np.divide(a, np.iinfo(a.dtype).max, dtype=np.float64)
    return np.clip(out, 0.0, 1.0, out=out).astype(np.float32)


def _exif_orientation(im: Image.Image) -> int:
    from PIL import Image

    try:
        if im.format == "PNG":  # Pillow's PNG getexif() would decode the whole image
            data = im.info.get("exif")
            exif = Image.Exif()
            if data:
                exif.load(data)
        else:
            exif = im.getexif()
        value = int(exif.get(0x0112, 1))
    except Exception:  # a broken EXIF block only costs the orientation
        return 1
    return value if 1 <= value <= 8 else 1


def _decode_tiff(
    f: BinaryIO, path: Path, max_pixels: int, palette_indices: bool
) -> tuple[_Raw | None, int]:
    """A TIFF read by tifffile (any compression, sample type, planar or tiled);
    (None, 1) leaves it to Pillow."""
    import tifffile

    f.seek(0)
    try:
        tif = tifffile.TiffFile(f)
    except Exception:  # not parseable by tifffile: Pillow decides what is wrong
        return None, 1
    with tif:
        try:
            page = tif.pages.first
        except Exception:  # no readable first page: damaged, or for Pillow
            return None, 1
        _check_size(path, page.imagewidth, page.imagelength, max_pixels)
        tags = page.tags
        orientation = int(tags.valueof(274, 1) or 1)
        icc = tags.valueof(34675) or None
        raw = _tiff_pixels(page, palette_indices)
    if raw is None:
        return None, 1
    return replace(raw, icc=icc if isinstance(icc, bytes) else None), orientation


def _tiff_pixels(page, palette_indices: bool) -> _Raw | None:
    photometric, samples = int(page.photometric), page.samplesperpixel
    extras = tuple(int(e) for e in page.extrasamples)
    colour_samples = {0: 1, 1: 1, 2: 3, 3: 1, 5: 4}.get(photometric)  # MINISWHITE..SEPARATED
    if colour_samples is None or samples < colour_samples or page.axes not in ("YX", "YXS", "SYX"):
        return None
    try:
        a = page.asarray()
    except Exception:  # damaged, or a feature tifffile lacks: Pillow decides
        return None
    if page.axes == "SYX":
        a = np.moveaxis(a, 0, -1)
    if a.ndim == 2:
        a = a[..., None]
    if a.dtype == bool:
        a = a.astype(np.uint8) * 255
    elif a.dtype.kind in "iuf" and a.dtype not in (np.uint8, np.uint16):
        a = _fraction(a)
    elif a.dtype not in (np.uint8, np.uint16):  # complex: Pillow decides
        return None
    colour, alpha = a[..., :colour_samples], None
    if samples > colour_samples and extras and extras[0] in (1, 2):
        alpha = a[..., colour_samples]
    if photometric == 0:  # MINISWHITE
        colour = (1.0 if colour.dtype.kind == "f" else np.iinfo(colour.dtype).max) - colour
    if photometric == 3 and not palette_indices:
        return _palette_colours(page.colormap, colour[..., 0])
    mode = {1: "L", 3: "RGB", 4: "CMYK"}[colour_samples]
    return _Raw(colour, mode, "TIFF", alpha=alpha, premultiplied=bool(extras) and extras[0] == 1)


def _palette_colours(colormap: np.ndarray | None, indices: np.ndarray) -> _Raw | None:
    """A TIFF colour map applied; many writers store 8-bit entries, some times 256."""
    if colormap is None:
        return None
    cmap = np.asarray(colormap)
    if cmap.max() < 256:
        cmap = cmap.astype(np.uint8)
    elif not (cmap % 256).any():
        cmap = (cmap >> 8).astype(np.uint8)
    return _Raw(np.moveaxis(cmap[:, indices], 0, -1), "RGB", "TIFF")


# ---------------------------------------------------------------------------
# orientation and conversion

_ORIENTATIONS: dict[int, Callable[[np.ndarray], np.ndarray]] = {
    2: lambda a: cv2.flip(a, 1),  # mirrored left-right
    3: lambda a: cv2.rotate(a, cv2.ROTATE_180),
    4: lambda a: cv2.flip(a, 0),  # mirrored top-bottom
    5: cv2.transpose,
    6: lambda a: cv2.rotate(a, cv2.ROTATE_90_CLOCKWISE),  # the camera was held on its side
    7: lambda a: cv2.flip(cv2.transpose(a), -1),  # transversed
    8: lambda a: cv2.rotate(a, cv2.ROTATE_90_COUNTERCLOCKWISE),
}


def _orient(raw: _Raw, orientation: int) -> _Raw:
    """Apply the EXIF orientation (OpenCV copies fast where strided views convert slowly)."""
    turn = _ORIENTATIONS.get(orientation)
    if turn is None:
        return raw

    def turned(a: np.ndarray) -> np.ndarray:
        out = turn(np.ascontiguousarray(a))
        return out.reshape(*out.shape[:2], *a.shape[2:])  # OpenCV drops a last axis of 1

    alpha = None if raw.alpha is None else turned(raw.alpha)
    return replace(raw, colour=turned(raw.colour), alpha=alpha)


def _to_float(a: np.ndarray) -> np.ndarray:
    """uint8 / uint16 / float to contiguous float32 in [0, 1]."""
    if a.dtype == np.uint8:
        return np.divide(a, np.float32(255), dtype=np.float32, order="C")
    if a.dtype == np.uint16:
        return np.divide(a, np.float32(65535), dtype=np.float32, order="C")
    out = np.nan_to_num(np.array(a, dtype=np.float32, order="C"), copy=False, nan=0.0)
    return np.clip(out, 0.0, 1.0, out=out)


def composite(
    colour: np.ndarray, alpha: np.ndarray, premultiplied: bool = False, *, paper: float = 1.0
) -> np.ndarray:
    """Colour over a plain paper value (1 = white): the one rule for transparency.

    A photo's transparent parts are drawn on white paper, whether it comes from a
    file (:func:`load_image`, the command line) or as an array
    (:func:`pencilstudio.render`); a mask's count as black (``paper=0``).

    Parameters
    ----------
    colour : (H, W, C) or (H, W) float32 ndarray
        In [0, 1], as stored (sRGB-encoded for a photo).
    alpha : (H, W) float32 ndarray
        Coverage in [0, 1].
    premultiplied : bool
        Whether ``colour`` is already multiplied by ``alpha``.
    paper : float

    Returns
    -------
    ndarray of ``colour``'s shape
    """
    a = alpha[..., None] if colour.ndim == 3 else alpha
    out = colour if premultiplied else colour * a
    if paper:
        out += paper * (1.0 - a)
    return out


def _cmyk_to_rgb(cmyk: np.ndarray) -> np.ndarray:
    """Uncalibrated CMYK (ink amounts in [0, 1]) to RGB, for files without a profile."""
    white = 1.0 - cmyk[..., 3:]
    return (1.0 - cmyk[..., :3]) * white


def _to_srgb(raw: _Raw) -> np.ndarray:
    """The colour channels as (H, W, 3) float32 sRGB."""
    if raw.icc:
        stored = raw.colour if raw.colour.dtype.kind == "u" else _to_float(raw.colour)
        converted = icc.to_srgb(stored, raw.mode, raw.icc)
        if converted is not None:
            return converted
    colour = _to_float(raw.colour)
    if raw.mode == "L":
        return cv2.cvtColor(colour, cv2.COLOR_GRAY2RGB)
    if raw.mode == "CMYK":
        return _cmyk_to_rgb(colour)
    return colour


# ---------------------------------------------------------------------------
# writing


def quantize(image: np.ndarray, bit_depth: int) -> np.ndarray:
    """Float [0, 1] (or bool) to uint8 or uint16: clipped, rounded to nearest.

    Every writer converts with this, so a layered file's merged image and the
    drawing's PNG hold the same numbers.
    """
    top, depth = (255, cv2.CV_8U) if bit_depth == 8 else (65535, cv2.CV_16U)
    if image.dtype == np.bool_:
        return np.where(image, top, 0).astype(np.uint8 if bit_depth == 8 else np.uint16)
    a = np.ascontiguousarray(image, dtype=np.float32)
    return cv2.addWeighted(a, top, a, 0.0, 0.0, dtype=depth).reshape(a.shape)  # saturating


def _check_folder(path: Path) -> None:
    folder = path.parent
    if not folder.is_dir():
        if folder.exists():
            raise PencilError(f"{path}: {folder} is not a folder")
        raise PencilError(f"{path}: the folder {folder} does not exist")
