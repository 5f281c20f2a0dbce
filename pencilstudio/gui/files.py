"""Opening, saving and exporting: the file dialogs, recent files, and the jobs
that write files on the full-resolution worker (never on the GUI thread).

Every failure is a PencilError with a reason, shown by the window; the open
document stays as it was.
"""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QObject, Signal
from PySide6.QtWidgets import QFileDialog

from pencilstudio import engine
from pencilstudio.errors import PencilError

PROJECT_SUFFIX = ".pencil"
PHOTO_FILTER = (
    "Photos and projects (*.jpg *.jpeg *.png *.tif *.tiff *.bmp *.webp *.pencil);;"
    "PencilStudio projects (*.pencil);;All files (*)"
)
PROJECT_FILTER = "PencilStudio projects (*.pencil)"
DRAWING_FILTER = "PNG (*.png);;JPEG (*.jpg *.jpeg);;TIFF (*.tif *.tiff)"
LAYERS_FILTER = "OpenRaster (*.ora);;Photoshop (*.psd);;Layered TIFF (*.tif *.tiff)"


class Files(QObject):
    """File operations of one window.

    Signals: exported(str) and saved(str) once a file has been written.
    """

    exported = Signal(str)
    saved = Signal(str)

    def __init__(self, window) -> None:
        super().__init__(window)
        self.window = window
        self.document = window.document
        self.store = window.store

    # -- opening -----------------------------------------------------------------------
    def choose_photo(self) -> None:
        path, _ = QFileDialog.getOpenFileName(
            self.window, "Open a photo or project", self.store.last_folder(), PHOTO_FILTER
        )
        if path:
            self.open(path)

    def open_sample(self) -> None:
        from pencilstudio.paths import resources_dir

        self.open(resources_dir() / "sample.jpg", remember=False)

    def open(self, path, *, remember: bool = True) -> bool:
        """Open a photograph or a ``.pencil`` project; on failure say why.

        Over unsaved changes it asks first (Save / Discard / Cancel) and opens
        after the answer; it returns True only for a file opened now.
        """
        autosave = self.window.autosave
        if autosave.unsaved:
            autosave.ask("opening another file", lambda: self._open(path, remember))
            return False
        return self._open(path, remember)

    def _open(self, path, remember: bool) -> bool:
        path = Path(path)
        try:
            if path.suffix.lower() == PROJECT_SUFFIX:
                self._open_project(path)
            else:
                self._open_photo(path)
        except PencilError as error:
            self.window.report_error("Cannot open the file", str(error))
            return False
        if remember:
            self.store.add_recent(path)
            self.window.welcome.set_recent(self.store.recent())
        return True

    def _open_photo(self, path: Path) -> None:
        from pencilstudio.io.images import load_image

        def read():
            image = load_image(path, max_pixels=self.window.max_pixels)
            try:
                photo_bytes = path.read_bytes()  # kept for Save Project
            except OSError as error:
                raise PencilError(f"cannot read {path}: {error.strerror or error}") from None
            return image, photo_bytes

        image, photo_bytes = self.window.jobs.result(read)
        params = self.window.presets.new_photo_params()  # a fresh start, or None: keep
        self.window.show_document(
            image.shape,
            lambda: self.document.set_photo(image, path, photo_bytes=photo_bytes, params=params),
        )

    def restore(self, path) -> bool:
        """Open an autosaved project as an unsaved document: Save asks where."""
        try:
            self._open_project(Path(path), keep_path=False)
        except PencilError as error:
            self.window.report_error("Cannot restore the autosave", str(error))
            return False
        self.window.undo.resetClean()  # unsaved until saved (the title says so)
        return True

    def _open_project(self, path: Path, *, keep_path: bool = True) -> None:
        from pencilstudio.io.project import decode_photo, load_project

        project = self.window.jobs.result(lambda: load_project(path))
        h, w = project.shape or (0, 0)
        if h * w > self.window.max_pixels:
            raise PencilError(
                f"cannot open {path}: {w} x {h} pixels is more than the editor "
                f"opens ({self.window.max_pixels:,})"
            )
        image = self.window.jobs.result(lambda: decode_photo(project))
        if image.shape[0] * image.shape[1] > self.window.max_pixels:
            raise PencilError(
                f"cannot open {path}: its photo has more pixels than the editor "
                f"opens ({self.window.max_pixels:,})"
            )
        paint = None if project.rho_paint is None else project.rho_paint.copy()
        self.window.show_document(
            image.shape,
            lambda: self.document.set_photo(
                image,
                path.with_name(project.photo_name),
                photo_bytes=project.photo,
                params=project.params,
                paint=paint,
                objects=project.objects,
                project_path=path if keep_path else None,
            ),
        )

    def fill_recent(self, menu) -> None:
        menu.clear()
        for path in self.store.recent():
            menu.addAction(Path(path).name, lambda p=path: self.open(p))
        if not menu.actions():
            menu.addAction("No recent files").setEnabled(False)

    # -- saving --------------------------------------------------------------------------
    def _suggest(self, suffix: str) -> str:
        stem = Path(self.document.photo_name).stem or "drawing"
        return str(Path(self.store.last_folder()) / f"{stem}{suffix}")

    def save_project(self, *, then=None) -> None:
        """Save to the project it came from, or ask where; ``then()`` once written."""
        if self.document.image is None:
            return
        if self.document.project_path is None:
            self.choose_save_project(then=then)
        else:
            self.write_project(self.document.project_path, then=then)

    def choose_save_project(self, *, then=None) -> None:
        if self.document.image is None:
            return
        path, _ = QFileDialog.getSaveFileName(
            self.window, "Save the project", self._suggest(PROJECT_SUFFIX), PROJECT_FILTER
        )
        if path:
            if not path.lower().endswith(PROJECT_SUFFIX):
                path += PROJECT_SUFFIX
            self.write_project(path, then=then)

    def write_project(self, path, *, then=None) -> None:
        """Save photo, parameters, paint and objects as a ``.pencil`` file;
        then call ``then()`` (if given; not after a failure)."""
        from pencilstudio.io.project import save_project

        path = Path(path)
        undo = self.window.undo
        clean_at = undo.index()
        state = self.document.snapshot()

        def write():
            with self.window.renderer.full_pipeline() as pipeline:
                layers = engine.render(state.sources, state.params, ("drawing",), pipeline=pipeline)
            save_project(path, state.project(), drawing=layers["drawing"])

        def done(_):
            self.document.project_path = path
            if undo.index() == clean_at:  # nothing was edited while it saved
                undo.setClean()
            self.window.status.showMessage(f"Saved {path}", 8000)
            self.store.add_recent(path)
            self.window._update_title()  # the name, also when it was clean
            self.saved.emit(str(path))
            if then is not None:
                then()

        self._run(write, f"Saving {path.name}…", done, "Saving failed")

    # -- exporting ------------------------------------------------------------------------
    def choose_export(self) -> None:
        if self.document.image is None:
            return
        path, _ = QFileDialog.getSaveFileName(
            self.window, "Export the drawing", self._suggest("-pencil.png"), DRAWING_FILTER
        )
        if path:
            self.export_drawing(path)

    def choose_export_layers(self) -> None:
        if self.document.image is None:
            return
        path, _ = QFileDialog.getSaveFileName(
            self.window, "Export the layers", self._suggest("-layers.ora"), LAYERS_FILTER
        )
        if path:
            self.export_layers(path)

    def export_drawing(self, path) -> None:
        """Render at full resolution and save (PNG, JPEG or TIFF by extension)."""
        from pencilstudio.io.images import save_image

        state = self.document.snapshot()

        def export():
            with self.window.renderer.full_pipeline() as pipeline:
                layers = engine.render(state.sources, state.params, ("drawing",), pipeline=pipeline)
            save_image(path, layers["drawing"])

        self._export(path, export)

    def export_layers(self, path) -> None:
        """Render at full resolution and write a layered file (ORA, PSD, TIFF), with
        the visible objects' masks as hidden layers."""
        from pencilstudio.io.layers import write_layers

        state = self.document.snapshot()

        def export():
            with self.window.renderer.full_pipeline() as pipeline:
                stack = engine.layer_stack(
                    state.sources, state.params, objects=state.objects, pipeline=pipeline
                )
            write_layers(path, stack)

        self._export(path, export)

    def _export(self, path, job) -> None:
        def done(_):
            self.window.status.showMessage(f"Exported {path}", 8000)
            self.exported.emit(str(path))

        self._run(job, f"Exporting {Path(path).name}…", done, "Export failed")

    def _run(self, work, message: str, done, failure: str) -> None:
        self.window.status.showMessage(message)
        self.window.jobs.run(work, done, lambda error: self.window.report_error(failure, error))
