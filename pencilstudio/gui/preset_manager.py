"""Presets in the editor: the panel, applying one as an undo step, saving, importing,
exporting and deleting the user's, their thumbnails, and what a new photo starts
from (Preferences).

The files are :mod:`pencilstudio.io.presets`' (shared with the command line); this
module only shows them and turns clicks into edits. Its dialogs are window-modal and
answered through signals, as every dialog of the editor: the canvas goes on painting
and rendering behind them.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Qt, Signal
from PySide6.QtGui import QUndoStack
from PySide6.QtWidgets import QDialog, QInputDialog, QMessageBox, QWidget

from pencilstudio.core.params import Params
from pencilstudio.errors import PencilError
from pencilstudio.gui.commands import SetParams, seal
from pencilstudio.gui.dialogs import choose_file
from pencilstudio.gui.document import Document
from pencilstudio.gui.jobs import Jobs, Latest
from pencilstudio.gui.panels.presets_panel import THUMB, PresetsPanel
from pencilstudio.gui.settings import Store
from pencilstudio.io import presets as files
from pencilstudio.io.presets import Preset

PRESET_FILTER = "PencilStudio presets (*.json)"
#: settings keys
DEFAULT_KEY = "presets/new_photo"
KEEP_KEY = "presets/keep_settings"


def thumbnails(request) -> list[np.ndarray | None]:
    """Draw ``photo`` (full size, or None for the sample) in each preset, THUMB-sized.

    Runs on a worker thread; each drawing is a preview of the whole photo (the
    window scaled as the canvas' preview scales it; the texture is a fraction of
    the picture at any size).
    """
    from pencilstudio import engine
    from pencilstudio.core.grid import shrink_image
    from pencilstudio.gui.preview import preview_params
    from pencilstudio.io.textures import load_texture

    photo, styles = request
    if photo is None:
        from pencilstudio.io.images import load_image
        from pencilstudio.paths import resources_dir

        photo = load_image(resources_dir() / "sample.jpg")
    h, w = photo.shape[:2]
    scale = min(THUMB[0] / w, THUMB[1] / h, 1.0)
    small = shrink_image(photo, (max(1, round(h * scale)), max(1, round(w * scale))))
    out = []
    for params in styles:
        try:
            texture = load_texture(params.texture)
        except PencilError:  # a preset's texture file is gone: nothing to show
            out.append(None)
            continue
        sources = engine.sources_from(small, texture)
        layers = engine.render(sources, preview_params(params, scale), ("drawing",))
        drawing = np.clip(layers["drawing"] * 255 + 0.5, 0, 255).astype(np.uint8)
        canvas = np.full((THUMB[1], THUMB[0], 3), 255, np.uint8)  # centred on white
        y, x = (THUMB[1] - drawing.shape[0]) // 2, (THUMB[0] - drawing.shape[1]) // 2
        canvas[y : y + drawing.shape[0], x : x + drawing.shape[1]] = drawing
        out.append(canvas)
    return out


class Presets(QObject):
    """The presets of one window.

    Parameters
    ----------
    document, undo, store
        Whose parameters a preset sets (one undo step), and where the choice for new
        photos is kept.
    window : QWidget
        The parent of its dialogs.
    folder : path-like, optional
        The user's presets (tests pass a temporary folder); the data folder's otherwise.

    Signals: changed() when the list of presets changed, thumbnailsShown() when
    their thumbnails are drawn, message(str, int) a status line and how long to
    show it (ms), failed(str, str) what failed and why.
    """

    changed = Signal()
    thumbnailsShown = Signal()
    message = Signal(str, int)
    failed = Signal(str, str)

    def __init__(
        self, document: Document, undo: QUndoStack, store: Store, window: QWidget, *, folder=None
    ) -> None:
        super().__init__(window)
        self.window = window
        self.document = document
        self.undo = undo
        self.store = store
        self.folder = Path(folder) if folder is not None else files.presets_dir()
        self.panel = PresetsPanel()
        self.panel.chosen.connect(self.apply)
        self.panel.saveRequested.connect(self.choose_name)
        self.panel.importRequested.connect(self.choose_import)
        self.panel.exportRequested.connect(self.choose_export)
        self.panel.deleteRequested.connect(self.confirm_delete)
        self._jobs = Jobs(self, threads=1)
        self._painter = Latest(self._jobs, thumbnails, self._on_thumbnails)
        self._request = None
        self.document.photoChanged.connect(self._draw_thumbnails)
        self.document.paramsChanged.connect(lambda old, new: self._show_current())
        self.presets: list[Preset] = list(files.BUNDLED)  # until reload() reads the user's
        self.dialog: QDialog | None = None  # the dialog last shown (window-modal)

    def shutdown(self) -> None:
        self._jobs.shutdown()

    # -- the list ---------------------------------------------------------------------
    def reload(self) -> None:
        """Read the user's presets (again; a file refused is said in ``message``). The
        window calls it first once it has wired the signals."""
        own, refused = files.user_presets(self.folder)
        self.presets = [*files.BUNDLED, *own]
        self.panel.set_presets(self.presets)
        if refused:
            self.message.emit(refused[0], 10000)
        self._show_current()
        self._draw_thumbnails()
        self.changed.emit()

    def named(self, name: str) -> Preset | None:
        return next((p for p in self.presets if p.name.casefold() == name.casefold()), None)

    def _show_current(self) -> None:
        values = Preset("", self.document.params).values()
        self.panel.show_current(next((p for p in self.presets if p.values() == values), None))

    def _draw_thumbnails(self) -> None:
        self._request = (self.document.image, tuple(p.params for p in self.presets))
        self._painter.submit(self._request)

    def _on_thumbnails(self, request, images) -> None:
        if request is self._request:  # else a newer photo or list is being drawn
            self.panel.set_thumbnails(images)
            self.thumbnailsShown.emit()

    # -- applying ---------------------------------------------------------------------
    def apply(self, preset: Preset) -> bool:
        """Apply ``preset`` to the document as one undo step; False if it cannot."""
        try:
            new = preset.apply(self.document.params)
            if new.texture != self.document.params.texture:
                self.document.load_texture(new.texture)  # a missing file fails here
        except PencilError as error:
            self.failed.emit("Cannot apply the preset", str(error))
            self._show_current()
            return False
        if new != self.document.params:
            self.undo.push(SetParams(self.document, new, f"Apply Preset “{preset.name}”", "preset"))
            seal(self.undo)  # the next preset is a step of its own
        return True

    # -- the user's presets -----------------------------------------------------------
    def save_current(self, name: str, *, overwrite: bool = False) -> Preset:
        """Save the current settings as the user's preset ``name`` (PencilError if not)."""
        preset = files.save_user_preset(
            Preset(name, self.document.params), self.folder, overwrite=overwrite
        )
        self.reload()
        return preset

    def choose_name(self) -> None:
        selected = self.panel.selected()
        dialog = QInputDialog(self.window)
        dialog.setObjectName("presetNameDialog")
        dialog.setWindowTitle("Save as Preset")
        dialog.setLabelText("Name of the preset:")
        dialog.setTextValue("" if selected is None or selected.bundled else selected.name)
        dialog.textValueSelected.connect(self._save_as)
        self._show(dialog)

    def _show(self, dialog: QDialog) -> None:
        dialog.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
        dialog.setWindowModality(Qt.WindowModality.WindowModal)
        self.dialog = dialog
        dialog.open()

    def _save_as(self, name: str) -> None:
        self._ask_to_overwrite(
            lambda overwrite: self.save_current(name, overwrite=overwrite),
            "save",
            lambda saved: self.message.emit(f"Saved the preset “{saved.name}”", 8000),
        )

    def _ask_to_overwrite(self, action, verb: str, done, *, rename=None) -> None:
        """``action(overwrite=False)``; if the name is taken, ask whether to replace
        that preset (``action(True)``) or, given ``rename``, keep both (``rename()``),
        and say what went wrong when nothing was written. ``done(preset)`` once saved."""
        try:
            done(action(False))
            return
        except files.PresetExists as error:
            exists = str(error)[:1].upper() + str(error)[1:]  # a sentence in a box
        except PencilError as error:
            self.failed.emit(f"Cannot {verb} the preset", str(error))
            return

        def replace() -> None:
            self._report(lambda: done(action(True)), verb)

        if rename is None:
            self._ask("replacePresetBox", "Replace the preset?", f"{exists}. Replace it?", replace)
            return
        box = self._ask(
            "replacePresetBox",
            "Replace the preset?",
            f"{exists}: replace it, or keep both?",
            replace,
            other=("Keep Both", lambda: self._report(lambda: done(rename()), verb)),
        )
        box.button(QMessageBox.StandardButton.Yes).setText("Replace")
        box.button(QMessageBox.StandardButton.No).setText("Cancel")

    def _ask(self, name: str, title: str, text: str, yes, *, other=None) -> QMessageBox:
        """A window-modal question: ``yes()`` if answered Yes; ``other``, a (label,
        action) pair, adds a third answer."""
        buttons = QMessageBox.StandardButton
        box = QMessageBox(
            QMessageBox.Icon.Question, title, text, buttons.Yes | buttons.No, self.window
        )
        box.setObjectName(name)
        box.setDefaultButton(buttons.No)
        extra = (
            None if other is None else box.addButton(other[0], QMessageBox.ButtonRole.AcceptRole)
        )

        def answered(button) -> None:
            if button is extra:
                other[1]()
            elif box.standardButton(button) == buttons.Yes:
                yes()

        box.buttonClicked.connect(answered)
        self._show(box)
        return box

    def delete(self, preset: Preset) -> None:
        files.delete_preset(preset)
        self.reload()

    def confirm_delete(self, preset: Preset | None) -> None:
        if preset is None or preset.bundled:
            return
        self._ask(
            "deletePresetBox",
            "Delete the preset?",
            f"Delete your preset “{preset.name}”?",
            lambda: self._report(lambda: self.delete(preset), "delete"),
        )

    def import_file(self, path, *, overwrite: bool = False, rename: bool = False) -> Preset:
        """Add the preset file ``path`` to the user's (a bundled name is given a free one)."""
        preset = files.import_preset(path, self.folder, overwrite=overwrite, rename=rename)
        self.reload()
        return preset

    def choose_import(self) -> None:
        def chosen(path: str) -> None:
            try:
                name = files.load_preset(path).name
            except PencilError as error:
                self.failed.emit("Cannot import the preset", str(error))
                return

            def done(saved: Preset) -> None:
                if saved.name == name:
                    self.message.emit(f"Imported the preset “{name}”", 8000)
                    return
                bundled = any(b.name.casefold() == name.casefold() for b in files.BUNDLED)
                why = (
                    ": a bundled preset has its name" if bundled else ", beside yours of that name"
                )
                self.message.emit(f"Imported the preset “{name}” as “{saved.name}”{why}", 10000)

            self._ask_to_overwrite(
                lambda overwrite: self.import_file(path, overwrite=overwrite),
                "import",
                done,
                rename=lambda: self.import_file(path, rename=True),
            )

        self.dialog = choose_file(
            self.window, self.store, "presets", "Import a preset", PRESET_FILTER, chosen
        )

    def choose_export(self, preset: Preset | None) -> None:
        if preset is None:
            return

        def chosen(path: str) -> None:
            if not path.lower().endswith(files.SUFFIX):
                path += files.SUFFIX
            self._report(lambda: files.save_preset(path, preset), "export")

        self.dialog = choose_file(
            self.window,
            self.store,
            "presets",
            "Export the preset",
            PRESET_FILTER,
            chosen,
            save=True,
            name=files.file_name(preset.name),
        )

    def _report(self, action, verb: str) -> bool:
        try:
            action()
            return True
        except PencilError as error:
            self.failed.emit(f"Cannot {verb} the preset", str(error))
            return False

    # -- new photos -------------------------------------------------------------------
    @property
    def keep_settings(self) -> bool:
        return self.store.get(KEEP_KEY, False)

    @property
    def default_name(self) -> str:
        name = self.store.get(DEFAULT_KEY, files.DEFAULT)
        return name if self.named(name) is not None else files.DEFAULT

    def set_new_photo(self, name: str, keep: bool) -> None:
        """What a new photo starts from: the preset ``name``, or (``keep``) the settings
        of the photo before."""
        self.store.set(DEFAULT_KEY, name)
        self.store.set(KEEP_KEY, keep)

    def new_photo_params(self) -> Params | None:
        """The parameters a newly opened photo starts from; None keeps the current ones."""
        if self.keep_settings:
            return None
        preset = self.named(self.default_name)
        params = preset.apply(Params())
        try:
            self.document.load_texture(params.texture)
        except PencilError as error:  # the preset's texture file is gone
            self.message.emit(f"{preset.name}: {error}", 10000)
            return Params()
        return params
