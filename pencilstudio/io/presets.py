"""Presets: named sets of every drawing parameter, bundled or the user's own.

A preset holds all of :class:`~pencilstudio.core.params.Params` but the per-photo
fields (:data:`~pencilstudio.core.params.PER_PHOTO`): never a photo or masks. The
user's presets are small JSON files in ``presets`` of the data folder
(:func:`pencilstudio.paths.data_dir`), one per preset::

    {"format": "pencilstudio-preset", "version": 1, "name": "Soft colour",
     "description": "...", "params": {"kappa": 0.1, "gamma": 1.0, ...}}

A file that is not such a preset, or holds a bad value, is refused with a one-line
reason (a PencilError) before anything changes.

Names are unique, whatever their case: a name picks the bundled preset of that name,
else the user's file that sorts first; saving refuses a bundled name, importing gives
a clashing preset a free name ("Graphite (2)"), and the listing says which files a
name cannot pick (:func:`user_presets`).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

from pencilstudio.core.params import PER_PHOTO, Params
from pencilstudio.errors import PencilError
from pencilstudio.io.atomic import atomic_file
from pencilstudio.paths import data_dir

FORMAT = "pencilstudio-preset"
VERSION = 1
SUFFIX = ".json"
#: a preset is a few hundred bytes; anything this large is not one
MAX_BYTES = 64 << 10
MAX_NAME = 60
#: the fields a preset sets
FIELDS = tuple(name for name in Params().to_json() if name not in PER_PHOTO)
_UNSAFE = set('<>:"/\\|?*')


class PresetExists(PencilError):
    """A preset of that name is in the user's folder (save again to overwrite it)."""


@dataclass(frozen=True)
class Preset:
    """A named drawing style.

    Parameters
    ----------
    name : str
    params : Params
        Its per-photo fields are the defaults and mean nothing.
    description : str
    path : Path or None
        The file of a user's preset; None for a bundled one.
    """

    name: str
    params: Params
    description: str = ""
    path: Path | None = None

    @property
    def bundled(self) -> bool:
        return self.path is None

    def values(self) -> dict:
        """The fields the preset sets, by name."""
        return {name: getattr(self.params, name) for name in FIELDS}

    def apply(self, params: Params) -> Params:
        """``params`` with every drawing field taken from the preset (per-photo ones kept)."""
        return params.replace(**self.values())


BUNDLED = (
    Preset(
        "Paper (Wang et al. 2023)",
        Params(),
        "Every default: the method as published (kappa 0.15, hatching, gamma 2).",
    ),
    Preset(
        "Soft colour",
        Params(kappa=0.1, gamma=1.0, texture_strength=0.6, saturation="perceptual"),
        "Light and airy: pale but true colours, soft hatching, gentle outlines.",
    ),
    Preset(
        "Rich colour",
        Params(kappa=0.35, gamma=1.5, saturation="perceptual"),
        "Heavy pressure: darker, fuller colour true to the photo.",
    ),
    Preset(
        "Bold outline",
        Params(gamma=4.0, neighborhood=7, saturation="perceptual"),
        "Strong, wide contours around true colours, as with a fine-liner.",
    ),
    Preset(
        "Graphite",
        Params(kappa=0.2, gamma=2.5, texture="crosshatch", texture_strength=1.3, saturation="grey"),
        "A grey pencil: no colour, cross-hatched shading.",
    ),
)
DEFAULT = BUNDLED[0].name


def presets_dir() -> Path:
    """Where the user's presets live (created when the first one is saved)."""
    return data_dir() / "presets"


# -- files ----------------------------------------------------------------------------


def load_preset(path: str | os.PathLike) -> Preset:
    """Read a preset file.

    Raises
    ------
    PencilError
        ``cannot read preset FILE: reason`` for a missing, broken or foreign file.
    """
    path = Path(path)
    try:
        with open(path, "rb") as f:
            raw = f.read(MAX_BYTES + 1)
    except OSError as e:
        raise PencilError(f"cannot read preset {path}: {e.strerror or e}") from None
    try:
        return _from_json(raw, path)
    except PencilError as e:
        raise PencilError(f"cannot read preset {path}: {e}") from None


def _from_json(raw: bytes, path: Path) -> Preset:
    if len(raw) > MAX_BYTES:
        raise PencilError(f"it is larger than a preset ({MAX_BYTES // 1024} KiB)")
    try:
        data = json.loads(raw.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise PencilError(f"it is not JSON ({str(e)[:80]})") from None
    if not isinstance(data, dict) or data.get("format") != FORMAT:
        raise PencilError("it is not a PencilStudio preset")
    version = data.get("version")
    if not isinstance(version, int) or isinstance(version, bool) or version < 1:
        raise PencilError(f"its version {version!r} is not a version number")
    if version > VERSION:
        raise PencilError(f"it is version {version}, newer than this PencilStudio reads")
    name = check_name(data.get("name"))
    description = data.get("description", "")
    if not isinstance(description, str):
        raise PencilError("its description is not text")
    values = data.get("params", {})
    for key in PER_PHOTO if isinstance(values, dict) else ():
        if key in values:
            raise PencilError(
                f"it sets {key!r}, which belongs to one photo, not to a drawing style: "
                "a preset may not hold it"
            )
    params = Params.from_json(values, names=FIELDS)
    return Preset(name, params, description, path)


def save_preset(path: str | os.PathLike, preset: Preset) -> None:
    """Write a preset file atomically (the previous file survives any failure)."""
    data = {
        "format": FORMAT,
        "version": VERSION,
        "name": preset.name,
        "description": preset.description,
        "params": preset.values(),
    }
    with atomic_file(path) as f:
        f.write(json.dumps(data, indent=1, ensure_ascii=False).encode() + b"\n")


def check_name(name) -> str:
    """A preset's name, stripped; PencilError if it cannot be one."""
    if not isinstance(name, str) or not name.strip():
        raise PencilError("a preset needs a name")
    name = " ".join(name.split())
    if len(name) > MAX_NAME:
        raise PencilError(f"a preset's name has at most {MAX_NAME} characters")
    return name


def file_name(name: str) -> str:
    """A file name for the preset ``name``: unsafe characters become ``_``."""
    stem = "".join("_" if c in _UNSAFE or ord(c) < 32 else c for c in name).strip(". ")
    return (stem or "preset") + SUFFIX


# -- the user's folder ----------------------------------------------------------------


@dataclass(frozen=True)
class _Folder:
    presets: list[Preset]  # one per name, by file name
    shadowed: list[tuple[Preset, Preset]]  # (a file no name picks, the preset its name picks)
    refused: list[str]  # why each unreadable file is


def _scan(folder: Path) -> _Folder:
    picked = {b.name.casefold(): b for b in BUNDLED}
    presets, shadowed, refused = [], [], []
    for path in sorted(folder.glob("*" + SUFFIX)) if folder.is_dir() else []:
        try:
            preset = load_preset(path)
        except PencilError as e:
            refused.append(str(e))
            continue
        first = picked.setdefault(preset.name.casefold(), preset)
        if first is preset:
            presets.append(preset)
        else:
            shadowed.append((preset, first))
    return _Folder(presets, shadowed, refused)


def _owner(preset: Preset) -> str:
    return "a bundled preset" if preset.bundled else f"the preset in {preset.path}"


def user_presets(folder: str | os.PathLike | None = None) -> tuple[list[Preset], list[str]]:
    """The presets in the user's folder, by name, and a reason per file left out.

    A file is left out when it cannot be read, or when its preset's name (in any case)
    is a bundled preset's or that of a file sorting before it: that name picks the
    other one, and the reason says which.
    """
    found = _scan(Path(folder) if folder is not None else presets_dir())
    reasons = list(found.refused)
    for preset, first in found.shadowed:
        reasons.append(
            f"preset {preset.path} is left out: its name {preset.name!r} is that of "
            f"{_owner(first)}, which the name picks; rename one of them"
        )
    return sorted(found.presets, key=lambda p: p.name.casefold()), reasons


def all_presets(folder: str | os.PathLike | None = None) -> list[Preset]:
    """The bundled presets, then the user's (unreadable and shadowed files left out)."""
    return [*BUNDLED, *user_presets(folder)[0]]


def _is_file_spec(spec: str) -> bool:
    return spec.lower().endswith(SUFFIX) or os.sep in spec or "/" in spec


def find_preset(spec: str, folder: str | os.PathLike | None = None) -> Preset:
    """A preset by name (any case), or read from a ``.json`` file.

    Raises
    ------
    PencilError
        For an unknown name or an unreadable file.
    """
    if _is_file_spec(spec):
        return load_preset(spec)
    for preset in all_presets(folder):
        if preset.name.casefold() == " ".join(spec.split()).casefold():
            return preset
    raise PencilError(f"no preset is named {spec!r} ('pencilstudio presets' lists them)")


def others_named(spec: str, folder: str | os.PathLike | None = None) -> list[Path]:
    """The user's files whose preset has the name ``spec`` but which it does not pick."""
    if _is_file_spec(spec):
        return []
    name = " ".join(spec.split()).casefold()
    found = _scan(Path(folder) if folder is not None else presets_dir())
    return [p.path for p, _ in found.shadowed if p.name.casefold() == name]


def free_name(name: str, taken) -> str:
    """``name``, or "name (2)", "name (3)", ... : the first not in ``taken`` (any case)."""
    taken = {t.casefold() for t in taken}
    candidate, n = name, 1
    while candidate.casefold() in taken:
        n += 1
        tail = f" ({n})"
        candidate = name[: MAX_NAME - len(tail)].rstrip() + tail
    return candidate


def _free_file(folder: Path, name: str) -> Path:
    """A file for a new preset ``name`` that holds no other ("a/b" and "a_b" share one)."""
    stem = file_name(name)[: -len(SUFFIX)]
    path, n = folder / (stem + SUFFIX), 1
    while path.exists():
        n += 1
        path = folder / f"{stem} ({n}){SUFFIX}"
    return path


def save_user_preset(
    preset: Preset, folder: str | os.PathLike | None = None, *, overwrite: bool = False
) -> Preset:
    """Save ``preset`` into the user's folder under its name; returns it with its path.

    A new name gets a file of its own (never another preset's, even one whose name
    makes the same file name); ``overwrite`` replaces the preset of that name, and
    removes any other file that has its name.

    Raises
    ------
    PencilError
        If the name is a bundled preset's, or the write fails; PresetExists if a
        user's preset of that name exists and ``overwrite`` is false.
    """
    name = check_name(preset.name)
    if any(b.name.casefold() == name.casefold() for b in BUNDLED):
        raise PencilError(f"{name!r} is a bundled preset; choose another name")
    folder = Path(folder) if folder is not None else presets_dir()
    found = _scan(folder)
    same = [p for p in found.presets if p.name.casefold() == name.casefold()]
    if same and not overwrite:
        raise PresetExists(f"a preset named {same[0].name!r} exists")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise PencilError(f"cannot create the folder {folder}: {e.strerror or e}") from None
    path = same[0].path if same else _free_file(folder, name)
    saved = Preset(name, preset.params, preset.description, path)
    save_preset(path, saved)
    for old, _ in found.shadowed:  # the same name in another file (written by hand)
        if old.name.casefold() == name.casefold():
            old.path.unlink(missing_ok=True)
    return saved


def delete_preset(preset: Preset) -> None:
    """Delete a user's preset file (bundled presets cannot be deleted)."""
    if preset.bundled:
        raise PencilError(f"{preset.name!r} is a bundled preset; it cannot be deleted")
    try:
        preset.path.unlink()
    except FileNotFoundError:
        pass
    except OSError as e:
        raise PencilError(f"cannot delete {preset.path}: {e.strerror or e}") from None


def add_preset(
    preset: Preset,
    folder: str | os.PathLike | None = None,
    *,
    overwrite: bool = False,
    rename: bool = False,
) -> Preset:
    """Save a preset from elsewhere (a file imported) into the user's folder; returns
    it as saved.

    A preset named like a bundled one is saved under a free name ("Graphite (2)"), as
    is one named like a user's preset when ``rename`` is given; ``overwrite`` replaces
    that one instead; with neither, PresetExists.
    """
    folder = Path(folder) if folder is not None else presets_dir()
    bundled = [b.name for b in BUNDLED]
    own = [p.name for p in _scan(folder).presets]
    taken = [*bundled, *own] if rename and not overwrite else bundled
    name = free_name(preset.name, taken)
    renamed = Preset(name, preset.params, preset.description)
    return save_user_preset(renamed, folder, overwrite=overwrite)


def import_preset(
    path: str | os.PathLike,
    folder: str | os.PathLike | None = None,
    *,
    overwrite: bool = False,
    rename: bool = False,
) -> Preset:
    """Copy a preset file into the user's folder (read and checked first), as
    :func:`add_preset` does."""
    return add_preset(load_preset(path), folder, overwrite=overwrite, rename=rename)
