"""Brush settings and the painter that turns canvas strokes into rho edits.

The stroke lives on the model (napari's pattern): it is begun, extended with
interpolated points as the mouse moves (pencilstudio.core.brush), painted
tile by tile in time slices, and pushed as ONE undo step holding only the
touched tiles' old values.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from PySide6.QtCore import QObject, QPointF, QTimer, Signal
from PySide6.QtGui import QUndoStack

from pencilstudio.core.brush import Box, Brush, Patch, Stroke, TiledStroke
from pencilstudio.core.tiles import Tiles, box_of
from pencilstudio.gui.commands import EditQueue, PatchEdit
from pencilstudio.gui.document import Document

#: brush mode -> painted rho value (None erases back to the automatic rho)
TARGETS = {"max": 1.0, "min": 0.0, "erase": None}
#: brush modes that paint the selected object's mask instead -> erasing?
OBJECT_MODES = {"object": False, "object_erase": True}
SIZE_RANGE = (1, 2000)
SIZE_STEP = 1.25
#: A slice of stroke work holds the GUI thread about this long (seconds; at least
#: one tile of work is done), the paint of what it changed coming after it: at
#: 25 ms a big brush's slices were among the longest holds of the event loop.
SLICE_SECONDS = 0.012


class BrushSettings(QObject):
    """What the brush paints; panels bind to it, the painter and canvas read it.

    ``size`` is the diameter in photo pixels; ``hardness`` and ``opacity`` in [0, 1];
    ``mode`` one of :data:`TARGETS`.
    """

    changed = Signal()

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.size = 60
        self.hardness = 0.5
        self.opacity = 1.0
        self.mode = "min"

    def update(self, **values) -> None:
        changed = False
        for name, value in values.items():
            if name == "size":
                value = int(min(max(round(value), SIZE_RANGE[0]), SIZE_RANGE[1]))
            if name == "mode" and value not in TARGETS and value not in OBJECT_MODES:
                raise ValueError(f"unknown brush mode {value!r}")
            if getattr(self, name) != value:
                setattr(self, name, value)
                changed = True
        if changed:
            self.changed.emit()

    def grow(self) -> None:
        self.update(size=max(self.size * SIZE_STEP, self.size + 1))

    def shrink(self) -> None:
        self.update(size=min(self.size / SIZE_STEP, self.size - 1))

    def brush(self) -> Brush:
        """The rho brush (for a rho mode of :data:`TARGETS`)."""
        return Brush(
            radius=self.size / 2,
            hardness=self.hardness,
            opacity=self.opacity,
            target=TARGETS[self.mode],
        )


@dataclass(eq=False)
class _Open:
    """A stroke begun and not yet pushed: still drawn (not ``released``), or
    released with work still queued. ``announce`` tells the document a box changed
    (``paint_edited`` or ``masks_edited``), ``push`` puts its undo step on the
    stack (and says whether there was one). ``point`` is the newest point not
    queued yet: the moves that come while the stroke's queued work is not done
    fold into one segment, to the newest of them (what Qt does with the moves
    that come while the event loop is held), so the work never runs far behind
    the mouse."""

    stroke: TiledStroke
    announce: Callable[[Box], None]
    push: Callable[[TiledStroke], bool]
    released: bool = False
    point: tuple[float, float] | None = None

    @property
    def busy(self) -> bool:
        """Whether it has work queued, or a point to queue."""
        return bool(self.stroke.pending) or self.point is not None

    def catch_up(self) -> None:
        """Queue the newest point once the work before it is done."""
        if self.point is not None and not self.stroke.pending:
            self.stroke.queue(self.point)
            self.point = None


class Painter(QObject):
    """Applies strokes, clear and invert to the document's paint layer.

    In an object mode (:data:`OBJECT_MODES`) strokes go to ``objects``
    (:class:`pencilstudio.gui.object_edits.Objects`), which makes object strokes and
    pushes them.

    A stroke's moves queue work by tile (:class:`~pencilstudio.core.brush.TiledStroke`);
    the work is done in slices of about :data:`SLICE_SECONDS` on the GUI thread,
    from a zero-interval timer while any is queued (so the event loop runs between
    a move and a slice, and between slices), each slice announcing the box it
    changed: a large brush never holds the event loop long. Moves that come while
    the work is behind fold into one segment to the newest, so it never runs far
    behind the mouse (``_Open.point``). Released, a stroke
    is pushed as one undo step once its queue is drained. A stroke pressed while
    the one before still drains queues behind it (its tiles are painted, and their
    old values taken, only after the earlier stroke's), so nothing waits on a
    press. While any stroke is open or drains,
    ``edits`` holds back what would write a layer in place
    (:class:`~pencilstudio.gui.commands.EditQueue`): such edits land after the
    last stroke is pushed, each its own undo step.

    Signals: strokeFinished() once strokes have been pushed on the undo stack and
    none is open any more; drained() once no stroke is open or drains any more
    (pushed or not: the gesture is over for the renderer).
    """

    strokeFinished = Signal()
    drained = Signal()

    def __init__(
        self,
        document: Document,
        undo: QUndoStack,
        settings: BrushSettings,
        objects,
        edits: EditQueue,
        parent=None,
    ):
        super().__init__(parent)
        self.document = document
        self.undo = undo
        self.settings = settings
        self.objects = objects
        self.edits = edits
        self._strokes: list[_Open] = []  # oldest first; only the last may be unreleased
        self._pushed = False  # since the strokes last ended
        self._announcing = 0.0  # seconds the last slice's boxes took to announce
        self._timer = QTimer(self)
        self._timer.setInterval(0)
        self._timer.timeout.connect(self._slice)
        document.photoChanged.connect(self._abandon)
        document.settleRequested.connect(self.settle)

    @property
    def busy(self) -> bool:
        """Whether a stroke is open or still drains."""
        return bool(self._strokes)

    @property
    def queued(self) -> int:
        """How many tiles of work the strokes have queued."""
        return sum(o.stroke.pending for o in self._strokes)

    def _drawing(self) -> _Open | None:
        last = self._strokes[-1] if self._strokes else None
        return None if last is None or last.released else last

    def begin(self, pos: QPointF) -> None:
        if self.document.image is None:
            return
        if self._drawing() is not None:  # its end never came (a dialog took the mouse)
            self.finish()
        mode = self.settings.mode
        if mode in OBJECT_MODES:
            stroke = self.objects.start_stroke(OBJECT_MODES[mode])
            if stroke is None:
                return
            announce, push = self.document.masks_edited, self.objects.push_stroke
        else:
            stroke = Stroke(self.document.ensure_paint(), self.settings.brush())
            announce, push = self.document.paint_edited, self._push
        if not self._strokes:
            self.edits.begin_stroke()
        self._strokes.append(_Open(stroke, announce, push))
        self.extend(pos)

    def extend(self, pos: QPointF) -> None:
        drawing = self._drawing()
        if drawing is None:
            return
        drawing.point = (pos.x(), pos.y())
        drawing.catch_up()
        if drawing.busy and not self._timer.isActive():
            self._timer.start()  # (the slices run between events, never in one)

    def finish(self) -> None:
        """The button is up: the stroke is pushed once its work is done."""
        drawing = self._drawing()
        if drawing is None:
            return
        drawing.released = True
        self._settle()

    def settle(self) -> None:
        """Do all the queued work now (and push what is released): for what must
        see the strokes whole."""
        for o in list(self._strokes):
            while o.busy:
                o.catch_up()
                box = o.stroke.run()
                if box is not None:
                    o.announce(box)
        self._settle()

    def _slice(self) -> None:
        """Do queued work, oldest stroke first, for about :data:`SLICE_SECONDS` with
        the announcing of its boxes: the work gets what the last slice's announcing
        left of it (the renderer's answer grows with the box), a fifth at least."""
        start = time.perf_counter()
        deadline = start + max(SLICE_SECONDS - self._announcing, SLICE_SECONDS / 5)
        announcing = 0.0
        for o in list(self._strokes):
            o.catch_up()
            if o.stroke.pending:
                box = o.stroke.run(deadline)
                if box is not None:
                    t = time.perf_counter()
                    o.announce(box)
                    announcing += time.perf_counter() - t
            o.catch_up()  # (its work waits for the next slice)
            if o.busy:
                break
        self._announcing = announcing
        self._settle()

    def _settle(self) -> None:
        """Push the released strokes that are drained, in order; once none is left
        open, end the strokes (the edits that waited land). Keep the timer going
        while work is queued."""
        while self._strokes and self._strokes[0].released and not self._strokes[0].busy:
            o = self._strokes.pop(0)
            self._pushed |= o.push(o.stroke)
        if any(o.busy for o in self._strokes):
            self._timer.start()
        else:
            self._timer.stop()
        if not self._strokes and self.edits.stroke_open:
            pushed, self._pushed = self._pushed, False
            self.edits.end_stroke()
            if pushed:
                self.strokeFinished.emit()
            self.drained.emit()

    def _push(self, stroke: Stroke) -> bool:
        patch = stroke.finish()
        if patch is None:
            return False
        target = stroke.brush.target
        text = "Erase ρ" if target is None else f"Paint ρ → {target:g}"
        self.undo.push(PatchEdit(text, patch, self.document.paint_edited))
        return True

    def _abandon(self) -> None:
        """Another photo: the strokes open or draining belong to the old one."""
        open_ = bool(self._strokes)
        for o in self._strokes:
            o.stroke.drop()
        self._strokes.clear()
        self._pushed = False
        self._timer.stop()
        self.edits.clear()
        if open_:
            self.drained.emit()

    def clear(self) -> None:
        """Remove all hand paint: rho goes back to the automatic value."""
        self.edits.apply(self._clear)

    def _clear(self) -> None:
        layer = self.document.paint
        if layer is not None and len(layer):
            self._replace("Clear ρ paint", dict.fromkeys(layer.keys()))

    def apply_inverted(self, tiles: Tiles) -> None:
        """Make ``tiles`` (from :func:`~pencilstudio.core.brush.inverted`, which a job
        can run) the paint layer, as the undo step "Invert ρ"; once no stroke is open."""
        self.edits.apply(lambda: self._invert(tiles))

    def _invert(self, tiles: Tiles) -> None:
        if self.document.image is None or tiles.shape[:2] != self.document.shape:
            return  # (another photo came meanwhile)
        layer = self.document.ensure_paint()
        new = dict.fromkeys(layer.keys() - tiles.keys())
        new.update(tiles.table)
        self._replace("Invert ρ", new)

    def _replace(self, text: str, tiles: dict) -> None:
        """One undo step putting ``tiles`` (position -> tile, None: empty) in the
        paint layer: a swap of tile references, whatever the layer's size."""
        layer = self.document.paint
        patch = Patch(box_of(layer.shape, tiles), [(layer, layer.swap(tiles))])
        self.document.paint_edited(patch.box)
        self.undo.push(PatchEdit(text, patch, self.document.paint_edited))
