"""Preferences: what a newly opened photo starts from."""

from __future__ import annotations

from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QFormLayout,
    QLabel,
    QVBoxLayout,
)


class PreferencesDialog(QDialog):
    """Edits :class:`~pencilstudio.gui.presets.Presets`' new-photo settings on OK."""

    def __init__(self, presets, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("preferences")
        self.setWindowTitle("Preferences")
        self.presets = presets
        self.start = QComboBox()
        self.start.setObjectName("newPhotoPreset")
        for preset in presets.presets:
            self.start.addItem(preset.name)
        self.start.setCurrentText(presets.default_name)
        self.keep = QCheckBox("Keep the current settings instead")
        self.keep.setObjectName("keepSettings")
        self.keep.setToolTip("Open each photo with the settings of the photo before")
        self.keep.setChecked(presets.keep_settings)
        self.keep.toggled.connect(lambda on: self.start.setEnabled(not on))
        self.start.setEnabled(not self.keep.isChecked())

        form = QFormLayout()
        form.addRow("New photos start from:", self.start)
        form.addRow("", self.keep)
        note = QLabel("Projects always open with their own settings.")
        note.setObjectName("hint")
        buttons = QDialogButtonBox(
            QDialogButtonBox.StandardButton.Ok | QDialogButtonBox.StandardButton.Cancel
        )
        buttons.accepted.connect(self.accept)
        buttons.rejected.connect(self.reject)
        layout = QVBoxLayout(self)
        layout.addLayout(form)
        layout.addWidget(note)
        layout.addWidget(buttons)

    def accept(self) -> None:
        self.presets.set_new_photo(self.start.currentText(), self.keep.isChecked())
        super().accept()
