"""Outline panel: the window of Eq. 8-9 (size and shape), the noise robustness of
the outline, gamma (Eq. 12), and what the canvas shows."""

from __future__ import annotations

from PySide6.QtCore import Qt, Signal
from PySide6.QtGui import QValidator
from PySide6.QtWidgets import (
    QComboBox,
    QDoubleSpinBox,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)
from superqt import QLabeledDoubleSlider
from superqt.utils import qthrottled, signals_blocked

from pencilstudio.core.noise import CLEAN_NOISE
from pencilstudio.core.params import Params
from pencilstudio.gui.panels.tone_panel import THROTTLE_MS

#: (pipeline layer, menu text)
VIEWS = (
    ("drawing", "Drawing P"),
    ("tone", "Tone map T"),
    ("outline", "Colour outline C"),
    ("outline_strength", "Outline strength D"),
    ("rho", "Operator mask ρ"),
)
#: (Params.neighborhood_shape, menu text)
SHAPES = (("square", "Square"), ("round", "Round"))
#: (Params.denoise, menu text); None: the strength in the spin box
NOISE_MODES = (("auto", "Auto"), ("off", "Off"), (None, "Strength"))
#: the strength first offered when the photo's noise is unknown or low
DEFAULT_STRENGTH = 0.02


def noise_text(sigma: float | None) -> str:
    """The measured noise as the panel shows it: "low (0.4 %)", "3.2 %"."""
    if sigma is None:
        return "Measured noise: …"
    level = f"{100 * sigma:.1f} %"
    return f"Measured noise: {'low (' + level + ')' if sigma < CLEAN_NOISE else level}"


def _menu(name: str, items, tip: str) -> QComboBox:
    """A combo box of (value, text) items."""
    combo = QComboBox()
    combo.setObjectName(name)
    for value, text in items:
        combo.addItem(text, value)
    combo.setToolTip(tip)
    return combo


class OddSpinBox(QSpinBox):
    """A spin box that accepts odd numbers only (arrows step by 2)."""

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setSingleStep(2)

    def validate(self, text: str, pos: int):
        result = super().validate(text, pos)
        state = result[0] if isinstance(result, tuple) else result
        if state == QValidator.State.Acceptable and self.valueFromText(text) % 2 == 0:
            state = QValidator.State.Intermediate
        return state, text, pos

    def fixup(self, text: str) -> str:
        value = self.valueFromText(text)
        value = min(value + 1 - value % 2, self.maximum())
        return self.textFromValue(value)


class OutlinePanel(QWidget):
    """Signals: neighborhoodChanged(int), shapeChanged(str), noiseModeChanged("auto",
    "off" or the strength's level), noiseStrengthChanged(float level),
    gammaChanged(float) (throttled while the slider moves), editStarted() and
    editFinished() around a drag, viewChanged(str) with a pipeline layer name."""

    neighborhoodChanged = Signal(int)
    shapeChanged = Signal(str)
    noiseModeChanged = Signal(object)
    noiseStrengthChanged = Signal(float)
    gammaChanged = Signal(float)
    editStarted = Signal()
    editFinished = Signal()
    viewChanged = Signal(str)

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("outlinePanel")
        self.neighborhood = OddSpinBox()
        self.neighborhood.setObjectName("neighborhood")
        self.neighborhood.setRange(1, 99)
        self.neighborhood.setSuffix(" px")
        self.neighborhood.setToolTip(
            "Diameter n of the window of the gray-difference operators (Eq. 8, 9).\n"
            "Larger draws wider outlines. Odd numbers only."
        )
        self.neighborhood.valueChanged.connect(self.neighborhoodChanged)
        self.neighborhood.editingFinished.connect(self.editFinished)

        self.shape = _menu(
            "neighborhoodShape",
            SHAPES,
            "The window of the operators: the n × n square (the paper's), or a disc\n"
            "of diameter n, which draws round marks around specks and rounder corners.",
        )
        self.shape.currentIndexChanged.connect(self._on_shape)

        self.noise_mode = _menu(
            "noiseMode",
            NOISE_MODES,
            "Auto: outlines ignore the photo's grain as much as its measured noise\n"
            "needs (a clean photo gets the paper's outline, unchanged). Off: the\n"
            "paper's outline always. Strength: as for noise of that level.",
        )
        self.noise_mode.currentIndexChanged.connect(self._on_noise_mode)
        self.noise_strength = QDoubleSpinBox()
        self.noise_strength.setObjectName("noiseStrength")
        self.noise_strength.setRange(0.1, 100.0)
        self.noise_strength.setDecimals(1)
        self.noise_strength.setSingleStep(0.5)
        self.noise_strength.setSuffix(" %")
        self.noise_strength.setKeyboardTracking(False)
        self.noise_strength.setValue(100 * DEFAULT_STRENGTH)
        self.noise_strength.setVisible(False)
        self.noise_strength.setToolTip("The noise level (standard deviation) to ignore.")
        self.noise_strength.valueChanged.connect(lambda v: self.noiseStrengthChanged.emit(v / 100))
        self.noise_strength.editingFinished.connect(self.editFinished)
        self.noise_estimate = QLabel(noise_text(None))
        self.noise_estimate.setObjectName("noiseEstimate")
        self.noise_estimate.setToolTip(
            "Standard deviation of the photo's gray-level noise, measured when it opened."
        )
        self._sigma: float | None = None
        noise_row = QHBoxLayout()
        noise_row.addWidget(self.noise_mode, 1)
        noise_row.addWidget(self.noise_strength, 1)

        self.gamma = QLabeledDoubleSlider(Qt.Orientation.Horizontal)
        self.gamma.setObjectName("gamma")
        self.gamma.setRange(0.0, 6.0)
        self.gamma.setDecimals(2)
        self.gamma.setSingleStep(0.05)
        self.gamma.setToolTip(
            "Outline exponent γ of the fusion P = C^γ T (Eq. 12); 0 hides outlines."
        )
        self._emit_gamma = qthrottled(self.gammaChanged.emit, timeout=THROTTLE_MS, parent=self)
        self.gamma.valueChanged.connect(self._emit_gamma)
        self.gamma.sliderPressed.connect(self.editStarted)
        self.gamma.sliderReleased.connect(self._finish)
        self.gamma.editingFinished.connect(self._finish)

        self.view = QComboBox()
        self.view.setObjectName("view")
        for i, (name, text) in enumerate(VIEWS):
            self.view.addItem(text, name)
            self.view.setItemData(i, f"Show {text} (key {i + 1})", Qt.ItemDataRole.ToolTipRole)
        self.view.currentIndexChanged.connect(
            lambda i: self.viewChanged.emit(self.view.itemData(i))
        )

        form = QFormLayout()
        form.setFieldGrowthPolicy(QFormLayout.FieldGrowthPolicy.AllNonFixedFieldsGrow)
        form.addRow("Neighborhood", self.neighborhood)
        form.addRow("Window", self.shape)
        form.addRow("Noise", noise_row)
        form.addRow("", self.noise_estimate)
        form.addRow("Outline γ", self.gamma)
        form.addRow("Show", self.view)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(8, 6, 8, 8)
        layout.addLayout(form)

    def _finish(self) -> None:
        self._emit_gamma.flush()
        self.editFinished.emit()

    # a choice in a menu is a finished edit: its own undo step
    def _on_shape(self, index: int) -> None:
        self.shapeChanged.emit(self.shape.itemData(index))
        self.editFinished.emit()

    def _on_noise_mode(self, index: int) -> None:
        mode = self.noise_mode.itemData(index)
        self.noise_strength.setVisible(mode is None)
        if mode is None:
            if self._sigma is not None and self._sigma >= CLEAN_NOISE:
                with signals_blocked(self.noise_strength):  # start from what was measured
                    self.noise_strength.setValue(100 * self._sigma)
            mode = self.noise_strength.value() / 100
        self.noiseModeChanged.emit(mode)
        self.editFinished.emit()

    def set_noise(self, sigma: float | None) -> None:
        """Show the photo's measured noise (None while it is being measured)."""
        self._sigma = sigma
        self.noise_estimate.setText(noise_text(sigma))

    def set_params(self, params: Params) -> None:
        with signals_blocked(self.neighborhood):
            self.neighborhood.setValue(params.neighborhood)
        with signals_blocked(self.shape):
            self.shape.setCurrentIndex(self.shape.findData(params.neighborhood_shape))
        level = None if isinstance(params.denoise, str) else params.denoise
        with signals_blocked(self.noise_mode):
            mode = params.denoise if level is None else None
            self.noise_mode.setCurrentIndex(
                next(i for i, (value, _) in enumerate(NOISE_MODES) if value == mode)
            )
        self.noise_strength.setVisible(level is not None)
        if level is not None:
            with signals_blocked(self.noise_strength):
                self.noise_strength.setValue(100 * level)
        with signals_blocked(self.gamma):
            self.gamma.setValue(params.gamma)

    def set_view(self, view: str) -> None:
        with signals_blocked(self.view):
            self.view.setCurrentIndex(self.view.findData(view))
