"""The error log: what went wrong inside PencilStudio, kept for a bug report.

A user's mistake or a bad file is a :class:`~pencilstudio.errors.PencilError`
with its reason, and is never logged. Anything else is a fault of the program:
the user reads one plain line that names this log (:func:`internal_reason`),
and the log gets what a report needs: when, what was being made, the photo's
size and the settings, the versions, the traceback. The log is
``logs/pencilstudio.log`` in the user's data folder
(:func:`pencilstudio.paths.data_dir`); past :data:`MAX_BYTES` it starts again,
the older part kept as ``pencilstudio.log.1``. The same fault again (a render
that fails after every edit) adds one line, not another traceback.

Qt-free: the editor and the command line share it.
"""

from __future__ import annotations

import os
import platform
import sys
import threading
import time
import traceback
from pathlib import Path

from pencilstudio.paths import data_dir

LOG_NAME = "pencilstudio.log"
MAX_BYTES = 1 << 20
_LOCK = threading.Lock()
_last: tuple | None = None  # the last fault written in full (its signature)


def log_path() -> Path:
    """Where the error log is (it may not exist yet)."""
    return data_dir() / "logs" / LOG_NAME


def versions() -> str:
    """PencilStudio's, Python's, the system's and the libraries' versions, one line."""
    import cv2
    import numpy

    import pencilstudio

    parts = [
        f"PencilStudio {pencilstudio.__version__}",
        f"Python {platform.python_version()}",
        platform.platform(),
        f"NumPy {numpy.__version__}",
        f"OpenCV {cv2.__version__}",
    ]
    qt = sys.modules.get("PySide6")
    if qt is not None:  # (never imported for it: the command line has no Qt)
        from PySide6.QtCore import qVersion

        parts.append(f"PySide6 {qt.__version__} (Qt {qVersion()})")
    return ", ".join(parts)


def note(line: str) -> Path | None:
    """Add one dated line to the log (a failure that is not a fault of the program
    but worth keeping: an autosave that could not be written); its path, or None."""
    with _LOCK:
        return _append(f"{time.strftime('%Y-%m-%d %H:%M:%S')} {line}\n")


def _append(text: str) -> Path | None:
    """(with _LOCK held)"""
    path = log_path()
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        if path.exists() and path.stat().st_size > MAX_BYTES:
            os.replace(path, path.with_name(LOG_NAME + ".1"))
        with open(path, "a", encoding="utf-8") as f:
            f.write(text)
    except OSError:
        return None
    return path


def record(error: BaseException, context: dict[str, str] | None = None) -> Path | None:
    """Write ``error`` to the log with ``context`` (label -> text: what was being
    made, the photo's size, the settings); returns the log's path, or None if it
    could not be written (a read-only data folder)."""
    global _last
    frames = traceback.extract_tb(error.__traceback__)
    where = (frames[-1].filename, frames[-1].lineno) if frames else None
    signature = (type(error).__name__, str(error), where)
    stamp = time.strftime("%Y-%m-%d %H:%M:%S")
    what = "; ".join(f"{k}: {v}" for k, v in (context or {}).items())
    path = log_path()
    with _LOCK:
        if signature == _last and path.exists():
            text = f"{stamp} the same error again{f' ({what})' if what else ''}\n"
        else:
            lines = [f"=== {stamp} {type(error).__name__} ==="]
            lines += [f"{k}: {v}" for k, v in (context or {}).items()]
            lines.append(f"versions: {versions()}")
            lines += traceback.format_exception(error)
            text = "\n".join(line.rstrip("\n") for line in lines) + "\n\n"
        if _append(text) is None:
            return None
        _last = signature
    return path


def internal_reason(error: BaseException, context: dict[str, str] | None = None) -> str:
    """The line a user reads for a fault of the program: it is not their doing,
    and where the details are (the error is written to the log here)."""
    path = record(error, context)
    if path is None:
        return f"an error inside PencilStudio ({type(error).__name__}: {error})"
    return f"an error inside PencilStudio (the details are in {path})"
