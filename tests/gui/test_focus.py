"""Where the keyboard goes: single-key shortcuts are not swallowed by panel fields,
and the canvas takes the keyboard when the pointer comes over it."""

from PySide6.QtCore import QPoint, QPointF, Qt
from PySide6.QtGui import QEnterEvent
from PySide6.QtWidgets import QApplication, QLineEdit, QStyle, QStyleOptionSpinBox


def active(qtbot, window):
    window.activateWindow()
    qtbot.waitUntil(window.isActiveWindow)


def click_up_arrow(qtbot, spin):
    """A click on the spin box's up arrow, as the user makes it (it takes the focus)."""
    option = QStyleOptionSpinBox()
    spin.initStyleOption(option)
    arrow = spin.style().subControlRect(
        QStyle.ComplexControl.CC_SpinBox, option, QStyle.SubControl.SC_SpinBoxUp, spin
    )
    qtbot.mouseClick(spin, Qt.MouseButton.LeftButton, pos=arrow.center())


def test_a_digit_after_the_spin_box_arrows_switches_the_view(opened, qtbot):
    active(qtbot, opened)
    spin = opened.outline.neighborhood
    click_up_arrow(qtbot, spin)
    assert spin.hasFocus() and opened.document.params.neighborhood == 7
    qtbot.keyClick(spin, "3")  # the view shortcut, not a neighbourhood of 3 (or 73)
    assert opened.renderer.view == "outline" and opened.outline.view.currentData() == "outline"
    assert opened.document.params.neighborhood == 7 and spin.value() == 7
    qtbot.keyClick(spin, "b")  # a tool
    assert opened.mask.tool_actions["max"].isChecked()
    qtbot.keyClick(spin, Qt.Key.Key_Up)  # keys no shortcut takes still go to the field
    assert opened.document.params.neighborhood == 9


def test_a_spin_box_typed_in_keeps_its_digits(opened, qtbot):
    active(qtbot, opened)
    spin = opened.outline.neighborhood
    text = spin.findChild(QLineEdit)
    qtbot.mouseClick(text, Qt.MouseButton.LeftButton)  # in the text: the user will type
    text.selectAll()
    qtbot.keyClicks(spin, "11")
    qtbot.keyClick(spin, Qt.Key.Key_Return)
    assert opened.document.params.neighborhood == 11 and opened.renderer.view == "drawing"
    qtbot.keyClick(spin, "2")  # the value is in: digits are the views' again
    assert opened.renderer.view == "tone" and opened.document.params.neighborhood == 11


def test_tab_into_a_spin_box_types_there(opened, qtbot):
    active(qtbot, opened)
    spin = opened.outline.neighborhood
    opened.outline.shape.setFocus(Qt.FocusReason.TabFocusReason)
    spin.setFocus(Qt.FocusReason.TabFocusReason)
    qtbot.keyClicks(spin, "9")
    qtbot.keyClick(spin, Qt.Key.Key_Return)
    assert opened.document.params.neighborhood == 9 and opened.renderer.view == "drawing"


def enter(widget):
    center = QPointF(widget.width() / 2, widget.height() / 2)
    event = QEnterEvent(center, center, QPointF(widget.mapToGlobal(center.toPoint())))
    QApplication.sendEvent(widget, event)


def test_the_canvas_takes_the_keyboard_when_the_pointer_comes_over_it(opened, qtbot):
    active(qtbot, opened)
    spin = opened.outline.neighborhood
    click_up_arrow(qtbot, spin)
    assert spin.hasFocus()
    enter(opened.canvas)
    assert opened.canvas.hasFocus()
    qtbot.keyClick(opened.canvas, "5")
    assert opened.renderer.view == "rho"


def test_the_canvas_leaves_a_name_being_typed_alone(opened, qtbot):
    active(qtbot, opened)
    opened.objects.add("Cup")
    objects = opened.objects_panel.list
    objects.editItem(objects.item(0))
    editor = QApplication.focusWidget()
    assert isinstance(editor, QLineEdit)
    enter(opened.canvas)
    assert editor.hasFocus()
    qtbot.keyClicks(editor, "s 2")  # letters and digits of the name, no tool or view
    assert opened.renderer.view == "drawing" and not opened.mask.tool_actions["select"].isChecked()
    qtbot.keyClick(editor, Qt.Key.Key_Return)
    qtbot.waitUntil(lambda: opened.document.objects[0].name == "s 2")


def test_a_click_gives_the_canvas_the_keyboard(opened, qtbot):
    active(qtbot, opened)
    opened.outline.gamma.setFocus()
    qtbot.mouseClick(opened.canvas, Qt.MouseButton.LeftButton, pos=QPoint(40, 40))
    assert opened.canvas.hasFocus()
