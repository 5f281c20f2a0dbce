"""Depth-ordered objects in the editor: list edits, the object brush and quick
selection, each one undo step.

The objects are the fix for the paper's Fig. 20 limitation: each is a mask, the
list order is depth (the last nearest the viewer), and the Sources' labels come
from them (``core.objects.labels_from_masks``), so rho (Section 3.3.4, Eq. 10)
puts each contour on the nearer object's side.

Edits of the list (add, remove, rename, reorder, visibility, colour) swap one
tuple of records for another: the masks are shared, never copied. Edits of the
pixels (the object brush, GrabCut, saliency) replace the tiles of one object's
mask (``core.objects``), never another's: masks may overlap, the nearest
visible object winning each pixel, so hiding, removing or moving an object
gives its area back to those behind it. An edit keeps the tiles it replaced,
naming the mask by identity, so undo still finds it after a reorder. A cut-out is worked out in a
job against a snapshot of the masks
(:func:`~pencilstudio.core.objects.cut_out_change`) and made on the GUI thread by
one patch swap.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np
from PySide6.QtCore import QObject, QPointF, Signal
from PySide6.QtGui import QUndoStack

from pencilstudio.core.brush import Patch
from pencilstudio.core.objects import CutOut, ObjectStroke, SceneObject, cut_out_change
from pencilstudio.core.selection import scribble_map
from pencilstudio.core.tiles import Layer
from pencilstudio.gui.commands import EditQueue, ObjectsEdit, PatchEdit
from pencilstudio.gui.document import Document
from pencilstudio.gui.jobs import InTurn, Jobs
from pencilstudio.gui.painting import BrushSettings

#: Swatch colours given to new objects, in turn (no orange: the rho overlay's).
PALETTE = (
    (40, 150, 240),
    (60, 200, 90),
    (170, 90, 230),
    (245, 210, 40),
    (20, 200, 200),
    (240, 120, 200),
    (120, 120, 230),
    (140, 110, 70),
)
SALIENT_NAME = "Salient object"


class Objects(QObject):
    """The document's objects: list edits, the object brush, quick selection.

    Parameters
    ----------
    document, undo
        The objects it edits and where each edit goes.
    brush : BrushSettings
        The object brush's size and hardness.
    jobs : Jobs
        Where GrabCut and saliency run.
    edits : EditQueue
        A cut-out's result waits there for an open stroke to end.

    Signals
    -------
    currentChanged(int)   the object the brush paints (-1: none)
    busy(str)             a cut-out started ("" once none is under way)
    cutDone()             a GrabCut or saliency result was applied (one undo step)
    marksChanged(list)    the scribbles of the selection under way, to show
    message(str, int)     a status line and how long to show it (ms)
    failed(str, str)      what failed and why
    """

    currentChanged = Signal(int)
    busy = Signal(str)
    cutDone = Signal()
    marksChanged = Signal(object)
    message = Signal(str, int)
    failed = Signal(str, str)

    def __init__(
        self,
        document: Document,
        undo: QUndoStack,
        brush: BrushSettings,
        jobs: Jobs,
        edits: EditQueue,
        parent=None,
    ) -> None:
        super().__init__(parent)
        self.document = document
        self.undo = undo
        self.brush = brush
        self.jobs = jobs
        self.edits = edits
        self.current = -1
        self.marks: list[tuple[str, list[QPointF]]] = []  # this selection's scribbles
        self.rect: tuple[int, int, int, int] | None = None  # and its rectangle
        self._selections = InTurn()  # selection jobs under way: one runs at a time
        self._cuts: list = []  # GrabCut's masks come, in order: the first is being landed
        self._added: dict[ObjectStroke, ObjectsEdit] = {}  # strokes that added their object
        document.objectsChanged.connect(self._on_objects)
        document.photoChanged.connect(self._on_photo)

    # -- queries ----------------------------------------------------------------------
    @property
    def pending(self) -> int:
        """How many selections (GrabCut, saliency) are under way or wait their turn."""
        return len(self._selections)

    def _push(self, text: str, new, patch: Patch | None = None) -> ObjectsEdit:
        """A list edit (``new`` objects), perhaps with a patch of their pixels."""
        old = self.document.objects
        self.document.set_objects(new, None if patch is None else patch.box)
        edit = ObjectsEdit(self.document, text, old, new, patch)
        self.undo.push(edit)
        return edit

    def _push_pixels(self, text: str, patch: Patch) -> None:
        self.document.masks_edited(patch.box)
        self.undo.push(PatchEdit(text, patch, self.document.masks_edited))

    def set_current(self, index: int) -> None:
        index = index if 0 <= index < len(self.document.objects) else -1
        if index != self.current:
            self.current = index
            self.currentChanged.emit(index)

    def _on_objects(self, box) -> None:
        if box is None:  # keep a selection while there are objects
            n = len(self.document.objects)
            self.set_current(n - 1 if self.current < 0 or self.current >= n else self.current)

    def _on_photo(self) -> None:
        self._cuts.clear()  # (their jobs' results are dropped)
        if self._selections:
            self._selections.clear()  # (and those not started never start)
            self.busy.emit("")
        self._added.clear()
        self.clear_marks()
        self.current = len(self.document.objects) - 1
        self.currentChanged.emit(self.current)

    # -- list edits ----------------------------------------------------------------------
    def _new_object(self, name: str | None = None, mask: Layer | None = None):
        objects = self.document.objects
        used = {o.colour for o in objects}
        colour = next((c for c in PALETTE if c not in used), PALETTE[len(objects) % len(PALETTE)])
        if name is None:
            names = {o.name for o in objects}
            name = next(
                f"Object {k}" for k in range(1, len(objects) + 2) if f"Object {k}" not in names
            )
        if mask is None:
            mask = Layer(self.document.shape, bool)
        return SceneObject(name, colour, True, mask)

    def add(self, name: str | None = None) -> ObjectsEdit | None:
        """A new empty object, nearest the viewer, selected for the brush; its step."""
        if self.document.image is None:
            return None
        obj = self._new_object(name)
        edit = self._push(f"Add object “{obj.name}”", (*self.document.objects, obj))
        self.set_current(len(self.document.objects) - 1)
        return edit

    def remove(self, index: int | None = None) -> None:
        index = self.current if index is None else index
        objects = self.document.objects
        if not 0 <= index < len(objects):
            return
        self._push(f"Remove object “{objects[index].name}”", objects[:index] + objects[index + 1 :])

    def rename(self, index: int, name: str) -> None:
        objects = self.document.objects
        name = name.strip()
        if not 0 <= index < len(objects) or not name or name == objects[index].name:
            return
        old = objects[index]
        self._replace(index, f"Rename “{old.name}” to “{name}”", name=name)

    def set_visible(self, index: int, visible: bool) -> None:
        objects = self.document.objects
        if 0 <= index < len(objects) and objects[index].visible != visible:
            verb = "Show" if visible else "Hide"
            self._replace(index, f"{verb} “{objects[index].name}”", visible=visible)

    def set_colour(self, index: int, colour) -> None:
        objects = self.document.objects
        colour = tuple(int(c) for c in colour)
        if 0 <= index < len(objects) and objects[index].colour != colour:
            self._replace(index, f"Colour of “{objects[index].name}”", colour=colour)

    def _replace(self, index: int, text: str, **changes) -> None:
        objects = list(self.document.objects)
        objects[index] = dataclasses.replace(objects[index], **changes)
        self._push(text, tuple(objects))

    def reorder(self, order: list[int]) -> None:
        """New depth order: ``order[k]`` is the old index of the k-th (farthest first)."""
        objects = self.document.objects
        if sorted(order) != list(range(len(objects))) or order == sorted(order):
            return
        current = objects[self.current] if self.current >= 0 else None
        new = tuple(objects[k] for k in order)
        self._push("Reorder objects", new)
        if current is not None:
            self.set_current(new.index(current))

    def move(self, index: int, to: int) -> None:
        """Move object ``index`` to depth position ``to``."""
        order = list(range(len(self.document.objects)))
        order.insert(to, order.pop(index))
        self.reorder(order)

    # -- the object brush (the Painter drives its strokes) ----------------------------------
    def start_stroke(self, erase: bool) -> ObjectStroke | None:
        """A stroke of the object brush on the selected object (a new one if none is
        selected and it paints: the object and its first stroke are one undo step,
        :meth:`push_stroke`); None when there is nothing to erase from. The
        :class:`~pencilstudio.gui.painting.Painter` queues its points, paints it in
        slices and hands it to :meth:`push_stroke` once drained."""
        if self.document.image is None:
            return None
        added = None
        if self.current < 0:
            if erase:
                return None
            added = self.add()
        brush = self.brush
        mask = self.document.objects[self.current].mask
        stroke = ObjectStroke(mask, max(brush.size / 2, 0.5), brush.hardness, erase)
        if added is not None:
            added.waits_for_stroke = True
            self._added[stroke] = added
        return stroke

    def push_stroke(self, stroke: ObjectStroke) -> bool:
        """Push a finished object stroke as one undo step; whether it changed anything.

        A stroke that added its object joins that step (named after the stroke),
        unless another step came between them; one that changed nothing takes its
        object away again, leaving no step."""
        added = self._added.pop(stroke, None)
        patch = stroke.finish()
        undo = self.undo
        if added is not None:
            on_top = undo.index() == undo.count() and undo.command(undo.index() - 1) is added
            added.waits_for_stroke = on_top and patch is not None
            if on_top and patch is None:
                self.document.set_objects(added.old)
                added.setObsolete(True)  # (undo deletes it without undoing it again)
                undo.undo()
        if patch is None:
            return False
        name = next((o.name for o in self.document.objects if o.mask is stroke.mask), "object")
        text = f"Erase from “{name}”" if stroke.erase else f"Paint “{name}”"
        joins = added if added is not None and added.waits_for_stroke else None
        undo.push(PatchEdit(text, patch, self.document.masks_edited, joins=joins))
        if joins is not None:
            joins.waits_for_stroke = False  # (merged, or kept apart by a clean state)
        return True

    # -- quick selection ---------------------------------------------------------------------
    def clear_marks(self) -> None:
        self.marks, self.rect = [], None
        self.marksChanged.emit([])

    def select_from_canvas(self, kind: str, points: list) -> None:
        """A rectangle ("rect", two corners) or a scribble ("fg" / "bg") was drawn."""
        shape = self.document.shape
        if shape is None or not points:
            return
        if kind == "rect":
            (a, b) = points[0], points[-1]
            x0, x1 = sorted((a.x(), b.x()))
            y0, y1 = sorted((a.y(), b.y()))
            x0, y0 = max(0, math.floor(x0)), max(0, math.floor(y0))
            x1, y1 = min(shape[1], math.ceil(x1)), min(shape[0], math.ceil(y1))
            if x1 - x0 < 3 or y1 - y0 < 3:
                return
            self.marks, self.rect = [], (x0, y0, x1 - x0, y1 - y0)
        else:
            self.marks.append((kind, list(points)))
        self.marksChanged.emit(self.marks)
        self.cut_out()

    def cut_out(self) -> None:
        """GrabCut (``core.selection.grabcut_select``) in a job, into the
        selected object or a new one."""
        if self.document.image is None or (self.rect is None and not self.marks):
            return
        from pencilstudio.core.selection import grabcut_select

        image, rect = self.document.image, self.rect
        marks = [(kind, [(p.x(), p.y()) for p in pts]) for kind, pts in self.marks]
        width = max(2, round(self.brush.size / 4))
        target = self.document.objects[self.current].mask if self.current >= 0 else None

        def cut():
            scribbles = scribble_map(image.shape[:2], marks, width) if marks else None
            return grabcut_select(image, rect=rect, scribbles=scribbles)

        self._run(
            cut,
            "Cutting out the object…",
            lambda mask: self._land(mask, target),
            "The object could not be cut out",
        )

    def from_saliency(self) -> None:
        """Start an object from the salient region (``core.mask.foreground_from_saliency``)."""
        if self.document.image is None:
            return
        from pencilstudio.core.mask import foreground_from_saliency

        image = self.document.image
        self._run(
            lambda: foreground_from_saliency(image).view(bool),  # (0 or 1: no copy)
            "Finding the salient object…",
            lambda mask: self._land(mask, None, SALIENT_NAME),
            "The salient object could not be found",
        )

    def _run(self, work, message: str, done, failure: str) -> None:
        """``work`` (a GrabCut or a saliency) in a job, one at a time in the order
        asked: each holds arrays of the photo's size (140-200 MB at 48 MP), so
        selections drawn in quick succession wait for each other rather than
        stack up."""
        self.busy.emit(message)

        def start(ended) -> None:
            def end() -> None:
                ended()
                if not self._selections:
                    self.busy.emit("")

            def finished(result):
                end()
                done(result)

            def failed(reason):
                end()
                self.failed.emit("Selection failed", f"{failure}: {reason}.")

            self.jobs.run(work, finished, failed)

        self._selections.add(start)

    def _land(self, mask: np.ndarray, target: np.ndarray | None, name: str | None = None):
        """Put a cut-out into the object holding ``target`` (if it still exists),
        else into a new one; one undo step, once no stroke is open, after the
        cut-outs that came before it."""
        self._cuts.append((mask, target, name))
        if len(self._cuts) == 1:
            self._work_out()

    def _work_out(self, tries: int = 2) -> None:
        """A job works the first cut-out out against the objects as they are now
        (:func:`~pencilstudio.core.objects.cut_out_change`: 25-45 ms at 12 MP); if
        they are edited before it lands, again (up to ``tries`` times, then on
        landing)."""
        doc, (mask, target, name) = self.document, self._cuts[0]
        objects, revision = doc.objects, doc.revision["labels"]
        frozen = [o.mask.snapshot() for o in objects]

        def land(cut: CutOut | None) -> None:
            if not self._cuts or self._cuts[0][0] is not mask:  # (another photo came)
                return
            if doc.objects is not objects or doc.revision["labels"] != revision:
                if tries:
                    self._work_out(tries - 1)
                    return
                cut = cut_out_change(
                    doc.objects, [o.mask.snapshot() for o in doc.objects], mask, target
                )
            self._cuts.pop(0)
            self._apply(cut, name)
            if self._cuts:
                self._work_out()

        def failed(reason: str) -> None:
            if self._cuts and self._cuts[0][0] is mask:
                self._cuts.pop(0)
            self.failed.emit("Selection failed", f"The object could not be cut out: {reason}.")
            if self._cuts:
                self._work_out()

        self.jobs.run(
            lambda: cut_out_change(objects, frozen, mask, target),
            lambda cut: self.edits.apply(lambda: land(cut)),  # (after a stroke still open)
            failed,
        )

    def _apply(self, cut: CutOut | None, name: str | None) -> None:
        if cut is None:
            self.message.emit("Nothing was found to cut out", 5000)
            return
        if cut.patch is not None:
            cut.patch.swap()  # (the change made: the patch now undoes it)
            if cut.index < 0:
                obj = self._new_object(name, cut.mask)
                new = (*self.document.objects, obj)
                self._push(f"Cut out “{obj.name}”", new, cut.patch)
                self.set_current(len(new) - 1)
            else:
                into = self.document.objects[cut.index].name
                self._push_pixels(f"Cut out “{into}”", cut.patch)
        self.cutDone.emit()
