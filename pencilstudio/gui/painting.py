"""Brush settings and the painter that turns canvas strokes into rho edits.

The stroke lives on the model (napari's pattern): it is begun, extended with
interpolated points as the mouse moves (pencilstudio.core.brush), and pushed
as ONE undo step holding only the touched tiles' old values.
"""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QObject, QPointF, Signal
from PySide6.QtGui import QUndoStack

from pencilstudio.core.brush import Brush, Patch, Stroke, bounding_box
from pencilstudio.gui.commands import EditQueue, PatchEdit, ReplacePaint
from pencilstudio.gui.document import Document

#: brush mode -> painted rho value (None erases back to the automatic rho)
TARGETS = {"max": 1.0, "min": 0.0, "erase": None}
#: brush modes that paint the selected object's mask instead -> erasing?
OBJECT_MODES = {"object": False, "object_erase": True}
SIZE_RANGE = (1, 2000)
SIZE_STEP = 1.25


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


class Painter(QObject):
    """Applies strokes, clear and invert to the document's paint layer.

    In an object mode (:data:`OBJECT_MODES`) strokes go to ``objects``
    (:class:`pencilstudio.gui.objects.Objects`), which paints object masks.
    While a stroke is open, ``edits`` holds back what would write a layer in
    place (:class:`~pencilstudio.gui.commands.EditQueue`).
    Signals: strokeFinished() once a stroke has been pushed on the undo stack.
    """

    strokeFinished = Signal()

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
        self._stroke: Stroke | None = None
        self._object_stroke = False
        document.photoChanged.connect(self._abandon)

    def begin(self, pos: QPointF) -> None:
        if self.document.image is None:
            return
        if self.edits.stroke_open:  # its end never came (a dialog took the mouse)
            self.finish()
        mode = self.settings.mode
        self.edits.begin_stroke()
        self._object_stroke = mode in OBJECT_MODES
        if self._object_stroke:
            self.objects.begin(pos, OBJECT_MODES[mode])
            return
        self._stroke = Stroke(self.document.ensure_paint(), self.settings.brush())
        self.extend(pos)

    def extend(self, pos: QPointF) -> None:
        if self._object_stroke:
            self.objects.extend(pos)
            return
        if self._stroke is None:
            return
        box = self._stroke.to((pos.x(), pos.y()))
        if box is not None:
            self.document.paint_edited(box)

    def finish(self) -> None:
        if not self.edits.stroke_open:
            return
        if self._object_stroke:
            self._object_stroke = False
            pushed = self.objects.finish()
        else:
            stroke, self._stroke = self._stroke, None
            patch = None if stroke is None else stroke.finish()
            pushed = patch is not None
            if pushed:
                target = stroke.brush.target
                text = "Erase ρ" if target is None else f"Paint ρ → {target:g}"
                self.undo.push(PatchEdit(text, patch, self.document.paint_edited))
        self.edits.end_stroke()
        if pushed:
            self.strokeFinished.emit()

    def _abandon(self) -> None:
        """Another photo: a stroke still open belongs to the old one."""
        self._stroke = None
        self._object_stroke = False
        self.edits.clear()

    def clear(self) -> None:
        """Remove all hand paint: rho goes back to the automatic value."""
        self.edits.apply(self._clear)

    def _clear(self) -> None:
        layer = self.document.paint
        box = None if layer is None else bounding_box(layer[..., 1] != 0)
        if box is None:
            return
        patch = Patch.of_box([layer], box)
        layer[box[0] : box[1], box[2] : box[3]] = 0.0
        self.document.paint_edited(box)
        self.undo.push(PatchEdit("Clear ρ paint", patch, self.document.paint_edited))

    def apply_inverted(self, layer: np.ndarray) -> None:
        """Make ``layer`` (from :func:`~pencilstudio.core.brush.inverted`, which a job
        can run) the paint layer, as the undo step "Invert ρ"; once no stroke is
        open. The layers themselves are exchanged: no copy on the GUI thread.
        ``layer`` is taken over."""
        self.edits.apply(lambda: self._invert(layer))

    def _invert(self, layer: np.ndarray) -> None:
        if self.document.image is None:
            return
        self.document.ensure_paint()  # (undone, the layer is an empty one, as before)
        old = self.document.replace_paint(layer)
        self.undo.push(ReplacePaint("Invert ρ", self.document, old))
