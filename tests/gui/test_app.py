"""``pencilstudio.gui.app.run``: the editor's entry point."""

import gc
import sys

import pytest
from PySide6.QtCore import QSettings, QTimer
from PySide6.QtWidgets import QApplication

from pencilstudio.gui import app as app_module
from pencilstudio.gui.main_window import MainWindow


@pytest.fixture(autouse=True)
def _unfreeze():
    yield
    gc.unfreeze()  # (run() leaves the start-up objects out of the collector's passes)


def _run_until(qapp, path, tmp_path, done):
    """Run the editor; ``done(window)`` is polled and the window closed once true."""
    for fmt in (QSettings.Format.NativeFormat, QSettings.Format.IniFormat):
        QSettings.setPath(fmt, QSettings.Scope.UserScope, str(tmp_path))  # not the user's
    seen = {}

    def poll():
        windows = [
            w for w in QApplication.topLevelWidgets() if isinstance(w, MainWindow) and w.isVisible()
        ]
        if windows and done(windows[0]):
            window = seen["window"] = windows[0]
            if window.last_error is not None:
                seen["error"] = window.last_error.text()
            window.close()

    timer = QTimer(interval=20)
    timer.timeout.connect(poll)
    timer.start()
    guard = QTimer(singleShot=True, interval=30000)  # never hang the suite
    guard.timeout.connect(qapp.quit)
    guard.start()
    try:
        code = app_module.run(path)
    finally:
        timer.stop()
        guard.stop()
    return code, seen


def test_run_opens_the_photo_and_returns_zero_when_closed(qapp, tmp_path, small_photo, data_dir):
    def rendered(window):
        return window.document.path == small_photo and window.canvas.preview is not None

    code, seen = _run_until(qapp, small_photo, tmp_path, rendered)
    window = seen["window"]
    assert code == 0
    assert window is not None and window.windowTitle().startswith("astronaut.png")
    assert not any(t.isRunning() for t in window.renderer.threads.values())
    # the settings went to the data folder PENCILSTUDIO_DATA_DIR names (a temporary one)
    assert (data_dir / "settings.ini").exists() and not (tmp_path / "PencilStudio").exists()
    assert gc.get_freeze_count() > 10_000  # the start-up objects: no full collector passes


def test_run_makes_the_process_settings_once_before_the_window(qapp, tmp_path, monkeypatch):
    """OpenCV runs each call on the thread that makes it (its pool threads keep the
    priority of their first caller, the GUI thread: they would run the renders'
    filters above the background priority), the allocator keeps few arenas and
    maps large arrays, and the GIL goes to a thread that asks for it after 0.25 ms of
    Python in another (the GUI thread asks again for every handler and paint
    event: Python's 5 ms made each wait that long behind a busy worker), all set
    before the window and its render threads exist."""
    import cv2

    made = []
    monkeypatch.setattr(app_module, "limit_arenas", lambda *args: made.append("arenas"))
    monkeypatch.setattr(app_module, "map_large_arrays", lambda *args: made.append("mmap"))
    init = MainWindow.__init__
    monkeypatch.setattr(
        MainWindow,
        "__init__",
        lambda *a, **k: (made.append(("window", sys.getswitchinterval())), init(*a, **k))[1],
    )
    cv2.setNumThreads(2)
    interval = sys.getswitchinterval()
    try:
        _run_until(qapp, None, tmp_path, lambda window: True)
    finally:
        sys.setswitchinterval(interval)
    assert cv2.getNumThreads() == 1
    assert made == ["arenas", "mmap", ("window", pytest.approx(0.00025))]


def test_run_on_a_missing_photo_says_why(qapp, tmp_path):
    missing = tmp_path / "nowhere.jpg"

    def reported(window):
        return window.last_error is not None

    code, seen = _run_until(qapp, missing, tmp_path, reported)
    assert code == 0
    assert "nowhere.jpg" in seen["error"]
    assert seen["window"].pages.currentWidget() is seen["window"].welcome


def test_quit_after_load_smoke_switch(tmp_path):
    """The packaged-app smoke test: open the sample, print 'loaded', exit 0."""
    import os
    import subprocess
    import sys

    from pencilstudio.paths import resources_dir

    sample = resources_dir() / "sample.jpg"
    env = dict(
        os.environ,
        PENCILSTUDIO_QUIT_AFTER_LOAD="1",
        QT_QPA_PLATFORM="offscreen",
        XDG_CONFIG_HOME=str(tmp_path),
        HOME=str(tmp_path),
    )
    out = subprocess.run(
        [sys.executable, "-m", "pencilstudio", str(sample)],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 0, out.stderr
    assert f"loaded {sample} 600x400" in out.stdout
    (tmp_path / "broken.jpg").write_bytes(b"not a photo")
    out = subprocess.run(
        [sys.executable, "-m", "pencilstudio", str(tmp_path / "broken.jpg")],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 1  # the editor started, could not load it, and said so
    out = subprocess.run(
        [sys.executable, "-m", "pencilstudio", str(tmp_path / "missing.jpg")],
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert out.returncode == 2  # found before the editor starts
    assert out.stderr == f"pencilstudio: {tmp_path / 'missing.jpg'}: no such file\n"
