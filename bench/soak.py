"""Issue 14's soak: the real editor window, seeded random edits of every kind.

    python bench/soak.py [--seed 1] [--edits 400] [--megapixels 4] [--quick] [--sample-stalls]
        [--stall-threshold-ms 80]

Drives :class:`pencilstudio.gui.main_window.MainWindow` offscreen with real
mouse and keyboard events (sliders dragged by their handles, strokes pressed,
moved and released on the canvas, shortcuts typed): kappa, gamma and texture
strength drags, the neighbourhood, window shape, noise, texture, colour, stroke
direction and angle, the views (keys 1-5), zoom and pan, rho strokes of random
sizes partly off the photo, undo and redo bursts past both ends, GrabCut
rectangles (the whole photo too) and scribbles, objects added, painted, erased,
removed, reordered, hidden, shown and renamed, invert and clear rho, saliency
(rho and an object), before/after, window resizes and autosaves, with 0-50 ms
of event processing between edits so that edits land on running renders.

What the window shows is checked against a fresh ``pencilstudio.engine.render``
of the document's state (params, rho paint, objects), within 1/255, when the
photo has opened (``open``), at pauses (``pauses``: whatever the view is then),
and at the end, once the renders have settled:

(a) ``final``: at Fit, the preview against a fresh render of the document shrunk
    to the preview's size; at 100 %, the tiles the canvas draws against the same
    boxes of the fresh whole-photo drawing, over the four corners, the middle of
    each border, the centre and two seeded places;
(b) ``undo``: everything undone -- the same checks, and the document back to no
    paint, no objects, the first parameters;
(c) ``redo``: everything redone (up to the step the edits ended on: an undo burst
    may have left steps to redo) -- the same checks, and the document as it was
    at the end of the edits.

It records exceptions (``sys.excepthook``, logging, the window's error boxes),
Qt warnings (``qInstallMessageHandler``), resident memory (VmRSS after 25, 50,
75 and 100 % of the edits, and the peak: VmHWM without the soak's own fresh
renders, see :class:`PeakMeter`, with the edit it was last raised in) and the
longest stall of the GUI thread (a 10 ms timer's lateness) with the edit kind
that was running, and prints one summary line. The exit status is 1 when a
check fails: a drawing off by more than one level, an exception, a warning, or
the optional ``--max-rss-mb`` / ``--max-stall-ms`` limits exceeded.

Only ``random.Random`` and ``numpy.random.default_rng`` seeded from ``seed`` draw
the edits and the photo's noise: the kinds from one generator, each edit's
details from its own. The timing of renders is not seeded: two runs of one seed
make the same sequence of edit kinds, but they overlap renders differently, and
an edit that depends on a job's result (the object list after a cut-out) may
then differ.

``tests/gui/test_soak.py`` runs :func:`run` briefly on a small photo.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import dataclasses
import faulthandler
import gc
import logging
import math
import os
import random
import re
import sys
import tempfile
import time
import traceback
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from PySide6.QtCore import (  # noqa: E402
    QEvent,
    QObject,
    QPoint,
    QPointF,
    QSettings,
    QStandardPaths,
    Qt,
    QTimer,
    QtMsgType,
    qInstallMessageHandler,
)
from PySide6.QtGui import QMouseEvent, QWheelEvent  # noqa: E402
from PySide6.QtTest import QTest  # noqa: E402
from PySide6.QtWidgets import (  # noqa: E402
    QApplication,
    QPushButton,
    QStyle,
    QStyleOptionSlider,
    QToolButton,
)

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pencilstudio import engine  # noqa: E402
from pencilstudio.allocator import release_freed  # noqa: E402
from pencilstudio.core.grid import shrink_image  # noqa: E402
from pencilstudio.gui.worker import shrunk, to_bgrx  # noqa: E402

LEFT, MIDDLE, NONE = Qt.MouseButton.LeftButton, Qt.MouseButton.MiddleButton, Qt.MouseButton.NoButton
Press, Move, Release = (
    QEvent.Type.MouseButtonPress,
    QEvent.Type.MouseMove,
    QEvent.Type.MouseButtonRelease,
)
NO_MODS = Qt.KeyboardModifier.NoModifier
SHIFT, CTRL = Qt.KeyboardModifier.ShiftModifier, Qt.KeyboardModifier.ControlModifier

#: edit kind -> weight (how often it is drawn)
KINDS = {
    "kappa": 8,
    "gamma": 6,
    "neighbourhood": 4,
    "window shape": 1,
    "noise": 2,
    "texture": 3,
    "texture strength": 3,
    "stroke direction": 2,
    "stroke angle": 2,
    "colour": 2,
    "view": 4,
    "zoom": 4,
    "pan": 3,
    "rho stroke": 14,
    "brush keys": 1,
    "undo burst": 7,
    "redo burst": 5,
    "grabcut rect": 3,
    "grabcut scribble": 2,
    "object add": 2,
    "object paint": 5,
    "object erase": 3,
    "object remove": 1,
    "object reorder": 2,
    "object hide": 2,
    "object rename": 1,
    "object select": 1,
    "invert rho": 2,
    "clear rho": 1,
    "saliency rho": 2,
    "saliency object": 1,
    "before/after": 2,
    "resize": 2,
    "autosave": 3,
    "pause": 2,
}
#: Qt messages that say nothing about the editor: the offscreen platform's own
IGNORED_QT = ("This plugin does not support",)
#: and the stall sampler's own (``--sample-stalls``): a GUI frame it reads while the GUI
#: thread takes the GIL back keeps that frame's painter past its paint event
SAMPLER_QT = ("QBackingStore::endPaint() called with active painter",)
TICK_MS = 10


# -- measuring -------------------------------------------------------------------------------
def status_mb(field: str) -> float:
    """A memory figure of this process from /proc/self/status (VmRSS, VmHWM), MB."""
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith(field + ":"):
                return int(line.split()[1]) / 1024
    return float("nan")


def reset_peak() -> bool:
    """Reset this process's peak resident memory (VmHWM) to its resident memory
    now (``/proc/self/clear_refs``); False where that is not allowed."""
    try:
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")
    except OSError:
        return False
    return True


class PeakMeter:
    """The editor's peak resident memory, without the soak's own checks.

    A check renders the drawing afresh with the engine, in this process, on top
    of the editor's caches: during :meth:`left_out` the peak so far is kept, and
    after it the check's freed memory goes back to the system and the kernel's
    peak (VmHWM) is reset (``/proc/self/clear_refs``). Where that reset is not
    allowed, ``resets`` stays False and the peak includes the checks."""

    def __init__(self) -> None:
        self.kept = 0.0
        self.resets = True
        self.leaving_out = False  # (during a check: RssByKind skips its samples)
        self.after_checks = 0.0  # the highest VmRSS a check left behind

    @contextlib.contextmanager
    def left_out(self):
        self.kept = max(self.kept, status_mb("VmHWM"))
        self.leaving_out = True
        try:
            yield
        finally:
            release_freed()
            self.after_checks = max(self.after_checks, status_mb("VmRSS"))
            self.leaving_out = False
            if not reset_peak():
                self.resets = False

    def mb(self) -> float:
        return max(self.kept, status_mb("VmHWM"))


class StallMeter(QObject):
    """A 10 ms timer on the GUI thread: its longest lateness, and the edit kind
    that was running then (``kind``, set by the driver)."""

    def __init__(self, sampler: StallSampler | None = None) -> None:
        super().__init__()
        self.sampler = sampler
        self.kind = "start"
        self.longest = 0.0
        self.longest_kind = ""
        self.stalls: list[tuple[float, str]] = []  # the five longest, longest first
        self.over = collections.Counter()  # stalls longer than 30 / 50 ms: how many
        self._last = 0.0
        self._timer = QTimer(self, interval=TICK_MS)
        self._timer.setTimerType(Qt.TimerType.PreciseTimer)
        self._timer.timeout.connect(self._tick)

    def start(self) -> None:
        self._last = time.perf_counter()
        self._timer.start()

    def stop(self) -> None:
        self._timer.stop()

    def _tick(self) -> None:
        now = time.perf_counter()
        late = (now - self._last) * 1000 - TICK_MS
        if self.sampler is not None:
            self.sampler.stall(self._last, now, late, self.kind)
        self._last = now
        if late > self.longest:
            self.longest, self.longest_kind = late, self.kind
        self.over.update(limit for limit in (30, 50) if late > limit)
        if late > 50 and (len(self.stalls) < 5 or late > self.stalls[-1][0]):
            self.stalls = sorted([*self.stalls, (late, self.kind)], reverse=True)[:5]


class RssByKind:
    """The highest resident memory seen during each edit kind (``--rss-by-kind``):
    a daemon thread reads VmRSS every ``period_s`` and keeps, per the kind the
    :class:`StallMeter` says is running, the largest value and how many times it
    was the process's highest so far (the kinds that make the peaks), and at each
    new peak where each thread was in the editor's code (the innermost frames of
    ``pencilstudio``, :func:`where`); from the opening of the photo on, not during
    the soak's checks (:meth:`PeakMeter.left_out`)."""

    def __init__(self, meter: StallMeter, peak: PeakMeter, period_s: float = 0.005) -> None:
        import threading

        self.meter, self.peak, self.period_s = meter, peak, period_s
        self.highest: dict[str, float] = {}
        self.raised: collections.Counter = collections.Counter()
        self.peaks: list = []  # (MB, kind, the heap then, where the threads were)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="rss-by-kind", daemon=True)

    def start(self) -> None:
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join()

    def _loop(self) -> None:
        page = os.sysconf("SC_PAGE_SIZE") / 2**20
        top = 0.0
        with open("/proc/self/statm") as f:
            while not self._stop.wait(self.period_s):
                f.seek(0)
                mb = int(f.read().split()[1]) * page
                if self.peak.leaving_out:
                    continue
                kind = self.meter.kind
                if mb > self.highest.get(kind, 0.0):
                    self.highest[kind] = mb
                if mb > top + 10:  # (a new peak by more than 10 MB)
                    top = mb
                    self.raised[kind] += 1
                    self.peaks.append((mb, kind, heap(), where(self._thread.ident)))

    def report(self, out) -> None:
        ranked = sorted(self.highest.items(), key=lambda item: -item[1])
        print("highest RSS by edit kind (MB, times it raised the peak):", file=out)
        for kind, mb in ranked:
            print(f"  {mb:6.0f}  {self.raised[kind]:3d}  {kind}", file=out)
        print("the last peaks (MB; heap in use / free / mapped arrays):", file=out)
        for mb, kind, (used, free, mapped), threads in self.peaks[-6:]:
            print(f"  {mb:6.0f}  {used:5.0f} / {free:5.0f} / {mapped:5.0f}  {kind}", file=out)
            for name, frames in threads:
                print(f"          {name}: {' < '.join(frames)}", file=out)


#: faulthandler's lines: a thread's header, and one frame
THREAD_LINE = re.compile(r"(?:Current thread|Thread) 0x([0-9a-f]+)")
FRAME_LINE = re.compile(r'^  File "(.*)", line (\S+) in (.*)$', re.M)


def stacks(fd: int | None = None) -> dict[int, tuple[str, ...]]:
    """Every thread's Python frames at one moment, by thread ident, innermost first,
    each frame one string (``file\\0line\\0function``; line ``???`` unknown), at
    most 100 a thread. (Strings, which the garbage collector does not track: a
    tuple a frame, hundreds a sample, made it run a pass at almost every sample.)

    :func:`faulthandler.dump_traceback` writes them to ``fd`` (a memory file; one
    is made for the call when none is given) in one C call that keeps the GIL
    throughout: no thread runs Python while the frames are read, and no frame
    object is made or kept. Walking ``f_back`` from ``sys._current_frames()``
    runs Python between the reads, so a thread may take the GIL and leave the
    frames being walked: following such a frame crashed CPython 3.11 (a
    segmentation fault in the walk), and a frame kept alive keeps its locals."""
    own = fd is None
    if own:
        fd = os.memfd_create("stacks")
    try:
        os.lseek(fd, 0, os.SEEK_SET)
        faulthandler.dump_traceback(fd, all_threads=True)
        text = os.pread(fd, os.lseek(fd, 0, os.SEEK_CUR), 0).decode("ascii", "replace")
    finally:
        if own:
            os.close(fd)
    found = {}
    for block in text.split("\n\n"):
        thread = THREAD_LINE.match(block.lstrip("\n"))
        if thread:
            found[int(thread[1], 16)] = tuple("\0".join(f) for f in FRAME_LINE.findall(block))
    return found


def where(skip: int | None, depth: int = 3) -> list[tuple[str, list[str]]]:
    """Each thread's innermost ``depth`` frames in the editor's code (``module:line
    function``), but thread ``skip``'s and those not in it now."""
    import threading

    names = {t.ident: t.name for t in threading.enumerate()}
    found = []
    for ident, stack in stacks().items():
        frames = [
            f"{Path(path).stem}:{line} {name}"
            for path, line, name in StallSampler._frames(stack)
            if "pencilstudio" in path and ident != skip
        ][:depth]
        if frames:
            found.append((names.get(ident, str(ident)), frames))
    return found


def heap() -> tuple[float, float, float]:
    """The C heap in MB: in use, free (kept by the allocator), mapped arrays
    (glibc ``mallinfo2``; NaNs elsewhere)."""
    from pencilstudio.allocator import _INFO

    if _INFO is None:
        return (math.nan,) * 3
    info = _INFO()
    return info.uordblks / 2**20, info.fordblks / 2**20, info.hblkhd / 2**20


class StallSampler:
    """What the GUI thread was doing during each stall (``--sample-stalls``).

    A daemon thread takes, every ``period_s``, every thread's Python stack
    (:func:`stacks`: the GUI thread's innermost 40 frames, the others' 60), and the CPU
    and run-queue times of every thread of the process
    (``/proc/self/task/*/schedstat``), into a ring of the last few seconds. When
    the :class:`StallMeter` sees a stall longer than ``threshold_ms`` it keeps the
    samples taken during it (:meth:`stall`). :meth:`report` prints, for each kept
    stall: how the GUI thread spent it -- on a core, waiting for one (run queue),
    or blocked (waiting for the GIL, a lock, or idle) --, which threads used the
    cores meanwhile, the longest gap between samples (the sampler needs the GIL
    too: a long gap is a C call that kept it), and the GUI thread's frames by
    sample count, and how long its reads of the stacks took (``took``: the dump
    holds the GIL, some microseconds a frame of every thread).
    """

    def __init__(self, period_s: float = 0.005, threshold_ms: float = 80.0, keep_s: float = 4.0):
        import threading

        self.period_s, self.threshold_ms = period_s, threshold_ms
        self.gui_ident = threading.get_ident()
        self.gui_tid = threading.get_native_id()
        self._ring = collections.deque(maxlen=int(keep_s / period_s))
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._started = threading.Event()
        self._fds: dict[int, int] = {}  # tid -> open schedstat
        self._fd = os.memfd_create("stall-sampler")  # the stacks' text
        self.took: list[float] = []  # s a read of the stacks took
        self._names: dict[int, str] = {}
        self.kept: list[dict] = []
        self.threads: collections.Counter = collections.Counter()
        self.threads_cpu: collections.Counter = collections.Counter()
        self._thread = threading.Thread(target=self._loop, name="stall-sampler", daemon=True)
        self.sampler_tid = None
        # the garbage collector's passes: (start, end, generation, thread), which hold
        # the GIL throughout (no sample is taken meanwhile)
        self._passes = collections.deque(maxlen=2000)
        self._pass_start: dict[int, float] = {}
        self.gc_totals: dict = {}  # (thread, generation) -> [passes, ms, longest ms]

    def _on_gc(self, phase: str, info: dict) -> None:
        import threading

        now, tid = time.perf_counter(), threading.get_native_id()
        if phase == "start":
            self._pass_start[tid] = now
        elif tid in self._pass_start:
            start = self._pass_start.pop(tid)
            name = self._names.get(tid, str(tid))
            self._passes.append((start, now, info["generation"], name))
            total = self.gc_totals.setdefault((name, info["generation"]), [0, 0.0, 0.0])
            ms = (now - start) * 1000
            total[0], total[1], total[2] = total[0] + 1, total[1] + ms, max(total[2], ms)

    def start(self) -> None:
        import gc

        faulthandler.enable()  # (say where, should it crash)
        gc.callbacks.append(self._on_gc)
        self._thread.start()
        self._started.wait(5)  # (its first sample is taken)

    def stop(self) -> None:
        import gc

        if self._on_gc in gc.callbacks:
            gc.callbacks.remove(self._on_gc)
        self._stop.set()
        self._thread.join()
        self._tasks()
        self.threads = collections.Counter()  # "name/nice" -> how many threads
        self.threads_cpu = collections.Counter()  # and their CPU seconds
        for tid, key in self._names.items():
            try:
                with open(f"/proc/self/task/{tid}/stat") as f:
                    fields = f.read().rsplit(")", 1)[1].split()
            except OSError:
                continue
            self.threads[key] += 1
            self.threads_cpu[key] += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        for fd in self._fds.values():
            os.close(fd)
        self._fds.clear()
        os.close(self._fd)

    # -- the sampler thread ----------------------------------------------------------------
    def _tasks(self) -> None:
        """Open the schedstat of threads that appeared, close those that ended; name
        each thread by its name and nice value ("GUI" and "sampler" for those two)."""
        tids = {int(t) for t in os.listdir("/proc/self/task")}
        for tid in set(self._fds) - tids:
            os.close(self._fds.pop(tid))
        for tid in tids:
            try:
                if tid not in self._fds:
                    self._fds[tid] = os.open(f"/proc/self/task/{tid}/schedstat", os.O_RDONLY)
                with open(f"/proc/self/task/{tid}/stat") as f:
                    name, fields = f.read().split("(", 1)[1].rsplit(")", 1)
            except OSError:
                continue
            own = {self.gui_tid: "GUI", self.sampler_tid: "sampler"}
            self._names[tid] = f"{own.get(tid, name)}/{fields.split()[16]}"

    def _sched(self, every: bool) -> dict[int, tuple[int, int]]:
        """tid -> (ns on a core, ns waiting for one), of every thread or the GUI's."""
        out = {}
        fds = list(self._fds.items()) if every else [(self.gui_tid, self._fds.get(self.gui_tid))]
        for tid, fd in fds:
            try:
                run, wait, _ = os.pread(fd, 64, 0).split()
            except (OSError, ValueError):
                continue
            out[tid] = (int(run), int(wait))
        return out

    @staticmethod
    def _frames(stack: tuple) -> tuple:
        """A stack of :func:`stacks` as (file, line, function) tuples."""
        entries = (e.split("\0") for e in stack)
        return tuple(
            (path, int(line) if line.isdigit() else 0, name) for path, line, name in entries
        )

    def _loop(self) -> None:
        import threading

        self.sampler_tid = threading.get_native_id()
        # where in the kernel the GUI thread sleeps ("0": on a core or waiting for one)
        wchan = os.open(f"/proc/self/task/{self.gui_tid}/wchan", os.O_RDONLY)
        last_tasks, n = 0.0, 0
        while n == 0 or not self._stop.wait(self.period_s):
            now = time.perf_counter()
            if now - last_tasks > 0.5:
                self._tasks()
                last_tasks = now
            began = time.perf_counter()
            others = stacks(self._fd)
            self.took.append(time.perf_counter() - began)
            others.pop(threading.get_ident(), None)
            gui = others.pop(self.gui_ident, ())[:40]
            others = {ident: stack[:60] for ident, stack in others.items()}
            sleep = os.pread(wchan, 64, 0).decode() or "0"
            # every thread's times every 4th sample only: each read lets go of the
            # GIL, and getting it back can take a switch interval (5 ms) while the
            # GUI thread runs Python
            sample = (time.perf_counter(), gui, others, self._sched(n % 4 == 0), sleep)
            with self._lock:
                self._ring.append(sample)
            n += 1
            self._started.set()
        os.close(wchan)

    # -- the GUI thread ------------------------------------------------------------------------
    def stall(self, start: float, end: float, ms: float, kind: str) -> None:
        """The meter saw the GUI thread held from ``start`` to ``end`` (perf_counter)."""
        if ms <= self.threshold_ms:
            return
        with self._lock:
            samples = [s for s in self._ring if start - self.period_s <= s[0] <= end]
            before = next((s for s in reversed(self._ring) if s[0] < start and len(s[3]) > 1), None)
        # every thread's times now, against the last sample before the stall that read
        # them all: which threads ran (or waited for a core) through it, even when the
        # sampler could take no sample in it
        after = (time.perf_counter(), self._sched(True))
        passes = [p for p in list(self._passes) if p[1] >= start and p[0] <= end]
        self.kept.append(
            {
                "ms": ms,
                "kind": kind,
                "start": start,
                "end": end,
                "samples": samples,
                "around": None if before is None else ((before[0], before[3]), after),
                "gc": passes,
            }
        )

    # -- the report ------------------------------------------------------------------------------
    @staticmethod
    def _where(entry) -> str:
        path, line, name = entry
        parts = Path(path).parts
        short = "/".join(parts[-2:]) if "pencilstudio" in parts or "bench" in parts else parts[-1]
        return f"{short}:{line} {name}"

    @staticmethod
    def _ours(stack) -> tuple | None:
        """The innermost frame of the editor's own code (not the soak's)."""
        for entry in stack:
            if "/pencilstudio/" in entry[0]:
                return entry
        return None

    @staticmethod
    def _idle(stack) -> bool:
        """A thread waiting for work (or for a pool's results)."""
        return stack[0][2] in ("wait", "_worker", "step", "get") and "threading.py" in stack[0][0]

    def _thread_label(self, stack) -> str:
        names = {e[2] for e in stack}
        files = " ".join(e[0] for e in stack)
        if "_render" in names and "worker.py" in files:
            return "render"
        if "_work" in names and "jobs.py" in files:
            return "job"
        return self._where(stack[-1]) if stack else "?"

    def summary(self, stall: dict) -> dict:
        """How one stall was spent (see the class docstring)."""
        samples = [
            (t, self._frames(gui), {k: self._frames(v) for k, v in others.items()}, sched, sleep)
            for t, gui, others, sched, sleep in stall["samples"]
        ]
        out = {"ms": stall["ms"], "kind": stall["kind"], "n": len(samples), "at": stall["start"]}
        out["gc"] = [(gen, (b - a) * 1000, name) for a, b, gen, name in stall.get("gc", [])]
        if stall.get("around"):
            (t0, s0), (t1, s1) = stall["around"]
            threads = {}
            for tid, (run, wait) in s1.items():
                r0, w0 = s0.get(tid, (run, wait))
                threads[f"{self._names.get(tid, '?')} {tid}"] = (run - r0, wait - w0)
            out["around_ms"] = (t1 - t0) * 1000
            out["around"] = sorted(threads.items(), key=lambda kv: -kv[1][0])
        if len(samples) < 2:
            return out
        first, last = samples[0], samples[-1]
        span = (last[0] - first[0]) * 1e9
        g_run, g_wait = (
            last[3].get(self.gui_tid, (0, 0))[k] - first[3].get(self.gui_tid, (0, 0))[k]
            for k in (0, 1)
        )
        cpu = {}  # other threads, between the first and last samples that read them all
        every = [s for s in samples if len(s[3]) > 1]
        if len(every) >= 2:
            for tid, (run, wait) in every[-1][3].items():
                r0, w0 = every[0][3].get(tid, (run, wait))
                cpu[tid] = (run - r0, wait - w0)
        out["span_ms"] = span / 1e6
        out["gui_cpu"] = g_run / max(span, 1)
        out["gui_runq"] = g_wait / max(span, 1)
        out["gui_blocked"] = max(0.0, 1 - out["gui_cpu"] - out["gui_runq"])
        busy = sorted(
            (
                (run / 1e6, self._names.get(tid, str(tid)))
                for tid, (run, _) in cpu.items()
                if tid not in (self.gui_tid, self.sampler_tid) and run > 2e6
            ),
            reverse=True,
        )
        out["others_cpu_ms"] = busy[:4]
        gaps = [b[0] - a[0] for a, b in zip(samples, samples[1:], strict=False)]
        out["max_gap_ms"] = max(gaps) * 1000
        # the busy worker threads on each side of the longest gap (a C call that kept
        # the GIL throughout shows on both sides, or just after it)
        at = gaps.index(max(gaps))
        out["gap_sides"] = [
            sorted(
                f"{self._thread_label(st)}: {self._where(st[0])}"
                + (f" <- {self._where(self._ours(st))}" if self._ours(st) else "")
                for st in samples[i][2].values()
                if st and self._thread_label(st) in ("render", "job") and not self._idle(st)
            )
            for i in (at, at + 1)
        ]
        leaf, ours = collections.Counter(), collections.Counter()
        workers, sleeps = collections.Counter(), collections.Counter()
        for _, gui, others, _, sleep in samples:
            if gui:
                where = self._where(gui[0]) if sleep != "0" else ""
                sleeps["running" if sleep == "0" else f"{sleep} in {where}"] += 1
                leaf[self._where(gui[0])] += 1
                mine = self._ours(gui)
                ours[self._where(mine) if mine else "(soak driver / event loop)"] += 1
            for stack in others.values():
                label = self._thread_label(stack)
                if label in ("render", "job") and stack:
                    mine = self._ours(stack) or stack[0]
                    workers[f"{label}: {self._where(stack[0])} <- {self._where(mine)}"] += 1
        out["leaf"], out["ours"], out["workers"] = leaf, ours, workers
        out["sleeps"] = sleeps
        return out

    @staticmethod
    def _report_around(s: dict, file) -> None:
        """The garbage collector's passes in a stall, and the threads that used a
        core (or waited for one) from the last full read before it to its end."""
        for gen, ms, name in s.get("gc", []):
            print(f"           gc pass of generation {gen}: {ms:.0f} ms on {name}", file=file)
        if "around" in s:
            busy = ", ".join(
                f"{name} {run / 1e6:.0f}/{wait / 1e6:.0f}"
                for name, (run, wait) in s["around"][:6]
                if run + wait > 1e6
            )
            print(
                f"           over {s['around_ms']:.0f} ms to its end, threads' ms on a core / "
                f"waiting for one: {busy or '-'}",
                file=file,
            )

    def report(self, file=sys.stdout, top: int = 12, frames: int = 5) -> None:
        stalls = sorted(self.kept, key=lambda s: -s["ms"])
        print(f"\nstall sampler: {len(stalls)} stalls over {self.threshold_ms:g} ms", file=file)
        if self.took:
            took = sorted(self.took)
            print(
                f"its reads of the stacks (their dump holds the GIL): {len(took)}, median "
                f"{took[len(took) // 2] * 1000:.2f} ms, longest {took[-1] * 1000:.2f} ms",
                file=file,
            )
        totals, kinds = collections.Counter(), collections.Counter()
        spent = collections.Counter()  # GUI-thread ms over all stalls: on a core, ...
        sleeps = collections.Counter()
        for stall in stalls:
            s = self.summary(stall)
            for where, n in s.get("ours", {}).items():
                totals[where] += n
            kinds[s["kind"]] += 1
            for key in ("gui_cpu", "gui_runq", "gui_blocked"):
                spent[key] += s.get(key, 0.0) * s.get("span_ms", 0.0)
            sleeps.update(s.get("sleeps", {}))
        if spent:
            print(
                f"the GUI thread over all of them: on a core {spent['gui_cpu']:.0f} ms, "
                f"waiting for a core {spent['gui_runq']:.0f} ms, "
                f"blocked (GIL, locks, idle) {spent['gui_blocked']:.0f} ms",
                file=file,
            )
        for stall in stalls[:top]:
            s = self.summary(stall)
            if "span_ms" not in s:
                print(
                    f"{s['ms']:6.0f} ms  {s['kind']} at {s['at']:.3f}: {s['n']} samples", file=file
                )
                self._report_around(s, file)
                continue
            others = ", ".join(f"{name} {ms:.0f}" for ms, name in s["others_cpu_ms"])
            print(
                f"{s['ms']:6.0f} ms  {s['kind']} at {s['at']:.3f}: {s['n']} samples, longest gap "
                f"{s['max_gap_ms']:.0f} ms; GUI thread on a core {s['gui_cpu']:.0%}, "
                f"waiting for one {s['gui_runq']:.0%}, blocked {s['gui_blocked']:.0%}; "
                f"other threads' CPU ms: {others}",
                file=file,
            )
            n = max(s["n"], 1)
            for where, k in s["ours"].most_common(frames):
                print(f"           {k / n:4.0%}  {where}", file=file)
            for where, k in s["leaf"].most_common(3):
                print(f"           {k / n:4.0%}  leaf {where}", file=file)
            for where, k in s["workers"].most_common(3):
                print(f"           {k / n:4.0%}  {where}", file=file)
            for where, k in s["sleeps"].most_common(3):
                print(f"           {k / n:4.0%}  GUI thread {where}", file=file)
            if s["max_gap_ms"] > 40:
                before, after = s["gap_sides"]
                print(f"           before the gap: {'; '.join(before) or '-'}", file=file)
                print(f"           after the gap:  {'; '.join(after) or '-'}", file=file)
            self._report_around(s, file)
        print("all stalls: where the GUI thread was in the kernel, by samples", file=file)
        for where, k in sleeps.most_common(10):
            print(f"  {k:5d}  {where}", file=file)
        print("all stalls: the editor's innermost GUI-thread frame, by samples", file=file)
        for where, k in totals.most_common(15):
            print(f"  {k:5d}  {where}", file=file)
        print("garbage collector passes, by thread and generation: passes, ms, longest", file=file)
        for (name, gen), (n, ms, longest) in sorted(
            self.gc_totals.items(), key=lambda kv: -kv[1][1]
        ):
            print(f"  {name} gen {gen}: {n}, {ms:.0f} ms, {longest:.1f} ms", file=file)
        cpu = self.threads_cpu
        threads = ", ".join(f"{k} (x{n}, {cpu[k]:.1f} s)" for k, n in sorted(self.threads.items()))
        print(f"threads at the end, name/nice (how many, CPU): {threads}", file=file)
        print(
            "stalls by edit kind: " + ", ".join(f"{k} {n}" for k, n in kinds.most_common()),
            file=file,
        )


class Recorder:
    """Collects exceptions (excepthook, logging, error boxes) and Qt warnings, but
    those that start with one of ``ignore`` (counted in ``ignored``)."""

    def __init__(self, ignore: tuple[str, ...] = IGNORED_QT) -> None:
        self.exceptions: list[str] = []
        self.warnings: list[str] = []
        self.ignore = ignore
        self.ignored = 0

    @contextlib.contextmanager
    def installed(self, window_class):
        recorder = self
        old_hook = sys.excepthook
        old_thread_hook = __import__("threading").excepthook

        def hook(kind, value, tb):
            recorder.exceptions.append("".join(traceback.format_exception(kind, value, tb)))

        def thread_hook(args):
            hook(args.exc_type, args.exc_value, args.exc_traceback)

        class Handler(logging.Handler):
            def emit(self, record):
                recorder.exceptions.append(f"log {record.levelname}: {self.format(record)}")

        def on_message(kind, context, message):
            if kind in (QtMsgType.QtDebugMsg, QtMsgType.QtInfoMsg):
                return
            if any(message.startswith(text) for text in recorder.ignore):
                recorder.ignored += 1
                return
            recorder.warnings.append(f"{kind.name}: {message}")

        report_error = window_class.report_error

        def reported(window, title, message):
            recorder.exceptions.append(f"error box: {title}: {message}")
            report_error(window, title, message)

        handler = Handler(logging.WARNING)
        logging.getLogger().addHandler(handler)
        sys.excepthook = hook
        __import__("threading").excepthook = thread_hook
        old_messages = qInstallMessageHandler(on_message)
        window_class.report_error = reported
        try:
            yield self
        finally:
            window_class.report_error = report_error
            qInstallMessageHandler(old_messages)
            __import__("threading").excepthook = old_thread_hook
            sys.excepthook = old_hook
            logging.getLogger().removeHandler(handler)


@dataclasses.dataclass
class Summary:
    """What one soak found."""

    seed: int
    megapixels: float
    edits: int
    diffs: dict  # check -> max difference in 8-bit levels
    problems: list  # what failed besides the drawings (undo state, settling)
    exceptions: list
    warnings: list
    peak_rss_mb: float
    peak_kind: str  # the edit during which the peak was last raised
    peak_has_checks: bool  # the kernel's peak could not be reset after the checks
    rss_mb: list  # VmRSS after 25, 50, 75, 100 % of the edits
    stall_ms: float
    stall_kind: str
    stalls: list  # the five longest (ms, edit kind)
    stalls_over: dict  # how many stalls were longer than 30 and 50 ms
    kinds: dict  # edit kind -> how many were made
    seconds: float
    limits_exceeded: list = dataclasses.field(default_factory=list)
    sampler: StallSampler | None = None  # with ``sample_stalls``
    dropped: int = 0  # undo steps the memory limit let go
    undo_mb: float = 0.0  # what the undo steps kept at the end of the edits
    qt_ignored: int = 0  # Qt messages left out (Recorder.ignore)

    @property
    def exact(self) -> bool:
        checks = {"open", "final", "undo", "redo"}
        return checks <= set(self.diffs) and all(d <= 1 for d in self.diffs.values())

    @property
    def ok(self) -> bool:
        return (
            self.exact
            and not self.problems
            and not self.exceptions
            and not self.warnings
            and not self.limits_exceeded
        )

    def line(self) -> str:
        diffs = ",".join(f"{k}:{v}" for k, v in self.diffs.items())
        rss = "/".join(f"{v:.0f}" for v in self.rss_mb)
        return (
            f"soak seed={self.seed} mp={self.megapixels:g} edits={self.edits} "
            f"exact={'yes' if self.exact else 'NO'} maxdiff={diffs} "
            f"exceptions={len(self.exceptions)} warnings={len(self.warnings)} "
            f"problems={len(self.problems)} peak_rss_mb={self.peak_rss_mb:.0f} ({self.peak_kind})"
            f"{' (with the checks)' if self.peak_has_checks else ''} "
            f"rss_mb_25/50/75/100={rss} stall_ms={self.stall_ms:.0f} ({self.stall_kind}) "
            f"stalls_over_30/50_ms={self.stalls_over.get(30, 0)}/{self.stalls_over.get(50, 0)} "
            f"undo_mb={self.undo_mb:.0f} dropped={self.dropped} time_s={self.seconds:.0f}"
            + (f" LIMITS: {'; '.join(self.limits_exceeded)}" if self.limits_exceeded else "")
        )


# -- the photo --------------------------------------------------------------------------------
def make_photo(path: Path, megapixels: float, seed: int) -> Path:
    """scikit-image's coffee or astronaut (by the seed) upscaled to ``megapixels``
    with cv2.resize, plus mild seeded noise (sigma 2 levels), as a PNG."""
    from skimage import data

    rng = np.random.default_rng(seed)
    source = data.coffee() if seed % 2 else data.astronaut()
    h0, w0 = source.shape[:2]
    scale = math.sqrt(megapixels * 1e6 / (h0 * w0))
    size = (max(16, round(w0 * scale)), max(16, round(h0 * scale)))
    image = cv2.resize(source, size, interpolation=cv2.INTER_CUBIC).astype(np.float32)
    image += rng.normal(0.0, 2.0, image.shape).astype(np.float32)
    u8 = np.clip(image + 0.5, 0, 255).astype(np.uint8)
    cv2.imwrite(str(path), cv2.cvtColor(u8, cv2.COLOR_RGB2BGR))
    return path


def fresh_drawing(document) -> np.ndarray:
    """The document's drawing rendered from scratch by the engine, as BGRX."""
    paint = None if document.paint is None else document.paint.array()
    objects = tuple(dataclasses.replace(o, mask=o.mask.array()) for o in document.objects)
    sources = engine.sources_from(
        document.image, document.params.texture, paint=paint, objects=objects or None
    )
    return to_bgrx(engine.render(sources, document.params, ("drawing",))["drawing"])


def mapped(array: np.ndarray) -> np.ndarray:
    """``array`` written to a temporary file and mapped back read-only: a fresh
    drawing the checks keep while the editor renders (at 100 %, over several
    places), whose pages count in resident memory only where a check reads them,
    so that the editor's peak does not include it."""
    with tempfile.NamedTemporaryFile(suffix=".npy", delete=False) as f:
        np.save(f, array)
    try:
        return np.load(f.name, mmap_mode="r")
    finally:
        os.unlink(f.name)  # (the mapping stays until it is let go of)


def fresh_preview(document, shape: tuple[int, int]) -> np.ndarray:
    """The document's drawing at the preview's ``shape`` rendered from scratch: its
    photo, paint and labels shrunk as the preview's feed shrinks them, with the
    preview's parameters, as BGRX."""
    from pencilstudio.core.objects import labels_from_masks
    from pencilstudio.gui import preview

    w = document.shape[1]
    paint = None if document.paint is None else preview.downscale(document.paint.array(), shape)
    masks = [o.mask.array() for o in document.objects if o.visible]
    labels = None
    if masks:
        labels = preview.nearest(labels_from_masks(masks, [True] * len(masks)), shape)
    sources = engine.sources_from(
        shrink_image(document.image, shape),
        document.params.texture,
        paint=paint,
        labels=labels,
    )
    params = preview.preview_params(document.params, shape[1] / w)
    return to_bgrx(engine.render(sources, params, ("drawing",))["drawing"])


def state_of(document) -> dict:
    """What a drawing depends on: params, and the paint and objects as tile tables
    (a snapshot: nothing is copied, and nothing changes it)."""
    state = document.snapshot()
    objects = [(o.name, o.visible, o.colour, o.mask) for o in state.scene]
    return {"params": state.params, "paint": state.paint, "objects": objects}


def _tiles_differ(a, b) -> int:
    """Pixels that differ between two layers of tiles (None: an empty layer)."""
    if a is None and b is None:
        return 0
    layer = a if a is not None else b
    found = 0
    for key in set(() if a is None else a.keys()) | set(() if b is None else b.keys()):
        ta = a.tile(key) if a is not None else np.zeros_like(layer.tile(key))
        tb = b.tile(key) if b is not None else np.zeros_like(layer.tile(key))
        if not np.array_equal(ta, tb):
            found += int((ta != tb).reshape(ta.shape[0], ta.shape[1], -1).any(-1).sum())
    return found


def state_diff(state: dict, document) -> list[str]:
    """How ``document`` differs from ``state`` (empty: not at all)."""
    now = state_of(document)
    found = []
    if now["params"] != state["params"]:
        found.append(f"params {now['params']} instead of {state['params']}")
    painted = _tiles_differ(now["paint"], state["paint"])
    if painted:
        found.append(f"paint differs ({painted} px)")
    if len(now["objects"]) != len(state["objects"]):
        found.append(f"{len(now['objects'])} objects instead of {len(state['objects'])}")
    else:
        pairs = zip(now["objects"], state["objects"], strict=True)
        for (n0, v0, c0, m0), (n1, v1, c1, m1) in pairs:
            if (n0, v0, c0) != (n1, v1, c1):
                found.append(f"object {n0!r} {v0} {c0} instead of {n1!r} {v1} {c1}")
            elif _tiles_differ(m0, m1):
                found.append(f"object {n0!r}: mask differs ({_tiles_differ(m0, m1)} px)")
    return found


def max_diff(a: np.ndarray | None, b: np.ndarray) -> int:
    if a is None or a.shape != b.shape:
        return 255
    return int(cv2.absdiff(a[..., :3], b[..., :3]).max())


# -- the driver --------------------------------------------------------------------------------
class Driver:
    """Makes seeded random edits on ``window`` through real input events."""

    def __init__(self, app, window, seed: int, meter: StallMeter, *, sizes) -> None:
        self.app, self.w = app, window
        self.rng = random.Random(seed)
        self.meter = meter
        self.peak = PeakMeter()
        self.sizes = sizes  # ((min w, max w), (min h, max h)) of the window
        self.settle_s = 900.0
        self.kinds: dict[str, int] = {}
        self.problems: list[str] = []
        self.renames = 0
        self.diffs: dict[str, int] = {}  # check -> the largest difference found
        self.tiles_checked = 0

    # -- waiting ---------------------------------------------------------------------------
    def wait(self, ms: float) -> None:
        """Serve events for ``ms``; between turns the cores are left to the renders."""
        end = time.perf_counter() + ms / 1000
        while True:
            self.app.processEvents()
            if time.perf_counter() >= end:
                return
            time.sleep(0.001)

    def gap(self, high: float = 50.0) -> None:
        self.wait(self.rng.uniform(0.0, high))

    def settled(self) -> bool:
        w, r = self.w, self.w.renderer
        if w.jobs.busy or w.edits.stroke_open or w.edits.waiting or w.objects.pending:
            return False
        preview = w.canvas.preview
        return preview is not None and r.shows(r.generation, preview.generation)

    def state(self) -> str:
        """What the settling waits for (for the report when it never comes)."""
        w, r = self.w, self.w.renderer
        preview = w.canvas.preview
        wanted = r.wanted()
        return (
            f"jobs busy {w.jobs.busy}, stroke open {w.edits.stroke_open}, "
            f"edits waiting {w.edits.waiting}, cut-outs {w.objects.pending}, "
            f"generation {r.generation}, latest {r.latest}, "
            f"preview shown {None if preview is None else preview.generation}, "
            f"tiles wanted {len(wanted)}, current "
            f"{sum(r.board.current(k, r.generation) for k in wanted)}"
        )

    def settle(self) -> bool:
        """Serve events until the renders and jobs are done (several checks in a row)."""
        start, calm, timeout = time.perf_counter(), 0, self.settle_s
        while calm < 5:
            if time.perf_counter() - start > timeout:
                self.problems.append(f"did not settle within {timeout:.0f} s: {self.state()}")
                return False
            self.wait(20)
            calm = calm + 1 if self.settled() else 0
        return True

    def view_diff(self, fresh: np.ndarray, small: np.ndarray | None = None) -> int:
        """The largest difference between what the canvas shows and the drawing
        ``fresh`` (the whole photo's, BGRX): each tile drawn against the same box of
        it (shrunk as the tile is, for a tile of a coarser level), and the preview
        against ``small`` (the drawing rendered afresh at the preview's size), if
        given and the preview is what the view shows. Counts the tiles compared in
        :attr:`tiles_checked`."""
        canvas = self.w.canvas
        # (zoomed in, the view's tiles cover it: the preview under them is not seen, and
        # may be of an older edit until the view zooms out)
        seen = small is not None and not self.w.renderer.wanted()
        diff = max_diff(canvas.preview.array, small) if seen else 0
        for tile in canvas.shown_tiles():
            y0, y1, x0, x1 = tile.box
            expected = shrunk(np.ascontiguousarray(fresh[y0:y1, x0:x1]), tile.key[0])
            diff = max(diff, max_diff(tile.image, expected))
            self.tiles_checked += 1
        return diff

    def where_off(self, fresh: np.ndarray, small: np.ndarray, diff: int) -> str:
        """What a pause found off (the preview, or which tiles), after which edits."""
        canvas, r = self.w.canvas, self.w.renderer
        parts = [] if r.wanted() else [f"preview {max_diff(canvas.preview.array, small)}"]
        for tile in canvas.shown_tiles():
            y0, y1, x0, x1 = tile.box
            off = max_diff(
                tile.image, shrunk(np.ascontiguousarray(fresh[y0:y1, x0:x1]), tile.key[0])
            )
            if off:
                parts.append(f"tile {tile.key} gen {tile.generation} off {off}")
        return (
            f"pause off by {diff} (generation {r.generation}, zoom {canvas.zoom:.3f}): "
            + ", ".join(parts)
            + f"; after {getattr(self, 'recent', [])}"
        )

    def places(self) -> list[tuple[float, float]]:
        """Where the 100 % checks look: the corners, the middle of each border, the
        centre, and two seeded places (photo pixels)."""
        w, h = self.w.canvas.image_size
        edges = [(x, y) for x in (0, w / 2, w) for y in (0, h / 2, h)]
        return edges + [(self.rng.uniform(0, w), self.rng.uniform(0, h)) for _ in range(2)]

    def check(self, name: str) -> None:
        """What the window shows at Fit and at 100 % over :meth:`places`, against a
        fresh render of the document (the largest difference, in ``diffs[name]``);
        the view is left as it was."""
        canvas, doc = self.w.canvas, self.w.document
        zoom, centre, fitted = canvas.zoom, canvas.to_image(self._middle()), canvas._fit
        with self.peak.left_out():  # (the fresh renders are the soak's, not the editor's)
            fresh = mapped(fresh_drawing(doc))
            small = fresh_preview(doc, self.w.renderer.shape)
        canvas.fit()
        diff = self.view_diff(fresh, small) if self.settle() else 255
        checked = self.tiles_checked
        for place in self.places():
            canvas.actual_size()
            self.look_at(place)
            diff = max(diff, self.view_diff(fresh) if self.settle() else 255)
        if not self.w.renderer.preview_is_full and self.tiles_checked == checked:
            self.problems.append(f"{name}: no tile shown at 100 %")
        del fresh, small
        if fitted:
            canvas.fit()
        else:
            canvas.set_zoom(zoom)
            self.look_at((centre.x(), centre.y()))
        self.diffs[name] = max(self.diffs.get(name, 0), diff)

    def _middle(self) -> QPointF:
        canvas = self.w.canvas
        return QPointF(canvas.width() / 2, canvas.height() / 2)

    def look_at(self, point) -> None:
        """Pan so that the photo point (x, y) is in the middle of the canvas."""
        canvas = self.w.canvas
        here = canvas.to_image(self._middle())
        canvas.pan((here.x() - point[0]) * canvas.zoom, (here.y() - point[1]) * canvas.zoom)

    # -- input ------------------------------------------------------------------------------
    @staticmethod
    def mouse(widget, kind, pos, button=LEFT, buttons=None, mods=NO_MODS) -> None:
        pos = QPointF(pos)
        if buttons is None:
            buttons = NONE if kind == Release else button
        if kind == Move:
            button = NONE
        event = QMouseEvent(
            kind, pos, QPointF(widget.mapToGlobal(pos.toPoint())), button, buttons, mods
        )
        QApplication.sendEvent(widget, event)

    def key(self, key, mods=NO_MODS, widget=None) -> None:
        QTest.keyClick(widget or self.w.canvas, key, mods)

    def click(self, widget) -> None:
        if widget.isEnabled():
            QTest.mouseClick(widget, LEFT, NO_MODS, widget.rect().center())

    def canvas_point(self, image_point) -> QPointF:
        return self.w.canvas.to_widget(QPointF(*image_point))

    def image_point(self, margin: float = 0.15) -> tuple[float, float]:
        """A random point on the photo, or up to ``margin`` of its size off it."""
        w, h = self.w.canvas.image_size
        r = self.rng
        return (r.uniform(-margin, 1 + margin) * w, r.uniform(-margin, 1 + margin) * h)

    def drag_canvas(
        self, points, button=LEFT, mods=NO_MODS, high: float = 12.0, meanwhile=None
    ) -> None:
        """Press at the first image point, move through the rest, release at the last,
        with short gaps of event processing between moves; ``meanwhile()`` is called
        once halfway, the button still down."""
        canvas = self.w.canvas
        widget = [self.canvas_point(p) for p in points]
        self.mouse(canvas, Press, widget[0], button, mods=mods)
        for i, p in enumerate(widget[1:], start=1):
            self.gap(high)
            if meanwhile is not None and i == (len(widget) + 1) // 2:
                meanwhile()
            self.mouse(canvas, Move, p, button, button, mods)
        self.gap(high)
        self.mouse(canvas, Release, widget[-1], button, mods=mods)

    def walk(self, moves: int, step: float) -> list[tuple[float, float]]:
        """A random path on (and partly off) the photo."""
        x, y = self.image_point()
        points = [(x, y)]
        heading = self.rng.uniform(0, 2 * math.pi)
        for _ in range(moves):
            heading += self.rng.uniform(-0.8, 0.8)
            length = step * self.rng.uniform(0.2, 1.5)
            x, y = x + length * math.cos(heading), y + length * math.sin(heading)
            points.append((x, y))
        return points

    def drag_slider(self, labeled, values) -> None:
        """Drag a slider by its handle through ``values`` (press, moves, release)."""
        slider = labeled._slider
        if not slider.isEnabled() or not slider.isVisible():
            return
        style = slider.style()

        def handle():
            opt = QStyleOptionSlider()
            slider.initStyleOption(opt)
            cc, sc = QStyle.ComplexControl.CC_Slider, QStyle.SubControl
            return (
                style.subControlRect(cc, opt, sc.SC_SliderHandle, slider),
                style.subControlRect(cc, opt, sc.SC_SliderGroove, slider),
            )

        knob, groove = handle()
        start = QPointF(knob.center())
        self.mouse(slider, Press, start)
        if not slider.isSliderDown():
            self.problems.append(f"driver: the press missed the handle of {labeled.objectName()}")
            self.mouse(slider, Release, start)
            return
        low, high = labeled.minimum(), labeled.maximum()
        span = groove.width() - knob.width()
        offset = start.x() - knob.center().x()
        pos = start
        for value in values:
            fraction = (value - low) / (high - low)
            x = groove.x() + knob.width() / 2 + fraction * span + offset
            pos = QPointF(x, start.y())
            self.mouse(slider, Move, pos, LEFT, LEFT)
            self.gap(25)
        self.mouse(slider, Release, pos)

    def raise_dock(self, name: str) -> None:
        self.w.docks[name].raise_()  # the user clicks its tab

    def spin_steps(self, spin, steps: int, finish=True) -> None:
        if not spin.isEnabled():
            return
        key = Qt.Key.Key_Up if steps > 0 else Qt.Key.Key_Down
        for _ in range(abs(steps)):
            self.key(key, widget=spin)
            self.gap(15)
        if finish:
            self.key(Qt.Key.Key_Return, widget=spin)

    def combo_step(self, combo) -> None:
        if combo.isEnabled():
            up = self.rng.random() < 0.5
            self.key(Qt.Key.Key_Up if up else Qt.Key.Key_Down, widget=combo)

    # -- the edits ------------------------------------------------------------------------------
    def edit(self, kind: str) -> None:
        self.kinds[kind] = self.kinds.get(kind, 0) + 1
        self.recent = (getattr(self, "recent", []) + [kind])[-6:]
        getattr(self, "do_" + kind.replace(" ", "_").replace("/", "_"))()

    def do_kappa(self) -> None:
        from pencilstudio.gui.panels.tone_panel import KAPPA_RANGE

        self.raise_dock("tone")
        values = [self.rng.uniform(*KAPPA_RANGE) for _ in range(self.rng.randint(1, 8))]
        self.drag_slider(self.w.tone.kappa, values)

    def do_gamma(self) -> None:
        values = [self.rng.uniform(0.0, 6.0) for _ in range(self.rng.randint(1, 8))]
        self.drag_slider(self.w.outline.gamma, values)

    def do_texture_strength(self) -> None:
        self.raise_dock("tone")
        values = [self.rng.uniform(0.0, 2.0) for _ in range(self.rng.randint(1, 6))]
        self.drag_slider(self.w.tone.strength, values)

    def do_neighbourhood(self) -> None:
        spin = self.w.outline.neighborhood
        steps = self.rng.choice([-3, -2, -1, 1, 2, 3])
        if spin.value() + 2 * steps > 31:
            steps = -abs(steps)
        self.spin_steps(spin, steps)

    def do_window_shape(self) -> None:
        self.combo_step(self.w.outline.shape)

    def do_noise(self) -> None:
        outline = self.w.outline
        if outline.noise_strength.isVisible() and self.rng.random() < 0.5:
            self.spin_steps(outline.noise_strength, self.rng.choice([-2, -1, 1, 2]))
        else:
            self.combo_step(outline.noise_mode)

    def do_texture(self) -> None:
        self.raise_dock("tone")
        strip = self.w.tone.textures
        item = strip.item(self.rng.randrange(strip.count()))
        if item.data(Qt.ItemDataRole.UserRole) not in ("none", *self._bundled()):
            return  # a file of one's own: not in the soak
        strip.scrollToItem(item)
        QTest.mouseClick(strip.viewport(), LEFT, NO_MODS, strip.visualItemRect(item).center())

    @staticmethod
    def _bundled():
        from pencilstudio.io.textures import bundled_textures

        return tuple(bundled_textures())

    def do_stroke_direction(self) -> None:
        self.raise_dock("tone")
        self.combo_step(self.w.tone.direction)

    def do_stroke_angle(self) -> None:
        self.raise_dock("tone")
        self.spin_steps(self.w.tone.angle, self.rng.choice([-15, -5, -1, 1, 5, 15]))

    def do_colour(self) -> None:
        self.raise_dock("tone")
        self.combo_step(self.w.tone.saturation)

    def do_view(self) -> None:
        # mostly the drawing, which the other edits change
        key = self.rng.choice([Qt.Key.Key_1] * 3 + [Qt.Key.Key_2, Qt.Key.Key_3, Qt.Key.Key_4])
        self.key(key if self.rng.random() < 0.9 else Qt.Key.Key_5)

    def do_zoom(self) -> None:
        r = self.rng.random()
        canvas = self.w.canvas
        if r < 0.5:
            steps = self.rng.choice([-2, -1, 1, 2])
            pos = QPointF(self.rng.uniform(0, canvas.width()), self.rng.uniform(0, canvas.height()))
            self._wheel(pos, steps, CTRL)
        elif r < 0.7:
            self.key(Qt.Key.Key_0, CTRL)  # fit
        elif r < 0.85:
            self.key(Qt.Key.Key_1, CTRL)  # 100 %
        else:
            self.key(self.rng.choice([Qt.Key.Key_Plus, Qt.Key.Key_Minus]), CTRL)

    def _wheel(self, pos: QPointF, steps: int, mods) -> None:
        canvas = self.w.canvas
        event = QWheelEvent(
            pos,
            QPointF(canvas.mapToGlobal(pos.toPoint())),
            QPoint(0, 0),
            QPoint(0, 120 * steps),
            NONE,
            mods,
            Qt.ScrollPhase.NoScrollPhase,
            False,
        )
        QApplication.sendEvent(canvas, event)

    def do_pan(self) -> None:
        canvas = self.w.canvas
        if self.rng.random() < 0.5:
            pos = QPointF(canvas.width() / 2, canvas.height() / 2)
            self._wheel(pos, self.rng.choice([-2, -1, 1, 2]), self.rng.choice([NO_MODS, SHIFT]))
            return
        x, y = self.rng.uniform(0, canvas.width()), self.rng.uniform(0, canvas.height())
        points = [QPointF(x, y)]
        for _ in range(self.rng.randint(2, 6)):
            x += self.rng.uniform(-80, 80)
            y += self.rng.uniform(-80, 80)
            points.append(QPointF(x, y))
        self.mouse(canvas, Press, points[0], MIDDLE)
        for p in points[1:]:
            self.gap(10)
            self.mouse(canvas, Move, p, MIDDLE, MIDDLE)
        self.mouse(canvas, Release, points[-1], MIDDLE)

    def _brush(self) -> None:
        """A random brush: size log-uniform 2-2000 px, hardness, opacity (the panel)."""
        mask = self.w.mask
        w, h = self.w.canvas.image_size
        largest = min(2000, max(w, h))
        size = round(math.exp(self.rng.uniform(math.log(2), math.log(largest))))
        mask.size.setValue(size)
        mask.hardness.setValue(self.rng.randint(0, 100))
        mask.opacity.setValue(self.rng.choice([100, 100, self.rng.randint(1, 100)]))

    def _stroke(self) -> None:
        self._brush()
        size = self.w.brush.size
        points = self.walk(self.rng.randint(0, 14), max(size * 0.6, 4.0))
        r = self.rng.random()
        meanwhile = None
        if r < 0.08:  # Ctrl+Z with the button still down
            meanwhile = lambda: self.key(Qt.Key.Key_Z, CTRL)  # noqa: E731
        elif r < 0.12:
            meanwhile = lambda: self.key(Qt.Key.Key_Z, CTRL | SHIFT)  # noqa: E731
        elif r < 0.16:  # Invert or Clear clicked mid-stroke (the other hand)
            name = self.rng.choice(["Invert", "Clear"])
            meanwhile = lambda: self.click(self._button(self.w.mask, name))  # noqa: E731
        self.drag_canvas(points, meanwhile=meanwhile)

    def do_rho_stroke(self) -> None:
        self.key(self.rng.choice([Qt.Key.Key_B, Qt.Key.Key_N, Qt.Key.Key_E]))
        self._stroke()

    def do_brush_keys(self) -> None:
        for _ in range(self.rng.randint(1, 4)):
            self.key(self.rng.choice([Qt.Key.Key_BracketLeft, Qt.Key.Key_BracketRight]))

    def _burst(self, keys_mods, action) -> None:
        count = self.w.undo.count()
        n = self.rng.choice([1, 1, 2, 3, 5, 8, count + 2])
        for _ in range(n):
            if self.rng.random() < 0.7:
                self.key(Qt.Key.Key_Z, keys_mods)
            else:
                action.trigger()
            self.gap(10)

    def do_undo_burst(self) -> None:
        self._burst(CTRL, self.w.undo_action)

    def do_redo_burst(self) -> None:
        self._burst(CTRL | SHIFT, self.w.redo_action)

    def do_grabcut_rect(self) -> None:
        self.key(Qt.Key.Key_S)
        w, h = self.w.canvas.image_size
        if self.rng.random() < 0.15:  # the whole photo, or more
            m = self.rng.choice([0.0, 0.05])
            corners = [(-m * w, -m * h), (w * (1 + m), h * (1 + m))]
        else:
            corners = [self.image_point(0.1), self.image_point(0.1)]
        middle = ((corners[0][0] + corners[1][0]) / 2, (corners[0][1] + corners[1][1]) / 2)
        self.drag_canvas([corners[0], middle, corners[1]])

    def do_grabcut_scribble(self) -> None:
        self.key(Qt.Key.Key_S)
        w, h = self.w.canvas.image_size
        points = self.walk(self.rng.randint(1, 8), 0.05 * max(w, h))
        self.drag_canvas(points, mods=self.rng.choice([SHIFT, CTRL]))

    def do_object_add(self) -> None:
        self.raise_dock("mask")
        self.click(self.w.objects_panel.add_button)

    def do_object_paint(self) -> None:
        self.key(Qt.Key.Key_O)
        self._stroke()

    def do_object_erase(self) -> None:
        self.key(Qt.Key.Key_O, SHIFT)
        self._stroke()

    def do_object_remove(self) -> None:
        self.raise_dock("mask")
        self.click(self.w.objects_panel.remove_button)

    def do_object_reorder(self) -> None:
        self.raise_dock("mask")
        name = self.rng.choice(["raiseObject", "lowerObject"])
        self.click(self.w.objects_panel.findChild(QToolButton, name))

    def _row(self):
        """Click a random row of the object list (None when there is none)."""
        lst = self.w.objects_panel.list
        if lst.count() == 0:
            return None
        item = lst.item(self.rng.randrange(lst.count()))
        lst.scrollToItem(item)
        QTest.mouseClick(lst.viewport(), LEFT, NO_MODS, lst.visualItemRect(item).center())
        return item

    def do_object_select(self) -> None:
        self.raise_dock("mask")
        self._row()

    def do_object_hide(self) -> None:
        self.raise_dock("mask")
        if self.rng.random() < 0.5:
            item = self._row()
            if item is not None:  # the row's check box, as a click on it sets it
                on = item.checkState() == Qt.CheckState.Checked
                item.setCheckState(Qt.CheckState.Unchecked if on else Qt.CheckState.Checked)
        else:
            action = self.w.objects_panel.hide_action
            if action.isEnabled():
                action.trigger()

    def do_object_rename(self) -> None:
        self.raise_dock("mask")
        item = self._row()
        if item is not None:  # what the row's editor commits
            self.renames += 1
            item.setText(self.rng.choice(["", "  ", f"Thing {self.renames}"]))

    def do_invert_rho(self) -> None:
        self.raise_dock("mask")
        self.click(self._button(self.w.mask, "Invert"))

    def do_clear_rho(self) -> None:
        self.raise_dock("mask")
        self.click(self._button(self.w.mask, "Clear"))

    @staticmethod
    def _button(panel, text: str) -> QPushButton:
        return next(b for b in panel.findChildren(QPushButton) if b.text() == text)

    def do_saliency_rho(self) -> None:
        self.raise_dock("mask")
        self.click(self.w.mask.findChild(QToolButton, "autoMask"))

    def do_saliency_object(self) -> None:
        self.raise_dock("mask")
        self.click(self.w.objects_panel.salient_button)

    def do_before_after(self) -> None:
        canvas = self.w.canvas
        if canvas.compare and self.rng.random() < 0.5:  # drag the split line
            x = canvas.split * canvas.width()
            y = canvas.height() / 2
            to = self.rng.uniform(0, canvas.width())
            self.mouse(canvas, Press, QPointF(x, y))
            self.mouse(canvas, Move, QPointF((x + to) / 2, y), LEFT, LEFT)
            self.mouse(canvas, Release, QPointF(to, y))
        else:
            self.key(Qt.Key.Key_Backslash)

    def do_resize(self) -> None:
        (w0, w1), (h0, h1) = self.sizes
        self.w.resize(self.rng.randint(w0, w1), self.rng.randint(h0, h1))

    def do_autosave(self) -> None:
        self.w.autosave.tick()

    def do_pause(self) -> None:
        """The user stops to look: the renders finish, and the drawing on screen is
        checked against a fresh render (box updates on a finished render, cache hits)."""
        if not self.settle():
            return
        self.meter.stop()  # (the fresh render is the soak's work, not the editor's)
        if self.w.renderer.view == "drawing":
            renderer, doc = self.w.renderer, self.w.document
            with self.peak.left_out():
                fresh = fresh_drawing(doc)
                small = fresh_preview(doc, renderer.shape)
                diff = self.view_diff(fresh, small)
                if diff:
                    self.problems.append(self.where_off(fresh, small, diff))
                del fresh, small
            self.diffs["pauses"] = max(self.diffs.get("pauses", 0), diff)
        self.meter.start()


# -- one soak ------------------------------------------------------------------------------------
def run(
    seed: int = 1,
    edits: int = 400,
    megapixels: float = 4.0,
    *,
    folder: Path | None = None,
    window_size: tuple[int, int] = (1280, 820),
    sizes=((900, 1600), (600, 1000)),
    settle_s: float = 900.0,
    verbose: bool = False,
    sample_stalls: bool = False,
    stall_threshold_ms: float = 80.0,
    undo_limit_mb: int | None = None,
    rss_by_kind: bool = False,
) -> Summary:
    """One soak of ``edits`` seeded random edits on a photo of ``megapixels``.

    ``folder`` holds the photo, the settings and the autosaves (a temporary one
    by default); ``window_size`` is the first size of the window, ``sizes`` the
    ranges of its resizes ((w min, w max), (h min, h max)); ``settle_s`` how long
    to wait for the renders to settle before the checks (a problem if they do not);
    ``rss_by_kind`` prints the highest resident memory per edit kind
    (:class:`RssByKind`; a pause's includes its check's fresh render);
    ``sample_stalls`` keeps what the GUI thread did during stalls over
    ``stall_threshold_ms`` (:class:`StallSampler`, in the summary's ``sampler``);
    ``undo_limit_mb`` is the undo history's memory limit (Preferences; the default
    by physical memory if None). Past it the oldest steps go: undo-all then ends at
    the oldest step kept, and is checked against a fresh render of the document
    there.
    """
    from pencilstudio.gui.app import freeze_startup_objects, start_process
    from pencilstudio.gui.main_window import MainWindow

    start_process()  # (as the editor's start does)
    app = QApplication.instance() or QApplication([])
    QStandardPaths.setTestModeEnabled(True)  # never the user's folders
    started = time.perf_counter()
    peak_kind = "opening"
    with contextlib.ExitStack() as stack:
        if folder is None:
            folder = Path(stack.enter_context(tempfile.TemporaryDirectory(prefix="soak-")))
        folder = Path(folder)
        photo = make_photo(folder / f"soak-{seed}.png", megapixels, seed)
        release_freed()  # (making the photo is not the editor's: 2.3 GB at 48 MP)
        reset_peak()
        ignore = IGNORED_QT + (SAMPLER_QT if sample_stalls else ())
        recorder = stack.enter_context(Recorder(ignore).installed(MainWindow))
        settings = QSettings(str(folder / "settings.ini"), QSettings.Format.IniFormat)
        if undo_limit_mb is not None:
            from pencilstudio.gui.preferences import UNDO_LIMIT_KEY

            settings.setValue(UNDO_LIMIT_KEY, undo_limit_mb)
        window = MainWindow(
            settings, autosave_dir=folder / "autosave", presets_dir=folder / "presets"
        )
        freeze_startup_objects()  # (as the editor's start does)
        sampler = StallSampler(threshold_ms=stall_threshold_ms) if sample_stalls else None
        meter = StallMeter(sampler)
        driver = Driver(app, window, seed, meter, sizes=sizes)
        by_kind = RssByKind(meter, driver.peak) if rss_by_kind else None
        driver.settle_s = settle_s
        try:
            window.resize(*window_size)
            window.show()
            QTest.qWaitForWindowExposed(window)
            window.activateWindow()
            if by_kind is not None:
                meter.kind = "opening"
                by_kind.start()
            window.open_photo(photo)
            driver.settle()
            document = window.document
            first_params = document.params
            diffs = driver.diffs
            driver.check("open")

            names, weights = list(KINDS), list(KINDS.values())
            kinds = random.Random(seed)  # the sequence of edit kinds
            marks = {math.ceil(edits * q / 4) for q in (1, 2, 3, 4)}
            rss = []
            if sampler is not None:
                sampler.start()
            meter.start()
            hwm = status_mb("VmHWM")
            for n in range(1, edits + 1):
                kind = kinds.choices(names, weights)[0]
                # each edit draws from its own generator: what one edit draws may depend
                # on the state (how many objects there are yet), the next edits do not
                driver.rng = random.Random(f"{seed}-{n}")
                meter.kind = kind
                driver.edit(kind)
                driver.gap()
                if status_mb("VmHWM") > hwm:  # (a job it started may raise it later)
                    peak_kind, hwm = kind, status_mb("VmHWM")
                if window.last_error is not None:  # recorded; the user closes it
                    window.last_error.close()
                    window.last_error = None
                if n in marks:
                    rss.append(status_mb("VmRSS"))
                if verbose and n % 25 == 0:
                    print(f"  {n} edits, {status_mb('VmRSS'):.0f} MB", file=sys.stderr)
            meter.kind = "settling after the edits"
            window.set_view("drawing")  # what the checks compare
            driver.settle()
            meter.stop()
            if by_kind is not None:
                by_kind.stop()
                by_kind.report(sys.stderr)
                print(
                    f"  VmRSS after a check, highest: {driver.peak.after_checks:.0f} MB",
                    file=sys.stderr,
                )
            if status_mb("VmHWM") > hwm:
                peak_kind = "settling after the edits"
            peak = driver.peak.mb()
            driver.check("final")
            final_state = state_of(document)
            undo_mb = window.history.held / 2**20
            final_index = window.undo.index()  # (steps after it, undone by the edits, stay so)
            if verbose:
                steps = [window.undo.text(i) for i in range(window.undo.count())]
                print(f"  {len(steps)} undo steps, {window.undo.index()} done:", file=sys.stderr)
                print("  " + " | ".join(steps), file=sys.stderr)
                print(f"  edits made: {driver.kinds}", file=sys.stderr)

            while window.undo_action.isEnabled():  # (not past steps the memory limit let go)
                window.undo_action.trigger()
            driver.settle()
            dropped = window.history.floor
            # (the oldest steps went: what is left to undo ends above them, and the
            # checks are of the document there)
            driver.check("undo")
            if not dropped and document.params != first_params:
                driver.problems.append("undo all: the parameters are not the first ones")
            if not dropped and document.objects:
                driver.problems.append(f"undo all: {len(document.objects)} objects left")
            alpha = None if document.paint is None else document.paint.array()[..., 1]
            if not dropped and alpha is not None and alpha.any():
                driver.problems.append(f"undo all: {int((alpha != 0).sum())} px of paint left")
            while window.undo.index() < final_index:
                window.redo_action.trigger()
            driver.settle()
            driver.check("redo")
            driver.problems += [f"redo all: {d}" for d in state_diff(final_state, document)]
        finally:
            meter.stop()
            if sampler is not None and sampler._thread.is_alive():
                sampler.stop()
            window.undo.setClean()  # close without asking
            window.close()
            app.processEvents()
            window.deleteLater()
            app.processEvents()
            gc.unfreeze()  # (the process as it was: a test runs the soak)
    return Summary(
        seed=seed,
        megapixels=megapixels,
        edits=edits,
        diffs=diffs,
        problems=driver.problems,
        exceptions=recorder.exceptions,
        warnings=recorder.warnings,
        peak_rss_mb=peak,
        peak_kind=peak_kind,
        peak_has_checks=not driver.peak.resets,
        rss_mb=rss,
        stall_ms=meter.longest,
        stall_kind=meter.longest_kind,
        stalls=meter.stalls,
        stalls_over=dict(meter.over),
        kinds=driver.kinds,
        seconds=time.perf_counter() - started,
        sampler=sampler,
        dropped=dropped,
        qt_ignored=recorder.ignored,
        undo_mb=undo_mb,
    )


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--edits", type=int, default=400)
    parser.add_argument("--megapixels", type=float, default=4.0)
    parser.add_argument("--quick", action="store_true", help="40 edits on a 0.3 MP photo")
    parser.add_argument("--max-rss-mb", type=float, help="fail above this peak resident memory")
    parser.add_argument("--max-stall-ms", type=float, help="fail above this GUI-thread stall")
    parser.add_argument("--verbose", action="store_true", help="progress on stderr")
    parser.add_argument(
        "--sample-stalls",
        action="store_true",
        help="sample the GUI thread's stack every 5 ms; print what it did in stalls over "
        "--stall-threshold-ms",
    )
    parser.add_argument(
        "--stall-threshold-ms",
        type=float,
        default=80.0,
        help="the stalls --sample-stalls keeps: those longer than this (80 ms)",
    )
    parser.add_argument("--undo-limit-mb", type=int, help="the undo history's memory limit")
    parser.add_argument(
        "--rss-by-kind",
        action="store_true",
        help="sample VmRSS every 5 ms; print the highest per edit kind",
    )
    args = parser.parse_args(argv)
    edits, megapixels = (40, 0.3) if args.quick else (args.edits, args.megapixels)
    summary = run(
        args.seed,
        edits,
        megapixels,
        verbose=args.verbose,
        sample_stalls=args.sample_stalls,
        stall_threshold_ms=args.stall_threshold_ms,
        undo_limit_mb=args.undo_limit_mb,
        rss_by_kind=args.rss_by_kind,
    )
    if args.max_rss_mb is not None and summary.peak_rss_mb > args.max_rss_mb:
        summary.limits_exceeded.append(f"peak RSS {summary.peak_rss_mb:.0f} > {args.max_rss_mb:g}")
    if args.max_stall_ms is not None and summary.stall_ms > args.max_stall_ms:
        summary.limits_exceeded.append(f"stall {summary.stall_ms:.0f} > {args.max_stall_ms:g}")
    for text in summary.problems + summary.exceptions + summary.warnings:
        print(text.rstrip(), file=sys.stderr)
    stalls = ", ".join(f"{ms:.0f} ms ({kind})" for ms, kind in summary.stalls)
    print(f"longest stalls: {stalls or 'none over 50 ms'}", file=sys.stderr)
    if summary.sampler is not None:
        summary.sampler.report(sys.stderr)
        print(
            f"Qt messages left out (the platform's, the sampler's): {summary.qt_ignored}",
            file=sys.stderr,
        )
    print(summary.line())
    return 0 if summary.ok else 1


if __name__ == "__main__":
    sys.exit(main())
