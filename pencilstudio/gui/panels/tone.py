"""Tone panel: kappa (Eq. 3), the lightness curve, the colour (Eq. 6) and the
pencil texture."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QSize, Qt, Signal
from PySide6.QtGui import QIcon, QImage, QPixmap
from PySide6.QtWidgets import (
    QComboBox,
    QFileDialog,
    QHBoxLayout,
    QLabel,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QVBoxLayout,
    QWidget,
)
from superqt import QLabeledDoubleSlider
from superqt.utils import qthrottled, signals_blocked

from pencilstudio.core.params import KAPPA_MAX, Params
from pencilstudio.gui.panels.curve_plot import CurvePlot

KAPPA_RANGE = (0.005, round(KAPPA_MAX - 0.005, 3))
THUMB = 44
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


def _thumbnail(path: Path | None) -> QIcon:
    if path is None:  # "none": plain paper
        image = QImage(THUMB, THUMB, QImage.Format.Format_RGB32)
        image.fill(0xFFFFFFFF)
        return QIcon(QPixmap.fromImage(image))
    pixmap = QPixmap(str(path))
    if pixmap.isNull():
        return QIcon()
    side = min(pixmap.width(), pixmap.height(), 160)
    crop = pixmap.copy(0, 0, side, side)  # a piece at its own scale reads better
    return QIcon(
        crop.scaled(
            THUMB,
            THUMB,
            Qt.AspectRatioMode.IgnoreAspectRatio,
            Qt.TransformationMode.SmoothTransformation,
        )
    )


def _label(text: str) -> QLabel:
    label = QLabel(text)
    label.setObjectName("sectionLabel")
    return label


class TonePanel(QWidget):
    """Signals: kappaChanged(float) while it moves (throttled), editStarted() and
    editFinished() around a drag, saturationChosen(str) and textureChosen(str) with
    a ``Params.saturation`` / ``Params.texture`` value."""

    kappaChanged = Signal(float)
    editStarted = Signal()
    editFinished = Signal()
    saturationChosen = Signal(str)
    textureChosen = Signal(str)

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
        self.kappa.sliderPressed.connect(self.editStarted)
        self.kappa.sliderReleased.connect(self._finish)
        self.kappa.editingFinished.connect(self._finish)

        self.saturation = QComboBox()
        self.saturation.setObjectName("saturation")
        for i, (value, text, tip) in enumerate(SATURATIONS):
            self.saturation.addItem(text, value)
            self.saturation.setItemData(i, tip, Qt.ItemDataRole.ToolTipRole)
        self.saturation.setToolTip("How colour falls as the lightness rises (Eq. 6)")
        self.saturation.activated.connect(
            lambda i: self.saturationChosen.emit(self.saturation.itemData(i))
        )

        self.textures = QListWidget()
        self.textures.setObjectName("textures")
        self.textures.setViewMode(QListWidget.ViewMode.IconMode)
        self.textures.setIconSize(QSize(THUMB, THUMB))
        self.textures.setGridSize(QSize(THUMB + 32, THUMB + 24))
        self.textures.setMovement(QListWidget.Movement.Static)
        self.textures.setFlow(QListWidget.Flow.LeftToRight)
        self.textures.setWrapping(False)  # one row; a file of one's own scrolls it
        self.textures.setFixedHeight(THUMB + 34)
        self.textures.setVerticalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        for name, path in textures.items():
            self._add_texture(name.title(), name, _thumbnail(path))
        self._add_texture("None", "none", _thumbnail(None))
        self.textures.itemClicked.connect(self._on_texture_item)
        self.texture_file = QPushButton("Use an image of my own…")
        self.texture_file.setObjectName("textureFile")
        self.texture_file.clicked.connect(self._choose_texture_file)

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

    def _add_texture(self, text: str, value: str, icon: QIcon) -> QListWidgetItem:
        item = QListWidgetItem(icon, text)
        item.setData(Qt.ItemDataRole.UserRole, value)
        item.setToolTip(value)
        item.setTextAlignment(Qt.AlignmentFlag.AlignHCenter)
        self.textures.addItem(item)
        return item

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
            item = self._add_texture(
                Path(params.texture).name, params.texture, _thumbnail(Path(params.texture))
            )
        with signals_blocked(self.textures):
            self.textures.setCurrentItem(item)

    def set_histogram(self, hist) -> None:
        self.plot.set_histogram(hist)

    # -- widgets -> model --------------------------------------------------------
    def _on_kappa(self, value: float) -> None:
        self.plot.set_kappa(value)
        self._emit_kappa(value)

    def _finish(self) -> None:
        self._emit_kappa.flush()
        self.editFinished.emit()

    def _on_texture_item(self, item: QListWidgetItem) -> None:
        self.textureChosen.emit(item.data(Qt.ItemDataRole.UserRole))

    def _choose_texture_file(self) -> None:
        path, _ = QFileDialog.getOpenFileName(
            self, "Choose a texture", "", "Images (*.png *.jpg *.jpeg *.tif *.tiff *.bmp)"
        )
        if path:
            self.textureChosen.emit(path)
