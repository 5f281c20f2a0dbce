"""Take the README's screenshot of the editor: the window as a newcomer first sees it,
on the bundled sample photo, with its drawing on the canvas.

    python packaging/screenshot.py [--out docs/editor.png] [--size 1280 820]

Runs offscreen (``QT_QPA_PLATFORM=offscreen``, no display needed) with settings,
presets and autosaves in a temporary folder, so neither the user's settings nor an
earlier session change what it shows. Opens ``resources/sample.jpg``, waits until
the full-size drawing is on the canvas and grabs the window (``QWidget.grab``) to a
PNG of 256 colours (the drawing's paper and pencil tones need no more; 0.4 MB, against
1.0 MB in full colour).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # this checkout's editor, installed or not

SIZE = (1280, 820)
TIMEOUT_MS = 120_000


def grab_editor(photo: Path, size: tuple[int, int] = SIZE):
    """The editor window of ``size`` on ``photo`` once its full-size drawing is shown,
    as a QImage."""
    from PySide6.QtCore import QEventLoop, QSettings, QTimer
    from PySide6.QtWidgets import QApplication

    folder = Path(tempfile.mkdtemp(prefix="pencilstudio-screenshot-"))
    os.environ["PENCILSTUDIO_DATA_DIR"] = str(folder)  # the error log too
    app = QApplication.instance() or QApplication([])
    from pencilstudio.gui.app import freeze_startup_objects
    from pencilstudio.gui.main_window import MainWindow

    window = MainWindow(
        QSettings(str(folder / "settings.ini"), QSettings.Format.IniFormat),
        autosave_dir=folder / "autosave",
        presets_dir=folder / "presets",
    )
    freeze_startup_objects()  # (as the editor's start does)
    window.resize(*size)
    window.show()
    loop = QEventLoop()
    shown: dict[str, int] = {}

    def on_frame(frame) -> None:
        shown[frame.channel] = frame.generation
        channels = ("preview",) if window.renderer.preview_is_full else ("preview", "full")
        if all(shown.get(c) == window.renderer.generation for c in channels):
            loop.quit()

    window.renderer.frameReady.connect(on_frame)
    timer = QTimer(singleShot=True, interval=TIMEOUT_MS)
    timer.timeout.connect(lambda: loop.exit(1))
    timer.start()
    if not window.open_photo(photo):
        raise SystemExit(f"screenshot.py: the editor could not open {photo}")
    if loop.exec() != 0:
        raise SystemExit("screenshot.py: the drawing was not shown in time")
    for _ in range(3):  # the canvas paints the frame it was given
        app.processEvents()
    image = window.grab().toImage()
    window.undo.setClean()
    window.close()
    shutil.rmtree(folder, ignore_errors=True)
    return image


def save_small(image, path: Path) -> int:
    """Save a QImage as a 256-colour PNG; returns its size in bytes."""
    from PIL import Image
    from PySide6.QtCore import QBuffer, QIODevice

    buffer = QBuffer()
    buffer.open(QIODevice.OpenModeFlag.WriteOnly)
    image.save(buffer, "PNG")
    import io

    with Image.open(io.BytesIO(bytes(buffer.data()))) as im:
        few = im.convert("RGB").quantize(256, method=Image.Quantize.MEDIANCUT, dither=0)
    path.parent.mkdir(parents=True, exist_ok=True)
    few.save(path, optimize=True)
    return path.stat().st_size


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "editor.png")
    parser.add_argument("--photo", type=Path, default=ROOT / "resources" / "sample.jpg")
    parser.add_argument("--size", type=int, nargs=2, default=SIZE, metavar=("W", "H"))
    args = parser.parse_args()
    image = grab_editor(args.photo, tuple(args.size))
    size = save_small(image, args.out)
    print(f"{args.out}: {image.width()} x {image.height()}, {size / 1024:.0f} KB")
    return 0


if __name__ == "__main__":
    sys.exit(main())
