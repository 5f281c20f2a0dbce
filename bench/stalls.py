"""How long the GUI thread is held by the edits known to stall it, at a photo size.

    python bench/stalls.py [--megapixels 4] [--repeats 5]

Each handler is timed where it runs, on the GUI thread of the real window
(offscreen): the press and the mouse moves of the object brush and of a 2000 px
rho brush, an autosave's tick, asking for the invert of rho and applying it,
undoing and redoing the invert, asking for an invert right after undoing one,
an invert, an autosave, a save or an export asked right after a 2000 px rho
stroke across the photo, the undo and redo of that stroke and of an invert made
after it, undoing an invert three steps back, then rectangle cut-outs into a new
object in front of the ones before (the longest the loop was held from the
rectangle to the renders after it landed, :class:`interactive.Lateness`), their
undo and redo, and hiding the new object; then how long the loop was held
from a gamma edit to its drawing on screen, alone and beside a job running a
loop over tiles in Python (the check of a new object mask over the photo's
tiles, ``core.objects.mask_change``), with Python's default switch interval and
with the editor's (:data:`pencilstudio.gui.app.SWITCH_INTERVAL_S`), and what a
pass of that loop took meanwhile. Prints the median and the largest of each, in
milliseconds.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import numpy as np  # noqa: E402
from PySide6.QtCore import QEvent, QPointF, Qt  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from interactive import Lateness, print_times, start_editor  # noqa: E402

from pencilstudio.core import selection  # noqa: E402
from pencilstudio.core.brush import inverted  # noqa: E402
from pencilstudio.core.objects import mask_change  # noqa: E402
from pencilstudio.core.tiles import Layer  # noqa: E402
from pencilstudio.gui.app import SWITCH_INTERVAL_S  # noqa: E402
from pencilstudio.gui.jobs import background_priority  # noqa: E402


def timed(action) -> float:
    start = time.perf_counter()
    action()
    return (time.perf_counter() - start) * 1000


def beside_a_tile_loop(window, bench, rng, repeats: int) -> dict:
    """The loop held from a gamma edit to its drawing on screen (the renders, the
    frames landing, the paints), alone and beside a job's loop over tiles in
    Python, at Python's 5 ms switch interval and at the editor's; and a pass of
    that loop meanwhile."""
    h, w = window.document.image.shape[:2]
    mask = Layer.from_array(np.zeros((h, w), bool))
    new = np.zeros((h, w), bool)
    new[h // 4 : 3 * h // 4, w // 4 : 3 * w // 4] = True
    lateness, rows = Lateness(tick_ms=1), {}

    def loop(stop, passes):
        background_priority()  # (as a job's thread)
        while not stop.is_set():
            start = time.perf_counter()
            mask_change(mask.snapshot(), new)
            passes.append((time.perf_counter() - start) * 1000)

    def edit():
        lateness.start()
        window._edit("gamma", "gamma", gamma=float(rng.uniform(1.5, 2.5)))
        bench.idle()
        return lateness.stop()

    intervals = {
        "5 ms": 0.005,
        f"{SWITCH_INTERVAL_S * 1000:g} ms (the editor's)": SWITCH_INTERVAL_S,
    }
    for label in intervals:
        for row in (
            "gamma edit to screen (loop held)",
            "  beside a tile loop in a job",
            "  a pass",
        ):
            rows[f"{row}, switch {label}"] = []
    before = sys.getswitchinterval()
    try:
        for _ in range(repeats):  # (the two intervals in turn: the machine's load drifts)
            for label, interval in intervals.items():
                sys.setswitchinterval(interval)
                rows[f"gamma edit to screen (loop held), switch {label}"].append(edit())
                stop = threading.Event()
                passes = rows[f"  a pass, switch {label}"]
                thread = threading.Thread(target=loop, args=(stop, passes))
                thread.start()
                rows[f"  beside a tile loop in a job, switch {label}"].append(edit())
                stop.set()
                thread.join()
                bench.idle()
    finally:
        sys.setswitchinterval(before)
    return rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megapixels", type=float, default=4.0)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    window, bench, photo = start_editor(
        args.megapixels, "pencilstudio-stalls-", autosave_dir="autosave", autosave_ms=10**8
    )
    window.open_photo(photo)
    bench.idle()
    canvas, rows = window.canvas, {}
    h, w = window.document.image.shape[:2]
    rng = np.random.default_rng(0)

    def stroke(tool, size, name, hardness=0.5):
        window.brush.update(size=size, hardness=hardness)
        window.set_tool(tool)
        times, presses = [], []
        for _ in range(args.repeats):
            x, y = rng.uniform(0.3, 0.7) * w, rng.uniform(0.3, 0.7) * h
            p = canvas.to_widget(QPointF(x, y))
            presses.append(
                timed(
                    lambda p=p: bench.mouse(
                        QEvent.Type.MouseButtonPress, p, Qt.MouseButton.LeftButton
                    )
                )
            )
            for _ in range(6):
                p = p + QPointF(6, 3)
                times.append(
                    timed(
                        lambda p=p: bench.mouse(QEvent.Type.MouseMove, p, Qt.MouseButton.LeftButton)
                    )
                )
                bench.pause(0.02)
            bench.mouse(QEvent.Type.MouseButtonRelease, p, Qt.MouseButton.NoButton)
            bench.idle()
        window.set_tool("navigate")
        rows[f"{name}: press"] = presses
        rows[f"{name}: move"] = times

    window.objects.add()
    stroke("object", 120, "object brush 120 px")
    stroke("min", 2000, "rho brush 2000 px")

    ticks = []
    for _ in range(args.repeats):
        window._edit("gamma", "gamma", gamma=float(rng.uniform(1.5, 2.5)))
        ticks.append(timed(window.autosave.tick))
        bench.spin(lambda: not window.autosave.busy)
        bench.idle()
    rows["autosave tick"] = ticks

    asks, applies, undos, redos = [], [], [], []
    for _ in range(args.repeats):
        count = window.undo.count()
        asks.append(timed(window.invert_rho))
        bench.spin(lambda c=count: window.undo.count() > c)  # the job's result applied
        bench.idle()
        rho = window.renderer.threads["full"].pipeline.run(
            window.document.sources(), window.document.params, ("rho",)
        )["rho"]
        rho = inverted([(0, h, rho)], (h, w))  # (one band: the whole rho)
        applies.append(timed(lambda r=rho: window.painter._invert(r)))
        bench.idle()
        undos.append(timed(window.undo.undo))
        bench.idle()
        redos.append(timed(window.undo.redo))
        bench.idle()
    soon = []  # an invert asked right after undoing one: the layer before is back whole
    for _ in range(args.repeats):
        index = window.undo.index()
        window.invert_rho()
        bench.spin(lambda i=index: window.undo.index() > i)
        bench.idle()
        window.undo.undo()
        soon.append(timed(window.invert_rho))
        bench.spin(lambda i=index: window.undo.index() > i)
        bench.idle()

    def sweep():  # a 2000 px rho stroke across the photo: half its tiles or more edited
        window.brush.update(size=2000, hardness=0.5)
        window.set_tool("min")
        left = Qt.MouseButton.LeftButton
        bench.mouse(QEvent.Type.MouseButtonPress, canvas.to_widget(QPointF(0.1 * w, h / 2)), left)
        for k in range(1, 9):
            p = canvas.to_widget(QPointF((0.1 + 0.1 * k) * w, h / 2))
            bench.mouse(QEvent.Type.MouseMove, p, left)
            bench.pause(0.02)
        bench.mouse(QEvent.Type.MouseButtonRelease, p, Qt.MouseButton.NoButton)
        bench.idle()
        window.set_tool("navigate")

    swept = {"invert": [], "tick": [], "save": [], "export": [], "undo": [], "redo": []}
    swept_steps = {"undo invert": [], "redo invert": []}
    for _ in range(args.repeats):
        sweep()
        swept["undo"].append(timed(window.undo.undo))
        bench.idle()
        swept["redo"].append(timed(window.undo.redo))
        bench.idle()
        index = window.undo.index()
        swept["invert"].append(timed(window.invert_rho))
        bench.spin(lambda i=index: window.undo.index() > i)
        bench.idle()
        swept_steps["undo invert"].append(timed(window.undo.undo))
        bench.idle()
        swept_steps["redo invert"].append(timed(window.undo.redo))
        bench.idle()
        sweep()
        swept["tick"].append(timed(window.autosave.tick))
        bench.spin(lambda: window.autosave.up_to_date)
        bench.idle()
        sweep()
        saved = []
        window.files.saved.connect(saved.append)
        swept["save"].append(
            timed(lambda: window.files.write_project(photo.with_suffix(".pencil")))
        )
        bench.spin(lambda saved=saved: saved)
        window.files.saved.disconnect(saved.append)
        bench.idle()
        sweep()
        exported = []
        window.files.exported.connect(exported.append)
        out = photo.with_name("export.png")
        swept["export"].append(timed(lambda out=out: window.files.export_drawing(out)))
        bench.spin(lambda exported=exported: exported)
        window.files.exported.disconnect(exported.append)
        bench.idle()
    far = []  # an invert three steps back
    for _ in range(args.repeats):
        count = window.undo.count()
        window.invert_rho()
        bench.spin(lambda c=count: window.undo.count() > c)
        for control in ("gamma", "kappa", "gamma"):  # (three steps: not merged)
            value = float(rng.uniform(1.5, 2.5) if control == "gamma" else rng.uniform(0.05, 0.5))
            window._edit(control, control, **{control: value})
        bench.idle()
        for _ in range(3):
            window.undo.undo()
        far.append(timed(window.undo.undo))
        bench.idle()
        while window.undo.canRedo():
            window.undo.redo()
        bench.idle()
    lateness = Lateness(tick_ms=1)
    objects = window.objects  # cut-outs into new objects, over the ones before
    yy, xx = np.ogrid[:h, :w]

    def blob(image, rect=None, scribbles=None):  # GrabCut's result: an ellipse in the rectangle
        x, y, rw, rh = rect
        return ((xx - x - rw / 2) / (rw / 2)) ** 2 + ((yy - y - rh / 2) / (rh / 2)) ** 2 < 1

    selection.grabcut_select = blob  # (what is timed is the landing, not GrabCut)
    cuts, hides, cut_undos, cut_redos = [], [], [], []
    ended = []  # (a cut-out landed, found nothing, or failed)
    objects.cutDone.connect(lambda: ended.append("landed"))
    objects.message.connect(lambda text, _ms: ended.append(text))
    objects.failed.connect(lambda title, reason: ended.append(f"{title}: {reason}"))
    for _ in range(args.repeats):
        ended.clear()
        objects.set_current(-1)
        x, y = rng.uniform(0.05, 0.5) * w, rng.uniform(0.05, 0.5) * h
        lateness.start()
        objects.select_from_canvas("rect", [QPointF(x, y), QPointF(x + 0.45 * w, y + 0.45 * h)])
        bench.spin(lambda: ended)
        bench.idle()
        cuts.append(lateness.stop())
        if ended != ["landed"]:
            raise RuntimeError(f"the cut-out did not land: {ended}")
        cut_undos.append(timed(window.undo.undo))
        bench.idle()
        cut_redos.append(timed(window.undo.redo))
        bench.idle()
        hides.append(timed(lambda: objects.set_visible(len(window.document.objects) - 1, False)))
        bench.idle()
        objects.set_visible(len(window.document.objects) - 1, True)
        bench.idle()
    rows["invert: asked (snapshot)"] = asks
    rows["invert: applied"] = applies
    rows["undo invert"] = undos
    rows["redo invert"] = redos
    rows["invert right after undoing one"] = soon
    rows["undo a 2000 px stroke"] = swept["undo"]
    rows["redo a 2000 px stroke"] = swept["redo"]
    rows["invert right after a 2000 px stroke"] = swept["invert"]
    rows["undo that invert"] = swept_steps["undo invert"]
    rows["redo that invert"] = swept_steps["redo invert"]
    rows["autosave tick right after a 2000 px stroke"] = swept["tick"]
    rows["save right after a 2000 px stroke"] = swept["save"]
    rows["export right after a 2000 px stroke"] = swept["export"]
    rows["undo invert 3 back"] = far

    rows["cut-out, new object (loop held)"] = cuts
    rows["undo cut-out"] = cut_undos
    rows["redo cut-out"] = cut_redos
    rows["hide object"] = hides
    rows.update(beside_a_tile_loop(window, bench, rng, args.repeats))
    print(f"\n{args.megapixels:g} MP ({w} x {h}), milliseconds on the GUI thread")
    print_times(rows)
    window.undo.setClean()
    window.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
