"""The main window: wires the document, the undo stack, the renderer, the
canvas and the panels together. It holds no image processing of its own."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QSettings, Qt
from PySide6.QtGui import QAction, QActionGroup, QKeySequence, QUndoStack
from PySide6.QtWidgets import (
    QDockWidget,
    QMainWindow,
    QMessageBox,
    QScrollArea,
    QStackedWidget,
    QTabWidget,
    QToolBar,
)

from pencilstudio import engine
from pencilstudio.core.brush import TILE, inverted
from pencilstudio.core.params import Params
from pencilstudio.errors import PencilError
from pencilstudio.gui.about_dialog import AboutDialog
from pencilstudio.gui.autosave import Autosave
from pencilstudio.gui.canvas import Canvas
from pencilstudio.gui.commands import EditQueue, SetParams, seal
from pencilstudio.gui.dialogs import choose_file
from pencilstudio.gui.document import Document
from pencilstudio.gui.files import Files
from pencilstudio.gui.focus import KeyGuard
from pencilstudio.gui.history import History, default_limit
from pencilstudio.gui.jobs import InTurn, Jobs
from pencilstudio.gui.object_edits import Objects
from pencilstudio.gui.painting import TARGETS, BrushSettings, Painter
from pencilstudio.gui.panels.mask_panel import MaskPanel
from pencilstudio.gui.panels.objects_panel import ObjectsPanel
from pencilstudio.gui.panels.outline_panel import VIEWS, OutlinePanel
from pencilstudio.gui.panels.tone_panel import TonePanel
from pencilstudio.gui.preferences import UNDO_LIMIT_KEY, PreferencesDialog, autosave_minutes
from pencilstudio.gui.preset_manager import Presets
from pencilstudio.gui.renderer import Renderer
from pencilstudio.gui.settings import Store, default_settings
from pencilstudio.gui.status import StatusBar
from pencilstudio.gui.welcome import WelcomePage
from pencilstudio.io.images import MAX_PIXELS

TEXTURE_FILTER = "Images (*.png *.jpg *.jpeg *.tif *.tiff *.bmp)"
#: Largest photo the editor opens: the command line's default (the editor renders
#: what the screen shows, so its memory follows the photo only for the photo itself
#: and what is painted on it).
EDITOR_MAX_PIXELS = MAX_PIXELS
PANEL_WIDTH = 330
#: said at the first ρ → 1 stroke where ρ is still 1 everywhere
RHO_ONE_HINT = (
    "ρ is 1 everywhere until saliency or objects lower it, so ρ → 1 changes nothing yet: "
    "paint ρ → 0 where the background is, or start from saliency or objects (Mask panel)"
)
#: what a failed render of each channel could not make, and what the user can do
RENDER_FAILURES = {
    "full": (
        "The full-size drawing could not be made",
        "The canvas shows the preview only, and export needs the full size. Try other "
        "settings; your work is kept, and Save Project keeps it in a file.",
    ),
    "preview": (
        "The drawing could not be updated",
        "Try other settings, or undo the last change; your work is kept, and Save "
        "Project keeps it in a file.",
    ),
}


class MainWindow(QMainWindow):
    """The editor window: it makes the parts and wires them, and nothing else
    knows the window.

    Parameters
    ----------
    settings : QSettings, optional
        Where to remember layout, folders and panel values (tests pass a
        temporary one); the application's default settings otherwise.
    autosave_dir : path-like, optional
        Where unsaved work is autosaved (tests pass a temporary folder); the
        user's data folder otherwise. See :mod:`pencilstudio.gui.autosave`.
    autosave_ms : int, optional
        Time between autosaves (tests pass a short one); the user's preference
        otherwise (:func:`~pencilstudio.gui.preferences.autosave_minutes`).
    presets_dir : path-like, optional
        The user's presets (tests pass a temporary folder); the data folder's otherwise.

    The parts: :attr:`document` and :attr:`undo` (the model), :attr:`jobs`
    (background work), :attr:`history` (the undo memory limit), :attr:`renderer`, :attr:`files`
    (:class:`~pencilstudio.gui.files.Files`), :attr:`autosave`, :attr:`objects`,
    :attr:`painter`, :attr:`presets`, and the widgets.
    """

    def __init__(
        self,
        settings: QSettings | None = None,
        parent=None,
        *,
        autosave_dir=None,
        autosave_ms: int | None = None,
        presets_dir=None,
    ) -> None:
        super().__init__(parent)
        self.setObjectName("mainWindow")
        self.setWindowTitle("PencilStudio")
        self.last_error: QMessageBox | None = None
        self._render_box: QMessageBox | None = None  # the box of a failed render
        self._rho_one_hinted = None  # the photo the ρ → 1 hint was given on
        self._discarding = False  # closing without saving, as answered
        self.store = Store(settings if settings is not None else default_settings())
        self.jobs = Jobs(
            self, epoch=lambda: self.document.revision["image"], context=self._job_context
        )
        self.document = doc = Document(self._saved_params(), self)
        self._kept_params = doc.params  # (what was saved or opened: see _keep_params)
        self.undo = undo = QUndoStack(self)
        limit = self.store.get(UNDO_LIMIT_KEY, default_limit() >> 20) << 20
        self.history = History(undo, limit, undo)  # (lives as long as its stack)
        self.renderer = Renderer(doc, self.jobs, self)
        self.brush = BrushSettings(self)
        self.edits = EditQueue()
        self.objects = Objects(doc, undo, self.brush, self.jobs, self.edits, self)
        self.painter = Painter(doc, undo, self.brush, self.objects, self.edits, self)
        self._inverts = InTurn()  # Invert ρ asked and not landed yet
        doc.photoChanged.connect(self._inverts.clear)  # (their results are dropped)
        self.presets = Presets(doc, undo, self.store, self, folder=presets_dir)
        self.files = Files(
            doc,
            undo,
            self.store,
            self.jobs,
            self,
            max_pixels=EDITOR_MAX_PIXELS,
            start_params=self.presets.new_photo_params,
        )
        if autosave_ms is None:
            autosave_ms = autosave_minutes(self.store) * 60_000
        self.autosave = Autosave(
            doc,
            undo,
            self.jobs,
            self.files,
            self,
            folder=autosave_dir,
            interval_ms=autosave_ms,
            renders=self.renderer,
        )

        self.canvas = Canvas(self.renderer.board)
        self.welcome = WelcomePage()
        self.pages = QStackedWidget()
        self.pages.addWidget(self.welcome)
        self.pages.addWidget(self.canvas)
        self.setCentralWidget(self.pages)
        self.status = StatusBar()
        self.setStatusBar(self.status)

        self.tone = TonePanel(_bundled_textures())
        self.outline = OutlinePanel()
        self.mask = MaskPanel(self.brush)
        self.objects_panel = ObjectsPanel(self.objects, self.mask.tool_actions)
        self.mask.add_section(self.objects_panel)
        self.docks = {
            "tone": self._dock("Tone", self.tone),
            "presets": self._dock("Presets", self.presets.panel),
            "outline": self._dock("Outline", self.outline),
            "mask": self._dock("Mask ρ", self.mask),
        }
        # the tall panels share the upper tab group (Tone, Mask, Presets) and the short
        # Outline panel stays in view below, so that every panel fits the default
        # window without scrolling
        self.setTabPosition(Qt.DockWidgetArea.RightDockWidgetArea, QTabWidget.TabPosition.North)
        self.tabifyDockWidget(self.docks["tone"], self.docks["mask"])
        self.tabifyDockWidget(self.docks["mask"], self.docks["presets"])
        self.docks["tone"].raise_()
        tone_height = self.tone.sizeHint().height() + 48  # its title bar and tabs
        outline_height = self.outline.sizeHint().height() + 24  # its title bar
        self.resizeDocks(
            [self.docks["tone"], self.docks["outline"]],
            [tone_height, outline_height],
            Qt.Orientation.Vertical,
        )
        self._build_actions()
        self._connect()
        self._restore()
        if self.store.notes:  # (each such value is the default: the others are kept)
            notes = "; ".join(self.store.notes)
            self.status.showMessage(f"{notes[0].upper()}{notes[1:]}.", 30000)
        self.keys = KeyGuard(self, self.canvas)
        self.setAcceptDrops(True)

    # -- construction -----------------------------------------------------------------
    def _saved_params(self) -> Params:
        """The parameters of the last session; a saved value that cannot be used is
        the default, and a note says so once the window is up."""
        params = self.store.params()
        try:
            Document.load_texture(params.texture)
        except PencilError as error:  # the saved texture file is gone
            self.store.notes.append(f"the saved texture could not be used ({error})")
            params = params.replace(texture=Params().texture)
        return params

    def _job_context(self) -> dict[str, str]:
        """The document, for the error log when a job fails (read on its thread)."""
        doc = self.document
        if doc.image is None:
            return {}
        h, w = doc.shape
        return {"photo": f"{doc.photo_name}, {w} x {h} px", "settings": repr(doc.params)}

    def _dock(self, title: str, widget) -> QDockWidget:
        dock = QDockWidget(title, self)
        dock.setObjectName(f"{widget.objectName()}Dock")
        scroll = QScrollArea()  # a short window scrolls a panel instead of squeezing it
        scroll.setWidget(widget)
        scroll.setWidgetResizable(True)
        scroll.setFrameShape(QScrollArea.Shape.NoFrame)
        scroll.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        scroll.setMinimumWidth(max(PANEL_WIDTH, widget.minimumSizeHint().width() + 16))
        dock.setWidget(scroll)
        dock.setFeatures(
            QDockWidget.DockWidgetFeature.DockWidgetMovable
            | QDockWidget.DockWidgetFeature.DockWidgetFloatable
            | QDockWidget.DockWidgetFeature.DockWidgetClosable
        )
        self.addDockWidget(Qt.DockWidgetArea.RightDockWidgetArea, dock)
        return dock

    def _action(self, text: str, slot=None, shortcut=None, *, checkable=False, tip=None):
        action = QAction(text, self, checkable=checkable)
        if shortcut is not None:
            keys = shortcut if isinstance(shortcut, list) else [shortcut]
            action.setShortcuts([QKeySequence(k) for k in keys])
        if tip:
            action.setToolTip(tip)
            action.setStatusTip(tip)
        if slot is not None:
            (action.toggled if checkable else action.triggered).connect(slot)
        self.addAction(action)
        return action

    def _undo_action(self, prefix: str, step, enabled, text) -> QAction:
        """Undo or redo, applied once no stroke is open (an undo's tile swap must
        not land on tiles a stroke is painting from). The Edit menu and the tooltip
        name the step; the toolbar button keeps its one word, so nothing moves."""
        action = self._action(prefix, lambda: self.edits.apply(step))
        word = prefix.replace("&", "")
        action.setIconText(word)

        def name(what: str) -> None:
            action.setText(f"{prefix} {what}" if what else prefix)
            action.setToolTip(f"{word} {what}" if what else f"Nothing to {word.lower()}")

        enabled.connect(action.setEnabled)
        text.connect(name)
        name("")
        action.setEnabled(False)
        return action

    def _build_actions(self) -> None:
        a = self._action
        f = self.files
        self.open_action = a("&Open…", f.choose_photo, QKeySequence.StandardKey.Open)
        self.sample_action = a("Open &Sample Photo", f.open_sample)
        self.export_action = a("&Export Drawing…", f.choose_export, "Ctrl+E")
        self.layers_action = a("Export &Layers…", f.choose_export_layers, "Ctrl+Shift+E")
        self.save_project_action = a("&Save Project", f.save_project, QKeySequence.StandardKey.Save)
        self.save_as_action = a("Save Project &As…", f.choose_save_project, "Ctrl+Shift+S")
        self.quit_action = a("&Quit", self.close, QKeySequence.StandardKey.Quit)

        self.undo_action = self._undo_action(
            "&Undo", self.undo.undo, self.history.undoable, self.undo.undoTextChanged
        )
        self.undo_action.setShortcut(QKeySequence.StandardKey.Undo)
        self.redo_action = self._undo_action(
            "&Redo", self.undo.redo, self.undo.canRedoChanged, self.undo.redoTextChanged
        )
        self.redo_action.setShortcuts([QKeySequence("Ctrl+Shift+Z"), QKeySequence("Ctrl+Y")])

        self.fit_action = a("&Fit to Window", self.canvas.fit, "Ctrl+0")
        self.actual_action = a("&Actual Size (100%)", self.canvas.actual_size, "Ctrl+1")
        self.zoom_in_action = a("Zoom &In", self.canvas.zoom_in, ["Ctrl++", "Ctrl+="])
        self.zoom_out_action = a("Zoom &Out", self.canvas.zoom_out, "Ctrl+-")
        for action, short in ((self.fit_action, "Fit"), (self.actual_action, "100%")):
            action.setIconText(short)
        self.compare_action = a(
            "&Compare Before/After",
            self._set_compare,
            "\\",
            checkable=True,
            tip="Show the photo left of a draggable split line",
        )
        self.compare_action.setIconText("Before/After")
        self.export_action.setIconText("Export")
        self.view_actions: dict[str, QAction] = {}
        group = QActionGroup(self)
        for i, (name, text) in enumerate(VIEWS):
            action = a(text, shortcut=str(i + 1), checkable=True)
            action.setData(name)
            group.addAction(action)
            self.view_actions[name] = action
        group.triggered.connect(lambda action: self.set_view(action.data()))
        self.view_actions["drawing"].setChecked(True)

        bar = self.menuBar()
        file_menu = bar.addMenu("&File")
        file_menu.addAction(self.open_action)
        self.recent_menu = file_menu.addMenu("Open &Recent")
        self.recent_menu.aboutToShow.connect(lambda: self.files.fill_recent(self.recent_menu))
        file_menu.addAction(self.sample_action)
        file_menu.addSeparator()
        file_menu.addActions([self.export_action, self.layers_action])
        file_menu.addSeparator()
        file_menu.addActions([self.save_project_action, self.save_as_action])
        file_menu.addSeparator()
        file_menu.addAction(self.quit_action)
        edit_menu = bar.addMenu("&Edit")
        edit_menu.addActions([self.undo_action, self.redo_action])
        edit_menu.addSeparator()
        self.preferences_action = edit_menu.addAction("&Preferences…", self.show_preferences)
        self.preferences_action.setShortcut(QKeySequence.StandardKey.Preferences)
        view_menu = bar.addMenu("&View")
        view_menu.addActions(
            [self.fit_action, self.actual_action, self.zoom_in_action, self.zoom_out_action]
        )
        view_menu.addSeparator()
        view_menu.addAction(self.compare_action)
        view_menu.addAction(self.mask.overlay_action)
        view_menu.addSeparator()
        view_menu.addActions(list(self.view_actions.values()))
        view_menu.addSeparator()
        panels = view_menu.addMenu("&Panels")
        for dock in self.docks.values():
            panels.addAction(dock.toggleViewAction())
        mask_menu = bar.addMenu("&Mask")
        mask_menu.addAction(self.mask.auto_action)
        mask_menu.addSeparator()
        mask_menu.addActions(list(self.mask.tool_actions.values()))
        mask_menu.addActions([self.mask.grow_action, self.mask.shrink_action])
        mask_menu.addSeparator()
        mask_menu.addActions([self.mask.clear_action, self.mask.invert_action])
        help_menu = bar.addMenu("&Help")
        self.about_action = help_menu.addAction("&About PencilStudio", self.show_about)

        tools = QToolBar("Tools", self)
        tools.setObjectName("toolsBar")
        tools.setMovable(False)
        tools.setToolButtonStyle(Qt.ToolButtonStyle.ToolButtonTextOnly)
        tools.addActions([self.open_action, self.export_action])
        tools.addSeparator()
        tools.addActions([self.undo_action, self.redo_action])
        tools.addSeparator()
        tools.addActions([self.fit_action, self.actual_action, self.compare_action])
        tools.addSeparator()
        tools.addActions(list(self.mask.tool_actions.values()))
        tools.addAction(self.mask.overlay_action)
        self.addToolBar(Qt.ToolBarArea.TopToolBarArea, tools)
        self._document_actions = [
            self.export_action,
            self.layers_action,
            self.save_project_action,
            self.save_as_action,
            self.fit_action,
            self.actual_action,
            self.zoom_in_action,
            self.zoom_out_action,
            self.compare_action,
            self.mask.overlay_action,
            self.mask.clear_action,
            self.mask.invert_action,
            *self.view_actions.values(),
            *self.mask.tool_actions.values(),
        ]
        self._set_document_actions(False)

    def _connect(self) -> None:
        doc, canvas, r = self.document, self.canvas, self.renderer
        doc.paramsChanged.connect(self._on_params)
        r.frameReady.connect(self._on_frame)
        r.beforeReady.connect(canvas.set_before)
        r.histogramReady.connect(self.tone.set_histogram)
        r.progressed.connect(lambda info: self.status.show_progress(info[0], *info[2:]))
        r.failed.connect(self._on_render_failed)
        self.jobs.failed.connect(
            lambda reason: self.report_error(
                "Background work failed", f"A task in the background could not finish: {reason}."
            )
        )
        canvas.viewResized.connect(r.set_view_size)
        canvas.viewChanged.connect(r.set_view_box)
        canvas.zoomChanged.connect(self.status.set_zoom)
        canvas.strokeStarted.connect(r.begin_gesture)
        canvas.strokeStarted.connect(self._hint_rho_one)  # (before the stroke paints)
        canvas.strokeStarted.connect(self.painter.begin)
        canvas.strokeMoved.connect(self.painter.extend)
        canvas.strokeFinished.connect(self.painter.finish)
        self.painter.drained.connect(r.end_gesture)  # (a released stroke may still paint)

        self.tone.kappaChanged.connect(lambda v: self._edit("kappa", "Change κ", kappa=v))
        self.tone.textureChosen.connect(self._set_texture)
        self.tone.textureFileRequested.connect(
            lambda: choose_file(
                self, self.store, "textures", "Choose a texture", TEXTURE_FILTER, self._set_texture
            )
        )
        self.tone.saturationChosen.connect(
            lambda v: self._edit("saturation", "Change colour", saturation=v)
        )
        for signal, name, text in (
            (self.tone.strengthChanged, "texture_strength", "Change texture strength"),
            (self.tone.directionChanged, "texture_direction", "Change stroke direction"),
            (self.tone.angleChanged, "texture_angle", "Change stroke angle"),
        ):
            signal.connect(lambda v, name=name, text=text: self._edit(name, text, **{name: v}))
        self.outline.neighborhoodChanged.connect(
            lambda v: self._edit("neighborhood", "Change neighborhood", neighborhood=v)
        )
        self.outline.shapeChanged.connect(
            lambda v: self._edit("neighborhood_shape", "Change window shape", neighborhood_shape=v)
        )
        self.outline.noiseModeChanged.connect(
            lambda v: self._edit("noise_mode", "Change noise setting", denoise=v)
        )
        self.outline.noiseStrengthChanged.connect(
            lambda v: self._edit("denoise", "Change noise strength", denoise=v)
        )
        r.noiseReady.connect(self.outline.set_noise)
        doc.photoChanged.connect(lambda: self.outline.set_noise(None))
        self.outline.gammaChanged.connect(lambda v: self._edit("gamma", "Change γ", gamma=v))
        self.outline.viewChanged.connect(self.set_view)
        for panel in (self.tone, self.outline):
            panel.editStarted.connect(r.begin_gesture)
            panel.editFinished.connect(self._end_drag)
        self.mask.autoMaskToggled.connect(
            lambda on: self._edit("auto_mask", "Estimate ρ from saliency", auto_mask=on)
        )
        self.mask.toolChosen.connect(self.set_tool)
        self.mask.overlayToggled.connect(self._set_overlay)
        self.mask.overlayOpacityChanged.connect(self._set_overlay_opacity)
        self.mask.clearRequested.connect(self.painter.clear)
        self.mask.invertRequested.connect(self.invert_rho)
        self.brush.changed.connect(self._on_brush)

        self.welcome.openRequested.connect(self.files.choose_photo)
        self.welcome.sampleRequested.connect(self.files.open_sample)
        self.welcome.recentChosen.connect(self.open_photo)
        self.undo.cleanChanged.connect(self._update_title)
        self.undo.cleanChanged.connect(lambda clean: clean and self._keep_params())

        files, status = self.files, self.status
        files.opening.connect(canvas.set_image_size)  # before the renderer sends images
        files.opened.connect(self._on_opened)
        files.saved.connect(self._update_title)  # the name, also when it was clean
        files.saved.connect(self._keep_params)
        files.opened.connect(self._keep_params)
        files.recentChanged.connect(lambda: self.welcome.set_recent(self.store.recent()))
        files.message.connect(status.showMessage)
        files.progressed.connect(status.show_work)
        files.failed.connect(self.report_error)
        self.autosave.failed.connect(self._on_autosave_failed)
        self.autosave.saved.connect(lambda _path: status.set_warning(""))
        self.history.message.connect(status.showMessage)

        self.presets.message.connect(status.showMessage)
        self.presets.failed.connect(self.report_error)
        self.presets.reload()

        objects = self.objects
        canvas.selectionMade.connect(objects.select_from_canvas)
        objects.marksChanged.connect(canvas.set_marks)
        r.tintReady.connect(canvas.set_tint)
        self.mask.toolChosen.connect(lambda tool: objects.clear_marks())
        objects.busy.connect(lambda m: status.showMessage(m) if m else status.clearMessage())
        objects.message.connect(status.showMessage)
        objects.failed.connect(self.report_error)
        doc.objectsChanged.connect(self._sync_rho_source)
        doc.photoChanged.connect(self._sync_rho_source)

    def _restore(self) -> None:
        s = self.store
        self.resize(1280, 820)
        geometry = s.q.value("window/geometry")
        if geometry is not None:
            self.restoreGeometry(geometry)
        state = s.q.value("window/state")
        if state is not None:
            self.restoreState(state)
        self.brush.update(
            size=s.get("brush/size", self.brush.size),
            hardness=s.within("brush/hardness", self.brush.hardness, 0.0, 1.0),
            opacity=s.within("brush/opacity", self.brush.opacity, 0.0, 1.0),
        )
        mode = s.get("brush/mode", self.brush.mode)
        self.brush.update(mode=mode if mode in TARGETS else self.brush.mode)
        self._set_overlay_opacity(s.within("view/overlay_opacity", 0.5, 0.0, 1.0))
        self.mask.overlay_action.setChecked(s.get("view/overlay", True))
        self.mask.set_overlay_opacity(self.canvas.overlay_opacity)
        self._sync_panels(self.document.params)
        self._on_brush()
        self.welcome.set_recent(s.recent())

    def _save(self) -> None:
        s = self.store
        s.set("window/geometry", self.saveGeometry())
        s.set("window/state", self.saveState())
        # what was discarded does not come back: the settings as last saved or opened
        s.set_params(self._kept_params if self._discarding else self.document.params)
        for name in ("size", "hardness", "opacity", "mode"):
            s.set(f"brush/{name}", getattr(self.brush, name))
        s.set("view/overlay_opacity", self.canvas.overlay_opacity)
        s.set("view/overlay", self.mask.overlay_action.isChecked())
        s.sync()

    # -- files ---------------------------------------------------------------------
    def open_photo(self, path, *, remember: bool = True) -> bool:
        """Open a photograph or project; on failure say why and keep the document."""
        return self.files.open(path, remember=remember)

    def _on_opened(self, _path: str = "") -> None:
        h, w = self.document.shape
        self.status.set_image_size(w, h)
        self.status.set_zoom(self.canvas.zoom)
        self.pages.setCurrentWidget(self.canvas)
        self.canvas.setFocus()
        self._sync_notice()
        self._set_document_actions(True)
        self._update_title()

    def _keep_params(self, *_) -> None:
        """The settings of the document as saved or opened: what the next start shows
        if the changes since are discarded."""
        self._kept_params = self.document.params

    def _update_title(self) -> None:
        doc = self.document
        name = (doc.project_path or doc.path).name if doc.image is not None else ""
        edited = "" if self.undo.isClean() else " •"
        self.setWindowTitle(f"{name}{edited} — PencilStudio" if name else "PencilStudio")

    def show_about(self) -> None:
        self.about_box = AboutDialog(self)
        self.about_box.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
        self.about_box.open()

    def _on_autosave_failed(self, reason: str) -> None:
        """Never a box (it comes back every interval): a status line, and a warning
        that stays until an autosave is written."""
        self.status.showMessage(f"Autosave failed: {reason}", 15000)
        self.status.set_warning("Autosave failed", f"{reason}\n(tried again every interval)")

    def show_preferences(self) -> None:
        self.preferences = PreferencesDialog(
            self.presets, self.autosave, self.history, self.store, self
        )
        self.preferences.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
        self.preferences.open()

    def report_error(self, title: str, message: str, advice: str = "") -> QMessageBox:
        """Tell the user what went wrong (a window-modal box that does not block):
        ``message`` is what could not be done and why, ``advice`` what to do."""
        box = QMessageBox(
            QMessageBox.Icon.Warning, title, message, QMessageBox.StandardButton.Ok, self
        )
        box.setObjectName("errorBox")
        box.setInformativeText(advice)
        box.setTextInteractionFlags(
            Qt.TextInteractionFlag.TextSelectableByMouse
        )  # (the log's path)
        box.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
        self.last_error = box
        self.status.showMessage(message, 10000)
        box.open()
        return box

    def _on_render_failed(self, channel: str, reason: str, new: bool) -> None:
        """A render failed: its progress goes, the canvas says what it shows, and a
        box says why, once until the failure changes or a render succeeds (not after
        every edit that fails the same way)."""
        self.status.show_failed(channel)
        self._sync_notice()
        if not new:
            return
        what, advice = RENDER_FAILURES[channel]
        message = f"{what}: {reason}."
        box = self._render_box
        if box is not None and box.isVisible():  # (another failure while it is open)
            box.setText(message)
            box.setInformativeText(advice)
            return
        self._render_box = self.report_error("Drawing failed", message, advice)
        self._render_box.destroyed.connect(lambda: setattr(self, "_render_box", None))

    def _sync_notice(self) -> None:
        """Mark the canvas while what it shows is not the drawing (a render failed)."""
        failures, notice = self.renderer.failures, ""
        if "preview" in failures:
            notice = "Not up to date: the drawing could not be made"
        elif "full" in failures and not self.renderer.preview_is_full:
            notice = "Preview only: the full-size drawing could not be made"
        self.canvas.set_notice(notice)

    # -- edits -----------------------------------------------------------------------
    def _edit(self, control: str, text: str, **changes) -> None:
        """A parameter edit as an undo step (merged while the same control moves)."""
        try:
            new = self.document.params.replace(**changes)
            if new.texture != self.document.params.texture:
                self.document.load_texture(new.texture)  # a bad file fails here, not in redo
        except PencilError as error:
            self.report_error("Invalid setting", str(error))
            self._sync_panels(self.document.params)
            return
        if new != self.document.params:
            self.undo.push(SetParams(self.document, new, text, control))

    def _set_texture(self, spec: str) -> None:
        self._edit("texture", "Change texture", texture=spec)

    def _end_drag(self) -> None:
        seal(self.undo)
        self.renderer.end_gesture()

    def _on_params(self, old: Params, new: Params) -> None:
        self._sync_panels(new)  # (settings take them at close: a write may fsync)
        self._sync_rho_source()

    def _sync_rho_source(self) -> None:
        """Visible objects decide rho; the saliency parameter waits meanwhile. The
        status bar says when saliency decides it (nothing else on screen does)."""
        doc = self.document
        free = doc.image is not None and not doc.has_labels
        self.mask.auto_action.setEnabled(free)
        self.status.set_rho_source("saliency" if free and doc.params.auto_mask else None)

    def _sync_panels(self, params: Params) -> None:
        self.tone.set_params(params)
        self.outline.set_params(params)
        self.mask.set_auto_mask(params.auto_mask)

    def _hint_rho_one(self) -> None:
        """The first ρ → 1 stroke on a photo where ρ is 1 everywhere changes nothing
        (no saliency, no objects, no paint yet): the status bar says why, once."""
        doc = self.document
        if (
            self.brush.mode != "max"
            or self._rho_one_hinted is doc.image
            or doc.params.auto_mask
            or doc.has_labels
            or doc.paint is not None
        ):
            return
        self._rho_one_hinted = doc.image
        self.status.showMessage(RHO_ONE_HINT, 20000)

    def invert_rho(self) -> None:
        """Swap rho = 1 and 0. Inverts run one at a time in the order asked, each
        from what the one before left (twice gives the rho back)."""
        if self.document.image is not None:
            self._inverts.add(self._invert)

    def _invert(self, ended) -> None:
        """A job makes the inverted paint layer from the full-resolution rho of the
        document as it is now (of the strokes whole); it lands once no stroke is
        open, if the document is still as it was: else (a stroke, an undo, a
        setting came meanwhile) it is made again from the document as it is then,
        so that the step inverts what the steps before it left. A setting rho is
        not made from (kappa, gamma) lets it land."""
        doc = self.document
        doc.settle()
        held = [doc.snapshot()]
        taken = held[0].stage_key("rho")

        def full_rho():  # the paint layer it inverts to, as tiles ready to swap in
            state = held.pop()
            sources = state.tile_sources  # (read a box at a time)
            drawing = engine.Drawing(sources, state.params)
            h, w = drawing.shape  # (rho in bands of whole tile rows, each made into tiles)
            rows = max(1, engine.BAND_PIXELS // (w * TILE)) * TILE
            bands = ((y0, y1, band["rho"]) for y0, y1, band in drawing.bands(("rho",), rows=rows))
            return inverted(bands, (h, w))

        def land(tiles) -> None:
            if doc.snapshot().stage_key("rho") != taken:
                self._invert(ended)
                return
            self.painter.apply_inverted(tiles)
            ended()

        def failed(reason: str) -> None:
            ended()
            self.report_error("Invert failed", f"ρ could not be inverted: {reason}.")

        self.jobs.run(full_rho, lambda tiles: self.edits.apply(lambda: land(tiles)), failed)

    # -- view ------------------------------------------------------------------------------
    def set_view(self, view: str) -> None:
        self.view_actions[view].setChecked(True)
        self.outline.set_view(view)
        self.renderer.set_view(view)

    def set_tool(self, tool: str) -> None:
        """ "navigate", "select", or a brush mode of :data:`TARGETS` or
        :data:`OBJECT_MODES`. The overlay stays as M (Show overlay) left it."""
        self.mask.set_tool(tool)
        if tool == "navigate":
            self.canvas.set_tool("navigate")
            return
        self.docks["mask"].raise_()  # the brush's size and the objects in view
        if tool == "select":
            self.canvas.set_tool("select")
        else:
            self.brush.update(mode=tool)
            self.canvas.set_tool("brush")
        if not self.mask.overlay_action.isChecked():
            self.status.showMessage("The overlay is hidden: M shows ρ and the objects", 8000)

    def _set_compare(self, on: bool) -> None:
        self.canvas.compare = on
        self.canvas.update()

    def _set_overlay(self, on: bool) -> None:
        self.canvas.overlay_visible = on
        self.canvas.update()

    def _set_overlay_opacity(self, opacity: float) -> None:
        self.canvas.overlay_opacity = opacity
        self.canvas.update()

    def _on_brush(self) -> None:
        self.canvas.brush_radius = self.brush.size / 2
        self.canvas.update()

    def _on_frame(self, frame) -> None:
        if frame.key is None:  # (the tiles are on the renderer's board)
            self.canvas.set_preview(frame.generation, frame.image, frame.overlay, frame.box)
        self.status.show_frame(frame)
        self._sync_notice()

    def _set_document_actions(self, on: bool) -> None:
        """What needs a photo works only with one (no edit, no undo step before)."""
        for action in self._document_actions:
            action.setEnabled(on)
        for panel in (self.tone, self.outline, self.mask):
            panel.setEnabled(on)
        self.presets.panel.set_applicable(on)
        self._sync_rho_source()

    # -- window events -------------------------------------------------------------------
    def dragEnterEvent(self, event) -> None:
        if _dropped_file(event) is not None:
            event.acceptProposedAction()

    def dropEvent(self, event) -> None:
        path = _dropped_file(event)
        if path is not None:
            event.acceptProposedAction()
            self.open_photo(path)

    def closeEvent(self, event) -> None:
        self.document.settle()  # (a stroke still painting counts as a change)
        if self.files.unsaved and not self._discarding:
            # asks, and closes after Save or Discard
            self.files.ask("closing", self.close, self._close_discarding)
            event.ignore()
            return
        self.autosave.finish()
        self._save()
        self.renderer.shutdown()
        self.jobs.shutdown()
        self.tone.plot.shutdown()
        self.presets.shutdown()
        super().closeEvent(event)

    def _close_discarding(self) -> None:
        self._discarding = True
        if not self.close():
            self._discarding = False


def _dropped_file(event) -> str | None:
    mime = event.mimeData()
    if not mime.hasUrls():
        return None
    for url in mime.urls():
        if url.isLocalFile():
            return url.toLocalFile()
    return None


def _bundled_textures() -> dict[str, Path]:
    from pencilstudio.io.textures import bundled_textures

    return bundled_textures()
