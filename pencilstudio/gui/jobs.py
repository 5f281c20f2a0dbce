"""One-off background work: ``jobs.run(work, done, failed)``.

``work()`` runs on a pool thread (created on first use); ``done(result)`` or
``failed(message)`` then runs on the GUI thread, once. Renders have their own
newest-wins worker (:mod:`pencilstudio.gui.worker`); everything else that must
not hold up the GUI thread is a job: decoding a photo, exports, saves and
autosaves, GrabCut, saliency, the tone curve's solve. A job that needs the
full-size pipeline borrows it (``Renderer.full_pipeline``). :class:`Latest` runs
jobs for a value that keeps changing (a slider's), for the newest value only;
:class:`InTurn` runs tasks one at a time, in the order asked.

:func:`describe` is the one place that turns a worker's exception into the line
the user reads.
"""

from __future__ import annotations

import logging
import os
import queue
import sys
import threading
from collections.abc import Callable
from concurrent.futures import Future, wait
from dataclasses import dataclass

from PySide6.QtCore import QEventLoop, QObject, Qt, QTimer, Signal
from PySide6.QtWidgets import QApplication

from pencilstudio.errorlog import internal_reason
from pencilstudio.errors import PencilError

log = logging.getLogger("pencilstudio")

_UNBOUND = object()

#: how much less of a core than the GUI thread a background thread asks for (nice)
BACKGROUND_NICE = 10


def background_priority(nice: int = BACKGROUND_NICE) -> None:
    """Lower the calling thread's scheduling priority ``nice`` steps below the main
    (GUI) thread's, so that the GUI thread gets a core first when renders and jobs
    keep every core busy (they still use all of them while it is idle). Threads it
    starts inherit the priority: the core's strip and texture pools, started by the
    first render that needs them.

    Linux only, where a thread has its own nice value (``setpriority`` of its
    thread id); raising it needs no privilege. Elsewhere nothing changes.
    """
    if not sys.platform.startswith("linux"):
        return
    tid, main = threading.get_native_id(), threading.main_thread().native_id
    try:
        target = min(19, os.getpriority(os.PRIO_PROCESS, main) + nice)
        if target > os.getpriority(os.PRIO_PROCESS, tid):  # (once: started by a background one)
            os.setpriority(os.PRIO_PROCESS, tid, target)
    except OSError:  # (a sandbox that forbids it: the thread keeps its priority)
        pass


def describe(error: BaseException, context: dict[str, str] | None = None) -> str:
    """What the user reads when background work fails: a PencilError's reason,
    or, for a bug, a plain line naming the error log, where it goes with
    ``context`` (what was being made, the photo: :mod:`pencilstudio.errorlog`)."""
    if isinstance(error, PencilError):
        return str(error)
    if isinstance(error, MemoryError):
        return "there was not enough memory (close other programs, or open a smaller photo)"
    log.error("background work failed", exc_info=error)
    return internal_reason(error, context)


@dataclass(eq=False)
class Job:
    """One piece of background work and what to do with its outcome."""

    work: Callable[[], object]
    done: Callable[[object], None] | None
    failed: Callable[[str], None] | None
    epoch: object
    future: Future | None = None
    result: object = None
    error: str | None = None


class Jobs(QObject):
    """Runs one-off work on a small thread pool and hands the outcome back.

    Parameters
    ----------
    parent : QObject, optional
    threads : int
        Pool size.
    epoch : callable, optional
        ``epoch()`` names the current document (the photo's revision): the outcome
        of a job started under another epoch is dropped, unless it was run with
        ``bound=False``.
    context : callable, optional
        ``context()`` describes the document for the error log (:func:`describe`).

    Signals
    -------
    failed(str)   a job without its own ``failed`` failed, for this reason
    """

    failed = Signal(str)
    _finished = Signal(object)

    def __init__(self, parent=None, *, threads: int = 4, epoch=None, context=None) -> None:
        super().__init__(parent)
        self._threads = threads
        self._epoch = epoch or (lambda: None)
        self._context = context or dict
        self._tasks: queue.SimpleQueue | None = None  # (future, work) for the pool's threads
        self._pool: list[threading.Thread] = []
        self._running: set[Job] = set()
        self._finished.connect(self._deliver, Qt.ConnectionType.QueuedConnection)

    @property
    def busy(self) -> bool:
        """Whether any job's outcome is still to come."""
        return bool(self._running)

    def _submit(self, work: Callable[[], object]) -> Future:
        """``work()`` on a pool thread (started on first use), its Future. Handing
        it over is one put on a queue, a C call under the GIL alone: a
        ThreadPoolExecutor's submit takes a lock every executor of the process
        shares (the core's strip pools submit all the time), and the GUI thread
        waited there for a render thread holding it, niced and off its core."""
        if self._tasks is None:
            self._tasks = queue.SimpleQueue()
            self._pool = [
                threading.Thread(
                    target=_serve, args=(self._tasks,), name=f"pencilstudio-job_{i}", daemon=True
                )
                for i in range(self._threads)
            ]
            for thread in self._pool:
                thread.start()
        future = Future()
        self._tasks.put((future, work))
        return future

    def run(
        self,
        work: Callable[[], object],
        done: Callable[[object], None] | None = None,
        failed: Callable[[str], None] | None = None,
        *,
        bound: bool = True,
    ) -> Job:
        """Run ``work()`` on a pool thread; then ``done(result)`` or ``failed(message)``
        on this thread (``failed`` defaults to the :attr:`failed` signal)."""
        job = Job(work, done, failed, self._epoch() if bound else _UNBOUND)
        self._running.add(job)
        job.future = self._submit(lambda: self._work(job))
        return job

    def _work(self, job: Job) -> None:  # on a pool thread
        try:
            job.result = job.work()
        except Exception as error:
            job.error = describe(error, self._context())
        self._finished.emit(job)

    def _deliver(self, job: Job) -> None:
        if job not in self._running:  # delivered already by wait(), or shut down
            return
        self._running.discard(job)
        result, job.result = job.result, None  # (a handle kept keeps no mask or layer)
        if job.epoch is not _UNBOUND and job.epoch != self._epoch():
            return  # another photo was opened meanwhile
        if job.error is None:
            if job.done is not None:
                job.done(result)
        elif job.failed is not None:
            job.failed(job.error)
        else:
            self.failed.emit(job.error)

    def wait(self, job: Job) -> None:
        """Block until ``job`` has run, and hand its outcome over now."""
        wait([job.future])
        self._deliver(job)

    def result(self, work: Callable[[], object], *, quick: float = 0.03):
        """``work()`` on a pool thread while the window keeps painting (user input is
        held meanwhile, so nothing can start over what it prepares); returns what it
        returns, or raises what it raised. Work done within ``quick`` seconds never
        spins an event loop."""
        future = self._submit(work)
        if not wait([future], timeout=quick).done:
            loop = QEventLoop()
            poll = QTimer(interval=10)
            poll.timeout.connect(lambda: future.done() and loop.quit())
            QApplication.setOverrideCursor(Qt.CursorShape.BusyCursor)
            poll.start()
            try:
                loop.exec(QEventLoop.ProcessEventsFlag.ExcludeUserInputEvents)
            finally:
                poll.stop()
                QApplication.restoreOverrideCursor()
        return future.result()

    def shutdown(self) -> None:
        """Wait for the jobs that run, drop those not started; no outcome is delivered."""
        self._running.clear()
        if self._tasks is None:
            return
        tasks, self._tasks = self._tasks, None
        while True:
            try:
                future, _ = tasks.get_nowait()
            except queue.Empty:
                break
            future.cancel()
        for _ in self._pool:
            tasks.put(None)
        for thread in self._pool:
            thread.join()
        self._pool = []


def _serve(tasks: queue.SimpleQueue) -> None:
    """A pool thread: runs what ``tasks`` hands it, until a None."""
    background_priority()
    while (task := tasks.get()) is not None:
        future, work = task
        del task
        if future.set_running_or_notify_cancel():
            try:
                future.set_result(work())
            except BaseException as error:
                future.set_exception(error)
        del future, work  # (what it made is not kept while the thread waits)


class Latest:
    """``func(value)`` in a job for the newest value only, one at a time: values
    submitted while one runs replace each other, and ``done(value, result)`` is
    called for the newest (for the tone curve of a dragged kappa, thumbnails)."""

    def __init__(self, jobs: Jobs, func: Callable, done: Callable) -> None:
        self.jobs, self.func, self.done = jobs, func, done
        self._value, self._serial, self._running = None, 0, False

    def submit(self, value) -> None:
        self._value, self._serial = value, self._serial + 1
        if not self._running:
            self._start()

    def _start(self) -> None:
        value, serial, self._running = self._value, self._serial, True
        self.jobs.run(
            lambda: self.func(value),
            lambda result: self._ended(serial, value, result),
            lambda reason: self._ended(serial, value, None, failed=True),  # (logged)
        )

    def _ended(self, serial: int, value, result, *, failed: bool = False) -> None:
        self._running = False
        if serial != self._serial:
            self._start()  # a newer value came meanwhile
        elif not failed:
            self.done(value, result)


class InTurn:
    """Tasks one at a time, in the order asked: ``add(start)`` calls
    ``start(ended)`` once the tasks before it have called their ``ended()`` (at
    once if none is under way). A task ends when its outcome is in (a selection's
    job, an Invert landed), so each holds its memory alone and may start from
    what the one before left. :meth:`clear` drops them all (another photo):
    those not started never start, and an ``ended()`` that comes late does
    nothing."""

    def __init__(self) -> None:
        self._tasks: list[list] = []  # [start]: the first is under way

    def __len__(self) -> int:
        """How many tasks are under way or waiting."""
        return len(self._tasks)

    def add(self, start: Callable[[Callable[[], None]], None]) -> None:
        self._tasks.append([start])
        if len(self._tasks) == 1:
            self._start()

    def _start(self) -> None:
        task = self._tasks[0]

        def ended() -> None:
            if self._tasks and self._tasks[0] is task:
                self._tasks.pop(0)
                if self._tasks:
                    self._start()

        task[0](ended)

    def clear(self) -> None:
        self._tasks.clear()
