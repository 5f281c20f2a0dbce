"""How much memory the render caches may hold, and what the editor asks of the allocator.

The caches are budgeted by what they render, not by a constant: a number of
colour layers (float32, three channels) of the preview, or of the view (the
tiles rendered at full resolution follow the screen, not the photo), capped at
a share of the machine's physical memory.

The editor tells the allocator (:mod:`pencilstudio.allocator`) to keep its arenas
few (:data:`ARENAS`) and to map every array of :data:`MMAP_BYTES` or more, once at
start (:func:`pencilstudio.gui.app.start_process`), and gives back the freed
memory beyond what the next render will reuse (:data:`KEEP_FREED`) once renders
pause.
"""

from __future__ import annotations

import os

#: bytes per pixel of one colour layer (float32 RGB)
LAYER_BYTES = 3 * 4
#: preview-size layers the preview cache holds: one state and what a slider drag
#: recomputes (kappa: 2.7 layers), so each new value reuses everything upstream
PREVIEW_LAYERS = 10
#: view-size layers the tile cache holds at 100 % and closer: the stages of the
#: tiles of one view (the tiles reach past it, and a box's stages read margins:
#: about 13 layers) and what a slider drag recomputes of them (zoomed out further,
#: a view covers 4 or more times its pixels: the cache keeps the global stages of
#: the drawing shown only, see Pipeline.cache_boxes)
TILE_LAYERS = 24
#: the largest share of physical memory each cache may take
SHARE = 0.05
#: assumed when the system does not say (an 8 GB laptop)
DEFAULT_RAM = 8 << 30
#: free memory the allocator may keep for the next render to reuse (returned, a
#: render's arrays fault their pages in afresh: trimming after every render made
#: the full-size drawing after a 12 MP gamma drag 150-220 -> 370 ms here)
KEEP_FREED = 256 << 20
#: seconds without a render after which the freed memory goes back to the system
IDLE_TRIM_S = 1.0
#: arrays from this size get their own mapping: layers of a 1 MP photo and up;
#: tiles, strips and brush work stay in the heap
MMAP_BYTES = 8 << 20
#: malloc arenas: glibc makes up to eight per core, one for each thread that
#: allocates, and a block freed in one serves no other thread's next array
ARENAS = 2


def physical_memory() -> int:
    """The machine's physical memory in bytes (:data:`DEFAULT_RAM` if unknown)."""
    try:
        pages, page = os.sysconf("SC_PHYS_PAGES"), os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):
        return DEFAULT_RAM
    return pages * page if pages > 0 and page > 0 else DEFAULT_RAM


def cache_budget(
    shape: tuple[int, ...], *, layers: float, share: float, ram: int | None = None
) -> int:
    """Bytes a render cache may hold for a photo of ``shape``.

    Parameters
    ----------
    shape : tuple
        (height, width, ...) of the images rendered.
    layers : float
        How many full colour layers (float32, three channels) of that size.
    share : float
        The most it may take of ``ram``, in (0, 1].
    ram : int, optional
        Physical memory in bytes; :func:`physical_memory` by default.

    Returns
    -------
    int
        ``min(layers * height * width * 12, share * ram)``.

    Examples
    --------
    >>> cache_budget((1000, 1000), layers=10, share=0.25, ram=16 << 30)
    120000000
    >>> cache_budget((1000, 1000), layers=10, share=0.25, ram=256 << 20)
    67108864
    """
    if not 0 < share <= 1:
        raise ValueError(f"share must lie in (0, 1], not {share}")
    if layers < 0:
        raise ValueError(f"layers must not be negative, not {layers}")
    h, w = shape[:2]
    ram = physical_memory() if ram is None else ram
    return int(min(layers * h * w * LAYER_BYTES, share * ram))


def preview_budget(shape: tuple[int, ...], ram: int | None = None) -> int:
    """The preview cache's budget for a preview of ``shape``."""
    return cache_budget(shape, layers=PREVIEW_LAYERS, share=SHARE, ram=ram)


def tile_budget(view: tuple[int, int], photo: tuple[int, ...], ram: int | None = None) -> int:
    """The tile cache's budget for a view of ``view`` (h, w) device pixels on a
    photo of ``photo`` (a smaller photo: its own size)."""
    pixels = min(view[0] * view[1], photo[0] * photo[1])
    return cache_budget((pixels, 1), layers=TILE_LAYERS, share=SHARE, ram=ram)
