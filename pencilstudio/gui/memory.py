"""How much memory the render caches may hold, and giving freed memory back.

The caches are budgeted by the photo, not by a constant: a number of full-size
colour layers (float32, three channels) of the photo being rendered, capped at
a share of the machine's physical memory. A 4 MP photo gets a cache of a few
hundred megabytes, a 12 MP one about a gigabyte, and a laptop with little
memory never more than its share.

glibc keeps the blocks of freed arrays for reuse (in several arenas, one per
thread that allocated), so a process that allocates and frees many layers
holds far more than it uses. :func:`limit_arenas` keeps the arenas few and
:func:`map_large_arrays` gives every large array its own mapping (returned to
the system when it is freed), both once at start
(:func:`pencilstudio.gui.app.start_process`); :func:`release_freed` hands free
blocks back to the system (``malloc_trim``) beyond what the next render will
reuse, once renders pause. All do nothing where glibc is not the allocator.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import os
import sys

#: bytes per pixel of one colour layer (float32 RGB)
LAYER_BYTES = 3 * 4
#: full-size colour layers the full-resolution cache holds: one state's stages
#: (6.2-6.9 layers' worth: 74-82 bytes a pixel with objects, paint, denoising and
#: strokes that follow the photo) and a layer or so of the previous state's, which
#: go first (the pipeline evicts other states' stages first)
FULL_LAYERS = 8
#: preview-size layers the preview cache holds: one state and what a slider drag
#: recomputes (kappa: 2.7 layers), so each new value reuses everything upstream
PREVIEW_LAYERS = 10
#: the largest share of physical memory each cache may take
FULL_SHARE = 0.25
PREVIEW_SHARE = 0.05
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


def full_budget(shape: tuple[int, ...], ram: int | None = None) -> int:
    """The full-resolution cache's budget for a photo of ``shape``."""
    return cache_budget(shape, layers=FULL_LAYERS, share=FULL_SHARE, ram=ram)


def preview_budget(shape: tuple[int, ...], ram: int | None = None) -> int:
    """The preview cache's budget for a preview of ``shape``."""
    return cache_budget(shape, layers=PREVIEW_LAYERS, share=PREVIEW_SHARE, ram=ram)


class _MallInfo2(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_size_t)
        for name in (
            "arena ordblks smblks hblks hblkhd usmblks fsmblks uordblks fordblks keepcost"
        ).split()
    ]


def _glibc():
    """glibc's ``malloc_trim``, ``mallinfo2`` (None if it lacks it) and ``mallopt``,
    or Nones where glibc is not the C library (macOS, Windows, musl)."""
    if not sys.platform.startswith("linux"):
        return None, None, None
    try:
        libc = ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6")
        trim = libc.malloc_trim
        libc.mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    except (OSError, AttributeError):
        return None, None, None
    trim.argtypes = [ctypes.c_size_t]
    trim.restype = ctypes.c_int
    info = getattr(libc, "mallinfo2", None)  # (glibc 2.33 and later)
    if info is not None:
        info.restype = _MallInfo2
    return trim, info, libc.mallopt


_TRIM, _INFO, _MALLOPT = _glibc()
_M_ARENA_MAX = -8  # (malloc.h)
_M_TRIM_THRESHOLD = -1
_M_MMAP_THRESHOLD = -3


def limit_arenas(arenas: int = ARENAS) -> bool:
    """At most ``arenas`` malloc arenas from now on (glibc ``mallopt``; call it
    before the render threads start). Returns whether the allocator took it."""
    return _MALLOPT is not None and _MALLOPT(_M_ARENA_MAX, arenas) == 1


def map_large_arrays(threshold: int = MMAP_BYTES) -> bool:
    """Map every array of at least ``threshold`` bytes afresh (glibc
    ``M_MMAP_THRESHOLD``), and return it to the system when it is freed.

    glibc's own threshold grows to the largest array freed, up to 32 MB: a 4 MP
    photo's gray layers (16 MB) then come from the heap, and the heap holds the
    blocks of every one freed (150-200 MB of the 4 MP soak's peak). A mapped array
    costs its page faults afresh each time: cheap for layers (a render writes them
    once), dear for the small temporaries that stay in the heap. The trim threshold
    is set to twice this one, as glibc's dynamic rule would. Returns whether the
    allocator took it."""
    if _MALLOPT is None:
        return False
    return _MALLOPT(_M_MMAP_THRESHOLD, threshold) == 1 and (
        _MALLOPT(_M_TRIM_THRESHOLD, 2 * threshold) == 1
    )


def freed_bytes() -> int | None:
    """Bytes the allocator holds free in its arenas (None where it cannot say),
    counting free blocks whose pages a trim has already returned: it does not
    drop after :func:`release_freed`, so it bounds what a trim can give back."""
    return None if _INFO is None else _INFO().fordblks


def release_freed(keep: int = 0) -> bool:
    """Give the memory of freed arrays back to the system (glibc ``malloc_trim(0)``,
    which releases the free pages of every arena), unless the allocator holds no
    more than ``keep`` bytes free: those it reuses without faulting pages in
    again. Returns whether it trimmed; it costs a few milliseconds, so call it
    off the GUI thread, when renders pause."""
    if _TRIM is None:
        return False
    free = freed_bytes()
    if free is not None and free <= keep:
        return False
    _TRIM(0)  # (ctypes lets go of the GIL meanwhile)
    return True
