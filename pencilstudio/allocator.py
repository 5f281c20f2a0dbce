"""The C allocator, where it is glibc's malloc: how it maps arrays, and giving the
memory of freed ones back to the system.

glibc keeps the blocks of freed arrays for reuse (in several arenas, one per
thread that allocated), so a process that allocates and frees many layers
holds far more than it uses. :func:`limit_arenas` keeps the arenas few,
:func:`map_large_arrays` gives every large array its own mapping (returned to
the system when it is freed), and :func:`release_freed` hands free blocks back
(``malloc_trim``). All do nothing where glibc is not the allocator (macOS,
Windows, musl).
"""

from __future__ import annotations

import ctypes
import sys


class _MallInfo2(ctypes.Structure):
    _fields_ = [
        (name, ctypes.c_size_t)
        for name in (
            "arena ordblks smblks hblks hblkhd usmblks fsmblks uordblks fordblks keepcost"
        ).split()
    ]


def _glibc():
    """glibc's ``malloc_trim``, ``mallinfo2`` (None if it lacks it) and ``mallopt``,
    or Nones where glibc is not the C library (macOS, Windows, musl).

    Looked up among the symbols the process has loaded (``dlopen(NULL)``: the C
    library Python runs on), not found by name: ``ctypes.util.find_library``
    runs ``ldconfig -p`` in a child process (30 ms of a fresh process)."""
    if not sys.platform.startswith("linux"):
        return None, None, None
    try:
        libc = ctypes.CDLL(None)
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


def limit_arenas(arenas: int) -> bool:
    """At most ``arenas`` malloc arenas from now on (glibc ``mallopt``; call it
    before the render threads start). Returns whether the allocator took it."""
    return _MALLOPT is not None and _MALLOPT(_M_ARENA_MAX, arenas) == 1


def map_large_arrays(threshold: int) -> bool:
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
    again. Returns whether it trimmed; it costs a few milliseconds (the editor
    calls it off the GUI thread, when renders pause)."""
    if _TRIM is None:
        return False
    free = freed_bytes()
    if free is not None and free <= keep:
        return False
    _TRIM(0)  # (ctypes lets go of the GIL meanwhile)
    return True
