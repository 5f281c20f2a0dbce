"""Undo commands, and the order edits apply in. Each command stores what it
changed, never a whole document.

* :class:`SetParams`: a parameter edit. Edits of the same control merge into
  one step while they come in quick succession (a slider drag, arrow keys)
  until :func:`seal` closes the step (the slider is released).
* :class:`PatchEdit`: an edit of layers' tiles already made (a rho stroke,
  Clear, Invert; an object stroke or cut-out); it holds a
  :class:`~pencilstudio.core.brush.Patch`: the tiles it replaced, swapped back
  and forth by undo and redo (no pixel copied).
* :class:`ObjectsEdit`: the object list went from one tuple of records to
  another (the masks are shared, never copied), perhaps with a patch. An object
  the object brush added takes in the brush's first stroke (``mergeWith``):
  one step, named after the stroke.
* :class:`EditQueue`: edits that write layers in place wait for an open stroke.

The steps that keep tiles say how many bytes (``nbytes``), for the undo memory
limit (:class:`~pencilstudio.gui.history.History`), and can let them go
(``drop``) when they are past that limit.
"""

from __future__ import annotations

import time
from collections.abc import Callable

from PySide6.QtGui import QUndoCommand, QUndoStack

from pencilstudio.core.brush import Box, Patch
from pencilstudio.core.params import Params
from pencilstudio.gui.document import Document

#: Edits of one control this close together (seconds) make one undo step.
MERGE_SECONDS = 1.0
_SET_PARAMS_ID = 1
_FIRST_STROKE_ID = 2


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


class PatchEdit(QUndoCommand):
    """An edit of layers already made; undo and redo swap the patch's tiles back
    in and announce its box (``Document.paint_edited`` or ``Document.masks_edited``).

    ``joins``: the :class:`ObjectsEdit` that added the object this stroke paints
    first; pushed right after it, the two merge into one step.
    """

    def __init__(
        self,
        text: str,
        patch: Patch,
        edited: Callable[[Box], None],
        joins: ObjectsEdit | None = None,
    ) -> None:
        super().__init__(text)
        self.patch = patch
        self.edited = edited
        self.joins = joins
        self._applied = True

    def id(self) -> int:
        return -1 if self.joins is None else _FIRST_STROKE_ID

    def redo(self) -> None:
        if self._applied:  # the first redo: the edit is already on the layer
            self._applied = False
            return
        self.edited(self.patch.swap())

    def undo(self) -> None:
        self.edited(self.patch.swap())

    @property
    def nbytes(self) -> int:
        return self.patch.nbytes

    def drop(self) -> None:
        self.patch.tiles = []


class ObjectsEdit(QUndoCommand):
    """An object list edit already made: the list went from ``old`` to ``new``
    (records sharing their masks), and ``patch`` (if any) changed mask tiles.

    An object added for a brush stroke (``waits_for_stroke``) takes in that
    stroke's :class:`PatchEdit` when it is pushed next: undo then takes the
    object and its pixels away in one step.
    """

    def __init__(self, document: Document, text: str, old, new, patch: Patch | None = None):
        super().__init__(text)
        self.document = document
        self.old, self.new = tuple(old), tuple(new)
        self.patch = patch
        self.waits_for_stroke = False
        self._applied = True
        self._done = True

    def id(self) -> int:
        return _FIRST_STROKE_ID if self.waits_for_stroke else -1

    def mergeWith(self, other: QUndoCommand) -> bool:
        if not (
            self.waits_for_stroke
            and self.patch is None
            and isinstance(other, PatchEdit)
            and other.joins is self
        ):
            return False
        self.patch, self.waits_for_stroke = other.patch, False
        self.setText(other.text())
        return True

    def redo(self) -> None:
        self._done = True
        if self._applied:  # the first redo: already done
            self._applied = False
            return
        self._apply(self.new)

    def undo(self) -> None:
        self._done = False
        self._apply(self.old)

    def _apply(self, objects) -> None:
        if self.patch is not None:
            self.patch.swap()
        self.document.set_objects(objects, None if self.patch is None else self.patch.box)

    @property
    def nbytes(self) -> int:
        """The tiles of its patch, and the masks of the objects only the list not
        shown holds (an object removed, while the step is done)."""
        shown, other = (self.new, self.old) if self._done else (self.old, self.new)
        held = {id(o.mask) for o in shown}
        kept = sum(o.mask.nbytes for o in other if id(o.mask) not in held)
        return kept + (0 if self.patch is None else self.patch.nbytes)

    def drop(self) -> None:
        self.old = self.new = ()
        self.patch = None


class EditQueue:
    """Edits that write a layer in place wait while a brush stroke is open.

    A stroke keeps the tiles it replaced and paints from their values; an edit
    landing meanwhile (a job's result, an undo) would be painted over, and the
    stroke's undo would bring back tiles from before it. Such edits go through
    :meth:`apply`: at once when no stroke is open, else in order when it ends.
    """

    def __init__(self) -> None:
        self.stroke_open = False
        self._waiting: list[Callable[[], None]] = []

    @property
    def waiting(self) -> int:
        """How many edits wait for the stroke to end."""
        return len(self._waiting)

    def apply(self, edit: Callable[[], None]) -> None:
        if self.stroke_open:
            self._waiting.append(edit)
        else:
            edit()

    def begin_stroke(self) -> None:
        self.stroke_open = True

    def end_stroke(self) -> None:
        """The stroke's own command is on the stack: now the edits that waited."""
        self.stroke_open = False
        while self._waiting and not self.stroke_open:
            self._waiting.pop(0)()

    def clear(self) -> None:
        """Forget the open stroke and what waits for it (another photo was opened)."""
        self.stroke_open = False
        self._waiting.clear()
