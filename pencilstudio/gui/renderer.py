"""Keeps the preview and the full-resolution render in step with the document.

Two :class:`~pencilstudio.gui.worker.RenderThread` workers, each with its own
Pipeline and cache (darktable's preview and export pipes):

* ``preview``: the document downscaled to the canvas' resolution; every edit
  submits to it at once, and a newer request cancels the running one. During a
  gesture (a slider drag, a brush stroke) requests are paced instead: the
  newest waits until the running render has finished, so that renders finish
  and the preview follows the hand.
* ``full``: full resolution; it starts once edits pause and replaces the
  preview when ready. A stroke's full update recomputes its box only.

Each request carries a snapshot of the document (tile tables, taken in
microseconds); each worker's :class:`~pencilstudio.gui.feed.Feed` makes its
arrays from it on the worker's thread, the preview's shrunk, and brings them up
to date where tiles changed: nothing of a layer is copied or resized on the GUI
thread, whatever the edit. Their caches are budgeted for the photo open
(:mod:`pencilstudio.gui.memory`), and emptied when another opens.

Each edit bumps one generation number; a frame is passed on only if it is the
latest of its channel, so a stale render never reaches the screen.
"""

from __future__ import annotations

from contextlib import AbstractContextManager

import numpy as np
from PySide6.QtCore import QObject, QTimer, Signal

from pencilstudio.core.color import lightness
from pencilstudio.core.pipeline import Pipeline, Sources
from pencilstudio.engine import render
from pencilstudio.gui import preview
from pencilstudio.gui.document import Document
from pencilstudio.gui.feed import Feed
from pencilstudio.gui.jobs import Jobs
from pencilstudio.gui.memory import full_budget, preview_budget
from pencilstudio.gui.worker import Frame, RenderRequest, RenderThread, half_size, to_bgrx

FULL_DELAY_MS = 300


class Renderer(QObject):
    """Signals: frameReady(Frame), progressed(tuple),
    failed(channel, message, new) when the newest render of a channel failed
    (``new``: not the failure it already stands in, see :attr:`failures`),
    beforeReady(level, BGRX array) with the photo to compare against,
    histogramReady(ndarray) with the photo's lightness histogram,
    noiseReady(float) with the photo's measured noise (the full pipeline's, cached),
    tintReady(BGRA array or None) with the objects in their colours (preview size),
    fullTintReady(BGRA array or None) the same at full size, for the zooms past the
    preview's scale (the preview's tint, magnified, draws every border in steps of
    its pixels); made by the preview worker, edited in place by object strokes."""

    frameReady = Signal(object)
    progressed = Signal(object)
    failed = Signal(str, str, bool)
    beforeReady = Signal(str, object)
    histogramReady = Signal(object)
    noiseReady = Signal(object)
    tintReady = Signal(object)
    fullTintReady = Signal(object)

    def __init__(
        self, document: Document, jobs: Jobs, parent=None, *, full_delay_ms: int = FULL_DELAY_MS
    ):
        super().__init__(parent)
        self.document = document
        self.jobs = jobs
        self.view = "drawing"
        self.generation = 0
        self.latest = {"preview": 0, "full": 0}
        #: channel -> why its newest render failed; gone with its next frame or photo
        self.failures: dict[str, str] = {}
        self.shape: tuple[int, int] | None = None  # the preview's
        self._view_size = (1024, 768)
        self._photo = 0  # the first generation of the photo open
        self._gesture = False  # a drag or stroke under way
        self._preview_busy = False
        self._preview_held = False
        feed = Feed(self)
        feed.shrunk.connect(self._on_shrunk)
        feed.tinted.connect(self._on_tinted)
        feed.tintedFull.connect(self._on_tinted_full)
        self.threads = {
            # (budgeted when a photo opens)
            "preview": RenderThread("preview", cache_bytes=0, feed=feed),
            "full": RenderThread("full", cache_bytes=0),
        }
        for thread in self.threads.values():
            thread.frameReady.connect(self._on_frame)
            thread.progressed.connect(self.progressed)
            thread.failed.connect(self._on_failed)
            thread.start()
        self.threads["preview"].settled.connect(self._on_preview_settled)
        self._full_timer = QTimer(self, singleShot=True, interval=full_delay_ms)
        self._full_timer.timeout.connect(self._send_full)
        document.photoChanged.connect(self._on_photo)
        document.paramsChanged.connect(lambda old, new: self.invalidate())
        document.paintChanged.connect(lambda box: self.invalidate())
        document.objectsChanged.connect(lambda box: self.invalidate())

    # -- what the window tells us ---------------------------------------------------
    def set_view_size(self, width: int, height: int) -> None:
        """The canvas size in device pixels: the preview resolution follows it.

        The preview worker shrinks the photo and the layers to the new size; the
        old preview stays on screen until the new one is made."""
        self._view_size = (width, height)
        doc = self.document
        if self.shape is None or doc.image is None:
            return
        shape = preview.preview_shape(doc.image.shape, self._view_size)
        if shape == self.shape:
            return
        was_full = self.preview_is_full
        self.shape = shape
        # the same content at another size: same generation, so the full-size
        # frame stays current
        self.threads["preview"].forget()
        self.threads["preview"].rebudget(preview_budget(shape))
        self._send_preview()
        if self.preview_is_full:
            self._on_shrunk((self.generation, doc.image))
        elif was_full:
            self._send_full()  # (no full-size render ran while the preview was it)

    def set_view(self, view: str) -> None:
        self.view = view
        self.invalidate()

    @property
    def preview_scale(self) -> float:
        """Preview width over full width."""
        if self.shape is None:
            return 1.0
        return self.shape[1] / self.document.image.shape[1]

    @property
    def preview_is_full(self) -> bool:
        """True when the photo is small enough for the preview to be full size."""
        doc = self.document
        return self.shape is not None and doc.image is not None and self.shape == doc.shape

    def shutdown(self) -> None:
        """Stop both workers; returns once no thread is left running."""
        self._full_timer.stop()
        for thread in self.threads.values():
            thread.stop()
            thread.rebudget(0)  # (its caches go now, not when the window is collected)

    # -- document changes -------------------------------------------------------------
    def _on_photo(self) -> None:
        self.failures.clear()
        for thread in self.threads.values():
            thread.forget()
        image = self.document.image
        self.shape = preview.preview_shape(image.shape, self._view_size)
        self._photo = self.generation + 1
        # the old photo's stages go, and the caches fit this one
        self.threads["preview"].rebudget(preview_budget(self.shape))
        self.threads["full"].rebudget(full_budget(image.shape))
        half = self._wants_half()

        def before():
            full = to_bgrx(image)
            return full, half_size(full) if half else None

        def show(result):
            self.beforeReady.emit("full", result[0])
            if result[1] is not None:
                self.beforeReady.emit("half", result[1])

        self.jobs.run(before, show)
        if self.preview_is_full:
            self._on_shrunk((self._photo, image))
        state = self.document.snapshot()
        sources = Sources(image, state.texture, keys=state.keys)  # (the photo's noise only)

        def noise():  # measured by the full-size pipeline, which caches it for its renders
            with self.full_pipeline() as pipeline:
                return render(sources, state.params, ("noise",), pipeline=pipeline)["noise"]

        self.jobs.run(noise, self.noiseReady.emit)
        self.invalidate()

    def _on_shrunk(self, made) -> None:
        """The preview worker made the photo at the preview's size."""
        generation, small = made
        if generation < self._photo:
            return  # (of the photo before)
        self.beforeReady.emit("preview", to_bgrx(small))
        self.jobs.run(lambda: lightness_histogram(small), self.histogramReady.emit)

    def _on_tinted(self, made) -> None:
        generation, tint = made
        if generation >= self._photo:
            self.tintReady.emit(tint)

    def _on_tinted_full(self, made) -> None:
        generation, tint = made
        if generation >= self._photo:
            self.fullTintReady.emit(tint)

    def _wants_half(self) -> bool:
        """Whether a half-size copy lies between the preview and the full size."""
        return self.document.image.shape[1] // 2 > self.shape[1]

    def invalidate(self) -> None:
        """A new generation: submit the preview, schedule the full render."""
        if self.document.image is None:
            return
        self.generation += 1
        if self._gesture and self._preview_busy:
            self._preview_held = True  # sent when the running render settles
        else:
            self._send_preview()
        if not self.preview_is_full:
            self._full_timer.start()
            self.threads["full"].cancel()  # stale now: leave the cores to the preview

    # -- requests -------------------------------------------------------------------
    def begin_gesture(self) -> None:
        """A drag or stroke starts: pace preview requests to the renders."""
        self._gesture = True

    def end_gesture(self) -> None:
        """It ended: edits cancel running renders again; what is held back goes
        when the running render settles (or now, if none runs), and the full-size
        render starts without the pause (no edit is coming)."""
        self._gesture = False
        if self._preview_held and not self._preview_busy:
            self._send_preview()
        self.render_full_now()

    def _on_preview_settled(self, generation: int) -> None:
        if generation == self.latest["preview"]:
            self._preview_busy = False
            if self._preview_held:
                self._send_preview()

    def _send_preview(self) -> None:
        self._preview_held = False
        if self.shape is None or self.document.image is None:
            return
        request = RenderRequest(
            generation=self.generation,
            sources=None,
            params=preview.preview_params(self.document.params, self.preview_scale),
            view=self.view,
            state=self.document.snapshot(),
            shape=self.shape,
        )
        self.latest["preview"] = request.generation
        self._preview_busy = True
        self.threads["preview"].submit(request)

    def _send_full(self) -> None:
        if self.document.image is None:
            return
        request = RenderRequest(
            generation=self.generation,
            sources=None,
            params=self.document.params,
            view=self.view,
            half=self._wants_half(),
            state=self.document.snapshot(),
        )
        self.latest["full"] = request.generation
        self.threads["full"].submit(request)

    def render_full_now(self) -> None:
        """Skip the pause before the full render (an edit ended)."""
        if self._full_timer.isActive():
            self._full_timer.stop()
            self._send_full()

    # -- results -----------------------------------------------------------------------
    def _on_frame(self, frame: Frame) -> None:
        if frame.generation != self.latest[frame.channel]:
            return  # stale: a newer request is on its way
        self.failures.pop(frame.channel, None)
        self.frameReady.emit(frame)

    def _on_failed(self, info) -> None:
        channel, generation, message = info
        if generation == self.latest[channel]:
            new = self.failures.get(channel) != message
            self.failures[channel] = message
            self.failed.emit(channel, message, new)

    # -- one-off jobs ------------------------------------------------------------------------
    def full_pipeline(self) -> AbstractContextManager[Pipeline]:
        """``with renderer.full_pipeline() as pipeline:`` in a job: the full-size
        pipeline and its cache (see ``RenderThread.borrow``)."""
        return self.threads["full"].borrow()


def lightness_histogram(image: np.ndarray, bins: int = 256) -> np.ndarray:
    """Normalised histogram of the HSL lightness I_L of ``image``."""
    counts, _ = np.histogram(lightness(image), bins=bins, range=(0.0, 1.0))
    return counts / max(counts.max(), 1)
