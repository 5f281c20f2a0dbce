"""How many threads one process may give to the engine's pools.

Each pool (the strips of pointwise stages, the texture solve's blocks) has its own
cap and takes at most :func:`budget` threads. A program that runs several engines
side by side in processes (``pencilstudio render --jobs N``) lowers the budget of
each with :func:`set_budget` before the first render, so that together they use
the cores once over instead of N times.
"""

from __future__ import annotations

import os

_budget: int | None = None  # None: every core this process may run on


def cores() -> int:
    """The cores this process may run on (its CPU affinity, where the system has one)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # macOS, Windows
        return max(1, os.cpu_count() or 1)


def set_budget(threads: int | None) -> None:
    """Cap the threads of every pool started from now on (None: all cores).

    Pools started before keep their size: call it before the first render.
    """
    whole = isinstance(threads, int) and not isinstance(threads, bool)
    if threads is not None and not (whole and threads >= 1):
        raise ValueError(f"a thread budget is a whole number of at least 1, not {threads!r}")
    global _budget
    _budget = threads


def budget(cap: int) -> int:
    """The threads a pool of at most ``cap`` threads starts with.

    >>> set_budget(1); budget(8)
    1
    >>> set_budget(None)
    """
    return max(1, min(cap, cores() if _budget is None else _budget))
