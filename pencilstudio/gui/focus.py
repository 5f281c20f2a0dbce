"""Where the keyboard goes: the window's single-key shortcuts (views 1-5, the tools,
M, [ ], \\) work unless a text field is being typed in, and the canvas takes the
keyboard when the pointer comes over it.

A spin box that has the focus takes a digit or a letter as text, so a click on its
arrows left "3" (view C) going into the neighbourhood. Here a spin box counts as
being typed in only once the user clicked in its text, reached it with Tab (or the
program put the focus there) or typed into it; until then the window's shortcuts
go first, and a key no shortcut takes still goes to the field (arrows, other
digits). Any other line edit (the name of an object being renamed) keeps every key.
"""

from __future__ import annotations

from PySide6.QtCore import QEvent, QObject, Qt
from PySide6.QtWidgets import QAbstractSpinBox, QApplication, QLineEdit, QWidget

#: focus given to type: by the keyboard, or by the program (not a click on the arrows)
_TEXT_FOCUS = (
    Qt.FocusReason.TabFocusReason,
    Qt.FocusReason.BacktabFocusReason,
    Qt.FocusReason.ShortcutFocusReason,
    Qt.FocusReason.OtherFocusReason,
)
#: focus lost for a moment (another window, a menu): the typing goes on after it
_AWAY = (Qt.FocusReason.ActiveWindowFocusReason, Qt.FocusReason.PopupFocusReason)
_DONE_KEYS = (Qt.Key.Key_Return, Qt.Key.Key_Enter, Qt.Key.Key_Escape)


class KeyGuard(QObject):
    """Watches the spin boxes of ``window`` (those it has now) and the ``canvas``."""

    def __init__(self, window: QWidget, canvas: QWidget) -> None:
        super().__init__(window)
        self.canvas = canvas
        self._typing: set[QAbstractSpinBox] = set()
        canvas.installEventFilter(self)
        for box in window.findChildren(QAbstractSpinBox):
            box.installEventFilter(self)
            box.findChild(QLineEdit).installEventFilter(self)  # a click in the text itself

    def typing(self, widget: QWidget | None) -> bool:
        """Whether ``widget`` takes keys as text now."""
        if isinstance(widget, QAbstractSpinBox):
            return widget in self._typing
        return isinstance(widget, QLineEdit)

    def eventFilter(self, obj: QObject, event: QEvent) -> bool:
        kind = event.type()
        if obj is self.canvas:
            if kind == QEvent.Type.Enter and not self.typing(QApplication.focusWidget()):
                self.canvas.setFocus(Qt.FocusReason.MouseFocusReason)
        elif isinstance(obj, QLineEdit):  # a spin box's text field
            if kind == QEvent.Type.MouseButtonPress:
                self._typing.add(obj.parent())
        elif kind == QEvent.Type.FocusIn and event.reason() in _TEXT_FOCUS:
            self._typing.add(obj)
        elif kind == QEvent.Type.FocusOut and event.reason() not in _AWAY:
            self._typing.discard(obj)
        elif kind == QEvent.Type.KeyPress:
            if event.key() in _DONE_KEYS:
                self._typing.discard(obj)  # the value is in: shortcuts again
            elif event.text().isprintable() and event.text():
                self._typing.add(obj)  # a key no shortcut took: typed into
        elif kind == QEvent.Type.ShortcutOverride and obj not in self._typing:
            event.ignore()  # the window's shortcut, if it has one for the key
            return True
        return False
