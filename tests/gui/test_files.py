"""Files: opening a photo decodes it off the GUI thread (the window keeps painting);
the file dialogs leave the window working and remember a folder per kind of file."""

import threading
from pathlib import Path

import numpy as np
from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import QApplication

import pencilstudio.io.images as images
from pencilstudio.errors import PencilError


def held_loader(monkeypatch, result, release: threading.Event):
    """Replace the photo decoder by one that waits for ``release`` on its calling thread."""
    calls = []

    def load(path, **kwargs):
        calls.append(threading.current_thread())
        release.wait(10)  # stands in for decoding a large photo
        if isinstance(result, Exception):
            raise result
        return result

    monkeypatch.setattr(images, "load_photo", load)
    return calls


def test_a_slow_photo_opens_while_the_event_loop_runs(window, small_photo, monkeypatch):
    image = np.full((48, 64, 3), 0.5, np.float32)
    release = threading.Event()
    calls = held_loader(monkeypatch, image, release)
    ticks = []

    def tick():  # the GUI thread serves events while the photo decodes
        ticks.append(1)
        if len(ticks) == 5:
            release.set()

    timer = QTimer(interval=5)
    timer.timeout.connect(tick)
    timer.start()
    try:
        assert window.open_photo(small_photo)
    finally:
        timer.stop()
    assert len(calls) == 1 and calls[0] is not threading.main_thread()
    assert calls[0].name.startswith("pencilstudio-job")  # decoded on a job thread
    assert len(ticks) >= 5 and release.is_set()
    assert window.document.image.shape == (48, 64, 3)


def test_a_failure_on_the_loading_thread_is_reported(opened, small_photo, monkeypatch):
    release = threading.Event()
    release.set()
    held_loader(monkeypatch, PencilError("cannot open astronaut.png: it is damaged"), release)
    before = opened.document.image
    assert not opened.open_photo(small_photo)
    assert "damaged" in opened.last_error.text()
    assert opened.document.image is before
    opened.last_error.close()


def test_each_kind_of_file_starts_in_the_folder_last_used_for_it(
    opened, make_window, settings, qtbot, ui, photo, tmp_path
):
    exports, projects = tmp_path / "drawings", tmp_path / "projects"
    exports.mkdir()
    projects.mkdir()

    def start_of(choose):
        choose()
        return Path(ui.file_dialog(qtbot).directory().absolutePath())

    # nothing used yet: the photo's own folder, with a name from the photo
    assert start_of(opened.files.choose_export) == photo.parent
    assert ui.file_dialog(qtbot).selectedFiles()[0].endswith("coffee-pencil.png")
    with qtbot.waitSignal(opened.files.exported, timeout=20000):
        ui.answer_file(qtbot, exports / "first.png")
    assert start_of(opened.files.choose_save_project) == photo.parent
    with qtbot.waitSignal(opened.files.saved, timeout=20000):
        ui.answer_file(qtbot, projects / "coffee")
    assert (projects / "coffee.pencil").is_file()

    # each kind its own folder from now on, also in the next session
    assert start_of(opened.files.choose_photo) == photo.parent
    ui.answer_file(qtbot, None)
    assert start_of(opened.files.choose_export_layers) == exports
    ui.answer_file(qtbot, None)
    assert start_of(opened.files.choose_save_project) == projects
    assert ui.file_dialog(qtbot).selectedFiles()[0].endswith("coffee.pencil")  # its own name
    ui.answer_file(qtbot, None)
    second = make_window(settings=settings)
    assert start_of(second.files.choose_photo) == photo.parent
    ui.answer_file(qtbot, None)
    second.open_photo(projects / "coffee.pencil")
    assert start_of(second.files.choose_export) == exports
    ui.answer_file(qtbot, None)


def test_a_typed_folder_keeps_the_file_types_in_view(opened, qtbot, ui, tmp_path):
    from PySide6.QtWidgets import QComboBox, QLineEdit

    opened.files.choose_export()
    dialog = ui.file_dialog(qtbot)
    name = dialog.findChild(QLineEdit, "fileNameEdit")
    types = dialog.findChild(QComboBox, "fileTypeCombo")
    dialog.activateWindow()
    qtbot.waitUntil(lambda: QApplication.focusWidget() is name)
    name.clear()
    qtbot.keyClicks(name, str(tmp_path))
    qtbot.keyClick(name, Qt.Key.Key_Return)
    qtbot.waitUntil(lambda: dialog.directory().absolutePath() == str(tmp_path))
    covering = [
        w
        for w in QApplication.topLevelWidgets()
        if w.isVisible() and w is not dialog and w is not opened
    ]
    assert covering == []  # no list of completions left over "Files of type"
    assert types.isVisible() and types.currentText() == "PNG (*.png)"
    dialog.reject()


def test_the_window_goes_on_rendering_behind_a_file_dialog(window, qtbot, ui, photo):
    ui.wait_frames(qtbot, window, lambda: window.open_photo(photo))
    ui.look_at(qtbot, window, 600, 450)  # (at 100 %: tiles at full resolution)
    zoom, box = window.canvas.zoom, window.canvas.view_box()
    shown = []
    window.renderer.frameReady.connect(lambda frame: shown.append(frame.channel))
    window.files.choose_export()  # returns at once: the dialog is window-modal
    dialog = ui.file_dialog(qtbot)
    assert dialog.windowModality() == Qt.WindowModality.WindowModal
    ui.wait_frames(qtbot, window, lambda: window.tone.kappa.setValue(0.3))
    assert "full" in shown  # the tiles were rendered meanwhile
    assert (window.canvas.zoom, window.canvas.view_box()) == (zoom, box)  # at its zoom
    assert window.status.zoom.text() == f"{window.canvas.zoom * 100:.0f}%"
    dialog.reject()


def test_a_name_typed_without_extension_gets_the_chosen_type(opened, qtbot, ui, tmp_path):
    from PySide6.QtWidgets import QComboBox

    opened.files.choose_export()
    types = ui.file_dialog(qtbot).findChild(QComboBox, "fileTypeCombo")
    qtbot.keyClick(types, Qt.Key.Key_Down)  # PNG -> JPEG, as the user picks it
    assert types.currentText() == "JPEG (*.jpg *.jpeg)"
    with qtbot.waitSignal(opened.files.exported, timeout=20000):
        ui.answer_file(qtbot, tmp_path / "plain")
    assert (tmp_path / "plain.jpg").is_file()


def test_a_project_opens_as_tiles_saves_again_byte_for_byte_and_renders_the_same(
    window, qtbot, ui, tmp_path, photo
):
    """A project written by the project format (as the editor before its layers were
    tiles wrote one) opens, renders the drawing its own render gives, bit for bit,
    and saves again to the same bytes."""
    from pencilstudio import engine
    from pencilstudio.core.objects import SceneObject
    from pencilstudio.core.params import Params
    from pencilstudio.gui.worker import to_bgrx
    from pencilstudio.io.project import Project, load_project, save_project

    image = images.load_image(photo)
    h, w = image.shape[:2]
    yy, xx = np.mgrid[:h, :w]
    paint = np.zeros((h, w, 2), np.float32)
    paint[100:400, 150:700] = (0.2, 0.8)
    paint[600:, :300] = (1.0, 1.0)
    near = (xx - 700) ** 2 + (yy - 450) ** 2 < 200**2
    far = (xx - 400) ** 2 + (yy - 400) ** 2 < 250**2
    objects = (
        SceneObject("Far", (40, 150, 240), True, far & ~near),
        SceneObject("Near", (60, 200, 90), True, near),
        SceneObject("Hidden", (170, 90, 230), False, (xx < 100) & (yy < 100)),
    )
    project = Project(photo.read_bytes(), photo.name, Params(kappa=0.2), paint, objects)
    first = tmp_path / "first.pencil"
    save_project(first, project)
    ui.wait_frames(qtbot, window, lambda: window.open_photo(first))
    fresh = engine.render(engine.project_sources(load_project(first)), project.params)
    ui.wait_frames(qtbot, window, window.canvas.actual_size, edit=False)
    assert ui.assert_tiles_are_the_drawing(window, to_bgrx(fresh["drawing"])) > 0
    np.testing.assert_array_equal(window.document.paint.array(), paint)
    again = tmp_path / "again.pencil"
    with qtbot.waitSignal(window.files.saved, timeout=20000):
        window.files.write_project(again)
    first_bytes = first.read_bytes()  # (with the photo's thumbnail: no drawing given)
    save_project(first, project, drawing=fresh["drawing"])  # as the editor saves it
    assert again.read_bytes() == first.read_bytes() != first_bytes


def test_an_8_bit_photo_is_kept_as_decoded_and_shows_its_floats(window, qtbot, photo):
    """A plain 8-bit file stays in its bytes (a third of the floats' memory: 1.2 GB
    -> 300 MB at 100 MP); the before view is the floats shrunk, as it always was."""
    import cv2

    from pencilstudio.gui.worker import to_bgrx

    with qtbot.waitSignal(window.renderer.beforeReady, timeout=20000) as before:
        assert window.open_photo(photo)
    image = window.document.image
    floats = images.load_image(photo)
    assert image.dtype == np.uint8
    assert np.array_equal(image.astype(np.float32) / np.float32(255), floats)
    h, w = before.args[0].shape[:2]  # (the preview's size then)
    expected = to_bgrx(cv2.resize(floats, (w, h), interpolation=cv2.INTER_AREA))
    assert np.array_equal(before.args[0], expected)
