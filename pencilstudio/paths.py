"""Where the bundled resources and the user's data live."""

import os
import sys
from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent


def resources_dir() -> Path:
    """The ``resources`` folder: inside the package when installed from a wheel,
    beside it in a source checkout."""
    for candidate in (_PACKAGE / "resources", _PACKAGE.parent / "resources"):
        if candidate.is_dir():
            return candidate
    raise FileNotFoundError("PencilStudio's resources folder is missing from this installation")


def data_dir() -> Path:
    """The user's data folder for PencilStudio (presets, autosaves).

    ``PENCILSTUDIO_DATA_DIR`` when set; otherwise the folder Qt names
    ``AppDataLocation`` for the editor (organisation and application
    "PencilStudio"), found without Qt so the command line shares it:
    ``$XDG_DATA_HOME/PencilStudio/PencilStudio`` (``~/.local/share/...``) on Linux,
    ``~/Library/Application Support/...`` on macOS, ``%APPDATA%\\...`` on Windows.
    """
    own = os.environ.get("PENCILSTUDIO_DATA_DIR")
    if own:
        return Path(own)
    if sys.platform == "win32":
        base = Path(os.environ.get("APPDATA") or Path.home() / "AppData" / "Roaming")
    elif sys.platform == "darwin":
        base = Path.home() / "Library" / "Application Support"
    else:
        base = Path(os.environ.get("XDG_DATA_HOME") or Path.home() / ".local" / "share")
    return base / "PencilStudio" / "PencilStudio"


def cache_dir() -> Path:
    """The user's cache folder for PencilStudio (what can be made again: prepared
    texture tiles).

    ``PENCILSTUDIO_CACHE_DIR`` when set; otherwise ``$XDG_CACHE_HOME/PencilStudio``
    (``~/.cache/PencilStudio``) on Linux, ``~/Library/Caches/PencilStudio`` on
    macOS, ``%LOCALAPPDATA%\\PencilStudio\\cache`` on Windows.
    """
    own = os.environ.get("PENCILSTUDIO_CACHE_DIR")
    if own:
        return Path(own)
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
        return base / "PencilStudio" / "cache"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "PencilStudio"
    return Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "PencilStudio"
