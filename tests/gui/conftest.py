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


def wait_frames(qtbot, window, action, timeout=20000, *, edit=True):
    """Do ``action`` and wait until the window shows the newest generation: the
    preview on the canvas is of it and, zoomed in past the preview's scale, so is
    every tile of the view. With ``edit`` (an action that changes the drawing, maybe
    in a job), a preview of the newest generation must have come after the action.
    Returns the last frame of each channel ("full": a tile)."""
    shown = {}

    def on_frame(frame):
        shown[frame.channel] = frame

    def done():
        if edit and shown.get("preview", None) is None:
            return False
        if edit and shown["preview"].generation != window.renderer.generation:
            return False
        return showing_newest(window)

    window.renderer.frameReady.connect(on_frame)
    try:
        action()
        qtbot.waitUntil(done, timeout=timeout)
    finally:
        window.renderer.frameReady.disconnect(on_frame)
    return shown


def showing_newest(window) -> bool:
    """Whether the canvas shows the newest generation throughout (see wait_frames)."""
    r, preview = window.renderer, window.canvas.preview
    return preview is not None and r.shows(r.generation, preview.generation)


def shown_tiles(window) -> dict:
    """The tiles the canvas draws now, by their box (photo pixels)."""
    return {t.box: t for t in window.canvas.shown_tiles()}


def look_at(qtbot, window, x: float, y: float, zoom: float = 1.0):
    """Zoom to ``zoom`` with the photo pixel (x, y) in the middle of the canvas, and
    wait until the view shows the newest generation; returns the tile drawn over
    that pixel (None if none)."""
    canvas = window.canvas

    def look():
        canvas.set_zoom(zoom)
        here = canvas.to_image(QPointF(canvas.width() / 2, canvas.height() / 2))
        canvas.pan((here.x() - x) * canvas.zoom, (here.y() - y) * canvas.zoom)

    wait_frames(qtbot, window, look, edit=False)
    return next(
        (t for t in canvas.shown_tiles() if t.box[0] <= y < t.box[1] and t.box[2] <= x < t.box[3]),
        None,
    )


def fresh_drawing(document) -> np.ndarray:
    """The document's drawing rendered whole by the engine from its sources, BGRX."""
    from pencilstudio import engine
    from pencilstudio.gui.worker import to_bgrx

    state = document.snapshot()
    return to_bgrx(engine.render(state.sources, state.params, ("drawing",))["drawing"])


def assert_tiles_are_the_drawing(window, fresh=None) -> int:
    """Every tile the canvas draws (of level 0) holds the bits of the same box of
    the whole drawing (``fresh``, BGRX; rendered now by default). Returns how many."""
    fresh = fresh_drawing(window.document) if fresh is None else fresh
    tiles = window.canvas.shown_tiles()
    for tile in tiles:
        assert tile.key[0] == 0
        y0, y1, x0, x1 = tile.box
        np.testing.assert_array_equal(
            tile.image[..., :3], fresh[y0:y1, x0:x1, :3], err_msg=str(tile.box)
        )
    return len(tiles)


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
        showing_newest=showing_newest,
        look_at=look_at,
        shown_tiles=shown_tiles,
        fresh_drawing=fresh_drawing,
        assert_tiles_are_the_drawing=assert_tiles_are_the_drawing,
        screenshot=screenshot,
        drag=drag,
        wheel=wheel,
        send_mouse=send_mouse,
        file_dialog=file_dialog,
        answer_file=answer_file,
    )
