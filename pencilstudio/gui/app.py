"""Start the editor."""

from __future__ import annotations

import gc
import os
import sys

import cv2
from PySide6.QtCore import QTimer
from PySide6.QtGui import QIcon
from PySide6.QtWidgets import QApplication

from pencilstudio.allocator import limit_arenas, map_large_arrays
from pencilstudio.gui.main_window import MainWindow
from pencilstudio.gui.memory import ARENAS, MMAP_BYTES

ORGANIZATION = "PencilStudio"
APPLICATION = "PencilStudio"
#: how long a thread running Python keeps the GIL from one that asks for it (s)
SWITCH_INTERVAL_S = 0.00025


def _icon() -> QIcon:
    from pencilstudio.about import icon_paths

    icon = QIcon()
    for path in icon_paths().values():
        if path.exists():
            icon.addFile(str(path))
    return icon


def start_process() -> None:
    """The settings of the whole process, made once at start, before any thread
    that renders: OpenCV runs each call on the thread that makes it
    (``cv2.setNumThreads(1)``: its own pool threads, started by the GUI thread,
    kept the GUI thread's priority and ran the renders' filters above the
    background priority, 10 s of CPU in a 400-edit 12 MP soak, while the renders
    already keep both cores busy), and the allocator keeps few arenas and maps
    large arrays on their own (:mod:`pencilstudio.gui.memory`).

    The GIL goes to a thread that asks for it after :data:`SWITCH_INTERVAL_S` of
    Python in another (Python's default is 5 ms): the GUI thread lets go of it in
    Qt's event loop and takes it back for each Python handler, paint event and
    slot, and while a worker runs Python (a loop over tiles, many small numpy
    calls) each of those waits up to the interval: 7 ms a time here at 5 ms,
    1.6 ms at 1 ms. So does every numpy call of more than a few hundred values
    and every file-system call the GUI thread makes (they let go of the GIL):
    100 such calls beside two niced threads running Python took 13-19 ms at
    1 ms, 6-8 ms at 0.25 ms (0.2 ms alone); the workers lose nothing measurable."""
    cv2.setNumThreads(1)
    limit_arenas(ARENAS)
    map_large_arrays(MMAP_BYTES)
    sys.setswitchinterval(SWITCH_INTERVAL_S)


def freeze_startup_objects() -> None:
    """Leave the objects made at start-up (modules, classes, the window and its
    widgets: 110,000 of the 125,000 an editing session keeps) out of the garbage
    collector's passes. A full pass holds the GIL, and so stops every thread, the
    GUI thread too: 40-54 ms each in a 12 MP soak, 11-29 ms with them left out.
    Call once, with the window made."""
    gc.collect()
    gc.freeze()


def run(path=None) -> int:
    """Open the editor, on ``path`` if given; returns the exit code.

    Parameters
    ----------
    path : str or path-like, optional
        A photograph to open at start. A file that cannot be opened is reported
        in the window, which then offers Open, recent files and the sample.
    """
    start_process()
    app = QApplication.instance() or QApplication(sys.argv[:1])
    app.setOrganizationName(ORGANIZATION)
    app.setApplicationName(APPLICATION)
    app.setWindowIcon(_icon())
    from pencilstudio.about import APP_ID

    app.setDesktopFileName(APP_ID)  # Wayland matches the menu entry and icon by this
    window = MainWindow()
    freeze_startup_objects()
    window.show()
    if os.environ.get("PENCILSTUDIO_QUIT_AFTER_LOAD") == "1":
        _quit_after_load(app, window, path)
    elif path is not None:
        QTimer.singleShot(0, lambda: window.open_photo(path))
    return app.exec()


def _quit_after_load(app, window, path) -> None:
    """Smoke test for packaging/build.sh: open ``path``, and once its first preview
    is on screen print ``loaded PATH WxH`` and quit (status 1 if it cannot open)."""

    def shown(frame) -> None:
        h, w = window.document.image.shape[:2]
        print(f"loaded {path} {w}x{h}", flush=True)
        window.close()
        app.exit(0)

    def start() -> None:
        if path is None:
            print("loaded (no photo)", flush=True)
            app.exit(0)
        elif window.open_photo(path):
            window.renderer.frameReady.connect(shown)
        else:
            print(f"cannot open {path}", file=sys.stderr, flush=True)
            window.close()  # stops the render threads
            app.exit(1)

    QTimer.singleShot(0, start)
