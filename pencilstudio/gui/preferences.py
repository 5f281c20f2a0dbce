"""Preferences: what a newly opened photo starts from, how often work is autosaved,
and how much memory the undo history may keep."""

from __future__ import annotations

from PySide6.QtWidgets import (
    QCheckBox,
    QComboBox,
    QDialog,
    QDialogButtonBox,
    QFormLayout,
    QLabel,
    QSpinBox,
    QVBoxLayout,
)

from pencilstudio.gui.autosave import AUTOSAVE_MS
from pencilstudio.gui.history import MIN_LIMIT

#: the stored minutes between autosaves, and their range
AUTOSAVE_KEY = "autosave/minutes"
AUTOSAVE_RANGE = (1, 60)
#: where the undo memory limit is kept (MB)
UNDO_LIMIT_KEY = "undo/limit_mb"


def autosave_minutes(store) -> int:
    """The minutes between autosaves the user chose (a bad stored value: the default)."""
    minutes = store.get(AUTOSAVE_KEY, AUTOSAVE_MS // 60_000)
    low, high = AUTOSAVE_RANGE
    return minutes if low <= minutes <= high else AUTOSAVE_MS // 60_000


class PreferencesDialog(QDialog):
    """Edits :class:`~pencilstudio.gui.preset_manager.Presets`' new-photo settings and the
    :class:`~pencilstudio.gui.autosave.Autosave` interval and the
    :class:`~pencilstudio.gui.history.History`'s memory limit (kept in ``store``)
    on OK."""

    def __init__(self, presets, autosave, history, store, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("preferences")
        self.setWindowTitle("Preferences")
        self.presets, self.autosave, self.store = presets, autosave, store
        self.history = history
        self.undo_limit = QSpinBox()
        self.undo_limit.setObjectName("undoLimit")
        self.undo_limit.setRange(MIN_LIMIT >> 20, 1 << 20)
        self.undo_limit.setSingleStep(256)
        self.undo_limit.setSuffix(" MB")
        self.undo_limit.setValue(history.limit >> 20)
        self.undo_limit.setToolTip("Past it, the oldest undo steps can no longer be undone")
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
        self.minutes = QSpinBox()
        self.minutes.setObjectName("autosaveMinutes")
        self.minutes.setRange(*AUTOSAVE_RANGE)
        self.minutes.setSuffix(" min")
        self.minutes.setValue(autosave_minutes(store))
        self.minutes.setToolTip(
            "Unsaved work is also autosaved a few seconds after the first change\n"
            "since the last save, and offered for restoring if PencilStudio stops"
        )

        form = QFormLayout()
        form.addRow("New photos start from:", self.start)
        form.addRow("", self.keep)
        form.addRow("Autosave every:", self.minutes)
        form.addRow("Undo history memory:", self.undo_limit)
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
        self.store.set(AUTOSAVE_KEY, self.minutes.value())
        self.autosave.set_interval(self.minutes.value() * 60_000)
        self.store.set(UNDO_LIMIT_KEY, self.undo_limit.value())
        self.history.set_limit(self.undo_limit.value() << 20)
        super().accept()
