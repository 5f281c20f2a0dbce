"""How long a large brush holds the GUI thread, in the real window (offscreen).

    python bench/brush_block.py [--megapixels 12] [--size 2000] [--repeats 6] [--moves 10]

Each repeat presses the brush (rho "min", then the object brush) at a random
point of the photo, moves it ``--moves`` times by (6, 3) screen pixels at about
60 Hz, releases it, and waits until the stroke is on the undo stack and the
renders are idle. It records, in milliseconds:

* ``handler``: the longest call of the painter's own handlers (press, move,
  release and, when strokes are painted in slices, each slice);
* ``stall``: the longest lateness of a 2 ms timer while the stroke is drawn and
  drained (everything the GUI thread did: the painter, the renderer's answer to
  the changed boxes, the canvas);
* ``drained``: from the release to the stroke's undo step being pushed.

Prints the median and the largest over the repeats of each. Runs on the code it
is started from (``PYTHONPATH``), so the same script measures before and after.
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

from interactive import Lateness, print_times, start_editor  # noqa: E402

from pencilstudio.gui import painting  # noqa: E402

HANDLERS = ("begin", "extend", "finish", "_slice")


class Longest:
    """The longest call of the Painter's handlers since :meth:`reset`; installed on
    the class before the window connects them."""

    def __init__(self) -> None:
        self.ms = 0.0
        for name in HANDLERS:
            method = getattr(painting.Painter, name, None)
            if method is not None:
                setattr(painting.Painter, name, self._timed(method))

    def _timed(self, method):
        def timed(painter, *args):
            start = time.perf_counter()
            try:
                return method(painter, *args)
            finally:
                self.ms = max(self.ms, (time.perf_counter() - start) * 1000)

        timed.__name__ = method.__name__
        return timed

    def reset(self) -> None:
        self.ms = 0.0


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megapixels", type=float, default=12.0)
    parser.add_argument("--size", type=int, default=2000)
    parser.add_argument("--repeats", type=int, default=6)
    parser.add_argument("--moves", type=int, default=10)
    args = parser.parse_args()

    handlers = Longest()
    window, bench, photo = start_editor(
        args.megapixels, "pencilstudio-brush-", autosave_dir="autosave", autosave_ms=10**8
    )
    window.open_photo(photo)
    bench.idle()
    canvas = window.canvas
    h, w = window.document.image.shape[:2]
    rng = np.random.default_rng(0)
    lateness = Lateness()
    rows = {}

    def stroke(tool: str, name: str) -> None:
        window.brush.update(size=args.size, hardness=0.5, opacity=1.0)
        window.set_tool(tool)
        got = {"handler": [], "stall": [], "drained": []}
        for _ in range(args.repeats):
            x, y = rng.uniform(0.3, 0.7) * w, rng.uniform(0.3, 0.7) * h
            p = canvas.to_widget(QPointF(x, y))
            count = window.undo.count()
            handlers.reset()
            lateness.start()
            bench.mouse(QEvent.Type.MouseButtonPress, p, Qt.MouseButton.LeftButton)
            for _ in range(args.moves):
                bench.pause(1 / 60)
                p = p + QPointF(6, 3)
                bench.mouse(QEvent.Type.MouseMove, p, Qt.MouseButton.LeftButton)
            bench.pause(1 / 60)
            released = time.perf_counter()
            bench.mouse(QEvent.Type.MouseButtonRelease, p, Qt.MouseButton.NoButton)
            bench.spin(lambda c=count: window.undo.count() > c)
            got["drained"].append((time.perf_counter() - released) * 1000)
            bench.idle()
            got["stall"].append(lateness.stop())
            got["handler"].append(handlers.ms)
        window.set_tool("navigate")
        for what, times in got.items():
            rows[f"{name}: {what}"] = times

    stroke("min", f"rho brush {args.size} px")
    window.objects.add()
    stroke("object", f"object brush {args.size} px")

    print(
        f"\n{args.megapixels:g} MP ({w} x {h}), {args.moves} moves at 60 Hz, "
        f"{args.repeats} strokes; milliseconds"
    )
    print_times(rows)
    window.undo.setClean()
    window.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
