"""The allocator gives freed memory back, maps large arrays on their own and keeps
its arenas few, where it is glibc's; elsewhere it says it did nothing."""

import numpy as np

from pencilstudio import allocator


def test_release_freed_trims_what_is_free_beyond_what_it_may_keep():
    if allocator._TRIM is None:  # not glibc: nothing to do, and it says so
        assert allocator.release_freed() is False
        return
    blocks = [np.ones(1 << 17) for _ in range(64)]  # 1 MiB each, on the heap
    del blocks[::2]
    free = allocator.freed_bytes()
    assert free is None or free > 0
    if free is not None:
        assert allocator.release_freed(keep=free + (1 << 30)) is False
    assert allocator.release_freed() is True


def test_the_arenas_are_limited_where_glibc_allocates():
    assert allocator.limit_arenas(2) is (allocator._MALLOPT is not None)


_FREED_LAYER = """
import numpy as np
import os
from pencilstudio import allocator
def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")
mapped = allocator.map_large_arrays(2_000_000) if {mapped} else False
np.ones(12 << 20, np.uint8)  # (glibc's own threshold is 12 MB from now on)
before = rss()
layer = np.ones(8 << 20, np.uint8)
during = rss() - before
del layer
print(mapped, during >> 20, (rss() - before) >> 20)
"""


def test_large_arrays_go_back_to_the_system_when_freed():
    # in a fresh process: glibc serves a large array from free heap blocks (of
    # earlier tests) before it maps one
    import subprocess
    import sys

    def run(mapped):
        code = _FREED_LAYER.format(mapped=mapped)
        out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert out.returncode == 0, out.stderr
        took, during, after = out.stdout.split()
        return took == "True", int(during), int(after)

    took, during, after = run(True)
    if not took:  # not glibc: nothing to do, and it says so
        assert allocator._MALLOPT is None
        return
    assert during >= 7 and after == 0  # mapped, and unmapped when freed
    assert run(False)[2] >= 7  # glibc's own rule: in the heap, kept resident


def test_the_allocator_is_found_without_a_child_process():
    """Its functions come from the C library the process has loaded: finding one by
    name (``ctypes.util.find_library``) runs ``ldconfig -p`` in a child process,
    30 ms of every fresh render that asks the allocator anything."""
    import platform
    import subprocess
    import sys

    code = (
        "import sys\n"
        "from pencilstudio import allocator\n"
        "print('ctypes.util' in sys.modules, allocator._MALLOPT is not None,"
        " allocator._TRIM is not None)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
    searched, mallopt, trim = out.stdout.split()
    assert searched == "False"
    if platform.system() == "Linux" and platform.libc_ver()[0] == "glibc":
        assert mallopt == trim == "True"
