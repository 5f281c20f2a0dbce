"""What an undo costs the GUI thread over a long session: the real window, offscreen.

    python bench/undo_cost.py [--megapixels 4] [--strokes 2000] [--seed 0]

Paints ``strokes`` small rho strokes (30-60 px brushes, a press, three moves and
a release each, at seeded random places; the renders run meanwhile). Times
undo-and-redo pairs of the newest stroke after the first 20 strokes ("start") and
after all of them ("end"), then every undo of undo-all and every redo of
redo-all, one at a time with the event loop turning between: the stack's
``undo()`` / ``redo()`` on the GUI thread (the tile swap, what the history and
the renderer do when the index moves). Prints medians and maxima, and the ratio
of the end's median to the start's: an undo should cost the same with 2,000
steps on the stack as with 20.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import numpy as np  # noqa: E402
from PySide6.QtCore import QEvent, QPointF, Qt  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from interactive import start_editor  # noqa: E402
from stalls import timed  # noqa: E402


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megapixels", type=float, default=4.0)
    parser.add_argument("--strokes", type=int, default=2000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()

    window, bench, photo = start_editor(args.megapixels, "pencilstudio-undo-", autosave_ms=10**8)
    window.open_photo(photo)
    bench.idle()
    canvas, rng = window.canvas, np.random.default_rng(args.seed)
    h, w = window.document.image.shape[:2]
    left, none = Qt.MouseButton.LeftButton, Qt.MouseButton.NoButton

    def pairs(count=20):
        undos, redos = [], []
        for _ in range(count):
            undos.append(timed(window.undo.undo))
            bench.app.processEvents()
            redos.append(timed(window.undo.redo))
            bench.app.processEvents()
        bench.idle()
        return undos, redos

    rows = {}
    start = time.perf_counter()
    for k in range(args.strokes):
        window.brush.update(size=int(rng.integers(30, 61)), hardness=0.5)
        window.set_tool("min" if k % 2 else "max")
        x, y = rng.uniform(0.05, 0.95) * w, rng.uniform(0.05, 0.95) * h
        bench.mouse(QEvent.Type.MouseButtonPress, canvas.to_widget(QPointF(x, y)), left)
        for _ in range(3):
            x, y = x + rng.normal(0, 15), y + rng.normal(0, 15)
            bench.mouse(QEvent.Type.MouseMove, canvas.to_widget(QPointF(x, y)), left)
        bench.mouse(QEvent.Type.MouseButtonRelease, canvas.to_widget(QPointF(x, y)), none)
        bench.spin(lambda: not window.painter.busy)
        bench.app.processEvents()
        if k % 250 == 249:
            bench.idle()
        if k == 19:
            bench.idle()
            rows["undo, 20 steps"], rows["redo, 20 steps"] = pairs()
    window.set_tool("navigate")
    bench.idle()
    steps = window.undo.count()
    painted = time.perf_counter() - start
    rows[f"undo, {steps} steps"], rows[f"redo, {steps} steps"] = pairs()
    undos, redos = [], []
    while window.undo.canUndo():
        undos.append(timed(window.undo.undo))
        bench.app.processEvents()
    bench.idle()
    while window.undo.canRedo():
        redos.append(timed(window.undo.redo))
        bench.app.processEvents()
    bench.idle()
    rows["undo-all, each"], rows["redo-all, each"] = undos, redos
    n = max(1, len(undos) // 10)
    rows[f"undo-all, first {n}"], rows[f"undo-all, last {n}"] = undos[:n], undos[-n:]

    print(
        f"\n{args.megapixels:g} MP ({w} x {h}), {steps} strokes painted in {painted:.0f} s; "
        "milliseconds on the GUI thread"
    )
    width = max(map(len, rows))
    print(f"| {'':{width}} | median |  max |")
    print(f"|{'-' * (width + 2)}|--------|------|")
    for name, times in rows.items():
        print(f"| {name:{width}} | {statistics.median(times):6.2f} | {max(times):4.0f} |")
    for kind in ("undo", "redo"):
        ratio = statistics.median(rows[f"{kind}, {steps} steps"]) / statistics.median(
            rows[f"{kind}, 20 steps"]
        )
        print(f"{kind}: {steps} steps / 20 steps (medians) = {ratio:.2f}")
    window.undo.setClean()
    window.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
