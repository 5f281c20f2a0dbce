"""How much of the GIL the workers' loops leave to another thread (the GUI's).

    python bench/gil.py [--megapixels 12] [--repeats 5]

A thread that runs Python only when it holds the GIL (it counts) runs beside each
piece of work the editor's workers do: the share of its rate alone that it keeps
is the share of the time the work let go of the GIL (a thread on the other core,
the GUI thread's case while renders run). Work that is a loop of many small numpy
calls holds the GIL between them; whole-array calls let go of it. Each row: the
work's median time alone and beside the counting thread, and the counter's share
(medians of ``repeats``), at Python's 5 ms switch interval and the editor's.
"""

from __future__ import annotations

import argparse
import io
import statistics
import sys
import threading
import time
import zipfile
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pencilstudio.core import grid  # noqa: E402
from pencilstudio.core.brush import inverted  # noqa: E402
from pencilstudio.core.objects import mask_change  # noqa: E402
from pencilstudio.core.tiles import Layer, Tiles  # noqa: E402
from pencilstudio.gui.app import SWITCH_INTERVAL_S  # noqa: E402
from pencilstudio.io.layers import zip_entry  # noqa: E402
from pencilstudio.io.project import _save_npy  # noqa: E402


def counted(work=None, seconds: float = 0.3) -> tuple[float, float]:
    """(counts per second of a Python thread, seconds a run of ``work`` takes) while
    ``work`` runs over and over in this thread for ``seconds`` (None: alone)."""
    count, stop = [0], threading.Event()

    def spin():
        n = 0
        while not stop.is_set():
            for _ in range(1000):
                n += 1
            count[0] = n

    thread = threading.Thread(target=spin)
    thread.start()
    time.sleep(0.02)
    c0, t0, runs = count[0], time.perf_counter(), 0
    while time.perf_counter() - t0 < seconds:
        if work is None:
            time.sleep(seconds)
        else:
            work()
            runs += 1
    elapsed = time.perf_counter() - t0
    c1 = count[0]
    stop.set()
    thread.join()
    return (c1 - c0) / elapsed, elapsed / max(runs, 1)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megapixels", type=float, default=12.0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()
    w = round((args.megapixels * 1e6 * 4 / 3) ** 0.5)
    h = round(w * 3 / 4)
    rng = np.random.default_rng(0)
    exponent = rng.random((1024, 1024), dtype=np.float32)
    boxes = [
        (y, y + 256, x, x + 256) for y in range(0, h - 256, 768) for x in range(0, w - 256, 768)
    ]
    strokes = np.zeros((h, w, 2), np.float32)  # (soft paint over a third of the photo)
    strokes[h // 3 : 2 * h // 3] = np.linspace(0, 1, w, dtype=np.float32)[:, None]
    paint = Tiles.from_array(strokes)
    del strokes
    mask = Layer.from_array(np.zeros((h, w), bool))
    new = np.zeros((h, w), bool)
    new[h // 4 : 3 * h // 4, w // 4 : 3 * w // 4] = True

    rho = np.ones((h, w), np.float32)  # (an invert's rho: soft paint over a third)
    rho[h // 3 : 2 * h // 3] = np.linspace(0, 1, w, dtype=np.float32)
    bands = [(y0, min(h, y0 + 512), rho[y0 : y0 + 512]) for y0 in range(0, h, 512)]

    def tiles_of_texture():
        for box in boxes:
            grid.cubic_box(exponent, (h, w), box)

    def save_paint():  # (as a project's save writes it)
        entry = zip_entry("rho.npy", zipfile.ZIP_DEFLATED)
        with zipfile.ZipFile(io.BytesIO(), "w") as z, z.open(entry, "w") as out:
            _save_npy(out, paint)

    works = {
        f"texture exponent, {len(boxes)} tiles of 256 px (core.grid.cubic_box)": tiles_of_texture,
        "the paint layer saved (io.project._save_npy)": save_paint,
        "an object mask checked (core.objects.mask_change)": lambda: mask_change(
            mask.snapshot(), new
        ),
        "rho's bands made the inverted paint layer (core.brush.inverted)": lambda: inverted(
            bands, (h, w)
        ),
    }
    print(f"{args.megapixels:g} MP ({w} x {h}); medians of {args.repeats}")
    print("| work | switch | alone ms | beside ms | counter keeps |")
    print("|---|---|---|---|---|")
    before = sys.getswitchinterval()
    try:
        for name, work in works.items():
            for interval in (0.005, SWITCH_INTERVAL_S):
                sys.setswitchinterval(interval)
                alone, beside, keeps = [], [], []
                for _ in range(args.repeats):
                    start = time.perf_counter()
                    work()
                    alone.append(time.perf_counter() - start)
                    free, _ = counted()
                    rate, took = counted(work)
                    beside.append(took)
                    keeps.append(rate / free)
                print(
                    f"| {name} | {interval * 1000:g} ms | {statistics.median(alone) * 1000:.0f} "
                    f"| {statistics.median(beside) * 1000:.0f} | {statistics.median(keeps):.0%} |"
                )
    finally:
        sys.setswitchinterval(before)
    return 0


if __name__ == "__main__":
    sys.exit(main())
