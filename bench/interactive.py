"""How the editor feels on a 12 MP photograph: the real window, offscreen.

    python bench/interactive.py [--megapixels 12] [--repeats 7] [--noise SIGMA]

Times, from the input event to the canvas having painted the new frame:

* a brush dab (press and release), and a mouse move within a stroke;
* a gamma change (the drawing stage only) and a neighborhood change;
* a kappa change (tone stages, at preview resolution);
* the longest stall of the event loop during a 5 s kappa slider drag, and how
  many previews reached the screen meanwhile;
* at 100 %, the full-size drawing on screen once a kappa drag, a brush stroke or a
  gamma drag ends (from the release).

For scale, the same process times cv2.pencilSketch and one full-resolution
render of the method on the same photo. Prints a table of medians.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

import cv2  # noqa: E402
import numpy as np  # noqa: E402
from PySide6.QtCore import (  # noqa: E402
    QEvent,
    QEventLoop,
    QPointF,
    QSettings,
    Qt,
    QTimer,
    qInstallMessageHandler,
)
from PySide6.QtGui import QMouseEvent  # noqa: E402
from PySide6.QtWidgets import QApplication  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from pencilstudio import engine  # noqa: E402
from pencilstudio.core.params import Params  # noqa: E402
from pencilstudio.gui.app import freeze_startup_objects, start_process  # noqa: E402
from pencilstudio.gui.main_window import MainWindow  # noqa: E402

BUDGET_MS = {
    "dab": 30,
    "stroke move": 30,
    "gamma": 100,
    "neighborhood": 100,
    "kappa": 400,
    "full kappa": 1500,
    "full stroke": 500,
    "full gamma": 300,
}


def test_photo(path: Path, megapixels: float, noise: float = 0.0) -> Path:
    """A detailed photo of about ``megapixels``: scikit-image's photos in a grid,
    with Gaussian grain of ``noise`` per channel (0 to 1) if given."""
    from skimage import data

    width = round(math.sqrt(megapixels * 1e6 * 4 / 3))
    height = round(width * 3 / 4)
    tiles = [
        data.astronaut(),
        data.coffee(),
        data.chelsea(),
        data.rocket(),
        data.coffee()[::-1],
        data.astronaut()[:, ::-1],
    ]
    cols, rows = 3, 2
    tw, th = width // cols, height // rows
    canvas = np.zeros((th * rows, tw * cols, 3), np.uint8)
    for i, tile in enumerate(tiles):
        r, c = divmod(i, cols)
        canvas[r * th : (r + 1) * th, c * tw : (c + 1) * tw] = cv2.resize(
            tile, (tw, th), interpolation=cv2.INTER_CUBIC
        )
    if noise:
        grain = np.random.default_rng(0).normal(0, 255 * noise, canvas.shape)
        canvas = np.clip(canvas + grain, 0, 255).astype(np.uint8)
    cv2.imwrite(str(path), cv2.cvtColor(canvas, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 92])
    return path


#: how often Bench.spin asks its condition when nothing was painted or arrived (s)
ASK_S = 0.01


class Bench:
    def __init__(self, app: QApplication, window: MainWindow) -> None:
        self.app = app
        self.w = window
        self.shown: dict[str, object] = {}
        self.arrived = self.painted = 0.0
        self.arrived_at: dict[str, float] = {}
        window.renderer.frameReady.connect(self._on_frame, Qt.ConnectionType.DirectConnection)
        canvas = window.canvas
        paint = canvas.paintEvent

        def timed_paint(event):  # when the canvas really painted
            paint(event)
            self.painted = time.perf_counter()
            if self.watch is not None and self.full is None and self.showing(self.watch):
                self.full = self.painted

        self.watch: int | None = None  # a generation whose first full paint to note
        self.full: float | None = None  # when the canvas first painted it throughout

        canvas.paintEvent = timed_paint
        # wakes the event loop spin() waits in, so that it asks at least every ASK_S
        self._wake = QTimer(interval=round(ASK_S * 1000))

    def _on_frame(self, frame) -> None:
        # (not its layers: held, they would cost a stroke's box update a full copy)
        self.shown[frame.channel] = dataclasses.replace(frame, layers={})
        self.arrived = self.arrived_at[frame.channel] = time.perf_counter()

    def spin(self, until, timeout=120.0, every: float | None = None) -> float:
        """Serve events until ``until()``, waiting for them as the editor's own loop
        does: the cores are left to the renders.

        ``until`` is asked after each paint of the canvas and each frame, else every
        ``every`` s (:data:`ASK_S`): asked at every turn, 2,000 times a second, the
        view's tiles walked by :meth:`showing` (55 us a time at 48 MP, idle) took
        40-60 ms of the GUI thread's CPU per kappa edit, beside the renders it times.
        The loop sleeps until an event or a wake every :data:`ASK_S` s: turned 2,000
        times a second instead, it alone took 65-75 ms of the GUI thread's CPU a
        second. What is timed is taken in the paint itself (:attr:`painted`), so
        asking later changes no figure."""
        every = ASK_S if every is None else every
        start = time.perf_counter()
        seen, asked = None, 0.0
        self._wake.start()
        try:
            while True:
                now = time.perf_counter()
                if (self.painted, self.arrived) != seen or now - asked >= every:
                    seen, asked = (self.painted, self.arrived), now
                    if until():
                        break
                if now - start > timeout:
                    raise TimeoutError("the editor did not answer in time")
                self.app.processEvents(QEventLoop.ProcessEventsFlag.WaitForMoreEvents)
                time.sleep(0.0005)  # (a timer of 0 ms, always due, does not take a core)
        finally:
            self._wake.stop()
        return time.perf_counter() - start

    def pause(self, seconds: float) -> None:
        end = time.perf_counter() + seconds
        wake = QTimer(singleShot=True, timerType=Qt.TimerType.PreciseTimer)  # (at the end)
        wake.start(math.ceil(seconds * 1000))
        self.spin(lambda: time.perf_counter() >= end, every=0.0)

    def drawn(self) -> bool:
        """Whether the canvas has painted all that landed: no part of its picture
        waits for a paint (a frame that changes nothing on screen asks for none)."""
        return self.painted > 0 and not self.w.canvas.pending

    def preview_at(self, generation: int) -> bool:
        frame = self.shown.get("preview")
        return frame is not None and frame.generation >= generation

    def idle(self) -> None:
        """Wait until no stroke is being painted, the view shows the newest
        generation (the preview and, zoomed in, every tile in view), and nothing
        runs."""
        r = self.w.renderer

        def done():
            if self.w.painter.busy or any(
                t.running_generation is not None or t.pending_generation is not None
                for t in r.threads.values()
            ):
                return False
            return self.showing(r.generation)

        self.spin(done, timeout=300)

    def showing(self, generation: int) -> bool:
        """Whether the canvas draws ``generation`` (or newer) throughout: zoomed in,
        every tile the view wants among the tiles it draws; else the preview."""
        canvas, wanted = self.w.canvas, self.w.renderer.wanted()
        if wanted:
            drawn = {t.key for t in canvas.shown_tiles() if t.generation >= generation}
            return drawn.issuperset(wanted)
        return canvas.preview is not None and canvas.preview.generation >= generation

    def timed(self, action) -> float:
        """Milliseconds from ``action`` (an input) to the canvas having painted the
        preview of its generation, through the ordinary event loop."""
        start = time.perf_counter()
        generation = self._edited(action)
        self.spin(lambda: self.preview_at(generation) and self.drawn())
        return max(0.0, self.painted - start) * 1000  # (0: on screen before the input)

    def _edited(self, action, wait: float = 1.0) -> int:
        """Run ``action`` and return the generation of the edit it makes: a slider's
        edit comes after its pace (THROTTLE_MS), so wait up to ``wait`` seconds for it
        (an input that makes none, a stroke's release, leaves the generation as it was)."""
        renderer = self.w.renderer
        before = renderer.generation
        action()
        end = time.perf_counter() + wait
        self.spin(lambda: renderer.generation > before or time.perf_counter() > end)
        return renderer.generation

    def full_after(self, end, *, edit: bool = True) -> float:
        """Milliseconds from ``end()`` (the input that ends an edit, or a pan) to the
        canvas having painted the view of the newest generation (at 100 %: every
        tile in view at full resolution). ``edit``: ``end`` makes an edit (wait for
        its generation), not only a pan."""
        start = time.perf_counter()
        generation = self._edited(end, wait=1.0 if edit else 0.0)
        self.spin(lambda: self.showing(generation) and self.drawn())
        # 0: on screen before the input ended (a stroke's tiles, painted while it was drawn)
        return max(0.0, self.painted - start) * 1000

    def slider_drag(self, slider, target: float) -> float:
        """Drag ``slider`` to ``target`` over a quarter of a second; the full-size
        drawing's time after the release."""
        slider.sliderPressed.emit()
        start = slider.value()
        for k in range(1, 9):
            slider.setValue(start + (target - start) * k / 8)
            self.pause(0.03)
        return self.full_after(slider.sliderReleased.emit)

    def mouse(self, kind, pos, buttons) -> None:
        canvas = self.w.canvas
        button = (
            Qt.MouseButton.LeftButton if kind != QEvent.Type.MouseMove else Qt.MouseButton.NoButton
        )
        event = QMouseEvent(
            kind,
            pos,
            QPointF(canvas.mapToGlobal(pos.toPoint())),
            button,
            buttons,
            Qt.KeyboardModifier.NoModifier,
        )
        QApplication.sendEvent(canvas, event)


def _quiet(mode, context, message) -> None:
    """Qt's messages, but for the offscreen platform's note on every window it shows."""
    if "propagateSizeHints" not in message:
        print(message, file=sys.stderr)


def start_editor(megapixels: float, prefix: str, noise: float = 0.0, **options):
    """The window (1280 x 820, offscreen, settings in a temporary folder; ``options``
    go to MainWindow, an ``autosave_dir`` inside that folder), its Bench, and a test
    photo of ``megapixels`` not yet opened."""
    qInstallMessageHandler(_quiet)
    start_process()  # (as the editor's start does)
    app = QApplication.instance() or QApplication([])
    folder = Path(tempfile.mkdtemp(prefix=prefix))
    photo = test_photo(folder / "photo.jpg", megapixels, noise)
    if "autosave_dir" in options:
        options["autosave_dir"] = folder / options["autosave_dir"]
    window = MainWindow(
        QSettings(str(folder / "settings.ini"), QSettings.Format.IniFormat), **options
    )
    freeze_startup_objects()  # (as the editor's start does)
    window.resize(1280, 820)
    window.show()
    return window, Bench(app, window), photo


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megapixels", type=float, default=12.0)
    parser.add_argument("--repeats", type=int, default=7)
    parser.add_argument("--noise", type=float, default=0.0, help="grain per channel (0.05)")
    args = parser.parse_args()

    window, bench, photo = start_editor(args.megapixels, "pencilstudio-bench-", args.noise)
    t0 = time.perf_counter()
    window.open_photo(photo)
    opened = time.perf_counter() - t0
    first = bench.spin(lambda: bench.preview_at(window.renderer.generation)) + opened
    bench.idle()
    full_first = time.perf_counter() - t0
    h, w = window.document.image.shape[:2]
    ph, pw = window.renderer.shape
    rows: list[tuple[str, list[float], str]] = []

    # brush dabs and stroke moves
    canvas = window.canvas
    window.brush.update(size=200, hardness=0.5, opacity=1.0)
    window.set_tool("min")
    rng = np.random.default_rng(0)
    dabs, moves = [], []
    for _ in range(args.repeats):
        x, y = rng.uniform(0.2, 0.8) * w, rng.uniform(0.2, 0.8) * h
        pos = canvas.to_widget(QPointF(x, y))
        dabs.append(
            bench.timed(
                lambda p=pos: bench.mouse(
                    QEvent.Type.MouseButtonPress, p, Qt.MouseButton.LeftButton
                )
            )
        )
        for k in range(1, 6):
            step = pos + QPointF(12 * k, 5 * k)
            moves.append(
                bench.timed(
                    lambda p=step: bench.mouse(QEvent.Type.MouseMove, p, Qt.MouseButton.LeftButton)
                )
            )
        bench.mouse(QEvent.Type.MouseButtonRelease, step, Qt.MouseButton.NoButton)
        bench.idle()
    rows.append(("brush dab on screen", dabs, "dab"))
    rows.append(("mouse move in a stroke on screen", moves, "stroke move"))
    window.set_tool("navigate")

    def param_rows(name, label, values, budget):
        times = []
        for value in values:
            times.append(bench.timed(lambda v=value: bench_set(window, name, v)))
            bench.idle()
        rows.append((label, times, budget))

    n = args.repeats
    param_rows("gamma", "gamma change on screen", [1.5 + 0.25 * (i % 4) for i in range(n)], "gamma")
    param_rows(
        "neighborhood",
        "neighborhood change on screen",
        [7 + 2 * (i % 3) for i in range(n)],
        "neighborhood",
    )
    param_rows(
        "kappa",
        "kappa change on screen (preview)",
        [0.1 + 0.03 * (i % 6) for i in range(n)],
        "kappa",
    )

    # a 5 s kappa drag: the longest gap between two turns of the event loop
    slider = window.tone.kappa
    beats: list[float] = []
    heart = QTimer(interval=0)
    heart.timeout.connect(lambda: beats.append(time.perf_counter()))
    shown_during = []
    window.renderer.frameReady.connect(lambda f: shown_during.append(f.channel))
    slider.sliderPressed.emit()
    start = time.perf_counter()
    mover = QTimer(interval=16)
    mover.timeout.connect(
        lambda: slider.setValue(
            0.2 + 0.15 * math.sin(2 * math.pi * (time.perf_counter() - start) / 2.5)
        )
    )
    heart.start()
    mover.start()
    bench.spin(lambda: time.perf_counter() - start > 5.0)
    mover.stop()
    heart.stop()
    slider.sliderReleased.emit()
    gaps = np.diff(beats) * 1000
    previews = shown_during.count("preview")
    bench.idle()

    # the full-size drawing once an edit ends, at 100 % (where the canvas shows it)
    canvas.actual_size()
    bench.idle()
    full_kappa, full_stroke, full_gamma = [], [], []
    middle = QPointF(canvas.width() / 2, canvas.height() / 2)
    for i in range(n):
        # (values not seen before: a value met again comes from the cache at once)
        full_kappa.append(bench.slider_drag(window.tone.kappa, 0.11 + 0.013 * i))
        bench.idle()
        window.set_tool("max" if i % 2 else "min")
        start = middle + QPointF(-150 + 20 * i, -60)
        bench.mouse(QEvent.Type.MouseButtonPress, start, Qt.MouseButton.LeftButton)
        for k in range(1, 9):
            bench.mouse(
                QEvent.Type.MouseMove, start + QPointF(30 * k, 8 * k), Qt.MouseButton.LeftButton
            )
            bench.pause(0.016)
        end = start + QPointF(240, 64)
        full_stroke.append(
            bench.full_after(
                lambda p=end: bench.mouse(
                    QEvent.Type.MouseButtonRelease, p, Qt.MouseButton.NoButton
                ),
                edit=False,
            )
        )
        bench.idle()
        window.set_tool("navigate")
        full_gamma.append(bench.slider_drag(window.outline.gamma, 1.4 + 0.15 * i))
        bench.idle()
    rows.append(("full size on screen after a kappa drag", full_kappa, "full kappa"))
    rows.append(("full size on screen after a brush stroke", full_stroke, "full stroke"))
    rows.append(("full size on screen after a gamma drag", full_gamma, "full gamma"))

    # peers in the same process
    sources = window.document.snapshot().sources
    t = time.perf_counter()
    engine.render(sources, Params(), ("drawing",))
    full_render = time.perf_counter() - t
    sketch = sketch_seconds(window.document.image)
    window.undo.setClean()  # the bench's edits need no "save changes?" question
    window.close()

    print(
        f"photo {w} x {h} ({w * h / 1e6:.1f} MP), preview {pw} x {ph}, "
        f"{os.cpu_count()} cores; medians of {args.repeats} unless noted\n"
    )
    table_row("measure", "median", "worst", "budget")
    print(f"|{'-' * 42}|{'-' * 13}|{'-' * 13}|{'-' * 10}|")
    for label, times, budget in rows:
        table_row(label, ms(statistics.median(times)), ms(max(times)), ms(BUDGET_MS[budget]))
    table_row("longest event-loop stall, 5 s kappa drag", ms(gaps.max()), "", ms(50))
    table_row("  99th percentile of those gaps", ms(np.percentile(gaps, 99)))
    table_row("  previews shown during the drag", f"{previews / 5:.1f} / s")
    table_row("open: first preview on screen", ms(first * 1000))
    table_row("open: full-size render on screen", f"{full_first:.2f} s")
    table_row("full-size render, cold (the method)", f"{full_render:.2f} s")
    table_row("cv2.pencilSketch, same photo (peer)", f"{sketch:.2f} s")
    kappa = statistics.median(next(t for label, t, _ in rows if label.startswith("kappa"))) / 1000
    print(
        f"\nkappa preview / pencilSketch: {kappa / sketch:.3f}; "
        f"full-size render / pencilSketch: {full_render / sketch:.2f}"
    )
    return 0


class Lateness:
    """How long the event loop was held, from :meth:`start` to :meth:`stop`: the
    longest gap between the ticks of a short timer (and the gap up to stop, so an
    action that never turns the loop counts whole), less the timer's interval."""

    def __init__(self, tick_ms: int = 2) -> None:
        self.tick_ms = tick_ms
        self.timer = QTimer()
        self.timer.setInterval(tick_ms)
        self.timer.timeout.connect(self._tick)
        self.longest, self._last = 0.0, None

    def _tick(self) -> None:
        now = time.perf_counter()
        if self._last is not None:
            self.longest = max(self.longest, (now - self._last) * 1000 - self.tick_ms)
        self._last = now

    def start(self) -> None:
        self.longest, self._last = 0.0, time.perf_counter()
        self.timer.start()

    def stop(self) -> float:
        self._tick()
        self.timer.stop()
        return max(self.longest, 0.0)


def print_times(rows: dict) -> None:
    """``rows`` (name -> milliseconds) as a table of medians and maxima."""
    width = max(map(len, rows), default=0)
    print(f"| {'':{width}} | median | max |")
    print(f"|{'-' * (width + 2)}|--------|-----|")
    for name, times in rows.items():
        print(f"| {name:{width}} | {statistics.median(times):6.0f} | {max(times):3.0f} |")


def ms(value: float) -> str:
    return f"{value:.1f} ms"


def table_row(label: str, median: str = "", worst: str = "", budget: str = "") -> None:
    print(f"| {label:<40} | {median:>11} | {worst:>11} | {budget:>8} |")


def sketch_seconds(image: np.ndarray) -> float:
    """The peer: cv2.pencilSketch's time on the editor's photo (kept as decoded, 8 or
    16 bits, or as floats), given to it in 8 bits."""
    if image.dtype == np.uint16:
        image = (image >> 8).astype(np.uint8)
    elif image.dtype != np.uint8:
        image = np.clip(image * 255 + 0.5, 0, 255).astype(np.uint8)
    t = time.perf_counter()
    cv2.pencilSketch(cv2.cvtColor(image, cv2.COLOR_RGB2BGR))
    return time.perf_counter() - t


def bench_set(window: MainWindow, name: str, value) -> None:
    if name == "kappa":
        window.tone.kappa.setValue(value)
    elif name == "gamma":
        window.outline.gamma.setValue(value)
    else:
        window.outline.neighborhood.setValue(value)


if __name__ == "__main__":
    raise SystemExit(main())
