"""Project files (``.pencil``): everything needed to make a drawing again, bit for bit.

A project is a zip archive::

    manifest.json        format name and version, parameters, objects, what is where
    photo.<ext>          the photograph, its original bytes untouched
    rho_paint.npy        the hand-painted rho layer, float32 (H, W, 2) [value, alpha]
    masks/NNN.png        one 1-bit mask per object, in depth order (last nearest)
    thumbnail.png        a preview of at most 256 pixels

Each mask is its object's own: masks may overlap, and where they do the nearest
visible object wins the pixel (``core.objects.labels_from_masks``). Earlier
versions of PencilStudio read such files the same way and draw them the same;
files whose masks never overlap (all that earlier versions wrote) are as they
were, so the format version stays 1.

Saving is atomic. Opening trusts nothing in the file: names, sizes, types and
shapes are checked before anything large is read, so a damaged, hostile or
newer file is refused with a :class:`~pencilstudio.errors.PencilError` and the
caller's open document stays as it was. This module reads and writes the format;
:func:`pencilstudio.engine.project_sources` renders a project.
"""

from __future__ import annotations

import hashlib
import io
import json
import os
import re
import warnings
import zipfile
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path

import numpy as np
from PIL import Image, ImageOps

from pencilstudio.core.objects import SceneObject
from pencilstudio.core.params import Params
from pencilstudio.core.texture import TEXTURES
from pencilstudio.core.tiles import Tiles
from pencilstudio.errors import PencilError
from pencilstudio.io import PROJECT_SUFFIX
from pencilstudio.io.images import MAX_PIXELS
from pencilstudio.io.layers import atomic_file, encode_png, thumbnail, zip_entry

__all__ = [
    "FORMAT",
    "FORMAT_VERSION",
    "PROJECT_SUFFIX",
    "Project",
    "decode_photo",
    "load_project",
    "save_project",
]

FORMAT = "pencilstudio-project"
FORMAT_VERSION = 1
MAX_OBJECTS = 65535  # labels are uint16
MANIFEST = "manifest.json"
RHO_ENTRY = "rho_paint.npy"
THUMBNAIL_ENTRY = "thumbnail.png"

# how big an entry may be, from the photo's declared pixel count n
_MANIFEST_BUDGET = 16 << 20
_MASKS_MEMORY = 1 << 32  # bytes of decoded bool masks, all objects together


def _photo_budget(n: int) -> int:
    return 16 * n + (16 << 20)  # float RGBA TIFF, plus metadata


def _mask_budget(n: int) -> int:
    return 2 * n + (1 << 20)  # an uncompressed 16-bit grey PNG


def _rho_budget(n: int) -> int:
    return 8 * n + 4096  # float32 x 2, plus the .npy header


@dataclass(frozen=True, eq=False)
class Project:
    """An editable document, as saved.

    Parameters
    ----------
    photo : bytes
        The photograph file, byte for byte.
    photo_name : str
        Its original file name (the folder is dropped).
    params : Params
    rho_paint : (H, W, 2) float32 ndarray, Tiles of one, or None
        Hand-painted rho value and coverage, both in [0, 1]. (The editor saves its
        layers' tiles: written a band of rows at a time, to the same bytes.)
    objects : sequence of SceneObject
        Depth order: the last is nearest the viewer (their masks arrays or Tiles).
    version : int
        The format version it was read from (files are written at FORMAT_VERSION).
    textures : int
        The generation of the pencil textures it was made with
        (:data:`pencilstudio.core.texture.TEXTURES`; 1 before the manifest recorded
        it). A project of an older generation opens drawn with today's.
    """

    photo: bytes
    photo_name: str
    params: Params = field(default_factory=Params)
    rho_paint: np.ndarray | Tiles | None = None
    objects: tuple[SceneObject, ...] = ()
    version: int = FORMAT_VERSION
    textures: int = TEXTURES

    def __post_init__(self) -> None:
        if not isinstance(self.photo, bytes) or not self.photo:
            raise PencilError("the project has no photograph")
        name = re.split(r"[\\/]", str(self.photo_name))[-1]
        if not name:
            raise PencilError(f"the photograph's file name {self.photo_name!r} is empty")
        object.__setattr__(self, "photo_name", name)
        if not isinstance(self.params, Params):
            raise PencilError("the project's parameters must be a Params")
        object.__setattr__(self, "objects", tuple(self.objects))
        if len(self.objects) > MAX_OBJECTS:
            raise PencilError(f"a project holds at most {MAX_OBJECTS} objects")
        if not all(isinstance(o, SceneObject) for o in self.objects):
            raise PencilError("the project's objects must be SceneObject records")
        paint = self.rho_paint
        if paint is not None and (
            not isinstance(paint, np.ndarray | Tiles)
            or paint.dtype != np.float32
            or len(paint.shape) != 3
            or paint.shape[2] != 2
        ):
            raise PencilError("the rho paint layer must be a float32 (H, W, 2) array")
        shapes = {o.mask.shape for o in self.objects}
        if paint is not None:
            shapes.add(paint.shape[:2])
        if len(shapes) > 1:
            raise PencilError(f"the masks and the rho paint differ in size: {sorted(shapes)}")
        if not (isinstance(self.version, int) and 1 <= self.version <= FORMAT_VERSION):
            raise PencilError(f"unknown project format version {self.version!r}")
        if isinstance(self.textures, bool) or not isinstance(self.textures, int):
            raise PencilError(f"the texture generation {self.textures!r} is not a whole number")

    @property
    def shape(self) -> tuple[int, int] | None:
        """(H, W) of the masks and the paint, or None when it has neither."""
        if self.rho_paint is not None:
            return self.rho_paint.shape[:2]
        return self.objects[0].mask.shape if self.objects else None

    @property
    def photo_entry(self) -> str:
        """The archive name of the photograph: ``photo`` plus its extension."""
        ext = Path(self.photo_name).suffix.lower()
        return "photo" + (ext if re.fullmatch(r"\.[a-z0-9]{1,8}", ext) else "")


# --- saving -------------------------------------------------------------------------------


def _sha256(data: bytes) -> str:
    return hashlib.sha256(data).hexdigest()


def _photo_size(photo: bytes, name: str) -> tuple[int, int]:
    """(width, height) from the photograph's header, without decoding it."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(photo)) as im:
                return im.size
    except Image.DecompressionBombError:
        raise PencilError(f"the photograph {name} has too many pixels") from None
    except (OSError, ValueError) as e:
        raise PencilError(f"the photograph {name} is not an image file PencilStudio reads") from e


@lru_cache(maxsize=1)  # (the open photo's: every autosave of it shows the same)
def _photo_thumbnail(photo: bytes) -> np.ndarray | None:
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", Image.DecompressionBombWarning)
            with Image.open(io.BytesIO(photo)) as im:
                im.draft("RGB", (512, 512))
                # (in place: a copy of a 100 MP photo is 400 MB in Pillow, and a PNG
                # is decoded whole)
                ImageOps.exif_transpose(im, in_place=True)
                small = im if im.mode == "RGB" else im.convert("RGB")
                small.thumbnail((256, 256))
                thumb = np.asarray(small)
                thumb.flags.writeable = False
                return thumb
    except (OSError, ValueError, Image.DecompressionBombError):
        return None


def save_project(
    path: str | os.PathLike, project: Project, *, drawing: np.ndarray | None = None
) -> None:
    """Save a project atomically: the previous file survives any failure or kill.

    Parameters
    ----------
    path : str or path-like
        Ends in ``.pencil``.
    project : Project
    drawing : (H, W, 3) float32 ndarray, optional
        The current drawing, for the thumbnail; without it the photo is shown.

    Raises
    ------
    PencilError
        For a wrong extension, a missing folder, a photo whose size does not match
        the masks, or a failed write.
    """
    path = Path(path)
    if path.suffix.lower() != PROJECT_SUFFIX:
        raise PencilError(
            f"cannot save the project as {path}: the name must end in {PROJECT_SUFFIX}"
        )
    if not path.parent.is_dir():
        raise PencilError(f"cannot save {path}: the folder {path.parent} does not exist")
    width, height = _photo_size(project.photo, project.photo_name)
    shape = project.shape
    if shape is not None and shape[0] * shape[1] != width * height:
        raise PencilError(
            f"cannot save {path}: the masks are {shape[1]} x {shape[0]} pixels but the "
            f"photograph {project.photo_name} is {width} x {height}"
        )
    objects = []
    for i, obj in enumerate(project.objects, start=1):
        entry = {"name": obj.name, "colour": list(obj.colour), "visible": obj.visible}
        objects.append({**entry, "mask": f"masks/{i:03d}.png"})
    preview = thumbnail(drawing) if drawing is not None else _photo_thumbnail(project.photo)
    paint = project.rho_paint
    manifest = {
        "format": FORMAT,
        "version": FORMAT_VERSION,
        "textures": TEXTURES,
        "photo": {
            "entry": project.photo_entry,
            "name": project.photo_name,
            "width": width,
            "height": height,
            "bytes": len(project.photo),
            "sha256": _sha256(project.photo),
        },
        "shape": None if shape is None else list(shape),
        "params": project.params.to_json(),
        "rho_paint": None if paint is None else {"entry": RHO_ENTRY},
        "objects": objects,
        "thumbnail": None if preview is None else THUMBNAIL_ENTRY,
    }
    with atomic_file(path) as f, zipfile.ZipFile(f, "w") as z:
        text = json.dumps(manifest, indent=1, ensure_ascii=False)
        z.writestr(zip_entry(MANIFEST, zipfile.ZIP_DEFLATED), text.encode())
        z.writestr(zip_entry(project.photo_entry), project.photo)
        if paint is not None:
            big = 8 * shape[0] * shape[1] > (1 << 30)
            info = zip_entry(RHO_ENTRY, zipfile.ZIP_DEFLATED)
            with z.open(info, "w", force_zip64=big) as out:
                _save_npy(out, paint)
        for obj, entry in zip(project.objects, objects, strict=True):
            mask = obj.mask.array() if isinstance(obj.mask, Tiles) else obj.mask
            z.writestr(zip_entry(entry["mask"]), encode_png(mask.astype(bool, copy=False)))
        if preview is not None:
            z.writestr(zip_entry(THUMBNAIL_ENTRY), encode_png(preview))


def _save_npy(out, array: np.ndarray | Tiles, rows: int = 512) -> None:
    """``np.save(out, array)``, byte for byte; a layer's tiles are written a band of
    ``rows`` rows at a time, never put together whole, each from its own buffer: a
    bytes copy of each band (16 MB at 12 MP) held the GIL, and so every thread,
    5.6 s over a 150-edit 12 MP soak's autosaves."""
    if isinstance(array, np.ndarray):
        np.save(out, np.ascontiguousarray(array), allow_pickle=False)
        return
    header = {
        "descr": np.lib.format.dtype_to_descr(array.dtype),
        "fortran_order": False,
        "shape": tuple(array.shape),
    }
    np.lib.format.write_array_header_1_0(out, header)
    h, w = array.shape[:2]
    for y in range(0, h, rows):
        out.write(array.read((y, min(y + rows, h), 0, w)).data)  # (read: a new C array)


# --- opening --------------------------------------------------------------------------------


class _Refused(Exception):
    """A reason to refuse the file; load_project adds the file name."""


def _unsafe(name: str) -> bool:
    """Whether an entry name could land outside the archive's folder when extracted."""
    if not name or "\\" in name or "\x00" in name or ":" in name or name.startswith("/"):
        return True
    parts = name.split("/")
    if parts[-1] == "":  # a folder entry
        parts = parts[:-1]
    return any(part in ("", ".", "..") for part in parts)


def _read(z: zipfile.ZipFile, info: zipfile.ZipInfo, limit: int) -> bytes:
    """An entry's bytes, refusing more than ``limit`` whatever its header claims."""
    if info.file_size > limit:
        raise _Refused(f"{info.filename} claims {info.file_size:,} bytes, over its {limit:,}")
    with z.open(info) as f:
        data = f.read(limit + 1)
    if len(data) > limit:
        raise _Refused(f"{info.filename} holds more than its {limit:,} bytes")
    return data


def _typed(value, kind: type, what: str):
    """A JSON value of the expected type (ints allowed for floats, bools never for numbers)."""
    if kind is float and isinstance(value, int) and not isinstance(value, bool):
        return float(value)
    if not isinstance(value, kind) or (kind is not bool and isinstance(value, bool)):
        raise _Refused(f"{what} must be {kind.__name__}, not {value!r}")
    return value


def _params_from_json(data) -> Params:
    try:
        return Params.from_json(data)  # missing ones take their defaults
    except PencilError as error:
        raise _Refused(str(error)) from None


def _mask_from_png(data: bytes, shape: tuple[int, int], entry: str) -> np.ndarray:
    # the size in the PNG header is checked before the pixels are decoded
    if data[:8] != b"\x89PNG\r\n\x1a\n" or data[12:16] != b"IHDR":
        raise _Refused(f"{entry} is not a PNG")
    w, h = int.from_bytes(data[16:20], "big"), int.from_bytes(data[20:24], "big")
    height, width = shape
    if (w, h) != (width, height):
        raise _Refused(f"{entry} is {w} x {h} pixels, not {width} x {height}")
    import cv2

    a = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if a is None or a.ndim != 2 or a.shape != (height, width):
        raise _Refused(f"{entry} is not a readable grey PNG")
    return a > np.iinfo(a.dtype).max // 2


def _paint_from_npy(data: bytes, shape: tuple[int, int]) -> np.ndarray:
    try:
        paint = np.load(io.BytesIO(data), allow_pickle=False)
    except (ValueError, OSError, EOFError) as e:
        raise _Refused(f"{RHO_ENTRY} is not a readable array ({e})") from None
    if not isinstance(paint, np.ndarray) or paint.dtype != np.float32:
        raise _Refused(f"{RHO_ENTRY} must hold float32 values")
    if paint.shape != (*shape, 2):
        raise _Refused(f"{RHO_ENTRY} is {paint.shape}, not {(*shape, 2)}")
    if not np.isfinite(paint).all() or paint.min(initial=0) < 0 or paint.max(initial=0) > 1:
        raise _Refused(f"{RHO_ENTRY} holds values outside [0, 1]")
    return np.ascontiguousarray(paint)


def _positive_int(value, what: str) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value <= 0:
        raise _Refused(f"{what} must be a positive whole number, not {value!r}")
    return value


def _manifest(z: zipfile.ZipFile, entries: dict[str, zipfile.ZipInfo]) -> dict:
    if MANIFEST not in entries:
        raise _Refused(f"it is not a PencilStudio project ({MANIFEST} is missing)")

    def no_constants(name):
        raise ValueError(f"{name} is not a number")

    try:
        manifest = json.loads(
            _read(z, entries[MANIFEST], _MANIFEST_BUDGET), parse_constant=no_constants
        )
    except (ValueError, RecursionError) as e:
        raise _Refused(f"{MANIFEST} is not valid JSON ({str(e)[:80]})") from None
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT:
        raise _Refused("it is not a PencilStudio project (unknown manifest format)")
    version = manifest.get("version")
    if isinstance(version, bool) or not isinstance(version, int) or version < 1:
        raise _Refused(f"its format version {version!r} is not a version number")
    if version > FORMAT_VERSION:
        raise _Refused(
            f"it was saved by a newer PencilStudio (format version {version}; "
            f"this one reads up to {FORMAT_VERSION}); please update"
        )
    return manifest


def _load(z: zipfile.ZipFile) -> Project:
    entries: dict[str, zipfile.ZipInfo] = {}
    for info in z.infolist():
        if _unsafe(info.filename):
            raise _Refused(f"entry {info.filename!r} would land outside the project's folder")
        if info.filename in entries:
            raise _Refused(f"entry {info.filename!r} appears twice")
        if info.flag_bits & 0x1:
            raise _Refused(f"entry {info.filename!r} is encrypted")
        entries[info.filename] = info
    manifest = _manifest(z, entries)

    def table(key: str, optional: bool = False) -> dict | None:
        value = manifest.get(key)
        if value is None and optional:
            return None
        if not isinstance(value, dict):
            raise _Refused(f"the manifest's {key!r} is not a table")
        return value

    def entry(name, what: str) -> zipfile.ZipInfo:
        if not isinstance(name, str) or name not in entries:
            raise _Refused(f"the {what} ({name!r}) is missing from the archive")
        return entries[name]

    photo_meta, paint_meta = table("photo"), table("rho_paint", optional=True)
    width = _positive_int(photo_meta.get("width"), "the photograph's width")
    height = _positive_int(photo_meta.get("height"), "the photograph's height")
    pixels = width * height
    if pixels > MAX_PIXELS:
        raise _Refused(f"its photograph declares {width} x {height} pixels, over {MAX_PIXELS:,}")
    objects_meta = manifest.get("objects", [])
    if not isinstance(objects_meta, list) or len(objects_meta) > MAX_OBJECTS:
        raise _Refused(f"its object list is not a list of at most {MAX_OBJECTS} objects")
    if not all(isinstance(obj, dict) for obj in objects_meta):
        raise _Refused("an object in the manifest is not a table")
    if len(objects_meta) * pixels > _MASKS_MEMORY:
        raise _Refused(f"its {len(objects_meta)} object masks would not fit in memory")
    shape = None
    if paint_meta is not None or objects_meta:
        # the decoded photo's (H, W): its file's (W, H) unless EXIF turns it
        shape_meta = manifest.get("shape")
        if not (isinstance(shape_meta, list) and len(shape_meta) == 2):
            raise _Refused("the manifest does not give the masks' size")
        shape = tuple(_positive_int(v, "the masks' size") for v in shape_meta)
        if shape[0] * shape[1] != pixels:
            raise _Refused(f"the masks' size {shape} does not match the photograph's")

    # every declared size is checked before anything large is read
    photo_info = entry(photo_meta.get("entry"), "photograph")
    paint_info = None
    if paint_meta is not None:
        paint_info = entry(paint_meta.get("entry"), "rho paint layer")
    mask_infos = [entry(o.get("mask"), f"mask of object {o.get('name')!r}") for o in objects_meta]
    budgets = [(photo_info, _photo_budget(pixels))]
    budgets += [(paint_info, _rho_budget(pixels))] if paint_info is not None else []
    budgets += [(info, _mask_budget(pixels)) for info in mask_infos]
    for info, budget in budgets:
        if info.file_size > budget:
            raise _Refused(
                f"{info.filename} claims {info.file_size:,} bytes, out of proportion "
                f"to a {width} x {height} photograph"
            )

    name = photo_meta.get("name")
    if not isinstance(name, str) or not name:
        raise _Refused("the photograph's file name is missing")
    photo = _read(z, photo_info, _photo_budget(pixels))
    if photo_meta.get("sha256", _sha256(photo)) != _sha256(photo):
        raise _Refused("the photograph is damaged (its checksum does not match)")
    got_w, got_h = _photo_size(photo, name)
    if got_w * got_h != pixels:
        raise _Refused(f"the photograph is {got_w} x {got_h}, not the {width} x {height} declared")
    params = _params_from_json(manifest.get("params", {}))
    objects = []
    for obj, info in zip(objects_meta, mask_infos, strict=True):
        data = _read(z, info, _mask_budget(pixels))
        colour = obj.get("colour")
        objects.append(
            SceneObject(
                name=_typed(obj.get("name"), str, "an object's name"),
                colour=tuple(colour) if isinstance(colour, list) else colour,
                visible=_typed(obj.get("visible", True), bool, "an object's visibility"),
                mask=_mask_from_png(data, shape, info.filename),
            )
        )
    paint = None
    if paint_info is not None:
        paint = _paint_from_npy(_read(z, paint_info, _rho_budget(pixels)), shape)
    textures = _positive_int(manifest.get("textures", 1), "the texture generation")
    version = manifest["version"]
    return Project(photo, name, params, paint, tuple(objects), version, textures)


def load_project(path: str | os.PathLike) -> Project:
    """Open a project, refusing anything damaged, hostile or too new.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    Project

    Raises
    ------
    PencilError
        With the file name and one reason: not found, not a zip, damaged, a
        missing entry, a newer format version, an unsafe entry name, or an entry
        out of proportion to the photograph (a zip bomb).
    """
    path = Path(path)
    try:
        with zipfile.ZipFile(path) as z:
            return _load(z)
    except _Refused as e:
        raise PencilError(f"cannot open {path}: {e}") from None
    except PencilError as e:
        raise PencilError(f"cannot open {path}: {e}") from None
    except FileNotFoundError:
        raise PencilError(f"cannot open {path}: no such file") from None
    except IsADirectoryError:
        raise PencilError(f"cannot open {path}: it is a folder") from None
    except (zipfile.BadZipFile, zipfile.LargeZipFile, EOFError, NotImplementedError) as e:
        raise PencilError(
            f"cannot open {path}: the file is damaged or not a project ({e})"
        ) from None
    except OSError as e:
        raise PencilError(f"cannot open {path}: {e.strerror or e}") from None
    except MemoryError:
        raise PencilError(f"cannot open {path}: not enough memory") from None


# --- the photograph ----------------------------------------------------------------------------


def decode_photo(project: Project) -> np.ndarray:
    """The project's photograph decoded from its bytes exactly as ``load_photo``
    reads the original file: (H, W, 3) uint8 or uint16 as decoded where its floats
    are only a scaling of it (a 100 MP photo 300 MB, not 1.2 GB), else float32."""
    from pencilstudio.io import images

    image = images.decode_photo(project.photo, project.photo_name)
    shape = project.shape
    if shape is not None and image.shape[:2] != shape:
        raise PencilError(
            f"the photograph {project.photo_name} is {image.shape[1]} x {image.shape[0]} "
            f"but the project's masks are {shape[1]} x {shape[0]}"
        )
    return image
