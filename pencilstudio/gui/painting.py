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
from pencilstudio.gui.commands import PaintPatch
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

    In an object mode (:data:`OBJECT_MODES`) strokes go to :attr:`objects`
    (:class:`pencilstudio.gui.objects.Objects`), which paints object masks.
    Signals: strokeFinished() once a stroke has been pushed on the undo stack.
    """

    strokeFinished = Signal()

    def __init__(self, document: Document, stack: QUndoStack, settings: BrushSettings, parent=None):
        super().__init__(parent)
        self.document = document
        self.stack = stack
        self.settings = settings
        self._stroke: Stroke | None = None
        self.objects = None  # the object brush's delegate
        self._object_stroke = False

    def begin(self, pos: QPointF) -> None:
        if self.document.image is None:
            return
        mode = self.settings.mode
        self._object_stroke = mode in OBJECT_MODES and self.objects is not None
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
        if self._object_stroke:
            self._object_stroke = False
            if self.objects.finish():
                self.strokeFinished.emit()
            return
        stroke, self._stroke = self._stroke, None
        if stroke is None:
            return
        patch = stroke.finish()
        if patch is not None:
            text = (
                "Erase ρ" if stroke.brush.target is None else f"Paint ρ → {stroke.brush.target:g}"
            )
            self.stack.push(PaintPatch(self.document, patch, text))
            self.strokeFinished.emit()

    def clear(self) -> None:
        """Remove all hand paint: rho goes back to the automatic value."""
        layer = self.document.paint
        box = None if layer is None else bounding_box(layer[..., 1] != 0)
        if box is None:
            return
        patch = Patch.of_box([layer], box)
        layer[box[0] : box[1], box[2] : box[3]] = 0.0
        self.document.paint_edited(box)
        self.stack.push(PaintPatch(self.document, patch, "Clear ρ paint"))

    def invert(self, rho: np.ndarray | None) -> None:
        """Paint ``1 - rho`` everywhere, given the current composed rho (None: all 1)."""
        if self.document.image is None:
            return
        layer = self.document.ensure_paint()
        h, w = layer.shape[:2]
        box = (0, h, 0, w)
        patch = Patch.of_box([layer], box)
        layer[..., 0] = 0.0 if rho is None else 1.0 - rho
        layer[..., 1] = 1.0
        self.document.paint_edited(box)
        self.stack.push(PaintPatch(self.document, patch, "Invert ρ"))
