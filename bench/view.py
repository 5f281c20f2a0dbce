"""What the editor shows at 100 %: latency to full resolution on screen.

    python bench/view.py [--megapixels 12 48] [--repeats 5] [--size 1600 1000]

The real window, offscreen, in a window of ``--size``; times from the input to the
canvas having painted every tile in view at full resolution of the newest
generation:

* opening a photo at Fit, until the preview is on screen and settled;
* opening a photo with 100 % pressed at once, until the view at full resolution;
* at 100 %: a gamma change, a kappa change (values not seen before), a brush
  stroke (from its release), a pan to a part not seen yet.

For scale, the same process times cv2.pencilSketch on the same photo (the peer:
each median is also given as a fraction of its time), and the load average is
printed before and after (the machine may be shared). Beside each latency, the
CPU time the process spent meanwhile (all its threads): what a busy machine
delays, not what it costs. Prints a table of medians per photo size.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from PySide6.QtCore import QEvent, QPointF, Qt

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from interactive import bench_set, sketch_seconds, start_editor  # noqa: E402

TARGET_MS = {"gamma": 100, "kappa": 250, "stroke": 100, "pan": 300}


def opened_at_fit(window, bench, photo) -> float:
    """Seconds from opening ``photo`` at Fit to the preview on screen, settled."""
    window.canvas.fit()
    t0 = time.perf_counter()
    window.open_photo(photo)
    bench.idle()
    return bench.painted - t0


def opened_at_100(window, bench, photo) -> float:
    """Seconds from opening ``photo`` with 100 % pressed at once to the view at full
    resolution on screen."""
    t0 = time.perf_counter()
    window.open_photo(photo)
    window.canvas.actual_size()
    bench.watch, bench.full = window.renderer.generation, None
    bench.idle()  # (the preview may land after the tiles, and repaint what they leave)
    bench.spin(lambda: bench.full is not None)  # (idle: shown, maybe not yet painted)
    bench.watch = None
    return bench.full - t0


def stroke(window, bench, i: int) -> float:
    """A brush stroke in the view; ms from its release to its tiles on screen (the
    tiles it reached are rendered as it paints: at the release they may be there)."""
    canvas = window.canvas
    window.set_tool("max" if i % 2 else "min")
    start = QPointF(canvas.width() / 2 - 200 + 25 * i, canvas.height() / 2 - 80)
    bench.mouse(QEvent.Type.MouseButtonPress, start, Qt.MouseButton.LeftButton)
    for k in range(1, 9):
        point = start + QPointF(30 * k, 8 * k)
        bench.mouse(QEvent.Type.MouseMove, point, Qt.MouseButton.LeftButton)
        bench.pause(0.016)
    end = start + QPointF(240, 64)
    steps = window.undo.count()
    t0 = time.perf_counter()
    bench.mouse(QEvent.Type.MouseButtonRelease, end, Qt.MouseButton.NoButton)
    # (a released stroke may still be painting: its generation comes with its undo step)
    bench.spin(lambda: window.undo.count() > steps and not window.painter.busy)
    generation = window.renderer.generation
    bench.spin(lambda: bench.showing(generation) and bench.drawn())
    ms = max(bench.painted - t0, 0.0) * 1000  # (0: its tiles were on screen at the release)
    window.set_tool("navigate")
    return ms


def measure(megapixels: float, repeats: int, size: tuple[int, int]) -> dict:
    window, bench, photo = start_editor(megapixels, "pencilstudio-view-")
    window.resize(*size)
    bench.pause(0.2)
    times: dict[str, list[float]] = {k: [] for k in ("fit", "100", *TARGET_MS)}
    cpu: dict[str, list[float]] = {k: [] for k in TARGET_MS}

    def timed(name: str, measure) -> None:  # (ms, and the process's CPU ms meanwhile)
        start = time.process_time()
        times[name].append(measure())
        cpu[name].append((time.process_time() - start) * 1000)

    for _ in range(2):  # (a second open: the file read from the system's cache, as the first)
        times["fit"].append(opened_at_fit(window, bench, photo))
        times["100"].append(opened_at_100(window, bench, photo))
    canvas = window.canvas
    window.brush.update(size=120, hardness=0.5, opacity=0.8)
    h, w = window.document.image.shape[:2]
    rng = np.random.default_rng(0)
    for i in range(repeats):
        gamma, kappa = 1.3 + 0.11 * i, 0.11 + 0.013 * i  # (values not seen before)
        timed("gamma", lambda v=gamma: bench.full_after(lambda: bench_set(window, "gamma", v)))
        bench.idle()
        timed("kappa", lambda v=kappa: bench.full_after(lambda: bench_set(window, "kappa", v)))
        bench.idle()
        timed("stroke", lambda i=i: stroke(window, bench, i))
        bench.idle()
        # a part of the photo not seen yet: its middle moved to the view's middle
        x, y = rng.uniform(0.1, 0.9) * w, rng.uniform(0.1, 0.9) * h
        here = canvas.to_image(QPointF(canvas.width() / 2, canvas.height() / 2))
        dx, dy = here.x() - x, here.y() - y
        timed("pan", lambda: bench.full_after(lambda: canvas.pan(dx, dy), edit=False))  # noqa: B023
        bench.idle()
    sketch = sketch_seconds(window.document.image)
    window.undo.setClean()
    window.close()
    return {"shape": (h, w), "times": times, "cpu": cpu, "sketch": sketch}


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megapixels", type=float, nargs="+", default=[12.0, 48.0])
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--size", type=int, nargs=2, default=(1600, 1000))
    args = parser.parse_args()
    for mp in args.megapixels:
        before = os.getloadavg()[0]
        result = measure(mp, args.repeats, tuple(args.size))
        (h, w), times, cpu = result["shape"], result["times"], result["cpu"]
        sketch = result["sketch"]
        print(f"\nphoto {w} x {h} ({w * h / 1e6:.1f} MP), window {args.size[0]} x {args.size[1]}")
        print(f"load average {before:.1f} before, {os.getloadavg()[0]:.1f} after")
        print(f"cv2.pencilSketch on it (peer): {sketch:.2f} s")
        print(
            "| measure | median | worst | median / peer | CPU meanwhile | target |\n"
            "|---|---|---|---|---|---|"
        )
        print(
            f"| open at Fit, settled | {statistics.median(times['fit']):.2f} s | "
            f"{max(times['fit']):.2f} s | {statistics.median(times['fit']) / sketch:.3f} | | "
            "0.6-0.7 s (12 MP) |"
        )
        print(
            f"| open, 100 % at once: full resolution on screen | "
            f"{statistics.median(times['100']):.2f} s | {max(times['100']):.2f} s | "
            f"{statistics.median(times['100']) / sketch:.3f} | | "
            f"{1.0 if mp <= 12 else 2.0:.1f} s |"
        )
        for name, target in TARGET_MS.items():
            values = times[name]
            print(
                f"| 100 %: full resolution after {name} | {statistics.median(values):.0f} ms | "
                f"{max(values):.0f} ms | {statistics.median(values) / 1000 / sketch:.4f} | "
                f"{statistics.median(cpu[name]):.0f} ms | {target} ms |"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
