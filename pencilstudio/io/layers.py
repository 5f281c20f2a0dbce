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

Every image in every format is tagged sRGB (an sRGB ICC profile, grey images a
grey one with the sRGB curve: :mod:`~pencilstudio.io.icc`), so 16-bit files open
in Krita and GIMP without a question and with the right colours.
"""

from __future__ import annotations

import os
import re
import xml.etree.ElementTree as ET
import zipfile
import zlib
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import IO

import cv2
import numpy as np

from pencilstudio.errors import PencilError
from pencilstudio.io.atomic import atomic_file
from pencilstudio.io.icc import SRGB_PROFILE, tag_png
from pencilstudio.io.images import quantize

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


@dataclass(frozen=True, eq=False)
class Layer:
    """One layer of the exported stack.

    Parameters
    ----------
    key : str
        File-safe identifier, also the PNG's stem (``tone``, ``outline``, ...).
    name : str
        Name shown by painting programs.
    pixels : (H, W, 3) or (H, W) float32 ndarray, or (H, W) bool
        Values in [0, 1]; a bool mask is written as 1-bit where the format allows.
    blend : {"normal", "multiply"}
    visible : bool
    """

    key: str
    name: str
    pixels: np.ndarray
    blend: str = "normal"
    visible: bool = True


@dataclass(frozen=True, eq=False)
class LayerStack:
    """The layers of one render, ready to export.

    Parameters
    ----------
    drawing : (H, W, 3) float32 ndarray
        P of Eq. 12, the merged image.
    tone : (H, W, 3) float32 ndarray
        T of Eq. 7.
    outline : (H, W, 3) float32 ndarray
        C of Eq. 11 (the exported layer is C^gamma).
    outline_strength : (H, W) float32 ndarray
        D of Eq. 10.
    rho : (H, W) float32 ndarray
        The operator mask of Eq. 10.
    photo : (H, W, 3) float32 ndarray
        The photograph I.
    gamma : float
        The outline exponent of Eq. 12 the drawing was made with.
    masks : tuple of (str, (H, W) ndarray)
        Object masks, farthest first: bool, float in [0, 1], or integers (nonzero = in).
    """

    drawing: np.ndarray
    tone: np.ndarray
    outline: np.ndarray
    outline_strength: np.ndarray
    rho: np.ndarray
    photo: np.ndarray
    gamma: float
    masks: tuple[tuple[str, np.ndarray], ...] = ()

    def __post_init__(self) -> None:
        hw = self.drawing.shape[:2]
        for name in ("drawing", "tone", "outline", "photo", "outline_strength", "rho"):
            a = getattr(self, name)
            want = (*hw, 3) if name in ("drawing", "tone", "outline", "photo") else hw
            if not isinstance(a, np.ndarray) or a.dtype != np.float32 or a.shape != want:
                got = (a.dtype, a.shape) if isinstance(a, np.ndarray) else type(a).__name__
                raise ValueError(f"{name} must be float32 {want}, got {got}")
        if not (np.isfinite(self.gamma) and self.gamma >= 0):
            raise ValueError(f"gamma must be a finite number >= 0, not {self.gamma!r}")
        masks = []
        for name, m in self.masks:
            if not isinstance(m, np.ndarray) or m.shape != hw:
                raise ValueError(f"mask {name!r} must be an {hw} array")
            masks.append((str(name), m if m.dtype.kind in "bf" else m != 0))
        object.__setattr__(self, "masks", tuple(masks))

    @classmethod
    def from_arrays(
        cls,
        layers: Mapping[str, np.ndarray | None] | object,
        *,
        photo: np.ndarray,
        gamma: float,
        masks: Sequence[tuple[str, np.ndarray]] = (),
    ) -> LayerStack:
        """Build from a render result.

        Parameters
        ----------
        layers : mapping or object
            ``Pipeline.run``'s dict or ``api.Result``: ``drawing``, ``tone``, ``outline``,
            ``outline_strength`` and ``rho`` (None is read as rho = 1 everywhere).
        photo : (H, W, 3) float32 ndarray
        gamma : float
        masks : sequence of (name, (H, W) mask), farthest first
        """

        def get(name):
            return layers[name] if isinstance(layers, Mapping) else getattr(layers, name)

        rho = get("rho")
        if rho is None:
            rho = np.ones(photo.shape[:2], np.float32)
        return cls(
            drawing=get("drawing"),
            tone=get("tone"),
            outline=get("outline"),
            outline_strength=get("outline_strength"),
            rho=rho,
            photo=photo,
            gamma=float(gamma),
            masks=tuple(masks),
        )

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W)."""
        return self.drawing.shape[:2]

    @cached_property
    def outline_layer(self) -> np.ndarray:
        """C^gamma, the factor of Eq. 12 that multiplies the tone map."""
        if self.gamma == 0:
            return np.ones_like(self.outline)
        return cv2.pow(self.outline, self.gamma)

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
            Layer("photo", "Photograph", self.photo, visible=False),
            Layer("outline", f"Outline C^{self.gamma:g}", self.outline_layer, blend="multiply"),
            Layer("tone", "Tone T", self.tone),
        ]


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
    options = _PNG_OPTIONS
    if image.dtype == np.bool_:
        image = image.view(np.uint8) * np.uint8(255)
        options = [*_PNG_OPTIONS, cv2.IMWRITE_PNG_BILEVEL, 1]
    elif image.dtype.kind == "f":
        image = quantize(image, bit_depth)
    if image.ndim == 3:
        image = image[..., ::-1]  # OpenCV stores BGR
    ok, data = cv2.imencode(".png", image, options)
    if not ok:
        raise ValueError(f"OpenCV could not encode a {image.dtype} {image.shape} PNG")
    return tag_png(data.tobytes())


def thumbnail(image: np.ndarray, size: int = THUMBNAIL_SIZE) -> np.ndarray:
    """A copy whose longer side is at most ``size`` pixels (area-averaged)."""
    h, w = image.shape[:2]
    scale = size / max(h, w)
    if scale >= 1:
        return image
    dsize = (max(1, round(w * scale)), max(1, round(h * scale)))
    return cv2.resize(image, dsize, interpolation=cv2.INTER_AREA)


def _encoded(images: Sequence[np.ndarray], bit_depth: int) -> Iterator[bytes]:
    """PNG bytes of each image in order, two encoded at a time (OpenCV frees the GIL)."""
    with ThreadPoolExecutor(max_workers=2) as pool:
        yield from pool.map(lambda a: encode_png(a, bit_depth), images)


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
    bit_depth: int = 8,
    progress: Callable[[int, int], None] | None = None,
) -> None:
    """Write a drawing's layers to a layered file or a folder of PNGs.

    Parameters
    ----------
    path : str or path-like
        ``.ora`` (OpenRaster), ``.psd`` (Photoshop), ``.tif``/``.tiff`` (the drawing,
        with Photoshop's layers in a tag), or a folder: an existing one or a path
        ending in a separator, created if its parent exists (see :func:`write_png_folder`).
    layers : LayerStack
    bit_depth : {8, 16}
        Bits per channel of the layers (thumbnails are 8-bit).
    progress : callable, optional
        ``progress(done, total)`` after each layer written (and the merged image).

    Raises
    ------
    PencilError
        For an unknown extension, a missing folder, a bad bit depth or a failed write.
        A failed write leaves any previous file untouched.

    Notes
    -----
    The visible layers composite to the merged drawing, Eq. 12: ``C^gamma``
    multiplied over ``T``; within 1.5/255 of ``P`` at 8 bits, 1.5/65535 at 16. The
    merged image itself is ``P`` rounded, as :func:`~pencilstudio.io.images.save_image`
    rounds it.
    """
    if bit_depth not in (8, 16):
        raise PencilError(f"bit depth must be 8 or 16, not {bit_depth!r}")
    target, kind = _target(path)
    if kind == "folder":
        write_png_folder(target, layers, bit_depth=bit_depth, progress=progress)
        return
    writer: Callable[[IO[bytes], LayerStack, int, Callable[[], None]], None] = {
        "ora": _write_ora,
        "psd": _write_psd,
        "tiff": _write_tiff,
    }[kind]
    with atomic_file(target) as f:
        writer(f, layers, bit_depth, _counter(progress, len(layers.layers()) + 1))


def _counter(progress: Callable[[int, int], None] | None, total: int) -> Callable[[], None]:
    """``step()``: one more of ``total`` steps done, said to ``progress``."""
    done = 0

    def step() -> None:
        nonlocal done
        done += 1
        if progress is not None:
            progress(done, total)

    return step


# --- OpenRaster ------------------------------------------------------------------------


def zip_entry(name: str, compress: int = zipfile.ZIP_STORED) -> zipfile.ZipInfo:
    """A zip entry with a fixed date and ordinary file permissions."""
    info = zipfile.ZipInfo(name, date_time=(1980, 1, 1, 0, 0, 0))
    info.compress_type = compress
    info.external_attr = 0o644 << 16
    return info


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


def _write_ora(f: IO[bytes], stack: LayerStack, bit_depth: int, step) -> None:
    """OpenRaster 0.0.5: ``mimetype`` first and stored, ``stack.xml``, layer PNGs under
    ``data/``, ``mergedimage.png`` and ``Thumbnails/thumbnail.png`` (at most 256 px).
    Krita, GIMP and MyPaint open it with the layers, blend modes and visibility."""
    layers = stack.layers()
    entries = [(layer, f"data/{layer.key}.png") for layer in layers]
    images = [layer.pixels for layer in layers] + [stack.drawing]
    with zipfile.ZipFile(f, "w") as z:
        z.writestr(zip_entry("mimetype"), ORA_MIMETYPE)
        z.writestr(zip_entry("stack.xml", zipfile.ZIP_DEFLATED), _ora_stack_xml(stack, entries))
        names = [src for _, src in entries] + ["mergedimage.png"]
        for name, png in zip(names, _encoded(images, bit_depth), strict=True):
            z.writestr(zip_entry(name), png)
            step()
        z.writestr(zip_entry("Thumbnails/thumbnail.png"), encode_png(thumbnail(stack.drawing)))


# --- Photoshop -------------------------------------------------------------------------


def _channels(pixels: np.ndarray) -> list[np.ndarray]:
    """The R, G, B planes of an RGB document's layer (grey repeated)."""
    if pixels.ndim == 2:
        return [pixels] * 3
    return [pixels[..., c] for c in range(3)]


def _write_psd(f: IO[bytes], stack: LayerStack, bit_depth: int, step) -> None:
    """Photoshop RGB document at 8 or 16 bits per channel, layers bottom first, tagged
    sRGB (image resource 1039). The merged image is the drawing's own numbers, as the
    drawing PNG holds them, not a composite recomputed from the rounded layers."""
    from psd_tools import PSDImage
    from psd_tools.api.layers import PixelLayer
    from psd_tools.constants import BlendMode, Resource
    from psd_tools.psd.image_resources import ImageResource

    h, w = stack.shape
    psd = PSDImage.new("RGB", (w, h), color=(1.0, 1.0, 1.0), depth=bit_depth)
    psd.image_resources[Resource.ICC_PROFILE] = ImageResource(
        key=Resource.ICC_PROFILE, data=SRGB_PROFILE
    )
    for layer in reversed(stack.layers()):
        pixels = np.stack(_channels(quantize(layer.pixels, bit_depth)), axis=-1)
        made = PixelLayer.fromarray(pixels, psd)
        made.name = layer.name  # the setter also stores the Unicode name
        if layer.blend == "multiply":
            made.blend_mode = BlendMode.MULTIPLY
        made.visible = layer.visible
        step()
    # PSDImage.save would composite the layers again; write the record (psd-tools'
    # documented low-level structure) with the drawing as its merged image instead
    record = psd._record
    big_endian = ">u1" if bit_depth == 8 else ">u2"
    merged = _channels(quantize(stack.drawing, bit_depth))
    record.image_data.set_data([c.astype(big_endian).tobytes() for c in merged], record.header)
    record.write(f)
    step()


# --- TIFF -------------------------------------------------------------------------------


def _deflate(plane: np.ndarray) -> bytes:
    """One channel as Photoshop's compression 2: big-endian, deflated at zlib's fast
    level (its row prediction, compression 3, saves under 5 % on textured layers)."""
    return zlib.compress(plane.astype(plane.dtype.newbyteorder(">")), 1)


def _write_tiff(f: IO[bytes], stack: LayerStack, bit_depth: int, step) -> None:
    """Layered TIFF as Photoshop writes it: one page, the drawing, tagged sRGB (tag
    34675), and the layers in the Photoshop ImageSourceData tag (37724).

    Viewers and programs that do not read Photoshop layers (GIMP 2.10, browsers,
    Preview) show the drawing; Photoshop, Krita and Affinity Photo open the stack
    with its names, blend modes and visibility.
    """
    import tifffile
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
        PsdLayers,
        PsdRectangle,
        PsdString,
        PsdUserMask,
        TiffImageSourceData,
    )

    class Packed(PsdChannel):
        """A channel compressed here: on two cores, at zlib's fast level, equal planes
        once (psdtags would deflate each at the default level, several times slower)."""

        def __init__(self, channelid: PsdChannelId, packed: bytes) -> None:
            super().__init__(channelid, PsdCompressionType.ZIP)
            self.packed = packed

        def tobytes(self, psdformat: PsdFormat, /, compression=None) -> tuple[bytes, bytes]:
            data = psdformat.pack("H", self.compression) + self.packed
            return psdformat.pack("h", self.channelid) + psdformat.pack_size(len(data)), data

    h, w = stack.shape
    top, dtype = (255, np.uint8) if bit_depth == 8 else (65535, np.uint16)
    ids = [PsdChannelId(i) for i in (-1, 0, 1, 2)]  # transparency, R, G, B
    records = []
    with ThreadPoolExecutor(max_workers=2) as pool:
        opaque = _deflate(np.full((h, w), top, dtype))
        for layer in reversed(stack.layers()):  # Photoshop lists the bottom layer first
            planes = _channels(quantize(layer.pixels, bit_depth))
            unique = {id(p): p for p in planes}  # a grey layer's three planes are one
            packed = dict(zip(unique, pool.map(_deflate, unique.values()), strict=True))
            flags = PsdLayerFlag.PHOTOSHOP5
            if not layer.visible:
                flags |= PsdLayerFlag.VISIBLE  # this bit set means hidden
            blend = PsdBlendMode.MULTIPLY if layer.blend == "multiply" else PsdBlendMode.NORMAL
            records.append(
                PsdLayer(
                    name=layer.name.encode("macroman", "replace").decode("macroman"),
                    rectangle=PsdRectangle(0, 0, h, w),
                    channels=[
                        Packed(i, data)
                        for i, data in zip(
                            ids, [opaque, *(packed[id(p)] for p in planes)], strict=True
                        )
                    ],
                    mask=PsdLayerMask(),
                    blendmode=blend,
                    flags=flags,
                    info=[PsdString(PsdKey.UNICODE_LAYER_NAME, layer.name)],
                )
            )
            step()
    source = TiffImageSourceData(
        name="PencilStudio drawing",
        psdformat=PsdFormat.LE32BIT,
        layers=PsdLayers(
            key=PsdKey.LAYER if bit_depth == 8 else PsdKey.LAYER_16,
            has_transparency=False,
            layers=records,
        ),
        # the global mask overlay as Photoshop stores it: red at 50 %
        usermask=PsdUserMask(
            colorspace=PsdColorSpaceType.RGB, components=(65535, 0, 0, 0), opacity=50
        ),
    )
    with tifffile.TiffWriter(f, byteorder="<") as tif:
        tif.write(
            quantize(stack.drawing, bit_depth),
            photometric="rgb",
            compression="zlib",
            compressionargs={"level": 1},
            predictor=True,
            rowsperstrip=64,
            maxworkers=2,
            iccprofile=SRGB_PROFILE,
            metadata=None,
            software="PencilStudio",
            extratags=[source.tifftag()],
        )
    step()


# --- folder of PNGs -----------------------------------------------------------------------


def write_png_folder(
    folder: Path,
    stack: LayerStack,
    *,
    bit_depth: int = 8,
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
    """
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
    for layer, png in zip(layers, _encoded([la.pixels for la in layers], bit_depth), strict=True):
        path = folder / f"{layer.key}.png"
        with atomic_file(path) as f:
            f.write(png)
        written.append(path)
        step()
    return written
