"""Mask panel: the operator mask rho of Eq. 10, from saliency and by hand.

rho = 1 picks the maximal gray-difference operator (outlines on the darker
side), rho = 0 the minimal one (outlines on the brighter side). The brush
paints toward either; the eraser goes back to the automatic value.
"""

from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QAction, QActionGroup, QKeySequence
from PySide6.QtWidgets import (
    QCheckBox,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QPushButton,
    QSizePolicy,
    QToolButton,
    QVBoxLayout,
    QWidget,
)
from superqt import QLabeledSlider
from superqt.utils import signals_blocked

from pencilstudio.gui.painting import SIZE_RANGE, BrushSettings

#: tool name -> (text, shortcut, tip)
TOOLS = {
    "navigate": ("Pan", "H", "Pan and zoom (left-drag pans)"),
    "max": (
        "ρ → 1",
        "B",
        "Paint ρ toward 1: the maximal operator, outlines on the darker side.\n"
        "ρ is 1 everywhere until saliency or objects lower it: on a new photo, paint\n"
        "ρ → 0 where the background is, or start from saliency or objects",
    ),
    "min": ("ρ → 0", "N", "Paint ρ toward 0: the minimal operator, outlines on the brighter side"),
    "erase": ("Eraser", "E", "Erase hand paint: back to the automatic ρ"),
}
#: the object tools, shown in the Objects section (same exclusive group)
OBJECT_TOOLS = {
    "object": (
        "Paint object",
        "O",
        "Paint the selected object (those behind it keep their own masks)",
    ),
    "object_erase": (
        "Erase object",
        "Shift+O",
        "Erase from the selected object (what lies behind it shows again)",
    ),
    "select": (
        "Select object",
        "S",
        "Drag a rectangle around an object to cut it out (GrabCut);\n"
        "Shift-drag marks foreground, Ctrl-drag background",
    ),
}


def _slider(lo: int, hi: int, name: str) -> QLabeledSlider:
    slider = QLabeledSlider(Qt.Orientation.Horizontal)
    slider.setObjectName(name)
    slider.setRange(lo, hi)
    return slider


class MaskPanel(QWidget):
    """Binds to a :class:`BrushSettings`; owns the brush and mask actions.

    Signals: toolChosen(str) ("navigate" or a brush mode), autoMaskToggled(bool),
    overlayToggled(bool), overlayOpacityChanged(float), clearRequested(),
    invertRequested().
    """

    toolChosen = Signal(str)
    autoMaskToggled = Signal(bool)
    overlayToggled = Signal(bool)
    overlayOpacityChanged = Signal(float)
    clearRequested = Signal()
    invertRequested = Signal()

    def __init__(self, brush: BrushSettings, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("maskPanel")
        self.brush = brush
        self.tool_actions: dict[str, QAction] = {}
        group = QActionGroup(self)
        for name, (text, key, tip) in {**TOOLS, **OBJECT_TOOLS}.items():
            action = QAction(text, self, checkable=True)
            action.setShortcut(QKeySequence(key))
            action.setToolTip(f"{tip} ({key})")
            action.setData(name)
            group.addAction(action)
            self.tool_actions[name] = action
            self.addAction(action)
        self.tool_actions["navigate"].setChecked(True)
        group.triggered.connect(lambda action: self.toolChosen.emit(action.data()))

        self.grow_action = QAction("Larger brush", self, shortcut=QKeySequence("]"))
        self.shrink_action = QAction("Smaller brush", self, shortcut=QKeySequence("["))
        self.grow_action.triggered.connect(brush.grow)
        self.shrink_action.triggered.connect(brush.shrink)
        self.overlay_action = QAction(
            "Show overlay", self, checkable=True, shortcut=QKeySequence("M")
        )
        self.overlay_action.toggled.connect(self.overlayToggled)
        self.clear_action = QAction("Clear hand paint", self)
        self.clear_action.triggered.connect(self.clearRequested)
        self.invert_action = QAction("Invert ρ", self)
        self.invert_action.triggered.connect(self.invertRequested)
        self.auto_action = QAction("Estimate from saliency", self, checkable=True)
        self.auto_action.setToolTip(
            "Take the salient region as the foreground and build ρ from it\n"
            "(0 where the foreground is brighter than the background at its edge)"
        )
        self.auto_action.toggled.connect(self.autoMaskToggled)
        self.addActions([self.grow_action, self.shrink_action, self.overlay_action])

        auto = QToolButton()
        auto.setDefaultAction(self.auto_action)
        auto.setObjectName("autoMask")
        auto.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextOnly)
        auto.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Preferred)

        tools = QHBoxLayout()
        tools.setSpacing(2)
        for action in (self.tool_actions[name] for name in TOOLS):
            button = QToolButton()
            button.setDefaultAction(action)
            button.setObjectName(f"tool_{action.data()}")
            button.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Preferred)
            tools.addWidget(button)

        self.size = _slider(*SIZE_RANGE, "brushSize")
        self.size.setToolTip("Brush diameter in photo pixels ([ and ])")
        self.hardness = _slider(0, 100, "brushHardness")
        self.opacity = _slider(1, 100, "brushOpacity")
        self.size.valueChanged.connect(lambda v: brush.update(size=v))
        self.hardness.valueChanged.connect(lambda v: brush.update(hardness=v / 100))
        self.opacity.valueChanged.connect(lambda v: brush.update(opacity=v / 100))
        brush.changed.connect(self._from_brush)

        self.overlay = QCheckBox("Overlay (M)")
        self.overlay.setObjectName("overlay")
        self.overlay.toggled.connect(self.overlay_action.setChecked)
        self.overlay_action.toggled.connect(self._sync_overlay_box)
        self.overlay_opacity = _slider(5, 100, "overlayOpacity")
        self.overlay_opacity.valueChanged.connect(
            lambda v: self.overlayOpacityChanged.emit(v / 100)
        )

        clear = QPushButton("Clear")
        clear.setToolTip("Remove all hand paint")
        clear.clicked.connect(self.clear_action.trigger)
        invert = QPushButton("Invert")
        invert.setToolTip("Swap ρ = 1 and ρ = 0 everywhere")
        invert.clicked.connect(self.invert_action.trigger)
        edit = QHBoxLayout()
        edit.addWidget(clear)
        edit.addWidget(invert)

        form = QFormLayout()
        form.setFieldGrowthPolicy(QFormLayout.FieldGrowthPolicy.AllNonFixedFieldsGrow)
        form.addRow("Size", self.size)
        form.addRow("Hardness", self.hardness)
        form.addRow("Opacity", self.opacity)
        overlay_row = QHBoxLayout()
        overlay_row.addWidget(self.overlay)
        overlay_row.addWidget(self.overlay_opacity, 1)

        layout = QVBoxLayout(self)
        layout.setContentsMargins(8, 6, 8, 8)
        layout.setSpacing(5)
        layout.addWidget(auto)
        layout.addLayout(tools)
        layout.addLayout(form)
        layout.addLayout(overlay_row)
        layout.addLayout(edit)
        # more mask tools (the depth-ordered Objects list)
        self.sections = QVBoxLayout()
        layout.addLayout(self.sections)
        hint = QLabel("ρ = 1: outline on the darker side · ρ = 0: on the brighter side")
        hint.setObjectName("hint")
        hint.setWordWrap(True)
        layout.addWidget(hint)
        layout.addStretch(1)  # a tall dock leaves the room below, the buttons keep their size
        self._from_brush()

    def add_section(self, widget: QWidget) -> None:
        """Room for more mask tools (the Objects list) under the brush."""
        self.sections.addWidget(widget)

    # -- model -> widgets --------------------------------------------------------
    def _from_brush(self) -> None:
        b = self.brush
        for slider, value in (
            (self.size, b.size),
            (self.hardness, round(b.hardness * 100)),
            (self.opacity, round(b.opacity * 100)),
        ):
            with signals_blocked(slider):
                slider.setValue(value)

    def _sync_overlay_box(self, on: bool) -> None:
        with signals_blocked(self.overlay):
            self.overlay.setChecked(on)

    def set_auto_mask(self, on: bool) -> None:
        with signals_blocked(self.auto_action):
            self.auto_action.setChecked(on)

    def set_overlay_opacity(self, opacity: float) -> None:
        with signals_blocked(self.overlay_opacity):
            self.overlay_opacity.setValue(round(opacity * 100))

    def set_tool(self, tool: str) -> None:
        self.tool_actions[tool].setChecked(True)
