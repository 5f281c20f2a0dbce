"""The one job mechanism: work on a pool thread, its outcome on the GUI thread, once."""

import sys
import threading
import time

import pytest
from PySide6.QtCore import QTimer
from PySide6.QtWidgets import QApplication

from pencilstudio.errors import PencilError
from pencilstudio.gui.jobs import InTurn, Jobs


@pytest.fixture
def jobs(qapp):
    made = Jobs()
    yield made
    made.shutdown()


def test_work_runs_on_a_job_thread_and_its_result_comes_back_on_the_gui_thread(jobs, qtbot):
    seen = []
    jobs.run(
        lambda: threading.current_thread().name,
        lambda name: seen.append((name, threading.current_thread() is threading.main_thread())),
    )
    assert jobs.busy
    qtbot.waitUntil(lambda: bool(seen))
    name, on_gui_thread = seen[0]
    assert name.startswith("pencilstudio-job") and on_gui_thread
    assert not jobs.busy


def test_handing_work_over_waits_for_no_lock_the_thread_pools_share(jobs, qtbot):
    """A render thread submitting to the core's strip pools holds a lock that every
    ThreadPoolExecutor of the process shares (it may be niced and off its core
    meanwhile): a job asked on the GUI thread is handed over and runs all the same."""
    from concurrent.futures import thread

    held, release, locked, seen = threading.Event(), threading.Event(), [], []

    def hold():
        with thread._global_shutdown_lock:
            held.set()
            release.wait(10)

    holder = threading.Thread(target=hold)
    holder.start()
    try:
        assert held.wait(10)
        jobs.run(lambda: locked.append(thread._global_shutdown_lock.locked()), seen.append)
        assert thread._global_shutdown_lock.locked()  # (handed over while it is held)
        qtbot.waitUntil(lambda: bool(seen), timeout=20000)
        assert locked == [True]  # (and run)
    finally:
        release.set()
        holder.join()


def test_a_delivered_result_is_not_kept_by_its_job(jobs, qtbot):
    # (a cut-out's full-size mask, 46 MB at 48 MP, went on living in its job)
    import weakref

    import numpy as np

    seen = []
    job = jobs.run(lambda: np.zeros((64, 64), bool), lambda mask: seen.append(weakref.ref(mask)))
    qtbot.waitUntil(lambda: bool(seen))
    assert job.future.done() and seen[0]() is None


def test_a_failure_is_one_line_and_a_bug_goes_to_the_log(jobs, qtbot, caplog, data_dir):
    mine, unhandled = [], []
    jobs.failed.connect(unhandled.append)

    def refused():
        raise PencilError("cannot write x.png: permission denied")

    jobs.run(refused, failed=mine.append)
    jobs.run(lambda: 1 / 0)
    qtbot.waitUntil(lambda: bool(mine and unhandled))
    assert mine == ["cannot write x.png: permission denied"]
    log = data_dir / "logs" / "pencilstudio.log"
    assert unhandled == [f"an error inside PencilStudio (the details are in {log})"]
    assert "ZeroDivisionError: division by zero" in log.read_text()
    logged = [r for r in caplog.records if r.exc_info]
    assert len(logged) == 1 and logged[0].exc_info[0] is ZeroDivisionError  # the bug only


def test_the_outcome_of_a_job_for_another_photo_is_dropped(qapp, qtbot):
    epoch = [1]
    jobs = Jobs(epoch=lambda: epoch[0])
    release = threading.Event()
    seen = []
    try:
        jobs.run(lambda: release.wait(10) and "for the old photo", seen.append)
        jobs.run(lambda: release.wait(10) and "unbound", seen.append, bound=False)
        epoch[0] = 2  # another photo is opened meanwhile
        release.set()
        qtbot.waitUntil(lambda: not jobs.busy)
        assert seen == ["unbound"]
    finally:
        jobs.shutdown()


def test_wait_hands_the_outcome_over_now_and_only_once(jobs):
    seen = []
    job = jobs.run(lambda: 42, seen.append)
    jobs.wait(job)
    assert seen == [42]
    QApplication.processEvents()  # the queued delivery comes too late
    assert seen == [42]


def test_result_keeps_the_event_loop_running_and_raises_what_the_work_raised(jobs):
    release = threading.Event()
    ticks = []

    def tick():
        ticks.append(1)
        if len(ticks) == 3:
            release.set()

    timer = QTimer(interval=5)
    timer.timeout.connect(tick)
    timer.start()
    try:
        assert jobs.result(lambda: release.wait(10) and "decoded") == "decoded"
    finally:
        timer.stop()
    assert len(ticks) >= 3

    def damaged():
        raise PencilError("cannot open a.png: it is damaged")

    with pytest.raises(PencilError, match="damaged"):
        jobs.result(damaged)


def test_shutdown_waits_for_running_work_and_delivers_nothing(jobs):
    started = threading.Event()
    finished, seen = [], []

    def work():  # it ends only once the shutdown has begun (no outcome is to come)
        started.set()
        while jobs.busy:
            time.sleep(0.001)
        finished.append(1)

    jobs.run(work, seen.append)
    assert started.wait(10)
    jobs.shutdown()
    assert finished == [1]  # it ran to its end
    QApplication.processEvents()
    assert seen == [] and not jobs.busy


def _nice() -> int:
    import os

    return os.getpriority(os.PRIO_PROCESS, threading.get_native_id())


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="a nice value per thread")
def test_jobs_run_below_the_gui_threads_priority(jobs, qtbot):
    from pencilstudio.gui.jobs import BACKGROUND_NICE

    gui = _nice()
    if gui + BACKGROUND_NICE > 19:
        pytest.skip("the test runs at the lowest priority already")
    seen = []
    jobs.run(_nice, seen.append)
    qtbot.waitUntil(lambda: bool(seen))
    assert seen == [gui + BACKGROUND_NICE]
    assert _nice() == gui  # (the GUI thread's own is left alone)


def test_in_turn_starts_each_task_once_the_one_before_ended_and_clear_drops_them():
    turns, started, ends = InTurn(), [], {}

    def task(name):
        def start(ended):
            started.append(name)
            ends[name] = ended

        return start

    for name in "abc":
        turns.add(task(name))
    assert started == ["a"] and len(turns) == 3
    ends["a"]()
    ends["a"]()  # (twice: the next is not ended with it)
    assert started == ["a", "b"] and len(turns) == 2
    turns.clear()
    ends["b"]()  # late, after a clear: "c" never starts
    assert started == ["a", "b"] and not turns
    turns.add(task("d"))  # a new task after a clear starts at once
    assert started == ["a", "b", "d"]
