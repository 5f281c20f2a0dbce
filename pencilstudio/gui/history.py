"""The undo history's memory: a limit on the bytes the steps keep, past which
the oldest steps go, as in GIMP.

Undo steps keep the tiles their edit replaced (a step's ``nbytes``; tiles that
were empty cost nothing), and a removed object's mask. :class:`History` counts
them as the stack changes, at a cost that follows the steps the undo index
passed, never the number of steps. Past the limit it lets the oldest steps'
tiles go, oldest first and never the last step done, and marks them obsolete:
undo stops above them (:attr:`History.floor`), and the stack deletes them if an
undo ever reaches one.
"""

from __future__ import annotations

import shiboken6
from PySide6.QtCore import QObject, Signal
from PySide6.QtGui import QUndoStack

from pencilstudio.gui.memory import physical_memory

#: the default limit: this share of physical memory, and at least MIN_LIMIT bytes
LIMIT_SHARE = 0.25
MIN_LIMIT = 512 << 20


def default_limit(ram: int | None = None) -> int:
    """The undo memory limit a new user gets: a quarter of physical memory, at
    least 512 MB.

    Examples
    --------
    >>> default_limit(16 << 30) >> 20
    4096
    >>> default_limit(1 << 30) >> 20
    512
    """
    ram = physical_memory() if ram is None else ram
    return max(MIN_LIMIT, int(LIMIT_SHARE * ram))


class History(QObject):
    """Keeps the bytes the undo steps of ``stack`` keep at most ``limit``.

    Signals
    -------
    undoable(bool)      whether there is a step to undo (above the dropped ones)
    message(str, int)   a status line and how long to show it (ms): the first time
                        steps go
    """

    undoable = Signal(bool)
    message = Signal(str, int)

    def __init__(self, stack: QUndoStack, limit: int, parent=None) -> None:
        super().__init__(parent)
        self.stack = stack
        self.limit = limit
        self.held = 0  # bytes the steps keep
        self.floor = 0  # steps at the bottom whose tiles went
        self._steps: list[list] = []  # [command, its bytes] for each of the stack's, in order
        self._index = stack.index()
        self._noted = False
        stack.indexChanged.connect(self._changed)

    def set_limit(self, limit: int) -> None:
        self.limit = limit
        self._changed(self.stack.index())

    def _changed(self, index: int) -> None:
        if not shiboken6.isValid(self.stack):  # (cleared as it goes)
            return
        self._sync()
        lo, hi = sorted((self._index, index))
        self._index = index
        for i in range(lo, min(hi, len(self._steps))):  # (undone or redone: they hold others)
            step = self._steps[i]
            nbytes = getattr(step[0], "nbytes", 0)
            self.held += nbytes - step[1]
            step[1] = nbytes
        self._trim(index)
        self.undoable.emit(index > self.floor)

    def _sync(self) -> None:
        """Follow the stack: commands change at its top only (a push deletes those
        above the index, a merge or an obsolete step the one it meets)."""
        stack, steps = self.stack, self._steps
        n = min(len(steps), stack.count())
        while n and steps[n - 1][0] is not stack.command(n - 1):
            n -= 1
        for _, nbytes in steps[n:]:
            self.held -= nbytes
        del steps[n:]
        for i in range(n, stack.count()):
            command = stack.command(i)
            nbytes = getattr(command, "nbytes", 0)  # (a step of another kind keeps no tiles)
            steps.append([command, nbytes])
            self.held += nbytes
        self.floor = min(self.floor, n)

    def _trim(self, index: int) -> None:
        """Let the oldest steps' tiles go while the steps keep more than the limit
        (never the last step done, nor those to redo)."""
        dropped = self.floor
        while self.held > self.limit and self.floor < index - 1:
            step = self._steps[self.floor]
            if hasattr(step[0], "drop"):
                step[0].drop()
            step[0].setObsolete(True)
            step[0].setText("")
            self.held -= step[1]
            step[1] = 0
            self.floor += 1
        if self.floor > dropped and not self._noted:
            self._noted = True
            self.message.emit(
                f"The undo history reached its memory limit ({self.limit >> 20} MB, see "
                "Preferences): the oldest steps can no longer be undone",
                15000,
            )
