"""The Objects section of the Mask panel: the depth-ordered object list.

The top row is the object nearest the viewer (as in a layer stack); drag a row,
or use the arrows, to change the depth order; tick it to show or hide the object,
double-click to rename it; its context menu does all of these. The selected row
is the object the object brush and GrabCut edit.
"""

from __future__ import annotations

from PySide6.QtCore import QSize, Qt, QTimer
from PySide6.QtGui import QAction, QColor, QIcon, QPainter, QPixmap
from PySide6.QtWidgets import (
    QAbstractItemView,
    QColorDialog,
    QHBoxLayout,
    QLabel,
    QListWidget,
    QListWidgetItem,
    QMenu,
    QPushButton,
    QSizePolicy,
    QToolButton,
    QVBoxLayout,
    QWidget,
)
from superqt.utils import signals_blocked

SWATCH = 14
MIN_ROWS, MAX_ROWS = 3, 8
INDEX_ROLE = Qt.ItemDataRole.UserRole


def swatch(colour) -> QIcon:
    """A small square of the object's overlay colour."""
    pixmap = QPixmap(SWATCH, SWATCH)
    pixmap.fill(Qt.GlobalColor.transparent)
    p = QPainter(pixmap)
    p.setPen(QColor(0, 0, 0, 140))
    p.setBrush(QColor(*colour))
    p.drawRect(0, 0, SWATCH - 1, SWATCH - 1)
    p.end()
    return QIcon(pixmap)


class ObjectsPanel(QWidget):
    """Binds to an :class:`pencilstudio.gui.object_edits.Objects` controller."""

    def __init__(self, objects, tool_actions: dict, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("objectsPanel")
        self.objects = objects
        self.document = objects.document
        self._in_item = False

        title = QLabel("<b>Objects</b> · top row nearest")
        title.setToolTip(
            "Each object is a mask; the order is depth, as in a layer stack: a nearer\n"
            "object covers the farther ones, which keep their own masks (hide, delete\n"
            "or lower it and they show again). Where two objects meet, the outline\n"
            "goes on the nearer one and takes its colour."
        )
        self.list = QListWidget()
        self.list.setObjectName("objectList")
        self.list.setDragDropMode(QAbstractItemView.DragDropMode.InternalMove)
        self.list.setDefaultDropAction(Qt.DropAction.MoveAction)
        self.list.setSelectionMode(QAbstractItemView.SelectionMode.SingleSelection)
        self.list.setEditTriggers(
            QAbstractItemView.EditTrigger.DoubleClicked
            | QAbstractItemView.EditTrigger.EditKeyPressed
        )
        self.list.setIconSize(QSize(SWATCH, SWATCH))
        self.list.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Fixed)
        self.list.currentRowChanged.connect(self._on_row)
        self.list.itemChanged.connect(self._on_item)
        self.list.model().rowsMoved.connect(self._on_moved)
        self.list.setContextMenuPolicy(Qt.ContextMenuPolicy.CustomContextMenu)
        self.list.customContextMenuRequested.connect(self._show_menu)

        # what can be done to the selected object (buttons and its context menu)
        self.raise_action = self._action(
            "Bring Nearer", "Move the selected object one place nearer the viewer", 1
        )
        self.lower_action = self._action(
            "Send Farther", "Move the selected object one place farther away", -1
        )
        self.raise_action.setIconText("▲")
        self.lower_action.setIconText("▼")
        self.rename_action = self._action("Rename…", "Rename the selected object")
        self.rename_action.triggered.connect(self._rename)
        self.hide_action = self._action("Hide", "Hide or show the selected object")
        self.hide_action.triggered.connect(self._toggle_visible)
        self.delete_action = self._action("Delete", "Delete the selected object")
        self.delete_action.triggered.connect(lambda: objects.remove())
        self.colour_action = self._action("Colour…", "The selected object's overlay colour")
        self.colour_action.triggered.connect(self._choose_colour)
        self.menu = QMenu(self)
        self.menu.addActions([self.rename_action, self.colour_action, self.hide_action])
        self.menu.addSeparator()
        self.menu.addActions([self.raise_action, self.lower_action])
        self.menu.addSeparator()
        self.menu.addAction(self.delete_action)

        self.add_button = QPushButton("Add")
        self.add_button.setToolTip("A new empty object, nearest the viewer")
        self.add_button.clicked.connect(lambda: objects.add())
        self.remove_button = QPushButton("Delete")
        self.remove_button.setToolTip(self.delete_action.toolTip())
        self.remove_button.clicked.connect(self.delete_action.trigger)
        self.colour_button = QPushButton("Colour…")
        self.colour_button.setToolTip(self.colour_action.toolTip())
        self.colour_button.clicked.connect(self.colour_action.trigger)
        self.salient_button = QPushButton("From saliency")
        self.salient_button.setObjectName("salientObject")
        self.salient_button.setToolTip(
            "Estimate the salient region and add it as a new object\n"
            "(“Salient object”), to refine with the brush"
        )
        self.salient_button.clicked.connect(objects.from_saliency)
        edit = QHBoxLayout()
        edit.setSpacing(4)
        for button in (self.add_button, self.remove_button, self.colour_button):
            edit.addWidget(button)
        arrows = ((self.raise_action, "raiseObject"), (self.lower_action, "lowerObject"))
        for action, name in arrows:
            arrow = QToolButton()
            arrow.setObjectName(name)
            arrow.setDefaultAction(action)
            edit.addWidget(arrow)

        tools = QHBoxLayout()
        tools.setSpacing(2)
        for name in ("object", "object_erase", "select"):
            button = QToolButton()
            button.setDefaultAction(tool_actions[name])
            button.setObjectName(f"tool_{name}")
            button.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextOnly)
            button.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Preferred)
            tools.addWidget(button)

        hint = QLabel(
            "Select object: drag a box round it; Shift-drag marks more of it, Ctrl-drag what is not"
        )
        hint.setObjectName("hint")
        hint.setWordWrap(True)

        layout = QVBoxLayout(self)
        layout.setContentsMargins(0, 8, 0, 0)
        layout.setSpacing(4)
        layout.addWidget(title)
        layout.addWidget(self.list)
        layout.addLayout(edit)
        layout.addWidget(self.salient_button)
        layout.addLayout(tools)
        layout.addWidget(hint)

        self.document.objectsChanged.connect(self._on_objects)
        self.document.photoChanged.connect(self.refresh)
        objects.currentChanged.connect(self._show_current)
        objects.busy.connect(
            lambda message: self.setCursor(
                Qt.CursorShape.BusyCursor if message else Qt.CursorShape.ArrowCursor
            )
        )
        self.refresh()

    # -- rows <-> depth indices (row 0 is the last, nearest object) --------------------------
    def _index(self, row: int) -> int:
        return len(self.document.objects) - 1 - row

    def row_of(self, index: int) -> int:
        return len(self.document.objects) - 1 - index

    # -- model -> widget ----------------------------------------------------------------
    def _on_objects(self, box) -> None:
        if box is None and self._in_item:
            QTimer.singleShot(0, self.refresh)
        elif box is None:
            self.refresh()

    def refresh(self) -> None:
        """Show the document's objects as they are."""
        objects = self.document.objects
        with signals_blocked(self.list):
            self.list.clear()
            for index in reversed(range(len(objects))):
                obj = objects[index]
                item = QListWidgetItem(swatch(obj.colour), obj.name)
                item.setData(INDEX_ROLE, index)
                item.setFlags(
                    Qt.ItemFlag.ItemIsEnabled
                    | Qt.ItemFlag.ItemIsSelectable
                    | Qt.ItemFlag.ItemIsEditable
                    | Qt.ItemFlag.ItemIsUserCheckable
                    | Qt.ItemFlag.ItemIsDragEnabled
                )
                item.setCheckState(
                    Qt.CheckState.Checked if obj.visible else Qt.CheckState.Unchecked
                )
                item.setToolTip(f"{obj.name}: depth {index + 1} of {len(objects)}")
                self.list.addItem(item)
            current = self.objects.current
            self.list.setCurrentRow(self.row_of(current) if current >= 0 else -1)
        self._fit_rows()
        self._update_actions()
        enabled = self.document.image is not None
        self.add_button.setEnabled(enabled)
        self.salient_button.setEnabled(enabled)

    def _fit_rows(self) -> None:
        """As tall as its rows (between MIN_ROWS and MAX_ROWS; it scrolls beyond)."""
        row = max(self.list.sizeHintForRow(0), self.fontMetrics().height() + 6)
        rows = min(max(self.list.count(), MIN_ROWS), MAX_ROWS)
        self.list.setFixedHeight(rows * row + 2 * self.list.frameWidth() + 2)

    def _show_current(self, index: int) -> None:
        with signals_blocked(self.list):
            self.list.setCurrentRow(self.row_of(index) if index >= 0 else -1)
        self._update_actions()

    def _update_actions(self) -> None:
        """What applies to the selected object: all but the moves it cannot make."""
        index, count = self.objects.current, len(self.document.objects)
        has = 0 <= index < count
        for action in (self.rename_action, self.hide_action, self.delete_action):
            action.setEnabled(has)
        self.colour_action.setEnabled(has)
        self.raise_action.setEnabled(has and index < count - 1)
        self.lower_action.setEnabled(has and index > 0)
        visible = has and self.document.objects[index].visible
        self.hide_action.setText("Hide" if visible or not has else "Show")
        self.remove_button.setEnabled(has)
        self.colour_button.setEnabled(has)

    # -- widget -> model ---------------------------------------------------------------------
    def _action(self, text: str, tip: str, step: int = 0) -> QAction:
        """An action on the selected object; ``step`` != 0 moves it that many places
        nearer."""
        action = QAction(text, self)
        action.setToolTip(tip)
        if step:
            action.triggered.connect(lambda: self._move(step))
        return action

    def _move(self, step: int) -> None:
        index = self.objects.current
        if 0 <= index + step < len(self.document.objects) and index >= 0:
            self.objects.move(index, index + step)

    def _rename(self) -> None:
        item = self.list.currentItem()
        if item is not None:
            self.list.editItem(item)

    def _toggle_visible(self) -> None:
        index = self.objects.current
        if index >= 0:
            self.objects.set_visible(index, not self.document.objects[index].visible)

    def _show_menu(self, pos) -> None:
        """The context menu of the row under the pointer (which it selects)."""
        item = self.list.itemAt(pos)
        if item is None:
            return
        self.list.setCurrentItem(item)
        self.menu.popup(self.list.viewport().mapToGlobal(pos))

    def _on_row(self, row: int) -> None:
        self.objects.set_current(self._index(row) if row >= 0 else -1)

    def _on_item(self, item: QListWidgetItem) -> None:
        index, text = item.data(INDEX_ROLE), item.text()
        obj = self.document.objects[index]
        visible = item.checkState() == Qt.CheckState.Checked
        self._in_item = True  # the view still holds the item: refresh later
        try:
            if visible != obj.visible:
                self.objects.set_visible(index, visible)
            elif text != obj.name:
                self.objects.rename(index, text)
                QTimer.singleShot(0, self.refresh)  # a refused (empty) name shows the old one
        finally:
            self._in_item = False

    def _on_moved(self, *args) -> None:
        # the rows in their new order (nearest first), applied once the view
        # has finished its drop
        rows = [self.list.item(r).data(INDEX_ROLE) for r in range(self.list.count())]
        QTimer.singleShot(0, lambda: self._apply_order(rows[::-1]))

    def _apply_order(self, order: list[int]) -> None:
        if len(order) == len(self.document.objects):
            self.objects.reorder(order)
        self.refresh()

    def _choose_colour(self) -> None:
        index = self.objects.current
        if index < 0:
            return
        dialog = QColorDialog(QColor(*self.document.objects[index].colour), self)
        dialog.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
        dialog.colorSelected.connect(
            lambda c: self.objects.set_colour(index, (c.red(), c.green(), c.blue()))
        )
        self.colour_dialog = dialog
        dialog.open()
