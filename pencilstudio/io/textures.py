"""Pencil textures from disk: the bundled ones and the user's own images.

A texture spec is ``"none"`` (no texture), the name of a bundled texture
(``resources/textures/<name>.png``, made by ``resources/textures/generate.py``),
or the path of any image :func:`pencilstudio.io.images.load_image` reads. Colour
images are reduced to their luma (Rec. 601). Values are clamped to at least
1/255 so that ``ln H`` stays finite in the texture solve.
"""

from __future__ import annotations

import functools
import os
from pathlib import Path

import cv2
import numpy as np

from pencilstudio.core.texture import TEXTURE_FLOOR
from pencilstudio.errors import PencilError
from pencilstudio.io.images import load_image
from pencilstudio.paths import resources_dir

#: A texture is tiled, never scaled: anything larger is a mistake (its solve for
#: the texture's coupling, once per texture, takes 4 s and 1 GB at this size).
MAX_TEXTURE_PIXELS = 4096 * 4096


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
    return _read(str(path.resolve()), stat.st_mtime_ns, stat.st_size)


@functools.lru_cache(maxsize=16)
def _read(path: str, mtime_ns: int, size: int) -> np.ndarray:
    """Decode once per (path, modification time, size): an edited file is re-read."""
    rgb = load_image(path, max_pixels=MAX_TEXTURE_PIXELS)
    grey = cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY)
    np.clip(grey, TEXTURE_FLOOR, 1.0, out=grey)
    grey.flags.writeable = False
    return grey
