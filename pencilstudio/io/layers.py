r"""Layered export of a drawing: OpenRaster, Photoshop, layered TIFF, a folder of PNGs.

Every format holds the same stack, listed here from the top down:

==========================  ==========  =======  ========================================
layer                       blend       shown    what
==========================  ==========  =======  ========================================
object masks (nearest top)  normal      hidden   one grey layer per object, white inside
rho                         normal      hidden   operator mask of Eq. 10 (1 = D_M)
outline strength D          normal      hidden   D of Eq. 10
photograph                  normal      hidden   the original photo I
outline C^gamma             multiply    shown    the colour outline C of Eq. 11, raised
tone T                      normal      shown    the textured tone map of Eq. 7
==========================  ==========  =======  ========================================

The two visible layers composite to the drawing: multiplying C^gamma over T is
``P = C^gamma T``, Eq. 12, so a layered file opens looking exactly like the
flattened drawing, which is also stored as the merged image, number for number
the drawing's own PNG. Object layers carry the objects' names, and each holds its
object's own mask, whole where a nearer object covers it (a cup under its spoon).

A stack holds each layer as the files store it, in integers of the file's bit
depth (a 100 MP drawing's layers are about 1.4 GB at 8 bits, its floats were
5 GB), filled band by band as the engine renders them; the writers write a layer
at a time, holding one layer's encoded bytes (or two, encoded at once).

Every image in every format is tagged sRGB (an sRGB ICC profile, grey images a
grey one with the sRGB curve: :mod:`~pencilstudio.io.icc`), so 16-bit files open
in Krita and GIMP without a question and with the right colours.
"""

from __future__ import annotations

import os
import re
import shutil
import struct
import tempfile
import xml.etree.ElementTree as ET
import zipfile
import zlib
from collections import deque
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import IO

import cv2
import numpy as np

from pencilstudio.errors import PencilError
from pencilstudio.io.atomic import atomic_file
from pencilstudio.io.icc import SRGB_PROFILE
from pencilstudio.io.images import encode_tagged, quantize

__all__ = [
    "LAYER_FORMATS",
    "Layer",
    "LayerStack",
    "atomic_file",
    "encode_png",
    "object_masks",
    "thumbnail",
    "write_layers",
    "zip_entry",
]

#: file extensions write_layers understands (a folder path writes PNGs)
LAYER_FORMATS = (".ora", ".psd", ".tif", ".tiff")
THUMBNAIL_SIZE = 256
ORA_MIMETYPE = b"image/openraster"
#: rows of a channel compressed at a time (PSD's RLE, TIFF's deflate): a few MB
_CHUNK_ROWS = 256
#: the most bytes of layers' pixels whose PNGs are encoded at once
ENCODING_BYTES = 512 << 20


@dataclass(frozen=True, eq=False)
class Layer:
    """One layer of the exported stack.

    Parameters
    ----------
    key : str
        File-safe identifier, also the PNG's stem (``tone``, ``outline``, ...).
    name : str
        Name shown by painting programs.
    pixels : ndarray, or a function that makes it
        The integers the file stores, (H, W, 3) or (H, W) uint8 / uint16 (RGB in
        OpenCV's B, G, R order, as its PNG encoder takes them), or an (H, W) mask:
        bool (written as 1-bit where the format allows) or floats in [0, 1]
        (rounded to the file's depth). A function is called when the layer is
        written (the photo's layer is made from the photo then, not held).
    blend : {"normal", "multiply"}
    visible : bool
    """

    key: str
    name: str
    pixels: np.ndarray | Callable[[], np.ndarray]
    blend: str = "normal"
    visible: bool = True

    def array(self) -> np.ndarray:
        """:attr:`pixels`, made if need be."""
        return self.pixels() if callable(self.pixels) else self.pixels


class LayerStack:
    """The layers of one drawing as a layered file holds them, ready to export.

    Integers of ``bit_depth``, RGB in OpenCV's B, G, R order: ``drawing`` (P of
    Eq. 12, the merged image), ``tone`` (T of Eq. 7), ``outline_multiply`` (C^gamma,
    the factor of Eq. 12 that multiplies the tone map), ``outline`` (C of Eq. 11
    itself, held with ``plain_outline`` only: a folder of PNGs writes it),
    ``outline_strength`` (D of Eq. 10) and ``rho`` (the operator mask of Eq. 10);
    :attr:`photo` (the photograph I) is made from the photo when asked for, and
    :attr:`thumbnail` is the drawing's, in floats. A stack is filled band by band
    from a render's floats (:meth:`put`), or from whole layers (:meth:`from_arrays`).

    Parameters
    ----------
    photo : (H, W, 3) ndarray
        The photograph: float32 in [0, 1], or uint8 / uint16 as decoded (the
        engine's ``Sources.image``); kept, not copied.
    gamma : float
        The outline exponent of Eq. 12 the drawing was made with.
    bit_depth : {8, 16}
        Bits per channel of every layer (thumbnails are 8-bit).
    masks : sequence of (str, (H, W) ndarray)
        Object masks, farthest first: bool, float in [0, 1], or integers (nonzero = in).
    plain_outline : bool
        Also hold C itself (a folder of PNGs writes it beside C^gamma).

    Raises
    ------
    PencilError
        For a bit depth other than 8 or 16.
    """

    def __init__(
        self,
        photo: np.ndarray,
        *,
        gamma: float,
        bit_depth: int = 8,
        masks: Sequence[tuple[str, np.ndarray]] = (),
        plain_outline: bool = False,
    ) -> None:
        if bit_depth not in (8, 16):
            raise PencilError(f"bit depth must be 8 or 16, not {bit_depth!r}")
        if not (np.isfinite(gamma) and gamma >= 0):
            raise ValueError(f"gamma must be a finite number >= 0, not {gamma!r}")
        if not isinstance(photo, np.ndarray) or photo.ndim != 3 or photo.shape[2] != 3:
            got = photo.shape if isinstance(photo, np.ndarray) else type(photo).__name__
            raise ValueError(f"photo must be an (H, W, 3) array, got {got}")
        hw = photo.shape[:2]
        checked = []
        for name, m in masks:
            if not isinstance(m, np.ndarray) or m.shape != hw:
                raise ValueError(f"mask {name!r} must be an {hw} array")
            checked.append((str(name), m if m.dtype.kind in "bf" else m != 0))
        self.shape, self.gamma, self.bit_depth = hw, float(gamma), bit_depth
        self.masks: tuple[tuple[str, np.ndarray], ...] = tuple(checked)
        self.dtype = np.dtype(np.uint8 if bit_depth == 8 else np.uint16)
        rgb = (*hw, 3)
        self.drawing = np.empty(rgb, self.dtype)
        self.tone = np.empty(rgb, self.dtype)
        self.outline_multiply = np.empty(rgb, self.dtype)
        self.outline = np.empty(rgb, self.dtype) if plain_outline else None
        self.outline_strength = np.empty(hw, self.dtype)
        self.rho = _ones(hw, self.dtype)  # (made a plane by the first band with a rho)
        self._photo = photo
        self._thumbnail = _Thumbnail(hw)

    @classmethod
    def from_arrays(
        cls,
        layers: Mapping[str, np.ndarray | None] | object,
        *,
        photo: np.ndarray,
        gamma: float,
        bit_depth: int = 8,
        masks: Sequence[tuple[str, np.ndarray]] = (),
        plain_outline: bool = True,
    ) -> LayerStack:
        """Build from a whole render.

        Parameters
        ----------
        layers : mapping or object
            ``Pipeline.run``'s dict or ``api.Result``: ``drawing``, ``tone``, ``outline``,
            ``outline_strength`` and ``rho`` (None is read as rho = 1 everywhere).
        photo, gamma, bit_depth, masks, plain_outline
            As the class takes them.
        """

        def get(name):
            return layers[name] if isinstance(layers, Mapping) else getattr(layers, name)

        stack = cls(
            photo, gamma=gamma, bit_depth=bit_depth, masks=masks, plain_outline=plain_outline
        )
        stack.put(0, {name: get(name) for name in _RENDERED})
        return stack

    def put(self, y0: int, layers: Mapping[str, np.ndarray | None]) -> None:
        """Rows ``y0 ..`` of every layer from a band of a render, floats in [0, 1]:
        its ``drawing``, ``tone``, ``outline`` (C), ``outline_strength`` and ``rho``
        (None: 1 everywhere), as ``Pipeline.run`` gives them.

        Raises
        ------
        ValueError
            When a layer is not float32 of the band's shape.
        """
        drawing, w = layers["drawing"], self.shape[1]
        n = drawing.shape[0] if isinstance(drawing, np.ndarray) and drawing.ndim else 0
        for name in _RENDERED:
            a = layers[name]
            if a is None and name == "rho":
                continue
            want = (n, w, 3) if name in ("drawing", "tone", "outline") else (n, w)
            if not isinstance(a, np.ndarray) or a.dtype != np.float32 or a.shape != want:
                got = (a.dtype, a.shape) if isinstance(a, np.ndarray) else type(a).__name__
                raise ValueError(f"{name} must be float32 {want}, got {got}")
        rows = slice(y0, y0 + n)
        outline = layers["outline"]
        multiply = None if self.gamma == 0 else cv2.pow(outline, self.gamma)
        for out, value in [
            (self.drawing, layers["drawing"]),
            (self.tone, layers["tone"]),
            (self.outline_multiply, multiply),  # None: C^0 = 1
            (self.outline, outline),
            (self.outline_strength, layers["outline_strength"]),
        ]:
            if out is not None:
                self._put(out[rows], value)
        if layers["rho"] is not None:  # (None: 1 everywhere)
            if not self.rho.flags.writeable:
                self.rho = self.rho.copy()
            self._put(self.rho[rows], layers["rho"])
        self._thumbnail.put(y0, layers["drawing"])

    def _put(self, out: np.ndarray, value: np.ndarray | None) -> None:
        if value is None:
            out[...] = np.iinfo(out.dtype).max
            return
        band = quantize(value, self.bit_depth)
        if band.ndim == 3:
            cv2.cvtColor(band, cv2.COLOR_RGB2BGR, dst=out)
        else:
            out[...] = band

    @property
    def photo(self) -> np.ndarray:
        """The photograph's layer, made now from the photo (as a render reads it,
        rounded to the depth; a 100 MP photo's is 300 MB at 8 bits)."""
        from pencilstudio.core.pipeline import image_box

        (h, w), out = self.shape, np.empty((*self.shape, 3), self.dtype)
        for y0 in range(0, h, _CHUNK_ROWS):
            y1 = min(h, y0 + _CHUNK_ROWS)
            self._put(out[y0:y1], image_box(self._photo, (y0, y1, 0, w)))
        return out

    @property
    def thumbnail(self) -> np.ndarray:
        """The drawing's thumbnail (:func:`thumbnail`), RGB floats in [0, 1]."""
        return self._thumbnail.result()

    def layers(self) -> list[Layer]:
        """The stack from the top down (OpenRaster's order), without the merged image."""
        objects = [
            Layer(f"mask-{i:02d}-{_slug(name)}", _name(name, i), m, visible=False)
            for i, (name, m) in enumerate(self.masks, start=1)
        ]
        return [
            *reversed(objects),
            Layer("rho", "rho (1 = max operator)", self.rho, visible=False),
            Layer("outline_strength", "Outline strength D", self.outline_strength, visible=False),
            Layer("photo", "Photograph", lambda: self.photo, visible=False),
            Layer("outline", f"Outline C^{self.gamma:g}", self.outline_multiply, blend="multiply"),
            Layer("tone", "Tone T", self.tone),
        ]


#: the layers of a render a stack is made of
_RENDERED = ("drawing", "tone", "outline", "outline_strength", "rho")


class _Thumbnail:
    """:func:`thumbnail` of a picture given in bands of rows.

    OpenCV's area average is a weighted sum along each row, then down the columns:
    each band is averaged along its rows as it comes, the columns at the end. The
    numbers are those of averaging the whole picture at once (as one band is),
    except when a side is a whole multiple of the thumbnail's: OpenCV then takes a
    faster path for a one-way average, whose sums round otherwise (by about 1e-7).
    """

    def __init__(self, shape: tuple[int, int], size: int = THUMBNAIL_SIZE) -> None:
        h, w = shape
        scale = size / max(h, w)
        self.height = h
        self.size = None if scale >= 1 else (max(1, round(w * scale)), max(1, round(h * scale)))
        self.rows: np.ndarray | None = None  # each row averaged along (bands) or whole
        self.whole: np.ndarray | None = None

    def put(self, y0: int, rows: np.ndarray) -> None:
        if rows.shape[0] == self.height:
            self.whole = thumbnail(rows)
            return
        if self.size is None:  # a small picture is its own thumbnail
            if self.rows is None:
                self.rows = np.empty((self.height, *rows.shape[1:]), rows.dtype)
            self.rows[y0 : y0 + rows.shape[0]] = rows
            return
        n, width = rows.shape[0], self.size[0]
        if self.rows is None:
            self.rows = np.empty((self.height, width, *rows.shape[2:]), np.float32)
        self.rows[y0 : y0 + n] = cv2.resize(rows, (width, n), interpolation=cv2.INTER_AREA)

    def result(self) -> np.ndarray:
        if self.whole is not None:
            return self.whole
        if self.size is None:
            return self.rows
        return cv2.resize(self.rows, self.size, interpolation=cv2.INTER_AREA)


def object_masks(objects: Iterable) -> list[tuple[str, np.ndarray]]:
    """(name, mask) of the visible objects, the ones that shaped rho, farthest first:
    each its own mask (masks may overlap; rho took the nearest at each pixel).

    Parameters
    ----------
    objects : iterable of SceneObject
        A project's or the editor's objects (anything with name, mask and visible).
    """
    return [(o.name, o.mask) for o in objects if o.visible]


def _name(name: str, index: int) -> str:
    """The object's own name (at most 100 characters), or "Object N" for none."""
    return name.strip()[:100] or f"Object {index}"


def _slug(name: str) -> str:
    return re.sub(r"[^A-Za-z0-9_-]+", "_", name).strip("_")[:40] or "object"


# --- pixels --------------------------------------------------------------------------


# SUB filter + RLE strategy: about twice as fast as zlib's default and as small
_PNG_OPTIONS = [
    cv2.IMWRITE_PNG_COMPRESSION,
    1,
    cv2.IMWRITE_PNG_FILTER,
    cv2.IMWRITE_PNG_FILTER_SUB,
    cv2.IMWRITE_PNG_STRATEGY,
    cv2.IMWRITE_PNG_STRATEGY_RLE,
]


def encode_png(image: np.ndarray, bit_depth: int = 8) -> bytes:
    """PNG bytes of an (H, W, 3) RGB or (H, W) grey image, tagged sRGB.

    Floats in [0, 1] are rounded to ``bit_depth`` (8 or 16); uint8/uint16 are kept;
    a bool array becomes a 1-bit PNG. The ``iCCP`` chunk holds the sRGB profile,
    or for grey the grey profile with the sRGB curve.
    """
    if image.dtype.kind == "f":
        image = quantize(image, bit_depth)
    if image.ndim == 3:
        image = image[..., ::-1]  # OpenCV stores BGR
    return b"".join(_png(Layer("image", "", image), bit_depth))


def _png(layer: Layer, bit_depth: int) -> list:
    """A layer's PNG, as the parts of ``io.images.encode_tagged``."""
    pixels, options = np.ascontiguousarray(layer.array()), _PNG_OPTIONS
    if pixels.dtype == np.bool_:  # (1-bit: any non-zero byte is white, so no 0/255 copy)
        pixels = pixels.view(np.uint8)
        options = [*_PNG_OPTIONS, cv2.IMWRITE_PNG_BILEVEL, 1]
    elif pixels.dtype.kind == "f":
        pixels = quantize(pixels, bit_depth)
    return encode_tagged("a layer", ".png", pixels, options)


def thumbnail(image: np.ndarray, size: int = THUMBNAIL_SIZE) -> np.ndarray:
    """A copy whose longer side is at most ``size`` pixels (area-averaged)."""
    h, w = image.shape[:2]
    scale = size / max(h, w)
    if scale >= 1:
        return image
    dsize = (max(1, round(w * scale)), max(1, round(h * scale)))
    return cv2.resize(image, dsize, interpolation=cv2.INTER_AREA)


def _encoded(layers: Iterable[Layer], stack: LayerStack) -> Iterator[list]:
    """Each layer's PNG (:func:`_png`) in order: two encoded at a time (OpenCV frees
    the GIL) while their pixels come to at most ENCODING_BYTES, else one (an
    encoding holds up to three times its PNG: a 100 MP drawing's colour layers go
    one by one), and no more PNGs held than those and the one being written."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        pending: deque = deque()  # (PNG to come, bytes of the layer)
        for layer in layers:
            size = (
                layer.pixels.nbytes
                if isinstance(layer.pixels, np.ndarray)
                else stack.drawing.nbytes
            )
            while pending and (len(pending) == 2 or pending[0][1] + size > ENCODING_BYTES):
                yield pending.popleft()[0].result()
            pending.append((pool.submit(_png, layer, stack.bit_depth), size))
        while pending:
            yield pending.popleft()[0].result()


def _planes(layer: Layer, bit_depth: int) -> list[np.ndarray]:
    """The R, G, B planes of a layer in an RGB document (a grey layer's is repeated;
    a mask's rounded to the depth)."""
    pixels = layer.array()
    if pixels.dtype.kind in "bf":
        pixels = quantize(pixels, bit_depth)
    if pixels.ndim == 2:
        return [pixels] * 3
    return [pixels[..., c] for c in (2, 1, 0)]


def _ones(shape: tuple[int, int], dtype: np.dtype) -> np.ndarray:
    """A plane of the depth's 1 everywhere: a read-only view of one value."""
    return np.broadcast_to(dtype.type(np.iinfo(dtype).max), shape)


def _row_chunks(plane: np.ndarray, big_endian: bool = True) -> Iterator[np.ndarray]:
    """The plane's rows, a chunk at a time, contiguous and in the byte order asked."""
    dtype = plane.dtype.newbyteorder(">" if big_endian else "<")
    for y0 in range(0, plane.shape[0], _CHUNK_ROWS):
        yield np.ascontiguousarray(plane[y0 : y0 + _CHUNK_ROWS], dtype)


# --- files ---------------------------------------------------------------------------


def _target(path: str | os.PathLike) -> tuple[Path, str]:
    """Which format a path asks for, or a PencilError saying why it cannot be written."""
    text = os.fspath(path)
    p = Path(text)
    if p.is_dir() or text.endswith(("/", os.sep)):
        if not p.parent.is_dir():
            raise PencilError(f"cannot write PNG layers to {text}: {p.parent} does not exist")
        if p.exists() and not p.is_dir():
            raise PencilError(f"cannot write PNG layers to {text}: it is a file, not a folder")
        return p, "folder"
    ext = p.suffix.lower()
    if ext not in LAYER_FORMATS:
        raise PencilError(
            f"cannot write layers to {text}: unknown extension {p.suffix or '(none)'!r}; "
            "use .ora, .psd, .tif or a folder path ending in /"
        )
    if not p.parent.is_dir():
        raise PencilError(f"cannot write {text}: the folder {p.parent} does not exist")
    return p, {".ora": "ora", ".psd": "psd"}.get(ext, "tiff")


def write_layers(
    path: str | os.PathLike,
    layers: LayerStack,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> None:
    """Write a drawing's layers to a layered file or a folder of PNGs, at the stack's
    bit depth, a layer at a time.

    Parameters
    ----------
    path : str or path-like
        ``.ora`` (OpenRaster), ``.psd`` (Photoshop), ``.tif``/``.tiff`` (the drawing,
        with Photoshop's layers in a tag), or a folder: an existing one or a path
        ending in a separator, created if its parent exists (see :func:`write_png_folder`,
        which needs a stack with ``plain_outline``).
    layers : LayerStack
    progress : callable, optional
        ``progress(done, total)`` after each layer written (and the merged image).

    Raises
    ------
    PencilError
        For an unknown extension, a missing folder or a failed write. A failed
        write leaves any previous file untouched.

    Notes
    -----
    The visible layers composite to the merged drawing, Eq. 12: ``C^gamma``
    multiplied over ``T``; within 1.5/255 of ``P`` at 8 bits, 1.5/65535 at 16. The
    merged image itself is ``P`` rounded, as :func:`~pencilstudio.io.images.save_image`
    rounds it.
    """
    target, kind = _target(path)
    if kind == "folder":
        write_png_folder(target, layers, progress=progress)
        return
    writer: Callable[[IO[bytes], LayerStack, Callable[[], None]], None] = {
        "ora": _write_ora,
        "psd": _write_psd,
        "tiff": _write_tiff,
    }[kind]
    with atomic_file(target) as f:
        writer(f, layers, _counter(progress, len(layers.layers()) + 1))


def _counter(progress: Callable[[int, int], None] | None, total: int) -> Callable[[], None]:
    """``step()``: one more of ``total`` steps done, said to ``progress``."""
    done = 0

    def step() -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, total)

    return step


@contextmanager
def _length_block(f: IO[bytes], fmt: str, *, pad: int = 1) -> Iterator[None]:
    """A block of the file preceded by its length (struct ``fmt``), written when the
    block is; zeros pad the block to a multiple of ``pad`` bytes (counted in it)."""
    at = f.tell()
    f.write(struct.pack(fmt, 0))
    start = f.tell()
    yield
    f.write(b"\0" * (-(f.tell() - start) % pad))
    end = f.tell()
    f.seek(at)
    f.write(struct.pack(fmt, end - start))
    f.seek(end)


def _patch(f: IO[bytes], at: int, data: bytes) -> None:
    """Write ``data`` at ``at``, and go back to where the file was."""
    end = f.tell()
    f.seek(at)
    f.write(data)
    f.seek(end)


# --- OpenRaster ------------------------------------------------------------------------


def zip_entry(name: str, compress: int = zipfile.ZIP_STORED) -> zipfile.ZipInfo:
    """A zip entry with a fixed date and ordinary file permissions."""
    info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
    info.compress_type = compress
    info.external_attr = 0o644 << 16
    return info


def _write_entry(z: zipfile.ZipFile, name: str, parts: Sequence) -> None:
    """A stored entry of the zip from its parts (the bytes ``z.writestr`` would write
    of them joined, without joining them)."""
    info = zip_entry(name)
    info.file_size = sum(len(part) for part in parts)
    with z.open(info, "w") as entry:
        for part in parts:
            entry.write(part)


def _ora_stack_xml(stack: LayerStack, entries: Sequence[tuple[Layer, str]]) -> bytes:
    h, w = stack.shape
    image = ET.Element("image", version="0.0.5", w=str(w), h=str(h), xres="72", yres="72")
    root = ET.SubElement(image, "stack", name="PencilStudio drawing")
    for layer, src in entries:  # first child is the top of the stack
        attrs = {
            "name": layer.name,
            "src": src,
            "x": "0",
            "y": "0",
            "opacity": "1.0",
            "visibility": "visible" if layer.visible else "hidden",
            "composite-op": "svg:multiply" if layer.blend == "multiply" else "svg:src-over",
        }
        ET.SubElement(root, "layer", attrs)
    return ET.tostring(image, encoding="UTF-8", xml_declaration=True)


def _write_ora(f: IO[bytes], stack: LayerStack, step) -> None:
    """OpenRaster 0.0.5: ``mimetype`` first and stored, ``stack.xml``, layer PNGs under
    ``data/``, ``mergedimage.png`` and ``Thumbnails/thumbnail.png`` (at most 256 px).
    Krita, GIMP and MyPaint open it with the layers, blend modes and visibility."""
    layers = stack.layers()
    entries = [(layer, f"data/{layer.key}.png") for layer in layers]
    images = [*layers, Layer("drawing", "", stack.drawing)]
    with zipfile.ZipFile(f, "w") as z:
        z.writestr(zip_entry("mimetype"), ORA_MIMETYPE)
        z.writestr(zip_entry("stack.xml", zipfile.ZIP_DEFLATED), _ora_stack_xml(stack, entries))
        names = [src for _, src in entries] + ["mergedimage.png"]
        for name, png in zip(names, _encoded(images, stack), strict=True):
            _write_entry(z, name, png)
            step()
        z.writestr(zip_entry("Thumbnails/thumbnail.png"), encode_png(stack.thumbnail))


# --- Photoshop -------------------------------------------------------------------------


def _write_psd(f: IO[bytes], stack: LayerStack, step) -> None:
    """Photoshop RGB document at 8 or 16 bits per channel, layers bottom first, tagged
    sRGB (image resource 1039). The merged image is the drawing's own numbers, as the
    drawing PNG holds them, not a composite recomputed from the rounded layers.

    psd-tools makes the header, the image resources and each layer's record; the
    channels are compressed here, a layer at a time, as psd-tools compresses them
    (RLE, row by row), and written after the records, whose lengths of them are
    filled in then (psd-tools would hold every layer's compressed channels at once
    to know them first: 1.4 GB for a 100 MP drawing).
    """
    from psd_tools.constants import BlendMode, ColorMode, Resource, Tag
    from psd_tools.psd.color_mode_data import ColorModeData
    from psd_tools.psd.header import FileHeader
    from psd_tools.psd.image_resources import ImageResource, ImageResources
    from psd_tools.psd.layer_and_mask import ChannelInfo, GlobalLayerMaskInfo, LayerRecord

    h, w = stack.shape
    version = 1 if max(h, w) <= 30000 else 2  # a larger side needs a PSB, as psd-tools says
    size = ">I" if version == 1 else ">Q"  # lengths of sections and channels
    FileHeader(
        version=version,
        channels=3,
        height=h,
        width=w,
        depth=stack.bit_depth,
        color_mode=ColorMode.RGB,
    ).write(f)
    ColorModeData(b"").write(f)
    resources = ImageResources.new()
    resources[Resource.ICC_PROFILE] = ImageResource(key=Resource.ICC_PROFILE, data=SRGB_PROFILE)
    resources.write(f, "macroman")
    layers = list(reversed(stack.layers()))  # Photoshop lists the bottom layer first
    with _length_block(f, size):  # layer and mask information
        with _length_block(f, size, pad=4):  # layer info
            f.write(struct.pack(">h", len(layers)))
            records = []
            for layer in layers:
                record = LayerRecord(
                    top=0,
                    left=0,
                    bottom=h,
                    right=w,
                    channel_info=[ChannelInfo(i, 0) for i in (-1, 0, 1, 2)],  # alpha, R, G, B
                )
                record.name = layer.name if _macroman(layer.name) else "?"
                record.tagged_blocks.set_data(Tag.UNICODE_LAYER_NAME, layer.name)
                if layer.blend == "multiply":
                    record.blend_mode = BlendMode.MULTIPLY
                record.flags.visible = layer.visible
                records.append(f.tell())
                record.write(f, "macroman", version)
            opaque = _ones(stack.shape, stack.dtype)
            info = 2 + struct.calcsize(size)  # a channel's id and length in its record
            for layer, at in zip(layers, records, strict=True):
                for k, plane in enumerate([opaque, *_planes(layer, stack.bit_depth)]):
                    length = _write_rle(f, plane, stack.bit_depth, version)
                    _patch(f, at + 18 + k * info + 2, struct.pack(size, length))
                step()
        GlobalLayerMaskInfo().write(f)
    f.write(struct.pack(">H", 0))  # the merged image, uncompressed, R, G then B
    for plane in _planes(Layer("drawing", "", stack.drawing), stack.bit_depth):
        for rows in _row_chunks(plane):
            f.write(rows.data)
    step()


def _macroman(name: str) -> bool:
    try:
        name.encode("macroman")
    except UnicodeEncodeError:
        return False
    return True


def _write_rle(f: IO[bytes], plane: np.ndarray, bit_depth: int, version: int) -> int:
    """One channel of a layer, RLE-compressed by psd-tools a chunk of rows at a time
    (its rows' byte counts, then the rows: the counts' place is kept and filled at the
    end); returns the bytes written."""
    from psd_tools.compression import encode_rle
    from psd_tools.constants import Compression

    h, w = plane.shape
    count = 2 if version == 1 else 4  # bytes of a row's count
    start = f.tell()
    f.write(struct.pack(">H", Compression.RLE))
    counts_at = f.tell()
    f.seek(h * count, os.SEEK_CUR)
    counts = []
    for rows in _row_chunks(plane):
        data = encode_rle(rows.data, w, rows.shape[0], bit_depth, version)
        n = rows.shape[0] * count
        counts.append(data[:n])
        f.write(memoryview(data)[n:])
    _patch(f, counts_at, b"".join(counts))
    return f.tell() - start


# --- TIFF -------------------------------------------------------------------------------


def _write_tiff(f: IO[bytes], stack: LayerStack, step) -> None:
    """Layered TIFF as Photoshop writes it: one page, the drawing, tagged sRGB (tag
    34675), and the layers in the Photoshop ImageSourceData tag (37724).

    Viewers and programs that do not read Photoshop layers (GIMP 2.10, browsers,
    Preview) show the drawing; Photoshop, Krita and Affinity Photo open the stack
    with its names, blend modes and visibility.

    tifffile takes a tag's value whole (0.7-1 GB of deflated layers for a 100 MP
    drawing, which it copies once more): it writes the page with a stand-in for the
    layers' tag into a temporary file, the page is copied here with the layers
    streamed into the tag's place, a layer at a time, and the strips' offsets moved
    past them. The file is the one tifffile writes with the layers' bytes given.
    """
    import tifffile

    folder = os.path.dirname(os.path.abspath(f.name))
    with tempfile.TemporaryFile(dir=folder) as page:  # (unnamed: nothing is left behind)
        named = tifffile.FileHandle(page, mode="wb", name="page.tif")
        with tifffile.TiffWriter(named, byteorder="<") as tif:
            stand_in = (37724, 7, len(_STAND_IN), _STAND_IN, True)
            tif.write(stack.drawing[..., ::-1], **TIFF_PAGE, extratags=[stand_in])
        page.seek(0)
        with tifffile.TiffFile(tifffile.FileHandle(page, mode="rb", name="page.tif")) as tif:
            tags, strips = tif.pages.first.tags, tif.pages.first.dataoffsets
            layers_tag, offsets_tag = tags[37724], tags[273]
        value_at = layers_tag.valueoffset
        if offsets_tag.dtype != 4 or strips[0] != _align(_even(value_at + len(_STAND_IN)), 16):
            raise RuntimeError("tifffile laid out the page otherwise than this writer expects")
        page.seek(0)
        _copy(page, f, value_at)
        length = _write_image_source(f, stack, step)
        data_at = _align(_even(f.tell()), 16)
        f.write(b"\0" * (data_at - f.tell()))
        page.seek(strips[0])
        shutil.copyfileobj(page, f, 1 << 24)
    moved = [offset + data_at - strips[0] for offset in strips]
    _patch(f, layers_tag.offset + 4, struct.pack("<I", length))  # the entry's count
    _patch(f, offsets_tag.valueoffset, struct.pack(f"<{len(moved)}I", *moved))
    step()


#: how tifffile writes the page of a layered TIFF: the drawing, deflated at zlib's
#: fast level with row prediction, tagged sRGB
TIFF_PAGE = dict(
    photometric="rgb",
    compression="zlib",
    compressionargs={"level": 1},
    predictor=True,
    rowsperstrip=64,
    maxworkers=2,
    iccprofile=SRGB_PROFILE,
    metadata=None,
    software="PencilStudio",
)
_STAND_IN = b"\0" * 8  # longer than a tag entry holds, so tifffile writes it where the layers go


def _even(n: int) -> int:
    return n + n % 2


def _align(n: int, to: int) -> int:
    return n + -n % to


def _copy(src: IO[bytes], dst: IO[bytes], n: int) -> None:
    """``n`` bytes from ``src`` to ``dst``."""
    while n:
        data = src.read(min(n, 1 << 24))
        dst.write(data)
        n -= len(data)


def _write_image_source(f: IO[bytes], stack: LayerStack, step) -> int:
    """The ImageSourceData tag's value, as psdtags writes it (little-endian, the layers
    deflated at zlib's fast level): psdtags writes each layer's record; the channels
    are deflated here a layer at a time and written after the records, whose lengths
    of them are filled in then. Returns its length in bytes."""
    from psdtags import (
        PsdBlendMode,
        PsdChannel,
        PsdChannelId,
        PsdColorSpaceType,
        PsdCompressionType,
        PsdFormat,
        PsdKey,
        PsdLayer,
        PsdLayerFlag,
        PsdLayerMask,
        PsdRectangle,
        PsdString,
        PsdUserMask,
        TiffImageSourceData,
    )

    class Later(PsdChannel):
        """A channel whose record says where its length goes, filled in once written."""

        def write(self, fh, psdformat, /, compression=None) -> bytes:
            self.at = fh.tell() + 2  # past the channel's id
            fh.write(psdformat.pack("h", self.channelid) + psdformat.pack_size(0))
            return b""

    h, w = stack.shape
    fmt = PsdFormat.LE32BIT
    key = PsdKey.LAYER if stack.bit_depth == 8 else PsdKey.LAYER_16
    opaque = _ones(stack.shape, stack.dtype)
    start = f.tell()
    f.write(TiffImageSourceData.SIGNATURE)
    layers = list(reversed(stack.layers()))  # Photoshop lists the bottom layer first
    with _psd_tag(f, fmt, key):
        f.write(fmt.pack("h", len(layers)))
        channels = []
        for layer in layers:
            flags = PsdLayerFlag.PHOTOSHOP5
            if not layer.visible:
                flags |= PsdLayerFlag.VISIBLE  # this bit set means hidden
            blend = PsdBlendMode.MULTIPLY if layer.blend == "multiply" else PsdBlendMode.NORMAL
            ids = [PsdChannelId(i) for i in (-1, 0, 1, 2)]  # transparency, R, G, B
            record = [Later(i, PsdCompressionType.ZIP) for i in ids]
            PsdLayer(
                name=layer.name.encode("macroman", "replace").decode("macroman"),
                rectangle=PsdRectangle(0, 0, h, w),
                channels=record,
                mask=PsdLayerMask(),
                blendmode=blend,
                flags=flags,
                info=[PsdString(PsdKey.UNICODE_LAYER_NAME, layer.name)],
            ).write(f, fmt)
            channels.append(record)
        with ThreadPoolExecutor(max_workers=2) as pool:
            packed_opaque = _deflate(opaque)
            for layer, record in zip(layers, channels, strict=True):
                planes = _planes(layer, stack.bit_depth)
                unique = {id(p): p for p in planes}  # a grey layer's three planes are one
                packed = dict(zip(unique, pool.map(_deflate, unique.values()), strict=True))
                for channel, parts in zip(
                    record, [packed_opaque, *(packed[id(p)] for p in planes)], strict=True
                ):
                    n = f.tell()
                    f.write(fmt.pack("H", PsdCompressionType.ZIP))
                    for part in parts:
                        f.write(part)
                    _patch(f, channel.at, fmt.pack_size(f.tell() - n))
                step()
        if (f.tell() - start) % 2:
            f.write(b"\0")  # the layers' length is even
    with _psd_tag(f, fmt, PsdKey.USER_MASK):
        # the global mask overlay as Photoshop stores it: red at 50 %
        PsdUserMask(
            colorspace=PsdColorSpaceType.RGB, components=(65535, 0, 0, 0), opacity=50
        ).write(f, fmt)
    return f.tell() - start


@contextmanager
def _psd_tag(f: IO[bytes], fmt, key) -> Iterator[None]:
    """One of the ImageSourceData's keyed blocks: signature, key, length, the block,
    zeros to a multiple of 4 (uncounted), as psdtags writes them."""
    f.write(fmt.value)
    fmt.write_key(f, key)
    at = f.tell()
    fmt.write_size(f, 0, key)
    start = f.tell()
    yield
    end = f.tell()
    _patch(f, at, fmt.pack_size(end - start, key))
    f.write(b"\0" * (-(end - start) % 4))


def _deflate(plane: np.ndarray) -> list[bytes]:
    """One channel as Photoshop's compression 2: big-endian, deflated at zlib's fast
    level (its row prediction, compression 3, saves under 5 % on textured layers),
    a chunk of rows at a time (the bytes of deflating it whole)."""
    packer = zlib.compressobj(1)
    parts = [packer.compress(rows.data) for rows in _row_chunks(plane)]
    parts.append(packer.flush())
    return parts


# --- folder of PNGs -----------------------------------------------------------------------


def write_png_folder(
    folder: Path,
    stack: LayerStack,
    *,
    progress: Callable[[int, int], None] | None = None,
) -> list[Path]:
    """One PNG per layer in ``folder``, each written atomically (``progress(done,
    total)`` after each).

    tone.png (T), outline_multiply.png (C^gamma: multiplied over tone.png it gives
    drawing.png), outline.png (the colour outline C of Eq. 11), outline_strength.png,
    rho.png, photo.png, mask-NN-name.png per object, and drawing.png (P) last, so a
    complete set is there once it is.

    Returns
    -------
    list of Path
        The files written.

    Raises
    ------
    ValueError
        For a stack made without ``plain_outline`` (it holds no C).
    """
    if stack.outline is None:
        raise ValueError("a folder of PNGs holds C itself: make the stack with plain_outline")
    try:
        folder.mkdir(exist_ok=True)
    except OSError as e:
        raise PencilError(f"cannot create the folder {folder}: {e.strerror}") from e
    layers = []
    for layer in reversed(stack.layers()):
        if layer.key == "outline":
            layers.append(Layer("outline_multiply", layer.name, layer.pixels, blend="multiply"))
            layers.append(Layer("outline", "Outline C", stack.outline))
        else:
            layers.append(layer)
    layers.append(Layer("drawing", "Drawing", stack.drawing))
    written = []
    step = _counter(progress, len(layers))
    pngs = _encoded(layers, stack)
    for layer, png in zip(layers, pngs, strict=True):
        path = folder / f"{layer.key}.png"
        with atomic_file(path) as f:
            for part in png:
                f.write(part)
        written.append(path)
        step()
    return written
