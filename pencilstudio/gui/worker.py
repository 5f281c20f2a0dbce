"""The render worker: one thread that runs a Pipeline off the GUI thread.

The GUI submits frozen :class:`RenderRequest` objects stamped with a
generation number. The worker keeps only the latest one: a newer request
makes the running run stop at its next stage boundary (``Pipeline.run``'s
``cancelled``), and requests that were never started are simply replaced.
Results cross back as :class:`Frame` objects through ``Signal(object)``.

A request of the editor carries a snapshot of the document
(:class:`~pencilstudio.gui.document.Snapshot`): the worker's
:class:`~pencilstudio.gui.feed.Feed` makes it into arrays on the worker's thread,
and says where they changed since the last request. (A request may carry its
sources and that box itself.) The worker folds those boxes together from the
last run it completed, and passes them to ``Pipeline.run(update_from=...,
box=...)`` so the pointwise stages are recomputed only there.

A :class:`TileThread` renders the tiles of the view at full resolution
(:mod:`pencilstudio.gui.board`), one frame each, two at once, from regions of
one drawing per state (:class:`pencilstudio.engine.Drawing`): their global
stages once, their local ones cached by box, so the same tile of the next state
recomputes only what the edit changed.

A one-off job that needs a worker's pipeline borrows it with
:meth:`RenderThread.borrow` from its own thread: it waits for the running render
and goes before any render not yet started.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import contextmanager
from dataclasses import dataclass, field

import cv2
import numpy as np
from PySide6.QtCore import QThread, Signal

from pencilstudio.allocator import release_freed
from pencilstudio.core.brush import Box, union
from pencilstudio.core.params import Params
from pencilstudio.core.pipeline import LAYERS, Cancelled, Pipeline, Sources, image_box
from pencilstudio.core.threads import budget as thread_budget
from pencilstudio.core.tiles import Tiles
from pencilstudio.engine import Drawing
from pencilstudio.gui import preview
from pencilstudio.gui.board import tile_box
from pencilstudio.gui.feed import ALL as _ALL  # a dirty region covering everything
from pencilstudio.gui.feed import Feed
from pencilstudio.gui.jobs import background_priority, describe
from pencilstudio.gui.memory import IDLE_TRIM_S, KEEP_FREED

#: Overlay colours of the rho mask: toward 0 (the minimal operator) and toward 1.
OVERLAY_RGB = (255, 96, 32)
OVERLAY_ONE_RGB = (40, 70, 255)
#: how strongly rho = 0 shows where it is automatic (hand paint shows at 1)
OVERLAY_AUTO = 0.5


@dataclass(frozen=True)
class RenderRequest:
    """What to render.

    generation : edits are numbered; a frame is shown only if it is the latest.
    sources : what to render; or None, made from ``state`` by the worker's feed.
    box : region (y0, y1, x0, x1) where ``sources`` differ from the previous
        request of this worker, or None if anything may differ (with ``state``:
        the feed says).
    state : the document's snapshot to render (instead of ``sources``).
    shape : the size to render ``state`` at (None: full size).
    tiles : the keys of the tiles to render, in order (a :class:`TileThread`'s).
    """

    generation: int
    sources: Sources | None
    params: Params
    view: str = "drawing"
    box: Box | None = None
    state: object = None
    shape: tuple[int, int] | None = None
    tiles: tuple = ()


@dataclass(frozen=True)
class Frame:
    """A finished render, ready to show.

    image : (h, w, 4) uint8, BGRX (QImage.Format_RGB32) of the viewed layer.
    overlay : (h, w, 4) uint8, premultiplied BGRA of the rho overlay.
    layers : the pipeline's read-only float32 outputs (of a tile rendered in parts,
        :func:`parts`: none).
    box : the part that differs from the worker's previous frame (None: all of it);
        of a tile, the photo pixels it covers.
    key : the tile's (level, row, column); None for a whole frame.
    tint, before : of a tile, the objects' tint (premultiplied BGRA, None without
        objects) and the photo (BGRX), at its level as ``image``.
    """

    channel: str
    generation: int
    view: str
    image: np.ndarray
    overlay: np.ndarray
    layers: dict = field(repr=False)
    seconds: float = 0.0
    computed: tuple[str, ...] = ()
    box: Box | None = None
    key: tuple | None = None
    tint: np.ndarray | None = None
    before: np.ndarray | None = None


def _part(layer, box: Box) -> np.ndarray:
    """The box of a layer: an array's, or a layer of tiles' put together."""
    if isinstance(layer, Tiles):
        return layer.read(box)
    y0, y1, x0, x1 = box
    return layer[y0:y1, x0:x1]


def shrunk(image: np.ndarray | None, level: int) -> np.ndarray | None:
    """``image`` area-averaged ``2**level`` times smaller (a last part cell kept)."""
    if image is None or level == 0:
        return image
    h, w = image.shape[:2]
    size = (-(-w >> level), -(-h >> level))
    return cv2.resize(image, size, interpolation=cv2.INTER_AREA)


#: Threads rendering the tiles of a view at once, at most (after a state's global
#: stages, which its first tile computes on every core)
TILE_THREADS = 2

#: A request's tiles after its first are passed on together as this much time
#: passes (s), and its last at once: each frame passed on alone cost the GUI thread
#: a paint of the canvas, the 30 tiles of a 1600 x 1000 view coming 2-4 ms apart
FRAME_PACE_S = 0.02

#: Photo pixels on a side of the parts a tile of a coarse level is rendered in: a
#: tile of level 2 covers 1024 x 1024 photo pixels, one of level 3 2048 x 2048, and
#: the stages of one box at full resolution are some twenty float planes of it
PART = 512


def parts(box: Box, level: int) -> list[Box]:
    """The boxes the tile of ``level`` over ``box`` (photo pixels) is rendered in,
    whose images shrunk ``2**level`` times and put side by side are the tile's
    shrunk whole, bit for bit: its rows and its columns cut every :data:`PART`
    from its corner. An area average by a whole factor makes each pixel from its
    own block, and the cuts lie on blocks; a side that is no multiple of
    ``2**level`` (at the photo's edge: its last block is cut short, and the
    average is taken over the whole side) is left uncut.

    Examples
    --------
    >>> parts((0, 1024, 0, 1024), 2)
    [(0, 512, 0, 512), (0, 512, 512, 1024), (512, 1024, 0, 512), (512, 1024, 512, 1024)]
    >>> parts((0, 1024, 2048, 2651), 2)  # (603 columns: cut across only)
    [(0, 512, 2048, 2651), (512, 1024, 2048, 2651)]
    """
    y0, y1, x0, x1 = box
    block = 1 << level

    def cuts(a: int, b: int) -> list[tuple[int, int]]:
        if (b - a) % block:
            return [(a, b)]
        return [(c, min(c + PART, b)) for c in range(a, b, PART)]

    return [(a, b, c, d) for a, b in cuts(y0, y1) for c, d in cuts(x0, x1)]


def to_bgrx(layer: np.ndarray) -> np.ndarray:
    """A float [0, 1] layer, (h, w) or (h, w, 3) RGB, as uint8 BGRX (an 8-bit
    layer as it is: the same bytes as through its floats)."""
    u8 = layer if layer.dtype == np.uint8 else cv2.convertScaleAbs(layer, alpha=255.0)
    code = cv2.COLOR_GRAY2BGRA if u8.ndim == 2 else cv2.COLOR_RGB2BGRA
    return cv2.cvtColor(u8, code)


def view_image(view: str, layers: dict, shape: tuple[int, int]) -> np.ndarray:
    """The layer the user looks at, as BGRX. D is shown dark-on-white."""
    if view == "outline_strength":
        return to_bgrx(1.0 - layers["outline_strength"])
    if view == "rho":
        rho = layers["rho"]
        return to_bgrx(np.ones(shape, np.float32) if rho is None else rho)
    return to_bgrx(layers[view])


def rho_overlay(
    rho: np.ndarray | None, paint: np.ndarray | None, shape: tuple[int, int]
) -> np.ndarray:
    """Premultiplied BGRA of the operator mask: where the automatic rho (from saliency
    or objects) is 0, orange at :data:`OVERLAY_AUTO`; hand paint at full strength,
    orange toward 0 and blue toward 1, so that a stroke shows whatever it paints over;
    clear elsewhere.

    ``rho`` is the composed mask (None: 1 everywhere), ``paint`` the hand layer
    (value, coverage), as ``core.mask.compose_rho`` takes them.
    """
    if rho is None:  # (then nothing is painted either)
        return np.zeros((*shape, 4), np.uint8)
    free = cv2.convertScaleAbs(rho, alpha=-255.0, beta=255.0)  # 1 - rho, in 8 bits
    if paint is None:
        zero, one = cv2.convertScaleAbs(free, alpha=OVERLAY_AUTO), None
    else:
        value, cover = cv2.split(cv2.convertScaleAbs(paint, alpha=255.0))
        one = cv2.multiply(cover, value, scale=1 / 255)  # painted toward 1
        painted_zero = cv2.subtract(cover, one)
        # rho = auto (1 - cover) + value cover: the automatic zeros where nothing is
        # painted are (1 - rho) - (painted toward 0), saturated at 0
        zero = cv2.addWeighted(cv2.subtract(free, painted_zero), OVERLAY_AUTO, painted_zero, 1, 0)
    planes = []
    for toward_zero, toward_one in zip(OVERLAY_RGB[::-1], OVERLAY_ONE_RGB[::-1], strict=True):
        plane = cv2.convertScaleAbs(zero, alpha=toward_zero / 255)
        if one is not None:
            plane = cv2.addWeighted(zero, toward_zero / 255, one, toward_one / 255, 0)
        planes.append(plane)
    return cv2.merge([*planes, zero if one is None else cv2.add(zero, one)])


class RenderThread(QThread):
    """A worker thread owning one :class:`Pipeline` (one resolution).

    Signals
    -------
    frameReady(Frame)
    progressed(tuple)   (channel, generation, stage, done, total)
    failed(tuple)       (channel, generation, message)
    settled(int)        a render request ended (finished, cancelled or failed)
    """

    frameReady = Signal(object)
    progressed = Signal(object)
    failed = Signal(object)
    settled = Signal(int)

    def __init__(self, channel: str, *, cache_bytes: int, feed: Feed | None = None, parent=None):
        super().__init__(parent)
        self.setObjectName(f"render-{channel}")
        self.channel = channel
        self.pipeline = Pipeline(cache_bytes=cache_bytes)
        self.feed = feed if feed is not None else Feed(tint=False)
        self._cond = threading.Condition()
        self._pending: RenderRequest | None = None
        self._borrowers = 0  # jobs waiting for the pipeline
        self._lent = False  # a job has it
        self._rendering = False
        self._stopping = False
        self._cancel = False
        # the last completed run and what changed since (guarded by _cond)
        self._base: RenderRequest | None = None
        self._dirty: Box | str | None = None
        self._last_frame: Frame | None = None  # the base's, to patch box updates into
        self._rho_key: str | None = None  # the cache key of its rho
        # a new cache budget, and whether to empty the cache, set when the pipeline is free
        self._budget: tuple[int, bool] | None = None
        self._trimmed = True  # nothing rendered since the freed memory was returned
        self._release = False  # the emptied cache's memory is to go back (by this thread)
        self.running_generation: int | None = None

    @property
    def pending_generation(self) -> int | None:
        """The generation of the request waiting to start (None: none waits)."""
        pending = self._pending
        return None if pending is None else pending.generation

    @property
    def waiting_jobs(self) -> int:
        """How many jobs wait to borrow the pipeline (:meth:`borrow`)."""
        return self._borrowers

    # -- GUI thread -----------------------------------------------------------
    def submit(self, request: RenderRequest) -> None:
        """Queue a render; it replaces any request not yet started."""
        with self._cond:
            if request.state is not None:  # (the feed says what changed, when it runs)
                pass
            elif request.box is None or self._dirty == _ALL:
                self._dirty = _ALL
            else:
                self._dirty = union(self._dirty, request.box)
            self._pending = request
            self._cancel = False  # (a cancel stops what was asked before it)
            self._cond.notify_all()

    @contextmanager
    def borrow(self) -> Iterator[Pipeline]:
        """The pipeline, for a one-off job on another thread (its cache is this
        worker's): waits for the running render; no render starts until it is back."""
        with self._cond:
            self._borrowers += 1
            while self._rendering or self._lent:
                self._cond.wait()
            self._borrowers -= 1
            self._lent = True
            self._apply_budget()
        try:
            yield self.pipeline
        finally:
            with self._cond:
                self._apply_budget()
                self._lent = False
                self._cond.notify_all()

    def stop(self) -> None:
        """Cancel what runs at its next stage boundary and end the thread."""
        with self._cond:
            self._stopping = True
            self._pending = None
            self._cond.notify_all()
        self.wait()

    def cancel(self) -> None:
        """Stop the running render at its next stage boundary, or the one waiting
        to start at its first (a newer one will follow); its region stays due."""
        with self._cond:
            self._cancel = True

    def forget(self) -> None:
        """Drop the base of box updates (a new photo)."""
        with self._cond:
            self._base = None
            self._last_frame = None
            self._dirty = _ALL

    def rebudget(self, cache_bytes: int, *, keep: bool = False) -> None:
        """Empty the cache and give it a new budget (another photo, or none; with
        ``keep``, the same photo: what it holds stays, the oldest going first past
        the budget): before the next render or job, by :meth:`_apply_soon`."""
        with self._cond:
            self._budget = (cache_bytes, keep and (self._budget is None or self._budget[1]))
            self._apply_soon()

    def _apply_soon(self) -> None:
        """(with ``_cond`` held) Apply the new settings of the pipeline: by the
        worker's thread as soon as the pipeline is free, if it runs (emptying a
        cache frees its arrays, a few ms: never the caller's, the GUI thread's,
        work); else at once if the pipeline is unused."""
        if self.isRunning():
            self._cond.notify_all()
        elif not self._rendering and not self._lent:
            self._apply_budget()

    def _due(self) -> bool:
        """(with ``_cond`` held) Whether settings wait for :meth:`_apply_budget`."""
        return self._budget is not None

    def _apply_budget(self) -> None:
        """(with ``_cond`` held, the pipeline this thread's: rendering or lent)"""
        if self._budget is None:
            return
        (self.pipeline.cache_bytes, keep), self._budget = self._budget, None
        if not keep:
            self._rho_key = None
            if self.isRunning():  # (a trim takes 5-40 ms: never the GUI thread's)
                self._unlocked(self.pipeline.clear)  # (submit must not wait for it)
                self._release = True
                self._cond.notify_all()
            else:
                self.pipeline.clear()
                release_freed()

    # -- worker thread --------------------------------------------------------
    def _cancelled(self) -> bool:
        return self._stopping or self._cancel or self._pending is not None

    def run(self) -> None:
        background_priority()  # the GUI thread first: renders keep every core busy
        while self.step():
            pass

    def step(self) -> bool:
        """Wait for work and do one item (tests call it without starting the
        thread); False once the thread is stopping."""
        with self._cond:
            while True:
                if self._release:  # an emptied cache's memory goes back to the system
                    self._release, self._trimmed = False, True
                    self._unlocked(release_freed, 0)
                    continue
                if self._stopping or not (self._pending is None or self._borrowers or self._lent):
                    break
                if self._due() and not self._lent:  # (the pipeline is this thread's meanwhile)
                    self._rendering = True
                    try:
                        self._apply_budget()
                    finally:
                        self._rendering = False
                        self._cond.notify_all()
                    continue
                if not self._cond.wait(None if self._trimmed else IDLE_TRIM_S):
                    # renders paused: what they freed goes back to the system (while
                    # they go on, the next one reuses it without faulting pages in)
                    self._trimmed = True
                    self._unlocked(release_freed, KEEP_FREED)
            self._trimmed = False
            if self._stopping:
                return False
            request, self._pending = self._pending, None
            dirty, self._dirty = self._dirty, None
            base = self._base
            self._rendering = True
            self._apply_budget()
        try:
            self._render(request, base, dirty)
        finally:
            with self._cond:
                self._apply_budget()
                self._rendering = False
                self._cond.notify_all()
        self.settled.emit(request.generation)
        return True

    def _unlocked(self, func, *args) -> None:
        """``func(*args)`` with ``_cond`` let go meanwhile (submit must not wait for it)."""
        self._cond.release()
        try:
            func(*args)
        finally:
            self._cond.acquire()

    def _display(self, request: RenderRequest, layers: dict, box: Box | None):
        """The frame's BGRX view and overlay: after a box update only the box is
        converted, into a copy of the previous frame."""
        shape = request.sources.image.shape[:2]
        paint = request.sources.rho_paint
        last = self._last_frame
        rho_key = Pipeline.stage_keys(request.sources, request.params)["rho"]
        same_rho, self._rho_key = rho_key == self._rho_key and last is not None, rho_key
        if box is None or last is None or last.view != request.view:
            # the same rho (and so the same paint) as the last frame's: its overlay
            if not same_rho:
                whole = None if paint is None else _part(paint, (0, shape[0], 0, shape[1]))
                overlay = rho_overlay(layers["rho"], whole, shape)
            return view_image(request.view, layers, shape), last.overlay if same_rho else overlay
        y0, y1, x0, x1 = box
        crop = {k: None if v is None else v[y0:y1, x0:x1] for k, v in layers.items()}
        image, overlay = last.image.copy(), last.overlay.copy()
        image[y0:y1, x0:x1] = view_image(request.view, crop, (y1 - y0, x1 - x0))
        painted = None if paint is None else _part(paint, box)
        overlay[y0:y1, x0:x1] = rho_overlay(crop["rho"], painted, (y1 - y0, x1 - x0))
        return image, overlay

    @staticmethod
    def _update(request: RenderRequest, base: RenderRequest | None, dirty):
        """(update_from, box) for ``Pipeline.run``: a box update from the base when
        only the region ``dirty`` changed since."""
        if (
            base is not None
            and request.sources is not None
            and dirty not in (None, _ALL)
            and base.params == request.params
            and base.sources.image is request.sources.image
        ):
            return base.sources, dirty
        return None, None

    def _render(self, request: RenderRequest, base: RenderRequest | None, dirty) -> None:
        update_from, box = self._update(request, base, dirty)

        def progress(stage: str, done: int, total: int) -> None:
            self.progressed.emit((self.channel, request.generation, stage, done, total))

        self.running_generation = request.generation
        start = time.perf_counter()
        try:
            if request.state is not None:
                sources, fed = self.feed.sources(request.state, request.shape, request.generation)
                request = dataclasses.replace(request, sources=sources)
                if fed is not None:
                    dirty = _ALL if _ALL in (dirty, fed) else union(dirty, fed)
                update_from, box = self._update(request, base, dirty)
            layers = self.pipeline.run(
                request.sources,
                request.params,
                LAYERS,
                cancelled=self._cancelled,
                progress=progress,
                update_from=update_from,
                box=box,
                hold=False,  # (the next box update may write them: frames hold images)
            )
            image, overlay = self._display(request, layers, box)
        except Cancelled:
            with self._cond:  # the next run must still cover this run's region
                if dirty == _ALL or self._dirty == _ALL:
                    self._dirty = _ALL
                else:
                    self._dirty = union(self._dirty, dirty)
            return
        except Exception as error:
            with self._cond:
                self._dirty = _ALL
            self._report(request, error)
            return
        finally:
            self.running_generation = None
        with self._cond:
            # (its sources' keys and its params; not its snapshot, whose tiles the
            # document may have replaced since)
            self._base = dataclasses.replace(request, state=None)
        frame = Frame(
            channel=self.channel,
            generation=request.generation,
            view=request.view,
            image=image,
            overlay=overlay,
            layers=layers,
            seconds=time.perf_counter() - start,
            computed=tuple(self.pipeline.last_computed),
            box=box,
        )
        # what the next box update patches; not the layers, which the cache may drop
        self._last_frame = dataclasses.replace(frame, layers={})
        self.frameReady.emit(frame)

    def _report(self, request: RenderRequest, error: Exception) -> None:
        """A failed render: one plain line to the GUI, the details to the log."""
        h, w = (request.state or request.sources).image.shape[:2]
        context = {
            "making": "the full-size drawing" if self.channel == "full" else "the preview",
            "photo": f"{w} x {h} px at this size",
            "settings": repr(request.params),
        }
        self.failed.emit((self.channel, request.generation, describe(error, context)))


class TileThread(RenderThread):
    """A worker rendering tiles of the drawing at full resolution, a frame each in
    the order a request lists them (:attr:`RenderRequest.tiles`), two at once at
    100 % and closer.

    A request of another generation, view or level cancels the running one at its
    next stage boundary; one of the same (the view panned) takes over after the
    tile being rendered. The drawing of one state (:class:`~pencilstudio.engine.Drawing`)
    serves all its tiles: their global stages are computed once.
    """

    def __init__(self, channel: str, *, cache_bytes: int, parent=None) -> None:
        super().__init__(channel, cache_bytes=cache_bytes, feed=Feed(tint=False), parent=parent)
        self._drawing: Drawing | None = None
        self._running: tuple | None = None  # what the running request draws
        self._boxes: bool | None = None  # whether to cache boxes, set when the pipeline is free
        self._helpers: ThreadPoolExecutor | None = None  # threads rendering tiles beside it

    @staticmethod
    def _draws(request: RenderRequest) -> tuple:
        return request.generation, request.view, request.tiles[:1] and request.tiles[0][0]

    def _cancelled(self) -> bool:
        pending = self._pending
        return (
            self._stopping
            or self._cancel
            or (pending is not None and self._draws(pending) != self._running)
        )

    def cache_boxes(self, keep: bool) -> None:
        """Whether the pipeline keeps the local stages of the boxes it renders
        (:meth:`Pipeline.cache_boxes`; False: those kept go): before the next render
        or job (:meth:`_apply_soon`)."""
        with self._cond:
            self._boxes = keep
            self._apply_soon()

    def _due(self) -> bool:
        return self._boxes is not None or super()._due()

    def _apply_budget(self) -> None:
        if self._budget is not None and not self._budget[1]:
            self._drawing = None  # (another photo: its shared stages go too)
        if self._boxes is not None:
            self.pipeline.cache_boxes(self._boxes)
            self._boxes = None
        super()._apply_budget()

    def _drawing_of(self, request: RenderRequest) -> Drawing:
        sources, _ = self.feed.sources(request.state, None, request.generation)
        old = self._drawing
        if (
            old is None
            or old.params != request.params
            or old.sources.image is not sources.image
            or dict(old.sources.keys) != dict(sources.keys)
        ):
            self._drawing = Drawing(sources, request.params, pipeline=self.pipeline)
        return self._drawing

    def stop(self) -> None:
        super().stop()
        if self._helpers is not None:
            self._helpers.shutdown()

    def _render(self, request: RenderRequest, base, dirty) -> None:
        if not request.tiles:
            return
        self.running_generation, self._running = request.generation, self._draws(request)
        try:
            self._render_tiles(request, self._drawing_of(request), time.perf_counter())
        except Cancelled:
            return
        except Exception as error:
            self._report(request, error)
            return
        finally:
            self.running_generation = self._running = None

    def _render_tiles(self, request: RenderRequest, drawing: Drawing, start: float) -> None:
        """The request's tiles, those of 100 % and closer :data:`TILE_THREADS` at once
        within the cores' budget (a tile's stages keep one core busy): this thread
        and helpers take them in turn, and this thread passes them on in the
        request's order once those before them are: the first at once, the others
        together as :data:`FRAME_PACE_S` passes, the last at once. A state's first
        tile goes alone: its global stages use every core. A newer request stops
        them between tiles, a cancel at a stage boundary."""
        tiles, shape = request.tiles, drawing.shape
        colours = [o.colour for o in request.state.scene if o.visible]
        ready = threading.Condition()
        made: dict[int, Frame] = {}
        taken = shown = helping = 0
        failed = False
        held: list[Frame] = []  # made, in order, not yet passed on
        sent: float | None = None  # when frames were last passed on

        def work(most: int, *, helper: bool = False) -> None:
            nonlocal taken, helping, failed
            try:
                for _ in range(most):
                    with ready:  # (a newer list: the tiles not made are in it if still wanted)
                        if taken == len(tiles) or failed or self._pending is not None:
                            return
                        i, taken = taken, taken + 1
                    key = tiles[i]
                    frame = self._tile(request, drawing, key, tile_box(shape, key), colours)
                    with ready:
                        made[i] = frame
                        ready.notify()
                    if not helper:
                        pass_on()
            except BaseException:
                failed = True  # (the others stop too)
                raise
            finally:
                if helper:
                    with ready:
                        helping -= 1
                        ready.notify()

        def pass_on(end: bool = False) -> None:
            nonlocal shown, sent
            with ready:
                while shown in made:
                    held.append(made.pop(shown))
                    shown += 1
            now = time.perf_counter()
            if not held or not (
                end or shown == len(tiles) or sent is None or now - sent >= FRAME_PACE_S
            ):
                return
            sent = now
            first = shown - len(held)
            for k, frame in enumerate(held, first + 1):
                self.frameReady.emit(dataclasses.replace(frame, seconds=now - start))
                self.progressed.emit((self.channel, request.generation, "tiles", k, len(tiles)))
            held.clear()

        if not drawing.shared:
            work(1)
        # (a coarse tile's parts, 512 px a side, run their pointwise stages in strips
        # on every core already; two at once would hold two parts' stages)
        alone = taken == len(tiles) or tiles[0][0] > 0
        helping = 0 if alone else thread_budget(TILE_THREADS) - 1
        helpers = [
            self._helper_pool().submit(work, len(tiles), helper=True) for _ in range(helping)
        ]
        try:
            work(len(tiles))
        finally:
            while True:  # the helpers' last tiles
                with ready:
                    ready.wait_for(lambda: shown in made or not helping)
                    last = not helping
                pass_on(end=last)
                if last:
                    break
        for done in helpers:
            if done.exception() is not None:
                raise done.exception()

    def _helper_pool(self) -> ThreadPoolExecutor:
        if self._helpers is None:
            self._helpers = ThreadPoolExecutor(
                TILE_THREADS - 1, f"{self.objectName()}-tile", background_priority
            )
        return self._helpers

    def _tile(self, request, drawing, key, box, colours) -> Frame:
        """The tile ``key`` over ``box``, its parts (:func:`parts`) rendered one at a
        time and shrunk into its images: a coarse tile's stages are a part's."""
        level, (y0, y1, x0, x1) = key[0], box
        boxes = parts(box, level)
        images: dict[str, np.ndarray | None] = {}
        computed: list[str] = []
        for part in boxes:
            layers = drawing.region(part, LAYERS, cancelled=self._cancelled)
            computed += [name for name in self.pipeline.last_computed if name not in computed]
            made = _part_images(request.view, drawing.sources, part, layers, colours, level)
            if len(boxes) == 1:
                images = made
                break
            py0, px0 = (part[0] - y0) >> level, (part[2] - x0) >> level
            for name, image in made.items():
                if image is None:
                    images[name] = None
                    continue
                if name not in images:
                    size = (-(-(y1 - y0) >> level), -(-(x1 - x0) >> level))
                    images[name] = np.empty((*size, *image.shape[2:]), image.dtype)
                images[name][py0 : py0 + image.shape[0], px0 : px0 + image.shape[1]] = image
        return Frame(
            channel=self.channel,
            generation=request.generation,
            view=request.view,
            image=images["image"],
            overlay=images["overlay"],
            layers=layers if len(boxes) == 1 else {},
            computed=tuple(computed),
            box=box,
            key=key,
            tint=images["tint"],
            before=images["before"],
        )


def _part_images(view: str, sources: Sources, box: Box, layers, colours, level: int) -> dict:
    """The images of the tile box ``box`` at ``level`` from its ``layers``: the view,
    the rho overlay, the objects' tint (None without objects) and the photo."""
    y0, y1, x0, x1 = box
    shape = (y1 - y0, x1 - x0)
    paint = None if sources.rho_paint is None else _part(sources.rho_paint, box)
    labels = sources.labels
    tint = None if labels is None else preview.tint_box(labels, colours, box)
    photo = sources.image  # (an 8-bit photo straight to BGRX, not through floats)
    crop = photo[y0:y1, x0:x1] if photo.dtype == np.uint8 else image_box(photo, box)
    return {
        "image": shrunk(view_image(view, layers, shape), level),
        "overlay": shrunk(rho_overlay(layers["rho"], paint, shape), level),
        "tint": shrunk(tint, level),
        "before": shrunk(to_bgrx(crop), level),
    }
