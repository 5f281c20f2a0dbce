"""Presets panel: the drawing styles, each a thumbnail of the photo drawn in it."""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QSize, Qt, Signal
from PySide6.QtGui import QColor, QIcon, QImage, QPixmap
from PySide6.QtWidgets import (
    QGridLayout,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QVBoxLayout,
    QWidget,
)
from superqt.utils import signals_blocked

from pencilstudio.io.presets import Preset

#: thumbnail size (w, h)
THUMB = (112, 84)


def _untinted(pixmap: QPixmap) -> QIcon:
    icon = QIcon(pixmap)
    icon.addPixmap(pixmap, QIcon.Mode.Selected)  # the selection marks the name, not the picture
    return icon


def _blank() -> QIcon:
    pixmap = QPixmap(*THUMB)
    pixmap.fill(QColor(236, 236, 236))
    return _untinted(pixmap)


def icon(rgb: np.ndarray) -> QIcon:
    """A uint8 (h, w, 3) RGB image as an icon."""
    rgb = np.ascontiguousarray(rgb)
    h, w, _ = rgb.shape
    image = QImage(rgb.data, w, h, 3 * w, QImage.Format.Format_RGB888).copy()
    return _untinted(QPixmap.fromImage(image))


class PresetsPanel(QWidget):
    """Signals: chosen(Preset) when one is clicked; saveRequested(), importRequested(),
    exportRequested(Preset), deleteRequested(Preset) from the buttons."""

    chosen = Signal(object)
    saveRequested = Signal()
    importRequested = Signal()
    exportRequested = Signal(object)
    deleteRequested = Signal(object)

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("presetsPanel")
        self.presets: list[Preset] = []
        self.list = QListWidget()
        self.list.setObjectName("presets")
        self.list.setViewMode(QListWidget.ViewMode.IconMode)
        self.list.setIconSize(QSize(*THUMB))
        self.list.setGridSize(QSize(THUMB[0] + 12, THUMB[1] + 36))
        self.list.setMovement(QListWidget.Movement.Static)
        self.list.setResizeMode(QListWidget.ResizeMode.Adjust)
        self.list.setWordWrap(True)
        self.list.setMinimumHeight(THUMB[1] + 44)  # one row; it scrolls for more
        self.list.itemClicked.connect(lambda item: self.chosen.emit(self._preset(item)))
        self.list.currentItemChanged.connect(self._update_buttons)

        self.save = QPushButton("Save as Preset…")
        self.save.setObjectName("savePreset")
        self.save.setToolTip("Keep the current settings as a preset of your own")
        self.save.clicked.connect(self.saveRequested)
        self.import_ = QPushButton("Import…")
        self.import_.setObjectName("importPreset")
        self.import_.setToolTip("Add a preset file (.json) to your presets")
        self.import_.clicked.connect(self.importRequested)
        self.export = QPushButton("Export…")
        self.export.setObjectName("exportPreset")
        self.export.setToolTip("Write the selected preset to a file to share")
        self.export.clicked.connect(lambda: self.exportRequested.emit(self.selected()))
        self.delete = QPushButton("Delete")
        self.delete.setObjectName("deletePreset")
        self.delete.setToolTip("Delete the selected preset of yours")
        self.delete.clicked.connect(lambda: self.deleteRequested.emit(self.selected()))

        buttons = QGridLayout()
        buttons.addWidget(self.save, 0, 0, 1, 3)
        buttons.addWidget(self.import_, 1, 0)
        buttons.addWidget(self.export, 1, 1)
        buttons.addWidget(self.delete, 1, 2)
        layout = QVBoxLayout(self)
        layout.setContentsMargins(8, 6, 8, 8)
        layout.addWidget(self.list, 1)
        layout.addLayout(buttons)
        self._update_buttons()

    def _preset(self, item: QListWidgetItem | None) -> Preset | None:
        return None if item is None else self.presets[self.list.row(item)]

    def selected(self) -> Preset | None:
        return self._preset(self.list.currentItem())

    def set_presets(self, presets: list[Preset]) -> None:
        """Show these presets (thumbnails blank until :meth:`set_thumbnails`)."""
        self.presets = list(presets)
        with signals_blocked(self.list):
            self.list.clear()
            for preset in self.presets:
                item = QListWidgetItem(_blank(), preset.name)
                tip = preset.description or (str(preset.path) if preset.path else "")
                item.setToolTip(f"{preset.name}\n{tip}" if tip else preset.name)
                item.setTextAlignment(Qt.AlignmentFlag.AlignHCenter)
                self.list.addItem(item)
        self._update_buttons()

    def set_thumbnails(self, images: list[np.ndarray]) -> None:
        for i, rgb in enumerate(images[: self.list.count()]):
            self.list.item(i).setIcon(icon(rgb) if rgb is not None else _blank())

    def show_current(self, preset: Preset | None) -> None:
        """Select the preset the settings match, or none."""
        row = -1 if preset is None else self.presets.index(preset)
        with signals_blocked(self.list):
            self.list.setCurrentRow(row)
        self._update_buttons()

    def set_applicable(self, on: bool) -> None:
        """Whether a click applies a preset (not without a photo); the user's presets
        can be saved, imported, exported and deleted either way."""
        self.list.setEnabled(on)

    def _update_buttons(self, *_) -> None:
        preset = self.selected()
        self.export.setEnabled(preset is not None)
        self.delete.setEnabled(preset is not None and not preset.bundled)
