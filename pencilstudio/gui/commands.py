"""Undo commands. Each stores what it changed, never a whole document.

* :class:`SetParams`: a parameter edit. Edits of the same control merge into
  one step while they come in quick succession (a slider drag, arrow keys)
  until :func:`seal` closes the step (the slider is released).
* :class:`PaintPatch`: an edit of the rho paint layer that has already been
  applied (a brush stroke, clear, invert); it holds a
  :class:`~pencilstudio.core.brush.Patch` of the touched tiles only.
"""

from __future__ import annotations

import time

from PySide6.QtGui import QUndoCommand, QUndoStack

from pencilstudio.core.brush import Patch
from pencilstudio.core.params import Params
from pencilstudio.gui.document import Document

#: Edits of one control this close together (seconds) make one undo step.
MERGE_SECONDS = 1.0
_SET_PARAMS_ID = 1


class SetParams(QUndoCommand):
    """Change some parameters; ``control`` names what merges with what."""

    def __init__(self, document: Document, new: Params, text: str, control: str) -> None:
        super().__init__(text)
        self.document = document
        self.old = document.params
        self.new = new
        self.control = control
        self.sealed = False
        self.stamp = time.monotonic()

    def id(self) -> int:
        return _SET_PARAMS_ID

    def mergeWith(self, other: QUndoCommand) -> bool:
        if (
            not isinstance(other, SetParams)
            or other.control != self.control
            or self.sealed
            or other.stamp - self.stamp > MERGE_SECONDS
        ):
            return False
        self.new = other.new
        self.stamp = other.stamp
        self.setObsolete(self.new == self.old)
        return True

    def redo(self) -> None:
        self.document.set_params(self.new)

    def undo(self) -> None:
        self.document.set_params(self.old)


def seal(stack: QUndoStack) -> None:
    """End the current merged step: the next edit starts a new one."""
    index = stack.index()
    if index > 0:
        command = stack.command(index - 1)
        if isinstance(command, SetParams):
            command.sealed = True


class PaintPatch(QUndoCommand):
    """A paint layer edit already made; undo and redo swap the patch back in."""

    def __init__(self, document: Document, patch: Patch, text: str) -> None:
        super().__init__(text)
        self.document = document
        self.patch = patch
        self._applied = True

    def redo(self) -> None:
        if self._applied:  # the first redo: the edit is already on the layer
            self._applied = False
            return
        self._swap()

    def undo(self) -> None:
        self._swap()

    def _swap(self) -> None:
        box = self.patch.swap()
        self.document.paint_edited(box)
