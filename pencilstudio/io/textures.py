"""Pencil textures from disk: the bundled ones and the user's own images.

A texture spec is ``"none"`` (no texture), the name of a bundled texture
(``resources/textures/<name>.png``, made by ``resources/textures/generate.py``),
or the path of any image :func:`pencilstudio.io.images.load_image` reads. Colour
images are reduced to their luma (Rec. 601). Values are clamped to at least
1/255 so that ``ln H`` stays finite in the texture solve.
"""

from __future__ import annotations

import contextlib
import functools
import os
import time
from pathlib import Path

import cv2
import numpy as np

from pencilstudio.core.digest import blake2b
from pencilstudio.core.lanes import LANES
from pencilstudio.core.texture import TEXTURE_FLOOR
from pencilstudio.errors import PencilError
from pencilstudio.io.images import load_image, load_resource, opaque_image
from pencilstudio.paths import cache_dir, resources_dir

#: A texture is tiled, never scaled: anything larger is a mistake (its solve for
#: the texture's coupling, once per texture, takes 4 s and 1 GB at this size).
MAX_TEXTURE_PIXELS = 4096 * 4096
#: Prepared tiles a TileCache keeps, the most recently used (one per texture,
#: lambda and small picture size; 0.7 MB for a photo under 0.35 MP, 2 MB from 1 MP,
#: 128 MB for a user's texture of 4096 px), and the bytes they may take together
CACHED_TILES = 64
CACHED_BYTES = 256 << 20
#: Age in seconds after which a temporary file of a killed write is removed.
STALE = 3600.0
_DIGEST = 16


def bundled_textures() -> dict[str, Path]:
    """The textures shipped with PencilStudio.

    Returns
    -------
    dict of str to Path
        Name (the file's stem, e.g. ``"hatching"``) to its PNG, sorted by name.
    """
    folder = resources_dir() / "textures"
    return {path.stem: path for path in sorted(folder.glob("*.png"))}


def load_texture(spec: str | os.PathLike) -> np.ndarray | None:
    """Resolve a texture spec to a grey texture tile.

    Parameters
    ----------
    spec : str or path-like
        ``"none"`` (any case), a bundled name (any case; see
        :func:`bundled_textures`), or the path of a grey or colour image.
        A bundled name wins over a file of the same name in the working folder.

    Returns
    -------
    (h, w) float32 ndarray in [1/255, 1], or None for ``"none"``
        Read-only: the array is cached (per path and modification time) and
        shared between callers.

    Raises
    ------
    PencilError
        If the spec is neither a bundled name nor an existing file, names a
        folder, or the file cannot be read as an image.
    """
    text = os.fspath(spec)
    if text.strip().lower() == "none":
        return None
    bundled = bundled_textures()
    path = bundled.get(text.strip().lower())
    if path is None:
        path = Path(text).expanduser()
        if not text.strip() or not path.exists():
            names = ", ".join(bundled) or "none installed"
            raise PencilError(
                f"texture {text!r} is neither a bundled texture ({names}), 'none', "
                "nor an existing image file"
            )
        if path.is_dir():
            raise PencilError(f"texture {text!r} is a folder, not an image file")
    stat = path.stat()
    return _read(str(path.resolve()), stat.st_mtime_ns, stat.st_size, path in bundled.values())


@functools.lru_cache(maxsize=16)
def _read(path: str, mtime_ns: int, size: int, ours: bool) -> np.ndarray:
    """Decode once per (path, modification time, size): an edited file is re-read.
    ``ours``: a bundled texture (a PNG we ship, :func:`load_resource`)."""
    grey = _bundled(path) if ours else None
    if grey is None:
        rgb = load_resource(path) if ours else load_image(path, max_pixels=MAX_TEXTURE_PIXELS)
        grey = _tile_values(rgb)
    grey.flags.writeable = False
    return grey


def _tile_values(rgb: np.ndarray) -> np.ndarray:
    """A texture image's values: its luma (Rec. 601), at least TEXTURE_FLOOR."""
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    return np.clip(grey, TEXTURE_FLOOR, 1.0, out=grey)


def _bundled(path: str) -> np.ndarray | None:
    """A bundled texture's values looked up by its 8-bit grey levels (:func:`_levels`):
    the numbers of :func:`_tile_values` of its :func:`load_resource` image, without
    the three channels of floats in between (4 MB for a 512 px tile: 3-5 ms of a
    fresh process). None for other pixels, or rows that are not whole vectors
    (OpenCV converts a row's last few pixels one by one, rounding them otherwise)."""
    px = cv2.imread(path, cv2.IMREAD_UNCHANGED)
    if px is None or px.dtype != np.uint8 or px.ndim != 2 or px.shape[1] % LANES:
        return None
    return cv2.LUT(px, _levels())


@functools.cache
def _levels() -> np.ndarray:
    """The texture value of each 8-bit grey level, as :func:`_tile_values` of
    :func:`~pencilstudio.io.images.opaque_image` makes it: in one row of the 256
    levels, all in whole vectors, as in any row of them."""
    levels = np.arange(256, dtype=np.uint8)[None, :]
    return _tile_values(opaque_image(levels))[0]


class TileCache:
    """Prepared texture tiles (:func:`pencilstudio.core.texture.keep_tiles`) kept as
    files between runs, ``KEY.tile`` in ``folder`` (by default ``tiles`` in the
    user's cache folder, :func:`pencilstudio.paths.cache_dir`, looked up at each use).

    Each file ends in a digest of its key and its bytes: a damaged, cut short or
    renamed file reads as missing, and the tile is prepared again and rewritten.
    A file is written under a temporary name and renamed into place, so processes
    that share the folder (``render --jobs``) read a whole file or none. Only the
    most recently used are kept (CACHED_TILES, CACHED_BYTES). A folder that cannot
    be read or written costs the preparation, nothing else.
    """

    def __init__(self, folder: str | os.PathLike | None = None) -> None:
        self._folder = None if folder is None else Path(folder)

    @property
    def folder(self) -> Path:
        return cache_dir() / "tiles" if self._folder is None else self._folder

    def get(self, key: str) -> bytes | None:
        path = self.folder / f"{key}.tile"
        try:
            data = path.read_bytes()
        except OSError:
            return None
        body, digest = data[:-_DIGEST], data[-_DIGEST:]
        if len(data) <= _DIGEST or _digest(key, body) != digest:
            return None
        with contextlib.suppress(OSError):
            os.utime(path)  # used: the pruning keeps it
        return body

    def put(self, key: str, data: bytes) -> None:
        folder = self.folder
        tmp = folder / f".{key}.{os.urandom(4).hex()}.tmp"
        try:
            folder.mkdir(parents=True, exist_ok=True)
            with open(tmp, "xb") as f:
                f.write(data)
                f.write(_digest(key, data))
            os.replace(tmp, folder / f"{key}.tile")
        except OSError:
            with contextlib.suppress(OSError):
                tmp.unlink()
            return
        self._prune(folder)

    @staticmethod
    def _prune(folder: Path) -> None:
        """Keep the most recently used tiles, at most CACHED_TILES of them and
        CACHED_BYTES together; remove the temporary files of writes killed over
        STALE seconds ago."""
        tiles, now = [], time.time()
        with contextlib.suppress(OSError):
            for path in folder.iterdir():
                with contextlib.suppress(OSError):
                    stat = path.stat()
                    if path.suffix == ".tile":
                        tiles.append((stat.st_mtime, stat.st_size, path.name))
                    elif path.suffix == ".tmp" and now - stat.st_mtime > STALE:
                        path.unlink()
        kept = total = 0
        for _, size, name in sorted(tiles, reverse=True):
            kept, total = kept + 1, total + size
            if kept > CACHED_TILES or total > CACHED_BYTES:
                with contextlib.suppress(OSError):
                    (folder / name).unlink()


def _digest(key: str, data: bytes) -> bytes:
    h = blake2b(key.encode(), digest_size=_DIGEST)
    h.update(data)
    return h.digest()
