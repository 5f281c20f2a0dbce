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

Their caches are budgeted for the photo open (:mod:`pencilstudio.gui.memory`),
and emptied when another opens.

Each edit bumps one generation number; a frame is passed on only if it is the
latest of its channel, so a stale render never reaches the screen.
"""

from __future__ import annotations

import weakref
from contextlib import AbstractContextManager

import cv2
import numpy as np
from PySide6.QtCore import QObject, QTimer, Signal

from pencilstudio.core.brush import Box, union
from pencilstudio.core.color import lightness
from pencilstudio.core.pipeline import Pipeline, Sources
from pencilstudio.engine import render, sources_from
from pencilstudio.gui import preview
from pencilstudio.gui.document import Document
from pencilstudio.gui.jobs import Jobs
from pencilstudio.gui.memory import full_budget, limit_arenas, map_layers, preview_budget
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
    its pixels); edited in place by object strokes."""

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
        self._view_size = (1024, 768)
        self._small: dict | None = None  # the downscaled sources
        self._resizing: tuple[int, int] | None = None  # the preview shape being made
        self._resize_edits: list | None = None  # paint boxes edited meanwhile
        self._paint_due: list[Box] = []  # paint edited since the preview's copy was
        self._paint_of = None  # (weak reference) the paint layer the preview's copy is of
        self._shrinking = None  # (layer, shape) a job shrinks for the preview: sends wait
        self._shrink_running = False
        self._preview_box: Box | None | str = "all"
        self._tint_full: np.ndarray | None = None  # the objects' tint at full size
        self._tint_job = False  # a job makes it
        self._full_box: Box | None | str = "all"
        self._gesture = False  # a drag or stroke under way
        self._preview_busy = False
        self._preview_held = False
        limit_arenas()  # (before the render threads allocate)
        self.threads = {
            # (budgeted when a photo opens)
            "preview": RenderThread("preview", cache_bytes=0),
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
        document.paintChanged.connect(self._on_paint)
        document.objectsChanged.connect(self._on_objects)

    # -- what the window tells us ---------------------------------------------------
    def set_view_size(self, width: int, height: int) -> None:
        """The canvas size in device pixels: the preview resolution follows it.

        The photo and the paint are shrunk to the new size in a job (35-80 ms at
        12 MP); the old preview stays on screen until the new one is made, and paint
        edited meanwhile is brought over once it lands."""
        self._view_size = (width, height)
        doc = self.document
        if self._small is None or doc.image is None:
            return
        shape = preview.preview_shape(doc.image.shape, self._view_size)
        if shape == self._small["shape"]:
            self._resizing = self._resize_edits = None  # (a size asked for before is dropped)
            return
        if shape == self._resizing:
            return
        self._resizing = shape
        self._resize_edits = []
        image, paint = doc.image, doc.paint

        def shrink():
            return preview.downscale(image, shape), (
                None if paint is None else preview.downscale(paint, shape)
            )

        def shrunk(result) -> None:
            if self._resizing != shape or doc.image is not image:
                return  # another size was asked for since, or another photo opened
            small_image, small_paint = result
            edits, self._resizing, self._resize_edits = self._resize_edits, None, None
            if doc.paint is not paint or None in edits:  # a new layer, or edited whole
                small_paint = None if doc.paint is None else preview.downscale(doc.paint, shape)
            else:
                for box in edits:
                    preview.sync_region(doc.paint, small_paint, box)
            self._resized(shape, small_image, small_paint)

        self.jobs.run(shrink, shrunk)

    def _resized(self, shape, small_image, small_paint) -> None:
        was_full = self.preview_is_full
        # the same content at another size: same generation, so the full-size
        # frame stays current
        self._install_small(shape, small_image, small_paint)
        self.threads["preview"].forget()
        self.threads["preview"].rebudget(preview_budget(shape))
        self._preview_box = "all"
        self._send_preview()
        if was_full and not self.preview_is_full:
            # no full-size render ran while the preview was the full picture
            self._full_box = "all"
            self._send_full()

    def set_view(self, view: str) -> None:
        self.view = view
        self.invalidate()

    @property
    def preview_scale(self) -> float:
        """Preview width over full width."""
        if self._small is None:
            return 1.0
        return self._small["shape"][1] / self.document.image.shape[1]

    @property
    def preview_is_full(self) -> bool:
        """True when the photo is small enough for the preview to be full size."""
        return self._small is not None and self._small["image"] is self.document.image

    def shutdown(self) -> None:
        """Stop both workers; returns once no thread is left running."""
        self._full_timer.stop()
        for thread in self.threads.values():
            thread.stop()
            thread.rebudget(0)  # (its caches go now, not when the window is collected)

    # -- document changes -------------------------------------------------------------
    def _on_photo(self) -> None:
        self.failures.clear()
        self._tint_full = None  # (the canvas forgets it with the photo)
        for thread in self.threads.values():
            thread.forget()
        self._resizing = self._resize_edits = None
        self._rebuild_small()
        image = self.document.image
        # the old photo's stages go, and the caches fit this one
        self.threads["preview"].rebudget(preview_budget(self._small["shape"]))
        self.threads["full"].rebudget(full_budget(image.shape))
        map_layers(image.shape)
        half = self._wants_half()

        def before():
            full = to_bgrx(image)
            return full, half_size(full) if half else None

        def show(result):
            self.beforeReady.emit("full", result[0])
            if result[1] is not None:
                self.beforeReady.emit("half", result[1])

        self.jobs.run(before, show)
        sources, params = self.document.sources(), self.document.params

        def noise():  # measured by the full-size pipeline, which caches it for its renders
            with self.full_pipeline() as pipeline:
                return render(sources, params, ("noise",), pipeline=pipeline)["noise"]

        self.jobs.run(noise, self.noiseReady.emit)
        self.invalidate()

    def _wants_half(self) -> bool:
        """Whether a half-size copy lies between the preview and the full size."""
        return self.document.image.shape[1] // 2 > self._small["shape"][1]

    def _rebuild_small(self) -> None:
        self._paint_due = []
        image, paint = self.document.image, self.document.paint
        shape = preview.preview_shape(image.shape, self._view_size)
        small_paint = None if paint is None else preview.downscale(paint, shape)
        self._install_small(shape, preview.downscale(image, shape), small_paint)

    def _install_small(self, shape, small_image, small_paint) -> None:
        self._small = {"shape": shape, "image": small_image, "paint": small_paint}
        self._follow(self.document.paint)
        self._shrinking = None  # (its copy comes with the new preview sources)
        self._small_labels()
        self.beforeReady.emit("preview", to_bgrx(small_image))
        self.jobs.run(lambda: lightness_histogram(small_image), self.histogramReady.emit)

    def _small_labels(self, box: Box | None = None) -> None:
        """The labels at preview size (never averaged), and their tint; with
        ``box`` (full-size pixels where masks changed) both are redone there only,
        into copies (a render may still read the labels, the canvas shows the tint)."""
        doc, small = self.document, self._small
        labels, shape = doc.labels, small["shape"]
        old, tint = small.get("labels"), small.get("tint")
        colours = [o.colour for o in doc.objects if o.visible]
        if labels is None:
            small["labels"] = small["tint"] = None
        elif box is None or old is None or tint is None:
            small["labels"] = labels if labels.shape == shape else nearest(labels, shape)
            small["tint"] = object_tint(small["labels"], colours)
        else:
            if labels.shape != shape:
                y0, y1, x0, x1 = region = preview_region(labels.shape, shape, box)
                old = old.copy()
                old[y0:y1, x0:x1] = nearest(labels, shape, region)
            else:
                region, old = box, labels
            small["labels"], small["tint"] = old, object_tint(old, colours, region, into=tint)
        self.tintReady.emit(small["tint"])
        self._full_tint(box)

    def _full_tint(self, box: Box | None) -> None:
        """The tint at full size: remade in a job when the masks or the list changed
        whole (60-100 ms at 12 MP), redone in place inside ``box`` after a stroke."""
        doc = self.document
        labels = doc.labels
        if labels is None or self.preview_is_full:  # (then the preview's is full size)
            if self._tint_full is not None:
                self._tint_full = None
                self.fullTintReady.emit(None)
            return
        colours = [o.colour for o in doc.objects if o.visible]
        tint = self._tint_full
        if box is not None and tint is not None and not self._tint_job:
            object_tint(labels, colours, box, into=tint, in_place=True)
            self.fullTintReady.emit(tint)
            return
        if self._tint_job:
            return  # (it is made again when the running one lands: the labels changed)
        self._tint_job = True
        revision = doc.revision["labels"]

        def landed(made) -> None:
            self._tint_job = False
            if doc.labels is None or self.preview_is_full:
                return
            if doc.revision["labels"] != revision:  # edited meanwhile
                self._full_tint(None)
                return
            self._tint_full = made
            self.fullTintReady.emit(made)

        def failed(_reason) -> None:
            self._tint_job = False

        self.jobs.run(lambda: object_tint(labels, colours), landed, failed)

    def _on_objects(self, box: Box | None) -> None:
        """Object masks or the list changed: labels are not pointwise (rho looks
        across each boundary), so everything from rho on is rendered again."""
        if self._small is None:
            return
        self._small_labels(box)
        self.invalidate()

    def _on_paint(self, box: Box | None) -> None:
        small = self._small
        paint = self.document.paint
        if small is None:
            return
        if self._resize_edits is not None:  # for the preview being made at another size
            self._resize_edits.append(box)
        if self.preview_is_full:  # the preview is the full-size render
            small["paint"] = paint
            self.invalidate(box=box, preview_box=box)
            return
        if box is None:
            small["paint"] = None if paint is None else preview.downscale(paint, small["shape"])
            self._follow(paint)
            self._paint_due = []
            self.invalidate()
            return
        if small["paint"] is None:  # the layer was just created empty
            small["paint"] = np.zeros((*small["shape"], 2), np.float32)
            self._follow(paint)
        elif box == (0, paint.shape[0], 0, paint.shape[1]) and not self._follows(paint):
            # another layer put in whole (invert, Clear, their undo and redo): shrunk in
            # a job (15-45 ms at 12 MP), the preview sent once it lands
            self._paint_due = []
            self._shrinking = (paint, small["shape"])
            self._shrink()
            self.invalidate()
            return
        # brought to the preview's copy when the preview is sent (_sync_paint): the
        # moves of a stroke between two preview renders (paced to them) are shrunk
        # together where they overlap, not once each -- 13-30 % of the GUI thread's
        # samples in a 4 MP soak's long stalls were this resize
        self._paint_due = _fold(self._paint_due, box)
        sy, sx = small["shape"][0] / paint.shape[0], small["shape"][1] / paint.shape[1]
        self.invalidate(box=box, preview_box=preview.scale_box(box, sy, sx, small["shape"]))

    def _follow(self, paint) -> None:
        self._paint_of = None if paint is None else weakref.ref(paint)

    def _follows(self, paint) -> bool:
        return self._paint_of is not None and self._paint_of() is paint

    def _shrink(self) -> None:
        """Shrink the layer :attr:`_shrinking` names in a job, one at a time (an
        undo burst shrinks the layer it ends on)."""
        if self._shrink_running:
            return
        self._shrink_running = True
        value = self._shrinking
        self.jobs.run(
            lambda: preview.downscale(*value),
            lambda small: self._shrunk(value, small),
            lambda _message: self._shrunk(value, None),
            bound=False,  # (always lands: the next shrink waits for it)
        )

    def _shrunk(self, value, small_paint) -> None:
        self._shrink_running = False
        if self._shrinking is None:  # another photo or preview size since
            return
        if value is not self._shrinking:  # another layer came meanwhile
            self._shrink()
            return
        self._shrinking = None
        paint, shape = value
        if small_paint is None:  # (the job failed: here, then)
            small_paint = preview.downscale(paint, shape)
        self._small["paint"] = small_paint  # (edits since are synced when it is sent)
        self._follow(paint)
        if self._preview_held and not self._preview_busy:
            self._send_preview()

    def _sync_paint(self) -> None:
        """Bring the preview's paint up to date where the paint was edited since."""
        boxes, self._paint_due = self._paint_due, []
        small, paint = self._small, self.document.paint
        if small is None or paint is None or small["paint"] is None:
            return
        if small["paint"] is not paint:  # (not when the preview is the full size)
            for box in boxes:
                preview.sync_region(paint, small["paint"], box)

    def invalidate(self, box: Box | None = None, preview_box: Box | None = None):
        """A new generation: submit the preview, schedule the full render.

        ``box`` / ``preview_box``: the only region that changed (paint edits).
        """
        if self.document.image is None:
            return
        self.generation += 1
        self._preview_box = _merge(self._preview_box, preview_box)
        if self._gesture and self._preview_busy:
            self._preview_held = True  # sent when the running render settles
        else:
            self._send_preview()
        if not self.preview_is_full:
            self._full_box = _merge(self._full_box, box)
            self._full_timer.start()
            self.threads["full"].cancel()  # stale now: leave the cores to the preview

    # -- requests -------------------------------------------------------------------
    def _small_sources(self) -> Sources:
        doc, small = self.document, self._small
        shape = small["shape"]
        return sources_from(
            small["image"],
            doc.texture,  # the same tile: the texture grid does not depend on the size
            labels=small["labels"],
            paint=small["paint"],
            keys={
                "image": ("image", doc.revision["image"], shape),
                "texture": ("texture", doc.params.texture),
                "labels": None
                if small["labels"] is None
                else ("labels", doc.revision["labels"], shape),
                "rho_paint": None
                if small["paint"] is None
                else ("paint", doc.revision["paint"], shape),
            },
        )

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
        if self._shrinking is not None:  # the preview's paint is being made
            self._preview_held = True
            return
        self._preview_held = False
        if self._small is None:
            return
        self._sync_paint()
        box, self._preview_box = self._preview_box, None
        request = RenderRequest(
            generation=self.generation,
            sources=self._small_sources(),
            params=preview.preview_params(self.document.params, self.preview_scale),
            view=self.view,
            box=None if box == "all" else box,
        )
        self.latest["preview"] = request.generation
        self._preview_busy = True
        self.threads["preview"].submit(request)

    def _send_full(self) -> None:
        if self.document.image is None:
            return
        box, self._full_box = self._full_box, None
        request = RenderRequest(
            generation=self.generation,
            sources=self.document.sources(),
            params=self.document.params,
            view=self.view,
            box=None if box == "all" else box,
            half=self._wants_half(),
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


def _area(box: Box) -> int:
    return max(box[1] - box[0], 0) * max(box[3] - box[2], 0)


def _fold(boxes: list[Box], box: Box) -> list[Box]:
    """``boxes`` with ``box`` added: into the last one when their union is no larger
    than the two apart (the dabs of a large brush), else as one more (a long stroke's
    boxes along its path, whose union would be mostly untouched)."""
    if boxes:
        last = boxes[-1]
        merged = union(last, box)
        if _area(merged) <= _area(last) + _area(box):
            return [*boxes[:-1], merged]
    return [*boxes, box]


def _merge(pending, box):
    """Fold a changed box into what is pending ("all" when anything changed)."""
    if pending == "all" or box is None:
        return "all"
    return union(pending, box)


def lightness_histogram(image: np.ndarray, bins: int = 256) -> np.ndarray:
    """Normalised histogram of the HSL lightness I_L of ``image``."""
    counts, _ = np.histogram(lightness(image), bins=bins, range=(0.0, 1.0))
    return counts / max(counts.max(), 1)


#: tint opacity inside an object, and on its outline
TINT_FILL, TINT_EDGE = 0.45, 1.0


def nearest(labels: np.ndarray, shape: tuple[int, int], box: Box | None = None) -> np.ndarray:
    """``labels`` resized to ``shape`` by picking the nearest pixel (never averaged);
    with ``box`` (in the resized pixels), only that part of the result.

    Output pixel ``(i, j)`` is input pixel ``(floor(i H / h), floor(j W / w))``, so
    a box of the result equals that box of the whole result.
    """
    y0, y1, x0, x1 = (0, shape[0], 0, shape[1]) if box is None else box
    rows = (np.arange(y0, y1) * labels.shape[0]) // shape[0]
    cols = (np.arange(x0, x1) * labels.shape[1]) // shape[1]
    # whole rows first, then the columns of the few rows kept: 4x faster than one
    # gather of (rows, cols) pairs (2.1 -> 0.5 ms at 4 MP), and the same pixels;
    # take keeps rows in memory order, where [:, cols] gives column order, which
    # OpenCV copies and the tint walks across (its tint 3.8 -> 1.3 ms at 0.8 MP)
    return labels[rows].take(cols, axis=1)


def preview_region(full: tuple[int, ...], shape: tuple[int, int], box: Box) -> Box:
    """The preview pixels (of a ``shape`` preview of a ``full`` photo) whose nearest
    full-size pixel (:func:`nearest`) lies in ``box``."""
    (h, w), (sh, sw) = full[:2], shape
    y0, y1, x0, x1 = box
    # the i with y0 <= floor(i h / sh) < y1 are ceil(y0 sh / h) <= i < ceil(y1 sh / h)
    return -(-y0 * sh // h), -(-y1 * sh // h), -(-x0 * sw // w), -(-x1 * sw // w)


def object_tint(
    labels: np.ndarray,
    colours,
    box: Box | None = None,
    into: np.ndarray | None = None,
    *,
    in_place: bool = False,
) -> np.ndarray:
    """Premultiplied BGRA: each depth label in its object's colour, stronger on
    the outlines so that touching objects stay apart; clear on the background.

    ``colours[k - 1]`` is the (r, g, b) of label ``k``. With ``box`` and ``into``
    (the tint of the labels before they changed inside ``box`` only), a copy of
    ``into`` (``in_place``: ``into`` itself) redone around the box: the same as
    the whole tint.
    """
    if box is None or into is None:
        return _tint(labels, colours)
    h, w = labels.shape

    def grown(by):  # the outline test looks one pixel around
        return max(box[0] - by, 0), min(box[1] + by, h), max(box[2] - by, 0), min(box[3] + by, w)

    (y0, y1, x0, x1), (py0, py1, px0, px1) = grown(1), grown(2)
    out = into if in_place else into.copy()
    if y0 < y1 and x0 < x1:
        part = _tint(labels[py0:py1, px0:px1], colours)
        out[y0:y1, x0:x1] = part[y0 - py0 : y1 - py0, x0 - px0 : x1 - px0]
    return out


def _tint(labels: np.ndarray, colours) -> np.ndarray:
    colour = np.zeros((len(colours) + 1, 4), np.float32)
    for k, (r, g, b) in enumerate(colours, start=1):
        colour[k] = (b, g, r, 255)
    # one premultiplied uint8 table: labels 0..n filled, n+1..2n+1 on an outline
    table = np.concatenate([colour * np.float32(TINT_FILL), colour * np.float32(TINT_EDGE)])
    table = (table + np.float32(0.5)).astype(np.uint8).view(np.uint32)[:, 0]  # a pixel a row
    kernel = np.ones((3, 3), np.uint8)
    edge = cv2.dilate(labels, kernel) != cv2.erode(labels, kernel)
    index = labels.astype(np.uint16)
    index[edge] += len(colours) + 1  # (label 0 is clear either way)
    return np.take(table, index).view(np.uint8).reshape(*labels.shape, 4)
