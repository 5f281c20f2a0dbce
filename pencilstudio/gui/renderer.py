"""Keeps the preview and the full-resolution tiles of the view in step with the
document.

Two workers, each with its own Pipeline and cache (darktable's preview pipe and
its darkroom's region of interest):

* ``preview`` (:class:`~pencilstudio.gui.worker.RenderThread`): the document
  downscaled to the canvas' resolution, the drawing at Fit and below. Every edit
  submits to it at once, and a newer request cancels the running one.
* ``full`` (:class:`~pencilstudio.gui.worker.TileThread`): zoomed in past the
  preview's scale, the tiles of the view at full resolution
  (:mod:`pencilstudio.gui.board`), nearest the centre first; panning asks for the
  tiles it exposes. An edit restamps the tiles it leaves alone (a stroke's box,
  grown by how far the drawing changes around it: ``pipeline.reach``) and asks
  for the others again. Nothing renders the whole photo at full resolution. Its
  cache keeps the tiles' stages at 100 % and closer only: a view of a coarser
  level covers 4**level times its pixels, more than the cache holds.

During a gesture (a slider drag, a brush stroke) requests are paced instead:
the newest waits until the running render has finished, so that renders finish
and the picture follows the hand. Zoomed in, the preview of an edit waits for
its tiles: they cover the view, and the cores go to what is seen first. So does
a photo's first preview when the view zooms in before it is made (100 % pressed
as the photo opens): it stops at its next stage and follows the tiles.

Each request carries a snapshot of the document (tile tables, taken in
microseconds); each worker's :class:`~pencilstudio.gui.feed.Feed` makes its
sources from it on the worker's thread. Each edit bumps one generation number;
a frame is passed on only if it is the latest of its channel, and a tile only if
no edit since touched it, so a stale render never reaches the screen.
"""

from __future__ import annotations

from collections import deque
from contextlib import AbstractContextManager

import numpy as np
from PySide6.QtCore import QObject, Signal

from pencilstudio.core.color import lightness
from pencilstudio.core.grid import shrink_image
from pencilstudio.core.pipeline import Pipeline, Sources, reach
from pencilstudio.engine import Drawing
from pencilstudio.gui import preview
from pencilstudio.gui.board import Board, Tile, keys_in, level_for, meets
from pencilstudio.gui.document import Document
from pencilstudio.gui.feed import Feed
from pencilstudio.gui.jobs import Jobs
from pencilstudio.gui.memory import preview_budget, tile_budget
from pencilstudio.gui.worker import Frame, RenderRequest, RenderThread, TileThread, to_bgrx

#: tiles of the view's size the board keeps (the view's, and some to pan back to)
BOARD_VIEWS = 3
#: edits remembered, to tell whether a tile rendered for an older one still holds
CHANGES_KEPT = 256


class Renderer(QObject):
    """Signals: frameReady(Frame) (the preview's, and each tile's), progressed(tuple),
    failed(channel, message, new) when the newest render of a channel failed
    (``new``: not the failure it already stands in, see :attr:`failures`),
    beforeReady(BGRX array) with the photo at the preview's size,
    histogramReady(ndarray) with the photo's lightness histogram,
    noiseReady(float) with the photo's measured noise (the tile pipeline's, cached),
    tintReady(BGRA array or None) with the objects in their colours (preview size),
    idle() when the last render in flight settled, none held back (:attr:`rendering`).

    :attr:`board` holds the tiles of the view (:class:`~pencilstudio.gui.board.Board`),
    for the canvas to draw."""

    frameReady = Signal(object)
    progressed = Signal(object)
    failed = Signal(str, str, bool)
    beforeReady = Signal(object)
    histogramReady = Signal(object)
    noiseReady = Signal(object)
    tintReady = Signal(object)
    idle = Signal()

    def __init__(self, document: Document, jobs: Jobs, parent=None):
        super().__init__(parent)
        self.document = document
        self.jobs = jobs
        self.view = "drawing"
        self.generation = 0
        self.latest = {"preview": 0, "full": 0}
        #: channel -> why its newest render failed; gone with its next frame or photo
        self.failures: dict[str, str] = {}
        self.shape: tuple[int, int] | None = None  # the preview's
        self.board = Board(parent=self)
        self._view_size = (1024, 768)
        self._scale = 0.0  # screen pixels per photo pixel, and the photo box in view
        self._box: tuple[int, int, int, int] = (0, 0, 0, 0)
        self._changes: deque = deque(maxlen=CHANGES_KEPT)  # (generation, region)
        self._asked: tuple | None = None  # the last tile request: (generation, view, keys)
        self._wanted: tuple = (None, [])  # (shape, box, level) -> its tiles (wanted())
        self._photo = 0  # the first generation of the photo open
        self._previewed = 0  # the generation of the last preview passed on
        self._gesture = False  # a drag or stroke under way
        self._busy = {"preview": False, "full": False}
        self._held = {"preview": False, "full": False}
        feed = Feed(self)
        feed.shrunk.connect(self._on_shrunk)
        feed.tinted.connect(self._on_tinted)
        self.threads = {
            # (budgeted when a photo opens)
            "preview": RenderThread("preview", cache_bytes=0, feed=feed),
            "full": TileThread("full", cache_bytes=0),
        }
        for channel, thread in self.threads.items():
            thread.frameReady.connect(self._on_frame)
            thread.progressed.connect(self.progressed)
            thread.failed.connect(self._on_failed)
            thread.settled.connect(lambda generation, c=channel: self._on_settled(c, generation))
            thread.start()
        document.photoChanged.connect(self._on_photo)
        document.paramsChanged.connect(lambda old, new: self.invalidate())
        document.paintChanged.connect(lambda box: self.invalidate(self._reached(box, "rho_paint")))
        document.objectsChanged.connect(lambda box: self.invalidate(self._reached(box, "labels")))

    # -- what the window tells us ---------------------------------------------------
    def set_view_size(self, width: int, height: int) -> None:
        """The canvas size in device pixels: the preview resolution follows it.

        The preview worker shrinks the photo and the layers to the new size; the
        old preview stays on screen until the new one is made."""
        self._view_size = (width, height)
        doc = self.document
        if self.shape is None or doc.image is None:
            return
        self._budget_tiles(keep=True)
        shape = preview.preview_shape(doc.image.shape, self._view_size)
        if shape == self.shape:
            return
        self.shape = shape
        # the same content at another size: same generation, so the tiles stay current
        self.threads["preview"].forget()
        self.threads["preview"].rebudget(preview_budget(shape))
        self._send_preview()
        if self.preview_is_full:
            self._on_shrunk((self.generation, shrink_image(doc.image, doc.shape)))
        self._send_tiles()

    def set_view_box(self, scale: float, box: tuple[int, int, int, int]) -> None:
        """What the canvas shows: ``scale`` device pixels per photo pixel over the
        photo pixels ``box`` (y0, y1, x0, x1). Past the preview's scale, the tiles
        of the view are asked for (those it has not got)."""
        self._scale, self._box = scale, box
        if self.level is not None and self._busy["preview"] and self._previewed < self._photo:
            # no preview of this photo yet: the tiles go first, the preview after them
            self.threads["preview"].cancel()
            self._held["preview"] = True
        self._send_tiles()
        self._flush()  # (zoomed out: a preview held for the tiles goes)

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

    @property
    def level(self) -> int | None:
        """The level of the tiles the view wants (None: the preview suffices)."""
        if self.shape is None or self.preview_is_full:
            return None
        if self._scale * 0.98 <= self.preview_scale:
            return None
        return level_for(self._scale)

    def wanted(self) -> list:
        """The tiles of the view, nearest its centre first (none at Fit); worked out
        once per view (asked as each tile lands)."""
        level = self.level
        if level is None:
            return []
        view = (self.document.shape, self._box, level)
        if self._wanted[0] != view:
            self._wanted = (view, keys_in(*view))
        return list(self._wanted[1])

    @property
    def rendering(self) -> bool:
        """Whether a render is in flight (the preview's or the tiles')."""
        return any(self._busy.values())

    def shows(self, generation: int, shown_preview: int) -> bool:
        """Whether the view shows ``generation`` throughout: zoomed in, every tile
        the view wants is of it (they cover the view); else the preview on screen
        (of generation ``shown_preview``) is."""
        wanted = self.wanted()
        if wanted:
            return all(self.board.current(k, generation) for k in wanted)
        return shown_preview >= generation

    def shutdown(self) -> None:
        """Stop both workers; returns once no thread is left running."""
        for thread in self.threads.values():
            thread.stop()
            thread.rebudget(0)  # (its caches go now, not when the window is collected)

    # -- document changes -------------------------------------------------------------
    def _reached(self, box, source: str):
        """The drawing's region that changes where ``source`` changed in ``box``
        (None: everywhere): the box grown by the reach of the stages on the way,
        and a pixel more for the objects' tint (its outlines)."""
        doc = self.document
        if box is None or doc.image is None:
            return None
        far = reach(doc.params, doc.shape, source)
        if far is None:
            return None
        far += 1 if source == "labels" else 0
        y0, y1, x0, x1 = box
        return y0 - far, y1 + far, x0 - far, x1 + far

    def _on_photo(self) -> None:
        self.failures.clear()
        for thread in self.threads.values():
            thread.forget()
        image = self.document.image
        self.shape = preview.preview_shape(image.shape, self._view_size)
        self._photo = self.generation + 1
        self._changes.clear()
        self.board.clear()
        # the old photo's stages go, and the caches fit this one
        self.threads["preview"].rebudget(preview_budget(self.shape))
        self._budget_tiles(keep=False)
        if self.preview_is_full:
            self._on_shrunk((self._photo, shrink_image(image, image.shape[:2])))
        state = self.document.snapshot()
        sources = Sources(image, state.texture, keys=state.keys)  # (the photo's noise only)

        def noise():  # measured by the tile pipeline, which keeps it for its renders
            with self.full_pipeline() as pipeline:
                drawing = Drawing(sources, state.params, pipeline=pipeline)
                return drawing.region((0, 1, 0, 1), ("noise",))["noise"]

        self.jobs.run(noise, self.noiseReady.emit)
        self.invalidate()

    def _budget_tiles(self, *, keep: bool) -> None:
        """The tile cache and the board fit the view (``keep``: of the same photo)."""
        view = self._view_size[::-1]
        self.threads["full"].rebudget(tile_budget(view, self.document.shape), keep=keep)
        self.board.budget = BOARD_VIEWS * view[0] * view[1] * 16

    def _on_shrunk(self, made) -> None:
        """The preview worker made the photo at the preview's size."""
        generation, small = made
        if generation < self._photo:
            return  # (of the photo before)
        self.beforeReady.emit(to_bgrx(small))
        self.jobs.run(lambda: lightness_histogram(small), self.histogramReady.emit)

    def _on_tinted(self, made) -> None:
        generation, tint = made
        if generation >= self._photo:
            self.tintReady.emit(tint)

    def invalidate(self, region=None) -> None:
        """A new generation, changing the drawing within ``region`` (None: all of
        it): submit the preview and the tiles it touched."""
        if self.document.image is None:
            return
        self.generation += 1
        self._changes.append((self.generation, region))
        self.board.advance(self.generation, region)
        self._held["preview"] = self._held["full"] = True
        self._flush(now=True)

    # -- requests -------------------------------------------------------------------
    def begin_gesture(self) -> None:
        """A drag or stroke starts: pace requests to the renders."""
        self._gesture = True

    def end_gesture(self) -> None:
        """It ended: edits cancel running renders again; what is held back goes
        when the running render settles (or now, if none runs)."""
        self._gesture = False
        self._flush()

    def _on_settled(self, channel: str, generation: int) -> None:
        if generation == self.latest[channel]:
            self._busy[channel] = False
            self._flush()
            if not self.rendering:
                self.idle.emit()

    def _flush(self, *, now: bool = False) -> None:
        """Send what is held back and may go: to a busy worker only ``now`` (an
        edit, whose request cancels the running one) and outside a gesture; zoomed
        in, the preview once the tiles are in (it lies under them: the cores go to
        what is seen first)."""
        for channel in ("full", "preview"):
            if not self._held[channel]:
                continue
            if self._busy[channel] and (self._gesture or not now):
                continue
            if channel == "preview" and self.level is not None and self._busy["full"]:
                continue
            self._send(channel)

    def _send(self, channel: str) -> None:
        (self._send_preview if channel == "preview" else self._send_tiles)()

    def _send_preview(self) -> None:
        self._held["preview"] = False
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
        self._busy["preview"] = True
        self.threads["preview"].submit(request)

    def _send_tiles(self) -> None:
        """Ask for the tiles of the view not current yet (none: stop what runs)."""
        self._held["full"] = False
        if self.shape is None or self.document.image is None:
            return
        if self.board.level != self.level:
            # a view of level k covers 4**k times its pixels: past level 0 one state's
            # stages overflow the tile cache before the next state could reuse them
            self.threads["full"].cache_boxes(self.level == 0)
            self.board.set_level(self.level)
        keys = tuple(k for k in self.wanted() if not self.board.current(k, self.generation))
        asked = (self.generation, self.view, keys)
        if asked == self._asked or (not keys and not self._busy["full"]):
            return
        self._asked = asked
        request = RenderRequest(
            generation=self.generation,
            sources=None,
            params=self.document.params,
            view=self.view,
            state=self.document.snapshot(),
            tiles=keys,
        )
        self.latest["full"] = request.generation
        self._busy["full"] = bool(keys)
        self.threads["full"].submit(request)

    # -- results -----------------------------------------------------------------------
    def _on_frame(self, frame: Frame) -> None:
        if frame.key is not None:
            self._on_tile(frame)
            return
        if frame.generation != self.latest[frame.channel]:
            return  # stale: a newer request is on its way
        self.failures.pop(frame.channel, None)
        self._previewed = frame.generation
        self.frameReady.emit(frame)
        self.board.drop_before(frame.generation)  # (tiles older than it are never drawn)

    def _on_tile(self, frame: Frame) -> None:
        """A tile lands, current now if no edit since touched it."""
        if frame.view != self.view or frame.key[0] != self.board.level:
            return
        if frame.generation < self.generation:
            since = [r for g, r in self._changes if g > frame.generation]
            if len(since) < self.generation - frame.generation or any(
                meets(frame.box, r) for r in since
            ):
                return  # (touched since, or too long ago to tell)
        self.failures.pop("full", None)
        tile = Tile(
            frame.key,
            frame.box,
            self.generation,
            frame.image,
            frame.overlay,
            frame.tint,
            frame.before,
        )
        self.board.put(tile, keep=self.wanted())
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
        (tile) pipeline and its cache (see ``RenderThread.borrow``)."""
        return self.threads["full"].borrow()


def lightness_histogram(image: np.ndarray, bins: int = 256) -> np.ndarray:
    """Normalised histogram of the HSL lightness I_L of ``image``."""
    counts, _ = np.histogram(lightness(image), bins=bins, range=(0.0, 1.0))
    return counts / max(counts.max(), 1)
