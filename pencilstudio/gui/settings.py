"""What the editor remembers between runs, through one QSettings object.

The window takes the QSettings it is given, so tests pass one backed by a
temporary file and never touch the user's settings.
"""

from __future__ import annotations

import math
import os
from dataclasses import fields
from pathlib import Path

from PySide6.QtCore import QSettings

from pencilstudio.core.params import PER_PHOTO, Params
from pencilstudio.errors import PencilError

MAX_RECENT = 8


def _denoise(value):
    return value if value in ("auto", "off") else float(value)


#: how a stored value of each kind of Params field is read back (QSettings may
#: give strings)
_KINDS = {"float": float, "int": int, "str": str, "str | float": _denoise}


def _types() -> dict:
    """Field -> reader, for every field of a drawing style (a per-photo field,
    core.params.PER_PHOTO, is the project's to keep): a new field is stored too."""
    return {f.name: _KINDS[f.type] for f in fields(Params) if f.name not in PER_PHOTO}


_TYPES = _types()


def default_settings() -> QSettings:
    """The editor's settings: ``settings.ini`` in ``PENCILSTUDIO_DATA_DIR`` when it
    is set (then everything the editor writes is in that one folder), else where
    the platform keeps an application's settings (QSettings' default for the
    organisation and application "PencilStudio")."""
    own = os.environ.get("PENCILSTUDIO_DATA_DIR")
    if own:
        return QSettings(str(Path(own) / "settings.ini"), QSettings.Format.IniFormat)
    return QSettings()


class Store:
    """Typed access to the editor's settings."""

    def __init__(self, settings: QSettings) -> None:
        self.q = settings
        #: what could not be used of the stored values (each is the default instead)
        self.notes: list[str] = []

    def _note(self, name: str, stored, default) -> None:
        self.notes.append(f"the saved {name} {stored!r} could not be used: it is {default!r}")

    def _get(self, key: str, default, kind):
        value = self.q.value(key, default)
        if kind is bool and isinstance(value, str):
            return value.lower() == "true"
        try:
            return kind(value)
        except (TypeError, ValueError):
            return default

    # parameters
    def params(self) -> Params:
        """The stored parameters; a stored value that cannot be used (of another
        type, out of range, from another version) is the default, that value alone,
        with a note (:attr:`notes`)."""
        params = Params()
        for name, kind in _TYPES.items():
            key = f"params/{name}"
            if not self.q.contains(key):
                continue
            stored = self.q.value(key)
            try:
                value = kind(stored)
                params = params.replace(**{name: value})
            except (TypeError, ValueError, PencilError):
                self._note(name, stored, getattr(params, name))
        return params

    def set_params(self, params: Params) -> None:
        for name in _TYPES:
            self.q.setValue(f"params/{name}", getattr(params, name))

    # files
    def recent(self) -> list[str]:
        value = self.q.value("files/recent", [])
        if isinstance(value, str):
            value = [value]
        return [str(v) for v in value or []]

    def add_recent(self, path: Path) -> None:
        path = str(Path(path).resolve())
        recent = [p for p in self.recent() if p != path]
        self.q.setValue("files/recent", [path, *recent][:MAX_RECENT])

    def folder(self, kind: str, fallback: Path | None = None) -> str:
        """The folder last used for a kind of file ("photos", "projects", ...), while
        it exists; else ``fallback``, else the home folder."""
        for candidate in (self.q.value(f"files/folder/{kind}"), fallback):
            if candidate and Path(candidate).is_dir():
                return str(candidate)
        return str(Path.home())

    def set_folder(self, kind: str, folder: Path) -> None:
        self.q.setValue(f"files/folder/{kind}", str(folder))

    # anything else: plain typed values
    def get(self, key: str, default, kind=None):
        return self._get(key, default, kind or type(default))

    def within(self, key: str, default: float, low: float, high: float) -> float:
        """A stored number in [low, high]; anything else is ``default``, with a note."""
        if not self.q.contains(key):
            return default
        stored = self.q.value(key)
        value = self._get(key, math.nan, float)
        if low <= value <= high:  # (never NaN)
            return value
        self._note(key.rsplit("/", 1)[-1].replace("_", " "), stored, default)
        return default

    def set(self, key: str, value) -> None:
        self.q.setValue(key, value)

    def sync(self) -> None:
        self.q.sync()
