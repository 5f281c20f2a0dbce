"""Opening, saving and exporting: the file dialogs, recent files, the
unsaved-changes question, and the jobs that read and write files (never on the
GUI thread).

Every failure is a PencilError with a reason, reported through ``failed``; the
open document stays as it was.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from pathlib import Path

from PySide6.QtCore import QObject, Qt, Signal
from PySide6.QtGui import QUndoStack
from PySide6.QtWidgets import QFileDialog, QMessageBox, QWidget

from pencilstudio import engine
from pencilstudio.core.params import PER_PHOTO, Params
from pencilstudio.core.texture import TEXTURES
from pencilstudio.core.tiles import Tiles
from pencilstudio.errors import PencilError, TooLarge
from pencilstudio.gui.dialogs import choose_file
from pencilstudio.gui.document import Document
from pencilstudio.gui.jobs import Jobs
from pencilstudio.gui.settings import Store
from pencilstudio.io.project import PROJECT_SUFFIX

PHOTO_FILTER = (
    f"Photos and projects (*.jpg *.jpeg *.png *.tif *.tiff *.bmp *.webp *{PROJECT_SUFFIX});;"
    f"PencilStudio projects (*{PROJECT_SUFFIX});;All files (*)"
)
PROJECT_FILTER = f"PencilStudio projects (*{PROJECT_SUFFIX})"
DRAWING_FILTER = "PNG (*.png);;JPEG (*.jpg *.jpeg);;TIFF (*.tif *.tiff)"
LAYERS_FILTER = "OpenRaster (*.ora);;Photoshop (*.psd);;Layered TIFF (*.tif *.tiff)"


def too_large(path: Path, width: int, height: int, limit: int) -> str:
    """Why the editor does not open a photo of ``width`` x ``height``: whose limit
    ``limit`` is, and the way out (the command line, which takes up to its own
    limit, and more with ``--max-pixels``)."""
    from pencilstudio.io.images import MAX_PIXELS

    def mp(pixels: int) -> str:
        return f"{pixels / 1e6:.3g} MP"

    pixels = width * height
    way = "make it smaller in another program, or draw it from the command line"
    if pixels <= MAX_PIXELS:
        way += (
            f", which takes up to {mp(MAX_PIXELS)} (more with --max-pixels): "
            f"pencilstudio render {path.name} -o drawing.png"
        )
    else:
        way += (
            f" with a larger limit: pencilstudio render {path.name} --max-pixels {pixels} "
            "-o drawing.png"
        )
    return (
        f"{path.name} is {width} x {height} pixels ({mp(pixels)}), more than the "
        f"editor opens ({mp(limit)}): {way}"
    )


class Files(QObject):
    """File operations of one window.

    Parameters
    ----------
    document, undo, store, jobs
        What it reads and changes: the document and its undo stack, the settings
        (recent files, the folder of each kind of file), the job runner.
    window : QWidget
        The parent of its dialogs.
    max_pixels : int
        The largest photo it opens.
    start_params : callable, optional
        The parameters a newly opened photo starts from (None: keep the current ones).

    Signals
    -------
    opening(int, int)   a photo of this width and height replaces the document now
    opened(str)         ... it has (path of the photo or project)
    saved(str)          a project was written to this path
    exported(str)       a drawing or layers were written to this path
    recentChanged()     the recent files changed
    message(str, int)   a status line and how long to show it (ms; 0: until replaced)
    progressed(str, int, int)  how far a save or an export is: what, done, total steps
    failed(str, str)    what failed and why
    """

    opening = Signal(int, int)
    opened = Signal(str)
    saved = Signal(str)
    exported = Signal(str)
    recentChanged = Signal()
    message = Signal(str, int)
    progressed = Signal(str, int, int)
    failed = Signal(str, str)

    def __init__(
        self,
        document: Document,
        undo: QUndoStack,
        store: Store,
        jobs: Jobs,
        window: QWidget,
        *,
        max_pixels: int,
        start_params: Callable[[], Params | None] = lambda: None,
    ) -> None:
        super().__init__(window)
        self.document = document
        self.undo = undo
        self.store = store
        self.jobs = jobs
        self.window = window
        self.max_pixels = max_pixels
        self.start_params = start_params
        self.prompt: QMessageBox | None = None  # the Save / Discard / Cancel question
        self.dialog: QFileDialog | None = None  # the file dialog last shown

    def _choose(self, kind: str, title: str, filters: str, done, **options) -> None:
        """A file dialog (``gui.dialogs.choose_file``); a photo's own folder comes
        next after the kind's."""
        path = self.document.path
        fallback = path.parent if path is not None else None
        self.dialog = choose_file(
            self.window, self.store, kind, title, filters, done, fallback=fallback, **options
        )

    # -- opening -----------------------------------------------------------------------
    def choose_photo(self) -> None:
        self._choose("photos", "Open a photo or project", PHOTO_FILTER, self.open)

    def open_sample(self) -> None:
        from pencilstudio.paths import resources_dir

        self.open(resources_dir() / "sample.jpg", remember=False)

    def open(self, path, *, remember: bool = True) -> bool:
        """Open a photograph or a ``.pencil`` project; on failure say why.

        Over unsaved changes it asks first (Save / Discard / Cancel) and opens
        after the answer; it returns True only for a file opened now.
        """
        self.document.settle()  # (a stroke still painting counts as a change)
        if self.unsaved:
            self.ask("opening another file", lambda: self._open(path, remember))
            return False
        return self._open(path, remember)

    def _open(self, path, remember: bool) -> bool:
        path = Path(path)
        try:
            if path.suffix.lower() == PROJECT_SUFFIX:
                self._open_project(path, saves_to=path)
            else:
                self._open_photo(path)
        except PencilError as error:
            self.failed.emit("Cannot open the file", str(error))
            return False
        if remember:
            self._remember(path)
            is_project = path.suffix.lower() == PROJECT_SUFFIX
            self.store.set_folder("projects" if is_project else "photos", path.parent)
        return True

    def _remember(self, path: Path) -> None:
        self.store.add_recent(path)
        self.recentChanged.emit()

    def _open_photo(self, path: Path) -> None:
        from pencilstudio.io.images import load_photo

        def read():
            try:  # (as decoded where it can: a 100 MP photo 300 MB, not 1.2 GB of floats)
                image = load_photo(path, max_pixels=self.max_pixels)
            except TooLarge as error:
                raise PencilError(too_large(path, error.width, error.height, error.limit)) from None
            try:
                photo_bytes = path.read_bytes()  # kept for Save Project
            except OSError as error:
                raise PencilError(f"cannot read {path}: {error.strerror or error}") from None
            return image, photo_bytes

        image, photo_bytes = self.jobs.result(read)
        params = self.start_params()  # a fresh start, or None: keep the current ones
        if params is None:  # ... but for what belonged to the photo before (saliency rho)
            defaults = Params()
            params = self.document.params.replace(
                **{name: getattr(defaults, name) for name in PER_PHOTO}
            )
        self._show(path, image, path=path, photo_bytes=photo_bytes, params=params)

    def restore(self, path, project: Path | None = None) -> bool:
        """Open an autosaved project as an unsaved document of ``project`` (the
        project file it was opened from or saved to: Save writes there), or of
        none (Save asks where)."""
        try:
            self._open_project(Path(path), saves_to=project)
        except PencilError as error:
            self.failed.emit("Cannot restore the autosave", str(error))
            return False
        self.undo.resetClean()  # unsaved until saved (the title says so)
        return True

    def _open_project(self, path: Path, *, saves_to: Path | None) -> None:
        from pencilstudio.io.project import decode_photo, load_project

        def read():  # (the layers as tiles, made here, not on the GUI thread)
            project = load_project(path)
            paint = None if project.rho_paint is None else Tiles.from_array(project.rho_paint)
            objects = tuple(
                dataclasses.replace(o, mask=Tiles.from_array(o.mask.astype(bool, copy=False)))
                for o in project.objects
            )
            return project, paint, objects

        project, paint, objects = self.jobs.result(read)
        h, w = project.shape or (0, 0)
        if h * w > self.max_pixels:
            raise PencilError(too_large(path, w, h, self.max_pixels))
        try:
            image = self.jobs.result(lambda: decode_photo(project))
        except TooLarge as error:
            raise PencilError(too_large(path, error.width, error.height, self.max_pixels)) from None
        if image.shape[0] * image.shape[1] > self.max_pixels:
            raise PencilError(too_large(path, image.shape[1], image.shape[0], self.max_pixels))
        self._show(
            path,
            image,
            path=path.with_name(project.photo_name),
            photo_bytes=project.photo,
            params=project.params,
            paint=paint,
            objects=objects,
            project_path=saves_to,
        )
        if project.textures < TEXTURES and project.params.texture.strip().lower() != "none":
            self.message.emit(
                f"{path.name} was made with the earlier pencil textures: it is drawn with "
                "the new ones (calibrated, scaled to the picture, following it)",
                20000,
            )

    def _show(self, opened: Path, image, **photo) -> None:
        """Make ``image`` the document (``photo``: the rest of ``Document.set_photo``)."""
        h, w = image.shape[:2]
        self.opening.emit(w, h)
        self.document.set_photo(image, **photo)
        self.undo.clear()
        self.opened.emit(str(opened))

    def fill_recent(self, menu) -> None:
        menu.clear()
        for path in self.store.recent():
            menu.addAction(Path(path).name, lambda p=path: self.open(p))
        if not menu.actions():
            menu.addAction("No recent files").setEnabled(False)

    # -- the unsaved-changes question ------------------------------------------------------
    @property
    def unsaved(self) -> bool:
        """Whether the document has changes not in a saved file."""
        return self.document.image is not None and not self.undo.isClean()

    def ask(self, before: str, proceed, discard=None) -> None:
        """Ask whether to save the changes ``before`` doing something (non-blocking).

        Save: save as the Save action does (asking for a path when the document
        has none) and call ``proceed()`` once the file is written. Discard: call
        ``discard()`` (``proceed`` when not given). Cancel: nothing.
        """
        if self.prompt is not None:  # already asking
            self.prompt.raise_()
            return
        doc = self.document
        # Save writes a project, never the photo: the question names what it writes
        project = doc.project_path
        target = f"the project {project.name}" if project is not None else "a new project"
        buttons = QMessageBox.StandardButton
        box = QMessageBox(
            QMessageBox.Icon.Warning,
            "Unsaved changes",
            f"Save the changes to {target} before {before}?",
            buttons.Save | buttons.Discard | buttons.Cancel,
            self.window,
        )
        box.setObjectName("unsavedBox")
        photo = f"The photo {doc.photo_name} is not changed either way. " if doc.photo_name else ""
        box.setInformativeText(
            f"{photo}If you don't save, the changes since the last save are lost."
        )
        box.setDefaultButton(buttons.Save)
        box.setEscapeButton(buttons.Cancel)
        box.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)

        def answered(button) -> None:
            self.prompt = None
            choice = box.standardButton(button)
            if choice == buttons.Save:
                self.save_project(then=proceed)
            elif choice == buttons.Discard:
                (discard or proceed)()

        box.buttonClicked.connect(answered)
        self.prompt = box
        box.open()

    # -- saving --------------------------------------------------------------------------
    def _suggest(self, suffix: str) -> str:
        """A file name: the photo's stem and ``suffix``."""
        return f"{Path(self.document.photo_name).stem or 'drawing'}{suffix}"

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
        project = self.document.project_path
        name = project.name if project is not None else self._suggest(PROJECT_SUFFIX)

        def chosen(path: str) -> None:
            if not path.lower().endswith(PROJECT_SUFFIX):  # "holiday.v2" too
                path += PROJECT_SUFFIX
            self.write_project(path, then=then)

        self._choose("projects", "Save the project", PROJECT_FILTER, chosen, save=True, name=name)

    def write_project(self, path, *, then=None) -> None:
        """Save photo, parameters, paint and objects as a ``.pencil`` file;
        then call ``then()`` (if given; not after a failure)."""
        from pencilstudio.io.project import save_project

        path = Path(path)
        self.document.settle()  # (strokes whole)
        clean_at = self.undo.index()
        state = self.document.snapshot()

        def write(report):  # (the thumbnail from the drawing in bands, never whole)
            thumb = engine.drawing_thumbnail(state.tile_sources, state.params, progress=report)
            report("writing", 0, 0)
            save_project(path, state.project(), drawing=thumb)

        def done(_):
            self.document.project_path = path
            if self.undo.index() == clean_at:  # nothing was edited while it saved
                self.undo.setClean()
            self.message.emit(f"Saved {path}", 8000)
            self._remember(path)
            self.saved.emit(str(path))  # (the title shows the name, also when it was clean)
            if then is not None:
                then()

        self._run(
            write, f"Saving {path.name}…", done, "Saving failed", "The project could not be saved"
        )

    # -- exporting ------------------------------------------------------------------------
    def choose_export(self) -> None:
        if self.document.image is None:
            return
        title, name = "Export the drawing", self._suggest("-pencil.png")
        self._choose("exports", title, DRAWING_FILTER, self.export_drawing, save=True, name=name)

    def choose_export_layers(self) -> None:
        if self.document.image is None:
            return
        title, name = "Export the layers", self._suggest("-layers.ora")
        self._choose("exports", title, LAYERS_FILTER, self.export_layers, save=True, name=name)

    def export_drawing(self, path) -> None:
        """Render at full resolution, in bands into the file's pixels (as the command
        line does), and save (PNG, JPEG or TIFF by extension)."""
        self.document.settle()
        state = self.document.snapshot()

        def export(report):
            sources = state.tile_sources  # (the layers read a band at a time)
            pixels = engine.drawing_pixels(path, sources, state.params, progress=report)
            report("writing", 0, 0)
            pixels.save()

        self._export(path, export, "The drawing could not be exported")

    def export_layers(self, path) -> None:
        """Render at full resolution, in bands into the layers' integers (as the
        command line does), and write a layered file (ORA, PSD, TIFF), with the
        visible objects' masks as hidden layers."""
        from pencilstudio.io.layers import write_layers

        self.document.settle()
        state = self.document.snapshot()

        def export(report):
            stack = engine.layer_stack(
                state.tile_sources, state.params, objects=state.objects, progress=report
            )
            write_layers(path, stack, progress=lambda done, total: report("layers", done, total))

        self._export(path, export, "The layers could not be exported")

    def _export(self, path, work, failure: str) -> None:
        def done(_):
            self.message.emit(f"Exported {path}", 8000)
            self.exported.emit(str(path))

        self._run(work, f"Exporting {Path(path).name}…", done, "Export failed", failure)

    def _run(self, work, message: str, done, title: str, failure: str) -> None:
        """``work(report)`` in a job, ``message`` and a progress bar in the status bar
        meanwhile: ``report(step, done, total)`` from the job's thread (a render
        stage, "layers"; a total of 0 for a step of unknown length). A failure is
        ``failed(title, "FAILURE: reason.")``."""
        what = message.rstrip("…")

        def report(step: str, k: int, total: int) -> None:
            self.progressed.emit(f"{what}: {step}", k, total)

        def ended(then, *args) -> None:
            self.progressed.emit(what, 1, 1)  # the bar goes
            then(*args)

        self.progressed.emit(message, 0, 0)
        self.jobs.run(
            lambda: work(report),
            lambda result: ended(done, result),
            lambda reason: ended(self.failed.emit, title, f"{failure}: {reason}."),
        )
