"""Resident memory while editing: the real window, offscreen, seeded random edits.

    python bench/memory.py [--megapixels 4] [--edits 400] [--seed 0] [--actual-size]

Kappa, gamma, texture strength and texture drags, brush strokes of random sizes,
with 0-50 ms between edits (so that edits overlap renders), and a pause until the
view is rendered every 25 edits; at Fit, or with ``--actual-size`` at 100 % (the view's
tiles at full resolution). Prints the resident set (VmRSS) every 50 edits,
then the peak (VmHWM) and the growth over the second half.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import numpy as np  # noqa: E402
from PySide6.QtCore import QEvent, QPointF, Qt  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from interactive import start_editor  # noqa: E402
from soak import reset_peak, status_mb  # noqa: E402

from pencilstudio.allocator import release_freed  # noqa: E402

TEXTURES = ("hatching", "crosshatch", "grain", "tooth", "none")


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megapixels", type=float, default=4.0)
    parser.add_argument("--edits", type=int, default=400)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--actual-size", action="store_true", help="edit at 100 %%")
    args = parser.parse_args()

    window, bench, photo = start_editor(
        args.megapixels, "pencilstudio-memory-", autosave_dir="autosave", autosave_ms=5000
    )
    release_freed()  # (the test photo was made here: the peak is the editor's from now)
    reset_peak()
    window.open_photo(photo)
    if args.actual_size:
        window.canvas.actual_size()
    bench.idle()
    print(f"opened {args.megapixels:g} MP: RSS {status_mb('VmRSS'):.0f} MB", flush=True)
    rng = np.random.default_rng(args.seed)
    canvas = window.canvas
    samples = []
    start = time.perf_counter()
    for i in range(1, args.edits + 1):
        kind = rng.choice(
            ["kappa", "gamma", "strength", "texture", "brush"], p=[0.3, 0.2, 0.15, 0.1, 0.25]
        )
        if kind == "kappa":
            window._edit("kappa", "kappa", kappa=float(rng.uniform(0.05, 0.3)))
        elif kind == "gamma":
            window._edit("gamma", "gamma", gamma=float(rng.uniform(1.0, 3.0)))
        elif kind == "strength":
            window._edit("strength", "strength", texture_strength=float(rng.uniform(0.3, 1.5)))
        elif kind == "texture":
            window._edit("texture", "texture", texture=str(rng.choice(TEXTURES)))
        else:
            window.brush.update(
                size=int(rng.integers(10, 400)), mode=str(rng.choice(["min", "max", "erase"]))
            )
            window.set_tool(window.brush.mode)
            p = QPointF(rng.uniform(0, canvas.width()), rng.uniform(0, canvas.height()))
            bench.mouse(QEvent.Type.MouseButtonPress, p, Qt.MouseButton.LeftButton)
            for _ in range(int(rng.integers(2, 10))):
                p = p + QPointF(*rng.normal(0, 30, 2))
                bench.mouse(QEvent.Type.MouseMove, p, Qt.MouseButton.LeftButton)
                bench.pause(0.01)
            bench.mouse(QEvent.Type.MouseButtonRelease, p, Qt.MouseButton.NoButton)
            window.set_tool("navigate")
        window.renderer.end_gesture()
        bench.pause(float(rng.uniform(0, 0.05)))
        if i % 25 == 0:
            bench.idle()
        samples.append(status_mb("VmRSS"))
        if i % 50 == 0:
            print(f"edit {i}: RSS {samples[-1]:.0f} MB (peak {status_mb('VmHWM'):.0f})", flush=True)
    bench.idle()
    half = samples[len(samples) // 2 :]
    print(
        f"{args.megapixels:g} MP, {args.edits} edits in {time.perf_counter() - start:.0f} s: "
        f"peak RSS {status_mb('VmHWM'):.0f} MB, final {status_mb('VmRSS'):.0f} MB, "
        f"second half {min(half):.0f}-{max(half):.0f} MB; the undo history holds "
        f"{window.history.held / 2**20:.0f} MB of tiles",
        flush=True,
    )
    window.files.undo.setClean() if hasattr(window.files, "undo") else None
    window._discarding = True
    window.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
