import numpy as np
from PySide6.QtCore import QEvent, QObject

from pencilstudio.gui.status import StatusBar
from pencilstudio.gui.worker import Frame


class Seen(QObject):
    """An event filter that lists the objects it sees an event of ``kind`` on."""

    def __init__(self, kind, *widgets):
        super().__init__()
        self.kind, self.objects = kind, []
        for widget in widgets:
            widget.installEventFilter(self)

    def eventFilter(self, obj, event):
        if event.type() == self.kind:
            self.objects.append(obj)
        return False


def _frame(channel="preview"):
    image = np.zeros((2, 2, 4), np.uint8)
    return Frame(channel, 1, "drawing", image, image, {}, seconds=0.25)


def test_an_export_keeps_its_bar_while_a_preview_renders_and_lands(qtbot):
    status = StatusBar()
    qtbot.addWidget(status)
    status.show()
    status.show_work("Exporting drawing.psd: layers", 2, 6)
    status.show_progress("preview", "tone", 3, 4)  # a preview render meanwhile
    assert status.progress.isVisible()
    assert (status.progress.value(), status.progress.maximum()) == (2, 6)
    status.show_progress("preview", "drawing", 4, 4)
    status.show_frame(_frame())
    assert status.progress.isVisible()
    assert status.stage.text() == "Exporting drawing.psd: layers (2/6)"
    assert "preview 250 ms" in status.timing.text()  # its time is still shown
    status.show_work("Exporting drawing.psd", 1, 1)
    assert not status.progress.isVisible() and status.stage.text() == ""
    status.show_progress("preview", "tone", 1, 4)  # a render after it has the bar again
    assert status.progress.isVisible() and status.stage.text() == "Preview: tone (1/4)"
    status.show_frame(_frame())
    assert not status.progress.isVisible() and status.stage.text() == "Preview ready"


def test_progress_paints_nothing_before_the_event_loop_gets_to_it(qtbot):
    """A stage's progress leaves the window's painting to the loop: the bar's own
    repaint painted every pending update of the window then, the canvas's with it,
    for each stage and tile of every render."""
    from PySide6.QtWidgets import QMainWindow, QWidget

    window = QMainWindow()
    qtbot.addWidget(window)
    status, picture = StatusBar(), QWidget()
    window.setStatusBar(status)
    window.setCentralWidget(picture)
    window.resize(640, 400)
    window.show()
    qtbot.waitExposed(window)
    paints = Seen(QEvent.Type.Paint, picture, status.progress)
    painted = paints.objects
    for done in range(1, 6):
        picture.update()  # (a tile landed)
        status.show_progress("full", "tiles", done, 10)
        assert painted == []
        qtbot.waitUntil(lambda: picture in painted and status.progress in painted)
        painted.clear()
    assert status.progress.value() == 5 and status.progress.isVisible()


def test_the_bar_stays_up_while_a_view_s_tiles_land(qtbot):
    """A tile's progress comes after it: the bar is not hidden and shown again for
    each tile (each laid the status bar out twice), and goes with the last."""
    status = StatusBar()
    qtbot.addWidget(status)
    status.show()
    hides = Seen(QEvent.Type.Hide, status.progress)
    image = np.zeros((2, 2, 4), np.uint8)
    for k in range(1, 4):
        status.show_frame(Frame("full", 1, "drawing", image, image, {}, key=(0, 0, k)))
        status.show_progress("full", "tiles", k, 3)
        assert status.progress.isVisible() == (k < 3)
    assert "full size" in status.timing.text()
    assert len(hides.objects) == 1  # (the last tile's)
