"""All-or-nothing file writes, shared by every writer in io."""

from __future__ import annotations

import os
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO

from pencilstudio.errors import PencilError

_TEMPORARY = ".{name}.{token}.tmp"


def temporaries(path: str | os.PathLike) -> list[Path]:
    """The temporary files that killed writes of ``path`` left behind."""
    path = Path(path)
    return sorted(path.parent.glob(_TEMPORARY.format(name=path.name, token="*")))


@contextmanager
def atomic_file(path: str | os.PathLike) -> Iterator[IO[bytes]]:
    """Write a file all or nothing.

    The body writes to a temporary file in the same folder; on success it is
    flushed, fsynced and renamed over ``path``. On any error, or a kill midway,
    ``path`` keeps its previous content. An error removes the temporary file; a
    kill can leave it behind, hidden as ``.NAME.XXXXXXXX.tmp``.

    Raises
    ------
    PencilError
        When the file cannot be written (folder missing or read-only, a folder in
        the way, a full disk), naming the file and the reason.
    """
    path = Path(path)
    tmp = path.with_name(_TEMPORARY.format(name=path.name, token=os.urandom(4).hex()))
    try:
        f = open(tmp, "xb")  # closed by the with below, after the fsync
    except OSError as e:
        raise _reason(path, e) from None
    try:
        with f:
            yield f
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException as e:
        tmp.unlink(missing_ok=True)
        if isinstance(e, OSError):
            raise _reason(path, e) from None
        raise
    _fsync_folder(path.parent)


def _reason(path: Path, error: OSError) -> PencilError:
    if isinstance(error, PermissionError):
        return PencilError(f"cannot write {path}: permission denied")
    if isinstance(error, IsADirectoryError):
        return PencilError(f"cannot write {path}: it is a folder; give a file name to save to")
    return PencilError(f"cannot write {path}: {error.strerror or error}")


def _fsync_folder(folder: Path) -> None:
    """Make the rename itself durable (POSIX; Windows cannot open a folder)."""
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
