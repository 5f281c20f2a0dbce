"""The memory a photo needs: peak resident memory of ``pencilstudio render`` and of the
editor opening a photo, each in a fresh process.

    python bench/footprint.py [--sizes 1 12 48 100] [--editor 12 48 100]
    python bench/footprint.py --layers ora psd tif folder [--bit-depth 16] [--editor]

The photos are scikit-image's coffee scaled to each size, with film grain, as JPEG
(bench/engine.py's). ``render`` is the command line with the default parameters, to
a PNG (with ``--layers``, also to each layered format: ``--layers d.psd`` and so
on, a folder of PNGs for ``folder``); the editor is the real window (1280 x 820,
offscreen) from its start until the photo is on its canvas at 100 % (the tiles of
the view at full resolution), and, for scale, the same window with no photo. Each figure is the
process's peak resident set (ru_maxrss, VmHWM) in MB; "per MP" is the peak over
the photo's megapixels once the size of the process with no photo (Python with
numpy and OpenCV loaded; the window with no photo) is taken off. The defaults
reach the limits: 100 MP for the command line and for the editor.
Prints a table, and the machine it ran on.
"""

from __future__ import annotations

import argparse
import os
import platform
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(HERE))

from engine import photo, timed  # noqa: E402

#: --layers: the layered file each format writes (a folder of PNGs: a path ending in /)
LAYERED = {"ora": "d.ora", "psd": "d.psd", "tif": "d.tif", "folder": "layers/"}
#: the same Python with what a render imports, for the baseline
IMPORTS = "import numpy, cv2, pencilstudio.engine, pencilstudio.io.images"


def peak(cmd: list[str]) -> tuple[float, float]:
    """(seconds, peak resident MB) of ``cmd`` in a fresh process."""
    seconds, kib = timed(cmd, 1)
    return seconds, kib / 1024


def editor_peak(path: Path | None) -> float:
    """In this process: the editor window on ``path`` (None: no photo) until it
    shows the photo at 100 % (the view's tiles at full resolution); the peak
    resident MB."""
    os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")
    from interactive import start_editor
    from soak import status_mb

    window, bench, scratch = start_editor(0.01, "pencilstudio-footprint-")
    if path is not None:
        if not window.open_photo(path):
            raise SystemExit(f"the editor did not open {path} (over its limit?)")
        window.canvas.actual_size()
        bench.idle()
    else:
        bench.pause(1.0)
    mb = status_mb("VmHWM")
    window.undo.setClean()
    window.close()
    shutil.rmtree(scratch.parent, ignore_errors=True)  # its settings and test photo
    return mb


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo") as f:
            cpu = next(line.split(":", 1)[1].strip() for line in f if line.startswith("model name"))
        with open("/proc/meminfo") as f:
            total = int(f.readline().split()[1]) / 2**20
        memory = f", {total:.0f} GiB"
    except (OSError, StopIteration):
        memory = ""
    load = os.getloadavg()[0] if hasattr(os, "getloadavg") else float("nan")
    return (
        f"{platform.system()} {platform.release()}, {cpu}, {os.cpu_count()} cores{memory}; "
        f"Python {platform.python_version()}, OpenCV {cv2.__version__}; load {load:.1f}"
    )


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sizes", type=float, nargs="+", default=[1, 12, 48, 100])
    parser.add_argument(
        "--editor", type=float, nargs="*", default=[12, 48, 100], help="MP; none: skip"
    )
    parser.add_argument(
        "--layers",
        nargs="+",
        choices=LAYERED,
        default=[],
        help="also render with --layers to each of these formats",
    )
    parser.add_argument("--bit-depth", type=int, choices=(8, 16), default=8)
    parser.add_argument("--editor-child", help=argparse.SUPPRESS)  # PHOTO, or "-" for none
    args = parser.parse_args()
    if args.editor_child is not None:
        child = None if args.editor_child == "-" else Path(args.editor_child)
        print(editor_peak(child))
        return 0

    with tempfile.TemporaryDirectory(prefix="pencilstudio-footprint-") as folder:
        return measure(args, Path(folder))


def measure(args: argparse.Namespace, folder: Path) -> int:
    """Write the photos into ``folder``, measure, print the table."""
    os.environ["PENCILSTUDIO_DATA_DIR"] = str(folder / "data")  # (the children's too)
    photos, shapes = {}, {}
    for mp in sorted({*args.sizes, *args.editor}):
        image = photo(mp)
        photos[mp], shapes[mp] = folder / f"photo_{mp:g}mp.jpg", image.shape[:2]
        cv2.imwrite(str(photos[mp]), image, [cv2.IMWRITE_JPEG_QUALITY, 92])
        del image
    print(f"machine: {machine()}\n")

    _, base = peak([sys.executable, "-c", IMPORTS])
    rows = [("Python with numpy, OpenCV and the engine imported", "", "", f"{base:.0f}", "")]
    depth = [] if args.bit_depth == 8 else ["--bit-depth", str(args.bit_depth)]
    for mp in args.sizes:
        h, w = shapes[mp]
        cmd = [sys.executable, "-m", "pencilstudio", "render", str(photos[mp]), *depth]
        cmd += ["-o", str(folder / "drawing.png"), "-q", "--overwrite"]
        for kind in [None, *args.layers]:
            what = "" if kind is None else f" --layers {LAYERED[kind]}"
            extra = [] if kind is None else ["--layers", f"{folder}/{LAYERED[kind]}"]
            seconds, mb = peak([*cmd, *extra])
            if kind is not None:  # (a 100 MP drawing's layers are a few GB)
                written = folder / LAYERED[kind]
                shutil.rmtree(written) if written.is_dir() else written.unlink()
            rows.append(
                (
                    f"`pencilstudio render`{what}, {mp:g} MP",
                    f"{w} x {h}",
                    f"{seconds:.1f}",
                    f"{mb:.0f}",
                    f"{(mb - base) / mp:.0f}",
                )
            )
    if args.bit_depth != 8:
        print(f"{args.bit_depth} bits per channel\n")
    if args.editor:
        script = [sys.executable, str(Path(__file__).resolve()), "--editor-child"]

        def child(arg: str) -> tuple[float, float]:
            t = time.perf_counter()
            out = subprocess.run([*script, arg], capture_output=True, text=True, check=True)
            return time.perf_counter() - t, float(out.stdout.split()[-1])

        seconds, empty = child("-")
        rows.append(("the editor with no photo", "", f"{seconds:.1f}", f"{empty:.0f}", ""))
        for mp in args.editor:
            seconds, mb = child(str(photos[mp]))
            rows.append(
                (
                    f"the editor, {mp:g} MP photo, shown at 100 %",
                    "",
                    f"{seconds:.1f}",
                    f"{mb:.0f}",
                    f"{(mb - empty) / mp:.0f}",
                )
            )
    print("| process | size | s | peak MB | MB per MP |")
    print("|---|---|---|---|---|")
    for row in rows:
        print("| " + " | ".join(row) + " |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
