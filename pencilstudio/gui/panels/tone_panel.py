"""Tone panel: kappa (Eq. 3), the lightness curve, the colour (Eq. 6) and the
pencil texture: which one, how strongly it shows and which way its strokes run."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtCore import QSize, Qt, Signal
from PySide6.QtGui import QColor, QIcon, QImage, QPainter, QPixmap
from PySide6.QtWidgets import (
    QComboBox,
    QFormLayout,
    QHBoxLayout,
    QLabel,
    QListView,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QSpinBox,
    QVBoxLayout,
    QWidget,
)
from superqt import QLabeledDoubleSlider
from superqt.utils import qthrottled, signals_blocked

from pencilstudio.core.params import KAPPA_MAX, TEXTURE_STRENGTH_MAX, Params
from pencilstudio.errors import PencilError
from pencilstudio.gui.panels.curve_plot import CurvePlot

KAPPA_RANGE = (0.005, round(KAPPA_MAX - 0.005, 3))
THUMB = 42
#: at most one kappa edit per this many ms while the slider moves
THROTTLE_MS = 30
#: (Params.saturation, menu text, tip)
SATURATIONS = (
    (
        "paper",
        "As in the paper (HSL)",
        "Eq. 6 on HSL saturation: lifted dark colours get stronger, bright ones pale.",
    ),
    (
        "perceptual",
        "True to the photo (OKLab)",
        "Eq. 6's factor on perceptual chroma: "
        "colour falls evenly with the lightness gain, hue kept.",
    ),
    ("grey", "Grey pencil", "No colour: the lightness alone."),
)
#: (Params.texture_direction, menu text)
DIRECTIONS = (("follow", "Follow the photo"), ("fixed", "One direction"))


def _thumbnail(path: Path | None) -> QIcon:
    """A piece of the texture at its own scale, its levels stretched: the textures
    are calibrated to faint graphite, and a thumbnail shows their character."""
    image = QImage(THUMB, THUMB, QImage.Format.Format_RGB32)
    image.fill(0xFFFFFFFF)
    if path is None:  # "none": plain paper, framed (white alone is lost on the list)
        painter = QPainter(image)
        painter.setPen(QColor(170, 170, 175))
        painter.drawRect(0, 0, THUMB - 1, THUMB - 1)
        painter.end()
        return QIcon(QPixmap.fromImage(image))
    from pencilstudio.io.textures import load_texture

    try:
        tile = load_texture(str(path))
    except PencilError:
        return QIcon()
    side = min(*tile.shape, 160)
    piece = tile[:side, :side]
    low, high = np.percentile(piece, (1, 99))
    grey = np.clip((piece - low) / max(high - low, 1e-6), 0.0, 1.0) * 0.75 + 0.25
    grey = np.ascontiguousarray((grey * 255).astype(np.uint8))
    image = QImage(grey.data, side, side, side, QImage.Format.Format_Grayscale8).copy()
    return QIcon(
        QPixmap.fromImage(image).scaled(
            THUMB,
            THUMB,
            Qt.AspectRatioMode.IgnoreAspectRatio,
            Qt.TransformationMode.SmoothTransformation,
        )
    )


class TextureStrip(QListWidget):
    """The textures as thumbnails in rows that wrap to the panel's width, the
    cells sharing it evenly: a file of one's own adds a row, never a horizontal
    scrollbar, and the names keep their letters: a cell is as wide as the
    longest name (up to :data:`WIDEST`), and a longer one wraps to a second line
    (a file of one's own shows its name without the extension)."""

    #: narrowest cell, px
    CELL = THUMB + 20
    #: widest cell a long name asks for, px (beyond: two lines)
    WIDEST = 2 * THUMB + 20
    _MARGIN = 10  # of a name in its cell, px

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setViewMode(QListWidget.ViewMode.IconMode)
        self.setIconSize(QSize(THUMB, THUMB))
        self.setMovement(QListWidget.Movement.Static)
        self.setFlow(QListWidget.Flow.LeftToRight)
        self.setWrapping(True)
        self.setResizeMode(QListView.ResizeMode.Adjust)
        self.setTextElideMode(Qt.TextElideMode.ElideMiddle)
        self.setWordWrap(True)
        self.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.setVerticalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        font = self.font()
        font.setPointSizeF(font.pointSizeF() * 0.85)
        self.setFont(font)
        self._fit()

    def _names(self) -> list[int]:
        metrics = self.fontMetrics()
        return [metrics.horizontalAdvance(self.item(i).text()) for i in range(self.count())]

    def _cell(self) -> int:
        """The narrowest cell that shows the longest name on one line (within WIDEST)."""
        return min(max([self.CELL, *(w + self._MARGIN for w in self._names())]), self.WIDEST)

    def rows(self) -> int:
        return max(1, -(-self.count() // self._per_row()))

    def _per_row(self) -> int:
        # until it is shown, the width of the Tone dock it will have: five cells
        width = self.viewport().width() if self.isVisible() else 5 * self.CELL
        return max(1, width // self._cell())

    def _fit(self) -> None:
        width = self.viewport().width() if self.isVisible() else 5 * self.CELL
        narrowest = self._cell()
        cell_width = max(width // self._per_row() - 1, narrowest)
        lines = 2 if any(w + self._MARGIN > cell_width for w in self._names()) else 1
        cell = QSize(cell_width, THUMB + 8 + lines * self.fontMetrics().height())
        if cell != self.gridSize():
            self.setGridSize(cell)
        frame = 2 * self.frameWidth()
        self.setFixedHeight(self.rows() * self.gridSize().height() + frame + 4)

    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        self._fit()

    def add(self, text: str, value: str, icon: QIcon) -> QListWidgetItem:
        item = QListWidgetItem(icon, text)
        item.setData(Qt.ItemDataRole.UserRole, value)
        item.setToolTip(value)
        item.setTextAlignment(Qt.AlignmentFlag.AlignHCenter)
        self.addItem(item)
        self._fit()
        return item


def _label(text: str) -> QLabel:
    label = QLabel(text)
    label.setObjectName("sectionLabel")
    return label


class TonePanel(QWidget):
    """Signals: kappaChanged(float) and strengthChanged(float) while their sliders
    move (throttled), editStarted() and editFinished() around a drag,
    saturationChosen(str) and textureChosen(str) with a ``Params.saturation`` /
    ``Params.texture`` value, directionChanged(str) with a
    ``Params.texture_direction`` and angleChanged(float) in degrees;
    textureFileRequested() asks for an image of one's own."""

    kappaChanged = Signal(float)
    strengthChanged = Signal(float)
    angleChanged = Signal(float)
    directionChanged = Signal(str)
    editStarted = Signal()
    editFinished = Signal()
    saturationChosen = Signal(str)
    textureChosen = Signal(str)
    textureFileRequested = Signal()

    def __init__(self, textures: dict[str, Path], parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("tonePanel")
        self.plot = CurvePlot()
        self.kappa = QLabeledDoubleSlider(Qt.Orientation.Horizontal)
        self.kappa.setObjectName("kappa")
        self.kappa.setRange(*KAPPA_RANGE)
        self.kappa.setDecimals(3)
        self.kappa.setSingleStep(0.005)
        self.kappa.setToolTip(
            "κ = f′(1), the slope of the lightness curve at white (Eq. 3).\n"
            "Smaller is lighter; larger keeps more of the photo's contrast and colour."
        )
        self._emit_kappa = qthrottled(self.kappaChanged.emit, timeout=THROTTLE_MS, parent=self)
        self.kappa.valueChanged.connect(self._on_kappa)
        self._drag(self.kappa, self._emit_kappa)

        self.saturation = QComboBox()
        self.saturation.setObjectName("saturation")
        for i, (value, text, tip) in enumerate(SATURATIONS):
            self.saturation.addItem(text, value)
            self.saturation.setItemData(i, tip, Qt.ItemDataRole.ToolTipRole)
        self.saturation.setToolTip("How colour falls as the lightness rises (Eq. 6)")
        self.saturation.activated.connect(
            lambda i: self.saturationChosen.emit(self.saturation.itemData(i))
        )

        self.textures = TextureStrip()
        self.textures.setObjectName("textures")
        for name, path in textures.items():
            self.textures.add(name.title(), name, _thumbnail(path))
        self.textures.add("None", "none", _thumbnail(None))
        self.textures.itemClicked.connect(self._on_texture_item)
        self.texture_file = QPushButton("Use an image of my own…")
        self.texture_file.setObjectName("textureFile")
        self.texture_file.clicked.connect(self.textureFileRequested)

        self.strength = QLabeledDoubleSlider(Qt.Orientation.Horizontal)
        self.strength.setObjectName("textureStrength")
        self.strength.setRange(0.0, TEXTURE_STRENGTH_MAX)
        self.strength.setDecimals(2)
        self.strength.setSingleStep(0.05)
        self.strength.setToolTip(
            "How strongly the texture shows: 0 none, 1 the contrast of real graphite\n"
            "(the bundled textures are calibrated to it), 2 twice as strong.\n"
            "The tone of each area stays the same."
        )
        self._emit_strength = qthrottled(
            self.strengthChanged.emit, timeout=THROTTLE_MS, parent=self
        )
        self.strength.valueChanged.connect(self._emit_strength)
        self._drag(self.strength, self._emit_strength)

        self.direction = QComboBox()
        self.direction.setObjectName("textureDirection")
        for value, text in DIRECTIONS:
            self.direction.addItem(text, value)
        self.direction.setToolTip(
            "Follow the photo: strokes run along its forms (and at the angle below\n"
            "where it is smooth). One direction: every stroke at the angle below."
        )
        self.direction.currentIndexChanged.connect(
            lambda i: self.directionChanged.emit(self.direction.itemData(i))
        )

        self.angle = QSpinBox()
        self.angle.setObjectName("textureAngle")
        self.angle.setRange(0, 179)
        self.angle.setWrapping(True)  # 179 -> 0 is one degree on
        self.angle.setSuffix("°")
        self.angle.setToolTip(
            "Direction of the strokes in degrees, counter-clockwise from horizontal\n"
            "(45 rises to the right). When following the photo: in its smooth areas."
        )
        self.angle.valueChanged.connect(lambda v: self.angleChanged.emit(float(v)))
        self.angle.editingFinished.connect(self.editFinished)
        strokes = QHBoxLayout()
        strokes.addWidget(self.direction, 1)
        strokes.addWidget(self.angle)

        form = QFormLayout()
        form.setFieldGrowthPolicy(QFormLayout.FieldGrowthPolicy.AllNonFixedFieldsGrow)
        form.setContentsMargins(0, 0, 0, 0)
        form.addRow("Strength", self.strength)
        form.addRow("Strokes", strokes)

        layout = QVBoxLayout(self)
        layout.setContentsMargins(8, 6, 8, 8)
        layout.setSpacing(4)
        layout.addWidget(self.plot)
        layout.addWidget(_label("Lightness slope κ"))
        layout.addWidget(self.kappa)
        colour = QHBoxLayout()
        colour.addWidget(_label("Colour"))
        colour.addWidget(self.saturation, 1)
        layout.addLayout(colour)
        layout.addWidget(_label("Pencil texture"))
        layout.addWidget(self.textures)
        layout.addWidget(self.texture_file)
        layout.addLayout(form)
        layout.addStretch(1)

    def _drag(self, slider: QLabeledDoubleSlider, emit) -> None:
        """A slider's drag is one edit: editStarted at the press, editFinished (the
        throttled value sent) at the release or after typing a value."""

        def finish() -> None:
            emit.flush()
            self.editFinished.emit()

        slider.sliderPressed.connect(self.editStarted)
        slider.sliderReleased.connect(finish)
        slider.editingFinished.connect(finish)

    def _item_for(self, value: str) -> QListWidgetItem | None:
        for i in range(self.textures.count()):
            item = self.textures.item(i)
            if item.data(Qt.ItemDataRole.UserRole) == value:
                return item
        return None

    # -- model -> widgets ------------------------------------------------------
    def set_params(self, params: Params) -> None:
        with signals_blocked(self.kappa):
            self.kappa.setValue(params.kappa)
        self.plot.set_kappa(params.kappa)
        with signals_blocked(self.saturation):
            self.saturation.setCurrentIndex(self.saturation.findData(params.saturation))
        item = self._item_for(params.texture)
        if item is None:  # a file of one's own
            item = self.textures.add(
                Path(params.texture).stem, params.texture, _thumbnail(Path(params.texture))
            )
        with signals_blocked(self.textures):
            self.textures.setCurrentItem(item)
        with signals_blocked(self.strength):
            self.strength.setValue(params.texture_strength)
        with signals_blocked(self.direction):
            self.direction.setCurrentIndex(self.direction.findData(params.texture_direction))
        with signals_blocked(self.angle):
            self.angle.setValue(round(params.texture_angle) % 180)
        textured = params.texture.strip().lower() != "none"
        for widget in (self.strength, self.direction, self.angle):
            widget.setEnabled(textured)

    def set_histogram(self, hist) -> None:
        self.plot.set_histogram(hist)

    # -- widgets -> model --------------------------------------------------------
    def _on_kappa(self, value: float) -> None:
        self.plot.set_kappa(value)
        self._emit_kappa(value)

    def _on_texture_item(self, item: QListWidgetItem) -> None:
        self.textureChosen.emit(item.data(Qt.ItemDataRole.UserRole))
