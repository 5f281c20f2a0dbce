"""Not losing work: the unsaved-changes question, autosave, restoring after a crash."""

import shutil
import subprocess
import sys

import numpy as np
import pytest
from PySide6.QtCore import QPointF
from PySide6.QtWidgets import QMessageBox

from pencilstudio.io.project import load_project

FAST = 50  # ms between autosaves in these tests
Button = QMessageBox.StandardButton


@pytest.fixture
def edited(make_window, qtbot, ui, small_photo):
    """``edited(**options)``: a window on ``small_photo`` with kappa 0.3 and a stroke."""

    def make(**options):
        window = make_window(**options)
        ui.wait_frames(qtbot, window, lambda: window.open_photo(small_photo))
        window.tone.kappa.setValue(0.3)
        window.brush.update(size=40, hardness=1.0)
        window.set_tool("min")
        points = [window.canvas.to_widget(QPointF(*p)) for p in ((60, 60), (180, 120))]
        ui.wait_frames(qtbot, window, lambda: ui.drag(window.canvas, points))
        assert window.undo.count() == 2
        return window

    return make


def autosaves(folder):
    return sorted(folder.glob("*.pencil")) if folder.is_dir() else []


def wait_autosaved(qtbot, window):
    qtbot.waitUntil(lambda: window.autosave.up_to_date, timeout=10000)
    return window.autosave.path


def answer(qtbot, box, button) -> None:
    qtbot.waitUntil(box.isVisible)
    box.button(button).click()


def test_autosave_writes_a_loadable_project_after_an_edit_not_when_clean(
    make_window, edited, qtbot, ui, small_photo, tmp_path
):
    folder = tmp_path / "autosave"
    clean = make_window(autosave_ms=FAST)
    ui.wait_frames(qtbot, clean, lambda: clean.open_photo(small_photo))
    ticks = []
    clean.autosave.ticked.connect(lambda: ticks.append(1))
    qtbot.waitUntil(lambda: len(ticks) >= 3)
    assert autosaves(folder) == []

    window = edited(autosave_ms=FAST)
    project = load_project(wait_autosaved(qtbot, window))
    assert project.params == window.document.params and project.params.kappa == 0.3
    np.testing.assert_array_equal(project.rho_paint, window.document.paint)
    assert project.photo == small_photo.read_bytes()
    # an autosave is not a save: the title keeps the unsaved mark
    assert not window.undo.isClean()
    assert window.windowTitle().startswith("astronaut.png •")
    assert autosaves(folder) == [window.autosave.path]


def test_an_autosave_waits_for_the_running_one(edited, qtbot, monkeypatch):
    """A tick while an autosave is being written starts no second one: the next
    tick writes the edits made meanwhile."""
    import threading

    from pencilstudio.io import project

    window = edited()  # the timer is a minute: the test ticks it
    autosave = window.autosave
    written, writes = [], []
    autosave.saved.connect(written.append)
    entered, gate, save = threading.Event(), threading.Event(), project.save_project

    def held(*args, **kwargs):
        writes.append(1)
        entered.set()
        assert gate.wait(20)
        return save(*args, **kwargs)

    monkeypatch.setattr(project, "save_project", held)
    autosave.tick()
    assert entered.wait(20) and autosave.busy  # the first is being written
    window.tone.kappa.setValue(0.35)
    autosave.tick()  # (it would start its own job now, or never)
    gate.set()
    qtbot.waitUntil(lambda: not window.jobs.busy and not autosave.busy, timeout=10000)
    assert len(writes) == 1 and len(written) == 1
    assert load_project(written[0]).params.kappa == 0.3
    autosave.tick()
    qtbot.waitUntil(lambda: len(written) == 2, timeout=10000)
    assert load_project(written[1]).params.kappa == 0.35


def test_after_a_crash_the_autosave_is_offered_and_restored(
    edited, make_window, qtbot, ui, tmp_path
):
    folder = tmp_path / "autosave"
    first = edited(autosave_ms=FAST)
    wait_autosaved(qtbot, first)
    # a session killed after its autosave leaves the file behind, without a live lock
    crashed = folder / "crashed.pencil"
    shutil.copy(first.autosave.path, crashed)

    second = make_window(autosave_ms=FAST)
    qtbot.waitUntil(lambda: second.autosave.offer is not None and second.autosave.offer.isVisible())
    offer = second.autosave.offer
    assert "astronaut.png" in offer.text()
    ui.screenshot(offer, "autosave_restore_offer")
    assert second.pages.currentWidget() is second.welcome  # it waits for the answer
    restore = next(b for b in offer.buttons() if b.text() == "Restore")
    ui.wait_frames(qtbot, second, restore.click)
    doc = second.document
    assert doc.params == first.document.params
    np.testing.assert_array_equal(doc.paint, first.document.paint)
    assert not second.undo.isClean() and doc.project_path is None
    assert second.windowTitle().startswith("astronaut.png •")
    # the running first session's autosave was not offered, and is left alone
    assert first.autosave.path.exists()

    # Save asks for a path and does not overwrite the autosave; the autosave goes
    target = tmp_path / "restored.pencil"
    with qtbot.waitSignal(second.files.saved, timeout=10000):
        second.save_project_action.trigger()
        ui.answer_file(qtbot, target)
    assert load_project(target).params == first.document.params
    assert second.undo.isClean() and second.windowTitle().startswith("restored.pencil —")
    assert not crashed.exists() and not crashed.with_suffix(".lock").exists()


def test_an_autosave_of_a_killed_process_is_offered_and_discard_deletes_it(
    edited, make_window, qtbot, tmp_path
):
    folder = tmp_path / "autosave"
    first = edited(autosave_ms=FAST)
    wait_autosaved(qtbot, first)
    crashed = folder / "crashed.pencil"
    shutil.copy(first.autosave.path, crashed)
    # its lock is held by a process that then dies without unlocking
    kill = "from PySide6.QtCore import QLockFile; import os, sys; "
    kill += "lock = QLockFile(sys.argv[1]); assert lock.tryLock(0); os._exit(0)"
    subprocess.run([sys.executable, "-c", kill, str(folder / "crashed.lock")], check=True)
    assert (folder / "crashed.lock").exists()
    second = make_window()
    qtbot.waitUntil(lambda: second.autosave.offer is not None)
    answer(qtbot, second.autosave.offer, Button.Discard)
    assert not crashed.exists() and not (folder / "crashed.lock").exists()
    assert second.document.image is None and second.autosave.offer is None
    assert autosaves(folder) == [first.autosave.path]


def test_a_clean_close_removes_the_autosave(edited, qtbot, tmp_path):
    window = edited(autosave_ms=FAST)
    wait_autosaved(qtbot, window)
    path = window.autosave.path
    lock = path.with_suffix(".lock")
    assert path.exists() and lock.exists()
    with qtbot.waitSignal(window.files.saved, timeout=10000):
        window.files.write_project(tmp_path / "saved.pencil")
    assert not path.exists() and not lock.exists()  # saved: nothing to restore
    assert window.close()
    assert autosaves(tmp_path / "autosave") == []


def test_the_lock_is_taken_off_the_gui_thread(edited, qtbot, monkeypatch):
    # (taking it writes the lock file and syncs it to disk: a stall on a slow disk)
    import threading

    from PySide6.QtCore import QLockFile

    threads = []
    try_lock = QLockFile.tryLock

    def noted(lock, *args):
        threads.append(threading.current_thread())
        return try_lock(lock, *args)

    monkeypatch.setattr(QLockFile, "tryLock", noted)
    window = edited(autosave_ms=FAST)
    path = wait_autosaved(qtbot, window)
    assert path.with_suffix(".lock").exists()
    assert threads and threading.main_thread() not in threads


def test_an_autosave_writes_the_document_as_it_was_at_the_tick_while_edits_go_on(
    edited, qtbot, ui, monkeypatch
):
    """Right after an undo of Invert put the layer before back, an autosave takes its
    snapshot at once (tile tables, no copy) and writes that state, whatever is
    painted while its job writes."""
    import threading

    from pencilstudio.io import project

    window = edited(autosave_ms=10**8)  # (ticked by hand)
    doc = window.document
    window.invert_rho()
    qtbot.waitUntil(lambda: window.undo.index() == 3, timeout=20000)
    window.undo.undo()  # the stroke's layer, put back whole
    at_tick = doc.paint.array()
    painted, save = threading.Event(), project.save_project

    def held(*args, **kwargs):  # (the job reads the snapshot once the edits are made)
        assert painted.wait(20)
        return save(*args, **kwargs)

    monkeypatch.setattr(project, "save_project", held)
    window.autosave.tick()
    assert window.autosave.busy
    window.brush.update(size=80, mode="max")
    window.set_tool("max")
    canvas = window.canvas
    ui.drag(canvas, [canvas.to_widget(QPointF(x, 120)) for x in (40, 120, 200)])
    qtbot.waitUntil(lambda: window.undo.index() == 3)
    assert not np.array_equal(doc.paint.array(), at_tick)  # painted meanwhile...
    window.undo.undo()
    window.undo.undo()  # ... and undone past the state written
    assert not doc.paint.array().any()
    painted.set()
    qtbot.waitUntil(lambda: not window.autosave.busy, timeout=10000)
    np.testing.assert_array_equal(load_project(window.autosave.path).rho_paint, at_tick)


def test_close_with_unsaved_changes_and_cancel_keeps_everything(edited, qtbot, ui):
    window = edited(autosave_ms=FAST)
    wait_autosaved(qtbot, window)
    doc = window.document
    image, params, paint = doc.image, doc.params, doc.paint.copy()
    assert not window.close()
    box = window.files.prompt
    qtbot.waitUntil(box.isVisible)
    # Save writes a project, not the photo: the question says so
    assert box.text() == "Save the changes to a new project before closing?"
    assert "The photo astronaut.png is not changed" in box.informativeText()
    ui.screenshot(box, "autosave_close_prompt")
    answer(qtbot, box, Button.Cancel)
    assert window.isVisible() and window.files.prompt is None
    assert doc.image is image and doc.params == params
    np.testing.assert_array_equal(doc.paint, paint)
    assert window.undo.count() == 2 and window.windowTitle().startswith("astronaut.png •")
    assert all(t.isRunning() for t in window.renderer.threads.values())
    assert window.autosave.path.exists()


def test_close_with_unsaved_changes_and_discard_closes(edited, qtbot, tmp_path):
    window = edited(autosave_ms=FAST)
    wait_autosaved(qtbot, window)
    assert not window.close()
    answer(qtbot, window.files.prompt, Button.Discard)
    assert not window.isVisible()
    assert not any(t.isRunning() for t in window.renderer.threads.values())
    assert autosaves(tmp_path / "autosave") == []


def test_close_with_unsaved_changes_and_save_writes_the_project(edited, qtbot, ui, tmp_path):
    window = edited(autosave_ms=FAST)
    assert not window.close()
    answer(qtbot, window.files.prompt, Button.Save)
    ui.answer_file(qtbot, None)  # first the user cancels the file dialog
    assert window.isVisible() and not window.undo.isClean()  # nothing saved, still open

    assert not window.close()
    answer(qtbot, window.files.prompt, Button.Save)
    ui.answer_file(qtbot, tmp_path / "closing")  # the suffix is added
    qtbot.waitUntil(lambda: not window.isVisible(), timeout=10000)
    project = load_project(tmp_path / "closing.pencil")
    assert project.params.kappa == 0.3
    np.testing.assert_array_equal(project.rho_paint, window.document.paint)
    assert autosaves(tmp_path / "autosave") == []


def test_the_close_prompt_names_the_project_it_saves(edited, qtbot, tmp_path):
    window = edited(autosave_ms=FAST)
    with qtbot.waitSignal(window.files.saved, timeout=10000):
        window.files.write_project(tmp_path / "holiday.pencil")
    window.tone.kappa.setValue(0.2)
    assert not window.close()
    box = window.files.prompt
    assert box.text() == "Save the changes to the project holiday.pencil before closing?"
    answer(qtbot, box, Button.Save)  # saved where it came from, without a dialog
    qtbot.waitUntil(lambda: not window.isVisible(), timeout=10000)
    assert load_project(tmp_path / "holiday.pencil").params.kappa == 0.2


def test_opening_another_file_over_unsaved_changes_asks(edited, qtbot, ui, photo):
    window = edited()
    image = window.document.image
    assert not window.open_photo(photo)
    box = window.files.prompt
    assert "opening another file" in box.text()
    answer(qtbot, box, Button.Cancel)
    assert window.document.image is image and window.document.params.kappa == 0.3

    assert not window.open_photo(photo)
    ui.wait_frames(qtbot, window, lambda: answer(qtbot, window.files.prompt, Button.Discard))
    assert window.document.path == photo and window.undo.isClean()
    assert window.windowTitle().startswith("coffee.png —")


def test_a_failing_autosave_says_so_in_the_status_bar_and_loses_nothing(edited, qtbot, tmp_path):
    blocked = tmp_path / "blocked"
    blocked.write_text("a file where the folder should be")  # (root writes read-only folders)
    window = edited(autosave_dir=blocked, autosave_ms=FAST)
    failures = []
    window.autosave.failed.connect(failures.append)
    qtbot.waitUntil(lambda: len(failures) >= 2, timeout=10000)  # it tries again
    assert "blocked" in failures[0]
    message = window.status.currentMessage()
    assert message.startswith("Autosave failed: ") and "blocked" in message
    assert "\n" not in message
    assert window.last_error is None  # no dialog, every minute
    assert window.document.params.kappa == 0.3 and window.undo.count() == 2
    assert window.windowTitle().startswith("astronaut.png •")
    assert blocked.read_text() == "a file where the folder should be"
    assert not window.close()  # the changes are still asked about
    answer(qtbot, window.files.prompt, Button.Cancel)
    assert window.isVisible()


def test_the_autosave_of_a_running_editor_is_not_offered(edited, make_window, qtbot):
    first = edited(autosave_ms=FAST)
    wait_autosaved(qtbot, first)
    second = make_window(autosave_ms=FAST)
    ticks = []
    second.autosave.ticked.connect(lambda: ticks.append(1))
    qtbot.waitUntil(lambda: len(ticks) >= 2)  # the offer would come before the first tick
    assert second.autosave.offer is None
    assert first.autosave.up_to_date


def crash(window, folder, name="crashed"):
    """What a session killed after its autosave leaves: its autosave and the note
    of its project, without a live lock."""
    autosave = window.autosave.path
    shutil.copy(autosave, folder / f"{name}.pencil")
    shutil.copy(autosave.with_suffix(".json"), folder / f"{name}.json")


def restore(qtbot, ui, window):
    qtbot.waitUntil(lambda: window.autosave.offer is not None and window.autosave.offer.isVisible())
    offer = window.autosave.offer
    text = offer.text()
    button = next(b for b in offer.buttons() if b.text() == "Restore")
    ui.wait_frames(qtbot, window, button.click)
    return text


def test_restoring_after_a_crash_keeps_the_project_it_was_of(
    edited, make_window, qtbot, ui, tmp_path
):
    folder = tmp_path / "autosave"
    first = edited(autosave_ms=FAST)
    project = tmp_path / "holiday.pencil"
    with qtbot.waitSignal(first.files.saved, timeout=10000):
        first.files.write_project(project)
    first.tone.kappa.setValue(0.2)
    qtbot.waitUntil(lambda: first.autosave.up_to_date, timeout=10000)
    crash(first, folder)

    second = make_window(autosave_ms=FAST)
    offer = restore(qtbot, ui, second)
    assert "Restore the unsaved work on holiday.pencil?" in offer
    assert second.document.project_path == project
    assert second.document.params.kappa == 0.2 and not second.undo.isClean()
    assert second.windowTitle().startswith("holiday.pencil •")
    assert not second.close()  # the close prompt names it
    box = second.files.prompt
    assert box.text() == "Save the changes to the project holiday.pencil before closing?"
    answer(qtbot, box, Button.Cancel)
    # Save writes to it, without asking where
    with qtbot.waitSignal(second.files.saved, timeout=10000) as saved:
        second.save_project_action.trigger()
    assert saved.args == [str(project)] and load_project(project).params.kappa == 0.2
    assert not (folder / "crashed.pencil").exists() and not (folder / "crashed.json").exists()


def test_an_autosave_of_a_new_photo_restores_without_a_project(
    edited, make_window, qtbot, ui, tmp_path
):
    first = edited(autosave_ms=FAST)
    wait_autosaved(qtbot, first)
    crash(first, tmp_path / "autosave")
    second = make_window(autosave_ms=FAST)
    assert "on astronaut.png?" in restore(qtbot, ui, second)
    assert second.document.project_path is None


def test_the_first_autosave_comes_soon_after_the_first_edit(edited, qtbot):
    window = edited()  # the interval: a minute, the default preference
    assert window.autosave.timer.interval() == 60_000
    with qtbot.waitSignal(window.autosave.saved, timeout=15000):
        pass  # (edited already: the pause is a few seconds)
    assert window.autosave.up_to_date
    # after a save, the next edit is autosaved soon again
    window.undo.setClean()
    assert not window.autosave.path.exists()
    window.tone.kappa.setValue(0.35)
    with qtbot.waitSignal(window.autosave.saved, timeout=15000):
        pass


def test_the_autosave_interval_is_a_preference(make_window, settings, qtbot):
    settings.setValue("autosave/minutes", 5)
    window = make_window()
    assert window.autosave.timer.interval() == 5 * 60_000
    window.show_preferences()
    dialog = window.preferences
    qtbot.waitUntil(dialog.isVisible)
    dialog.minutes.setValue(7)
    dialog.accept()
    assert window.autosave.timer.interval() == 7 * 60_000
    assert window.store.get("autosave/minutes", 1) == 7
    settings.setValue("autosave/minutes", "often")  # a bad stored value: the default
    assert make_window().autosave.timer.interval() == 60_000


def test_an_autosave_out_of_memory_right_after_an_undo_of_invert_never_asks(
    edited, qtbot, monkeypatch, data_dir
):
    """Right after an undo of Invert put every tile of the layer back, an autosave
    that fails (out of memory while it writes) says so in the status bar and the
    log, never in a box, and the next one writes."""
    from pencilstudio.io import project

    window = edited(autosave_ms=10**8)  # (ticked by hand)
    window.invert_rho()
    qtbot.waitUntil(lambda: window.undo.index() == 3, timeout=20000)
    window.undo.undo()
    real = project.save_project

    def fails(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(project, "save_project", fails)
    with qtbot.waitSignal(window.autosave.failed, timeout=10000):
        window.autosave.tick()
    assert window.last_error is None  # no box
    assert window.status.warning.isVisible() and "Autosave failed" in window.status.warning.text()
    assert "not enough memory" in window.status.warning.toolTip()
    assert "autosave to" in (data_dir / "logs" / "pencilstudio.log").read_text()
    monkeypatch.setattr(project, "save_project", real)
    window.autosave.tick()
    wait_autosaved(qtbot, window)
    assert window.status.warning.isHidden()  # until the next good autosave


def test_autosaves_go_to_the_data_folder(make_window, data_dir):
    window = make_window(autosave_dir=None)
    assert window.autosave.folder == data_dir / "autosave"


def test_the_settings_go_to_the_data_folder_when_it_is_given(data_dir):
    from pencilstudio.gui.settings import default_settings

    assert default_settings().fileName() == str(data_dir / "settings.ini")


def _held_renders(window, monkeypatch):
    """Hold the preview worker at its next render until the returned event is set;
    the event it sets once a render is held comes second."""
    import threading

    thread = window.renderer.threads["preview"]
    render, gate, entered = thread._render, threading.Event(), threading.Event()

    def held(*args):
        entered.set()
        assert gate.wait(30)
        return render(*args)

    monkeypatch.setattr(thread, "_render", held)
    return gate, entered


def test_an_autosave_the_timer_makes_due_waits_for_the_render_in_flight(edited, qtbot, monkeypatch):
    """An autosave that falls due while an edit renders waits until the render has
    settled (the cores go to the drawing first), then writes the edit."""
    window = edited(autosave_ms=FAST)
    wait_autosaved(qtbot, window)
    gate, entered = _held_renders(window, monkeypatch)
    saved, ticks = [], []
    window.autosave.saved.connect(saved.append)
    window.autosave.ticked.connect(lambda: ticks.append(1))
    try:
        window.tone.kappa.setValue(0.35)
        qtbot.waitUntil(entered.is_set)  # (the edit's preview, held)
        qtbot.waitUntil(lambda: len(ticks) >= 3)  # (due, and due again)
        assert saved == [] and not window.autosave.busy
    finally:
        gate.set()
    qtbot.waitUntil(lambda: bool(saved), timeout=10000)
    assert not window.renderer.rendering
    assert load_project(saved[0]).params.kappa == 0.35


def test_an_autosave_waits_for_the_renders_no_longer_than_its_limit(edited, qtbot, monkeypatch):
    """Renders that go on and on (a long drag) do not keep the edits from being
    autosaved: past its wait, the autosave is written while they run."""
    window = edited(autosave_ms=FAST)
    wait_autosaved(qtbot, window)
    window.autosave.late.setInterval(300)  # (AUTOSAVE_WAIT_MS)
    gate, entered = _held_renders(window, monkeypatch)
    saved = []
    window.autosave.saved.connect(saved.append)
    try:
        window.tone.kappa.setValue(0.35)
        qtbot.waitUntil(entered.is_set)
        qtbot.waitUntil(lambda: bool(saved), timeout=10000)
        assert window.renderer.rendering
        assert load_project(saved[0]).params.kappa == 0.35
    finally:
        gate.set()
