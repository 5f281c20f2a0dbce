import os

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import time  # noqa: E402
from pathlib import Path  # noqa: E402

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pytest  # noqa: E402
from PySide6.QtCore import QEvent, QPoint, QPointF, QSettings, QStandardPaths, Qt  # noqa: E402
from PySide6.QtGui import QMouseEvent, QWheelEvent  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402
from skimage import data  # noqa: E402

QStandardPaths.setTestModeEnabled(True)  # never the user's folders, even by mistake

#: Screenshots go here when the variable is set (e.g. /work/out); never by default.
SHOTS = os.environ.get("PENCILSTUDIO_SCREENSHOTS")


def _write_photo(path: Path, image: np.ndarray, size: tuple[int, int]) -> Path:
    image = cv2.resize(image, size, interpolation=cv2.INTER_AREA)
    cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return path


@pytest.fixture(scope="session")
def photo_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("photos")


@pytest.fixture(scope="session")
def photo(photo_dir) -> Path:
    """A 1200 x 900 photo: larger than the test window's preview."""
    return _write_photo(photo_dir / "coffee.png", data.coffee(), (1200, 900))


@pytest.fixture(scope="session")
def noisy_photo(photo_dir) -> Path:
    """A dim phone shot: the coffee photo with grain of sigma 0.05 (13 levels)."""
    grain = np.random.default_rng(0).normal(0, 13, data.coffee().shape)
    image = np.clip(data.coffee() + grain, 0, 255).astype(np.uint8)
    path = photo_dir / "noisy.png"
    cv2.imwrite(str(path), cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return path


@pytest.fixture(scope="session")
def small_photo(photo_dir) -> Path:
    return _write_photo(photo_dir / "astronaut.png", data.astronaut(), (240, 240))


#: The ellipse photo's size, and its ellipse (centre x, y and semi-axes).
ELLIPSE_SIZE, ELLIPSE = (320, 240), (170, 115, 80, 60)


@pytest.fixture(scope="session")
def ellipse_photo(photo_dir) -> Path:
    """A red ellipse (:data:`ELLIPSE`) on noisy green: something for GrabCut to cut out,
    small enough that the preview is the full-size render."""
    truth = ellipse_truth()
    rng = np.random.default_rng(3)
    image = np.empty((*truth.shape, 3), np.float32)
    image[:] = (0.35, 0.55, 0.3)
    image[truth] = (0.85, 0.3, 0.25)
    image += rng.normal(0, 0.05, image.shape).astype(np.float32)
    path = photo_dir / "ellipse.png"
    u8 = (np.clip(image, 0, 1) * 255 + 0.5).astype(np.uint8)
    cv2.imwrite(str(path), cv2.cvtColor(u8, cv2.COLOR_RGB2BGR))
    return path


def ellipse_truth() -> np.ndarray:
    (w, h), (cx, cy, ax, ay) = ELLIPSE_SIZE, ELLIPSE
    yy, xx = np.mgrid[:h, :w]
    return ((xx - cx) / ax) ** 2 + ((yy - cy) / ay) ** 2 <= 1


@pytest.fixture
def settings(tmp_path) -> QSettings:
    """Settings in a temporary file: tests never touch the user's."""
    return QSettings(str(tmp_path / "settings.ini"), QSettings.Format.IniFormat)


@pytest.fixture
def make_window(qtbot, settings, tmp_path):
    """``make(size, settings, **options)``: a shown window; options go to MainWindow
    (the autosave folder is ``tmp_path / "autosave"`` unless given)."""
    from pencilstudio.gui.main_window import MainWindow

    made = []

    def make(size=(1000, 700), settings=settings, **options):
        options.setdefault("autosave_dir", tmp_path / "autosave")
        window = MainWindow(settings, **options)
        qtbot.addWidget(window)
        window.resize(*size)
        window.show()
        qtbot.waitExposed(window)
        made.append(window)
        return window

    yield make
    for window in made:
        window.undo.setClean()  # a test's unsaved edits: close without asking
        window.close()
        for thread in window.renderer.threads.values():
            assert not thread.isRunning()


@pytest.fixture
def window(make_window):
    return make_window()


@pytest.fixture
def opened(window, qtbot, photo):
    """A window on ``photo`` with its first preview and full render shown."""
    wait_frames(qtbot, window, lambda: window.open_photo(photo))
    return window


def wait_frames(qtbot, window, action, channels=("preview", "full"), timeout=20000):
    """Do ``action`` and wait until each channel shows a frame of the newest generation."""
    shown = {}

    def on_frame(frame):
        shown[frame.channel] = frame

    window.renderer.frameReady.connect(on_frame)
    try:
        action()
        if window.renderer.preview_is_full:
            channels = ("preview",)

        def done():
            return all(
                c in shown and shown[c].generation == window.renderer.generation for c in channels
            )

        qtbot.waitUntil(done, timeout=timeout)
    finally:
        window.renderer.frameReady.disconnect(on_frame)
    return shown


def screenshot(widget, name: str) -> None:
    if SHOTS:
        Path(SHOTS).mkdir(parents=True, exist_ok=True)
        widget.grab().save(str(Path(SHOTS) / f"gui_{name}.png"))


def send_mouse(widget, kind, pos, button=Qt.MouseButton.LeftButton, buttons=None, modifiers=None):
    pos = QPointF(pos)
    event = QMouseEvent(
        kind,
        pos,
        QPointF(widget.mapToGlobal(pos.toPoint())),
        button,
        buttons if buttons is not None else button,
        modifiers or Qt.KeyboardModifier.NoModifier,
    )
    QApplication.sendEvent(widget, event)


def drag(widget, points, button=Qt.MouseButton.LeftButton, modifiers=None):
    """Press at the first point, move through the rest, release at the last; on
    the canvas, wait until the stroke is painted (in slices) and pushed."""
    send_mouse(widget, QEvent.Type.MouseButtonPress, points[0], button, modifiers=modifiers)
    for p in points[1:]:
        send_mouse(widget, QEvent.Type.MouseMove, p, Qt.MouseButton.NoButton, button, modifiers)
    send_mouse(
        widget,
        QEvent.Type.MouseButtonRelease,
        points[-1],
        button,
        Qt.MouseButton.NoButton,
        modifiers,
    )
    painter = getattr(widget.window(), "painter", None)
    if painter is not None:
        wait_for(lambda: not painter.busy, "the stroke was not painted and pushed")


def wait_for(condition, what: str, timeout: float = 20.0) -> None:
    """Serve events until ``condition()``; fail after ``timeout`` seconds."""
    end = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > end:
            raise AssertionError(f"{what} within {timeout:g} s")
        QApplication.processEvents()
        time.sleep(0.0005)


def wheel(widget, pos, steps, modifiers=Qt.KeyboardModifier.ControlModifier):
    pos = QPointF(pos)
    event = QWheelEvent(
        pos,
        QPointF(widget.mapToGlobal(pos.toPoint())),
        QPoint(0, 0),
        QPoint(0, 120 * steps),
        Qt.MouseButton.NoButton,
        modifiers,
        Qt.ScrollPhase.NoScrollPhase,
        False,
    )
    QApplication.sendEvent(widget, event)


def file_dialog(qtbot):
    """The file dialog on screen (window-modal, not blocking the test)."""
    from PySide6.QtWidgets import QFileDialog

    def shown():
        found = [w for w in QApplication.topLevelWidgets() if isinstance(w, QFileDialog)]
        return next((w for w in found if w.isVisible()), None)

    qtbot.waitUntil(lambda: shown() is not None)
    return shown()


def answer_file(qtbot, path) -> None:
    """Choose ``path`` in the file dialog on screen, as typed; None cancels it."""
    dialog = file_dialog(qtbot)
    if path is None:
        dialog.reject()
        return
    dialog.selectFile(str(path))
    dialog.accept()


@pytest.fixture
def ui():
    """The helpers above, for the test modules."""
    import types

    return types.SimpleNamespace(
        ellipse_truth=ellipse_truth,
        wait_frames=wait_frames,
        screenshot=screenshot,
        drag=drag,
        wheel=wheel,
        send_mouse=send_mouse,
        file_dialog=file_dialog,
        answer_file=answer_file,
    )
