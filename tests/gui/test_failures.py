"""A render that fails: one plain sentence, once; the progress cleared, the canvas
marked, export saying the same, the details in the error log."""

import cv2
import pytest
from PySide6.QtWidgets import QMessageBox

from pencilstudio.core import tone
from pencilstudio.gui.panels.presets_panel import THUMB
from pencilstudio.paths import data_dir


def log_path():
    """Where the details go: the error log in the data folder."""
    return data_dir() / "logs" / "pencilstudio.log"


RAW = "OpenCV(5.1.0) arithm_expr.cpp:1214: error: (-215:Assertion failed) broadcastShape"


def break_lightness(monkeypatch, when):
    """Have the lightness curve (run again by the render after every kappa edit)
    raise cv2.error on the lightness ``l`` for which ``when(l)``."""
    curve = tone.lightness_curve

    def broken(l, a, b):
        if when(l):
            raise cv2.error(RAW)
        return curve(l, a, b)

    monkeypatch.setattr(tone, "lightness_curve", broken)


@pytest.fixture
def failing(monkeypatch, window):
    """Every full-resolution render (the view's tiles, an export in bands) fails
    while ``failing["on"]``; the preview and the presets' thumbnails work."""
    state = {"on": True}
    r = window.renderer  # (the preview's stages, in strips too, are as wide as it)

    def full(l):
        return r.shape is not None and l.shape[1] != r.shape[1] and l.shape[1] > THUMB[0]

    break_lightness(monkeypatch, lambda l: state["on"] and full(l))
    return state


def error_boxes(window):
    return [b for b in window.findChildren(QMessageBox, "errorBox") if b.isVisible()]


def full_fails(qtbot, window):
    """Wait until the newest full-size render has failed."""
    return qtbot.waitSignal(
        window.renderer.threads["full"].failed,
        check_params_cb=lambda info: info[1] == window.renderer.generation,
        timeout=20000,
    )


def test_a_failed_full_render_is_one_plain_sentence_shown_once(
    window, failing, qtbot, ui, photo, tmp_path
):
    ui.wait_frames(qtbot, window, lambda: window.open_photo(photo))
    with full_fails(qtbot, window):
        window.canvas.actual_size()  # (the view's tiles at full resolution)
    qtbot.waitUntil(lambda: bool(error_boxes(window)))
    box = window.last_error
    assert box.text().startswith("The full-size drawing could not be made: ")
    assert f"the details are in {log_path()}" in box.text()
    assert "OpenCV" not in box.text() and "error:" not in box.text()
    assert "preview" in box.informativeText()
    # the progress is cleared, the canvas says what it shows
    assert window.status.progress.isHidden()
    assert window.status.stage.text().lower().endswith("full size could not be made")
    assert window.canvas.notice.startswith("Preview only")
    ui.screenshot(window, "render_failed")
    ui.screenshot(box, "render_failed_box")
    # the details are in the log: traceback, versions, the photo's size, the settings
    log = log_path().read_text()
    assert "Traceback" in log and RAW in log
    assert "OpenCV 5" in log or "OpenCV 4" in log
    assert "1200 x 900 px" in log and "kappa=0.15" in log

    # more edits that fail the same way: no more boxes
    for kappa in (0.2, 0.25, 0.3):
        with full_fails(qtbot, window):
            window.tone.kappa.setValue(kappa)
    assert error_boxes(window) == [box]
    qtbot.waitUntil(window.status.progress.isHidden)  # (once the preview is in, too)
    assert log_path().read_text().count("Traceback") == 1  # and once in the log

    # export fails with the same plain sentence, and writes nothing
    target = tmp_path / "drawing.png"
    with qtbot.waitSignal(window.files.failed, timeout=20000) as failed:
        window.files.export_drawing(target)
    title, message = failed.args
    assert message.startswith("The drawing could not be exported: an error inside PencilStudio")
    assert str(log_path()) in message and "OpenCV" not in message
    assert not target.exists()
    box.close()
    window.last_error.close()

    # it works again: the marks go; a new failure is said again
    failing["on"] = False
    ui.wait_frames(qtbot, window, lambda: window.tone.kappa.setValue(0.35))
    assert window.canvas.notice == "" and window.renderer.failures == {}
    failing["on"] = True
    with full_fails(qtbot, window):
        window.tone.kappa.setValue(0.4)
    qtbot.waitUntil(lambda: bool(error_boxes(window)))
    window.last_error.close()


def test_a_new_photo_clears_the_mark_of_a_failed_render(
    window, failing, qtbot, ui, photo, small_photo
):
    ui.wait_frames(qtbot, window, lambda: window.open_photo(photo))
    with full_fails(qtbot, window):
        window.canvas.actual_size()
    qtbot.waitUntil(lambda: window.canvas.notice != "")
    ui.wait_frames(qtbot, window, lambda: window.open_photo(small_photo))
    assert window.canvas.notice == ""


def test_when_the_preview_fails_too_it_is_one_box_and_the_canvas_says_so(
    window, monkeypatch, qtbot, photo
):
    break_lightness(monkeypatch, lambda l: True)
    with qtbot.waitSignal(window.renderer.failed, check_params_cb=lambda c, m, n: c == "preview"):
        window.open_photo(photo)
    window.canvas.actual_size()
    qtbot.waitUntil(lambda: set(window.renderer.failures) == {"preview", "full"}, timeout=20000)
    assert len(error_boxes(window)) == 1
    assert window.canvas.notice.startswith("Not up to date")
    window.last_error.close()
