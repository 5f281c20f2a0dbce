"""Not losing work: autosave, and restoring after a crash.

* A few seconds (``pause_ms``) after the edits since the last save pause, and
  then every ``interval_ms`` (a preference) while there are unsaved changes,
  the document is written as a project to ``FOLDER/SESSION.pencil`` in a job,
  atomically (:func:`pencilstudio.io.project.save_project`), one write at a
  time, with ``SESSION.json`` naming the project file it was opened from or
  saved to. An autosave is not a save: the undo stack stays unclean. A failed
  autosave says so (``failed``) and goes to the error log; it never asks.
* A session holds ``SESSION.lock`` (a QLockFile) while its autosave exists. A
  clean close, a save, or discarding the changes deletes both. At start, an
  autosave whose lock is free or stale (its process died) is offered for
  restoring; Restore opens it as an unsaved document and takes its session
  over, so its file goes on being the autosave until the work is saved; the
  project it came from is its project again (Save writes there).

The unsaved-changes question before closing or opening is :meth:`Files.ask
<pencilstudio.gui.files.Files.ask>`.
"""

from __future__ import annotations

import json
import time
import uuid
import zipfile
from pathlib import Path

from PySide6.QtCore import QLockFile, QObject, Qt, QTimer, Signal
from PySide6.QtGui import QPixmap, QUndoStack
from PySide6.QtWidgets import QMessageBox, QWidget

from pencilstudio.errorlog import note
from pencilstudio.errors import PencilError
from pencilstudio.gui.document import Document
from pencilstudio.gui.files import Files
from pencilstudio.gui.jobs import Job, Jobs
from pencilstudio.io.atomic import atomic_file, temporaries
from pencilstudio.io.project import MANIFEST, PROJECT_SUFFIX, THUMBNAIL_ENTRY
from pencilstudio.paths import data_dir

#: How often unsaved changes are autosaved (milliseconds), unless the user chose.
AUTOSAVE_MS = 60_000
#: The first autosave after a save (or the start): once edits pause this long (ms).
AUTOSAVE_PAUSE_MS = 3_000
#: An autosave due while a render is in flight waits for it, at most this long (ms).
AUTOSAVE_WAIT_MS = 10_000
_SIDECAR = ".json"  # SESSION.json: which project the autosave is of
_PEEK_BYTES = 4 << 20  # the most the restore offer reads of a manifest or thumbnail


def _take_lock(folder: Path, session: str) -> QLockFile:
    """Make ``folder`` and lock ``SESSION.lock`` in it, or say why not (PencilError)."""
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as error:
        raise PencilError(
            f"cannot make the autosave folder {folder}: {error.strerror or error}"
        ) from None
    lock = QLockFile(str(folder / f"{session}.lock"))
    lock.setStaleLockTime(0)  # stale only when its process is gone
    if not lock.tryLock(0):
        reason = "it is in use" if lock.error() == lock.LockError.LockFailedError else ""
        raise PencilError(f"cannot write {lock.fileName()}: {reason or 'not writable'}")
    return lock


def default_folder() -> Path:
    """``autosave`` in the user's data folder (:func:`pencilstudio.paths.data_dir`)."""
    return data_dir() / "autosave"


class Autosave(QObject):
    """Autosave and the restore offer for one window.

    Parameters
    ----------
    document, undo, jobs
        What it saves, what tells it of changes, what writes in the background.
    files : Files
        Whether there are unsaved changes, the question before restoring over
        them, and the opening of an autosave.
    window : QWidget
        The parent of its offer.
    folder : path-like, optional
        Where autosaves go (tests pass a temporary folder); :func:`default_folder`
        otherwise, which is only looked at when needed.
    interval_ms : int
        Time between autosaves (:meth:`set_interval` changes it).
    pause_ms : int
        How long edits pause before the first autosave since the last save.
    renders : Renderer, optional
        While it is rendering (``rendering``), an autosave the timer makes due
        waits for its ``idle`` signal (at most :data:`AUTOSAVE_WAIT_MS`): the
        cores go to the drawing the user waits for, the write comes after.

    Signals
    -------
    ticked()        the timer fired (whether or not it saved, or waits for the renders)
    saved(str)      an autosave was written to this path
    failed(str)     an autosave failed, for this reason
    """

    ticked = Signal()
    saved = Signal(str)
    failed = Signal(str)

    def __init__(
        self,
        document: Document,
        undo: QUndoStack,
        jobs: Jobs,
        files: Files,
        window: QWidget,
        *,
        folder=None,
        interval_ms: int = AUTOSAVE_MS,
        pause_ms: int = AUTOSAVE_PAUSE_MS,
        renders=None,
    ) -> None:
        super().__init__(window)
        self.document = document
        self.undo = undo
        self.jobs = jobs
        self.files = files
        self.window = window
        self._folder = Path(folder) if folder is not None else None
        self.session = uuid.uuid4().hex[:12]
        self._lock: QLockFile | None = None  # held while our autosave file exists
        self._job: Job | None = None  # the autosave being written
        self._changes = 0  # undo index moves so far
        self._written = 0  # ... when the last autosave was taken
        self._taking = 0
        self._finished = False
        self.offer: QMessageBox | None = None  # the Restore / Discard offer
        self._offered: tuple[Path, QLockFile] | None = None
        self.undo.indexChanged.connect(self._on_change)
        self.undo.cleanChanged.connect(self._on_clean)
        self.timer = QTimer(self)
        self.timer.setInterval(interval_ms)
        self.timer.timeout.connect(self._due)
        self.timer.start()
        # the first autosave: soon, not a whole interval after the first edit
        self.soon = QTimer(self, singleShot=True, interval=pause_ms)
        self.soon.timeout.connect(self._due)
        # an autosave due while a render is in flight: when it settles, or this late
        self._renders = renders
        self.late = QTimer(self, singleShot=True, interval=AUTOSAVE_WAIT_MS)  # (active: waiting)
        self.late.timeout.connect(self.tick)
        if renders is not None:
            renders.idle.connect(self._on_idle)
        QTimer.singleShot(0, self.offer_restore)

    def set_interval(self, ms: int) -> None:
        """Autosave every ``ms`` from now on (the preference)."""
        self.timer.start(ms)

    # -- state ---------------------------------------------------------------------------
    @property
    def folder(self) -> Path:
        if self._folder is None:
            self._folder = default_folder()
        return self._folder

    @property
    def path(self) -> Path:
        """This session's autosave file."""
        return self.folder / f"{self.session}{PROJECT_SUFFIX}"

    @property
    def busy(self) -> bool:
        """Whether an autosave is being written."""
        return self._job is not None

    @property
    def up_to_date(self) -> bool:
        """Whether the autosave file holds the latest changes."""
        return not self.busy and self._changes == self._written and self.path.exists()

    def _on_change(self, _index: int) -> None:
        self._changes += 1
        if self._lock is None and not self._finished:  # no autosave of ours yet
            self.soon.start()  # (again: once the edits pause)

    def _on_clean(self, clean: bool) -> None:
        if clean and not self.busy:  # saved, or undone to the saved state
            self._remove()

    # -- autosaving -------------------------------------------------------------------------
    def _due(self) -> None:
        """The timer fired: autosave now, or once the render in flight settles."""
        self.ticked.emit()
        if self._renders is not None and self._renders.rendering and not self._finished:
            if not self.late.isActive():
                self.late.start()
            return
        self.tick()

    def _on_idle(self) -> None:
        if self.late.isActive():  # (an autosave waits for the renders)
            self.late.stop()
            self.tick()

    def tick(self) -> None:
        """Autosave now if there are changes since the last autosave and none is running."""
        if self._finished or self.busy or not self.files.unsaved or self.up_to_date:
            return
        from pencilstudio.io.project import save_project

        state, path = self.document.snapshot(), self.path
        held, folder, session = self._lock, self.folder, self.session
        project = self.document.project_path

        def write() -> QLockFile:  # (the lock is written and synced to disk: not here)
            lock = held if held is not None else _take_lock(folder, session)
            try:
                with atomic_file(path.with_suffix(_SIDECAR)) as f:  # (first: never older)
                    f.write(json.dumps({"project": project and str(project)}).encode())
                save_project(path, state.project())  # the photo's thumbnail: no render
            except BaseException:
                if lock is not held:  # (no autosave of ours exists without it)
                    lock.unlock()
                raise
            return lock

        self._taking = self._changes
        self._job = self.jobs.run(write, self._on_written, self._on_failed, bound=False)

    def _settle(self) -> None:
        """Wait for a running autosave and take its result now."""
        if self._job is not None:
            self.jobs.wait(self._job)

    def _on_failed(self, message: str) -> None:
        self._job = None
        self._report(message)

    def _on_written(self, lock: QLockFile) -> None:
        self._job = None
        self._lock = lock
        self._written = self._taking
        if self._finished or not self.files.unsaved:  # closed, saved or undone meanwhile
            self._remove()
            return
        self.saved.emit(str(self.path))

    def _report(self, message: str) -> None:
        note(f"autosave to {self.path} failed: {message}")
        self.failed.emit(message)

    def _remove(self) -> None:
        """Delete this session's autosave and its lock."""
        if self._folder is None:  # never autosaved: nothing to look for
            return
        _delete(self.path)
        if self._lock is not None:
            self._lock.unlock()  # removes the lock file
            self._lock = None

    def finish(self) -> None:
        """The window closes cleanly: wait for a running autosave, then delete it."""
        self._finished = True
        self.timer.stop()
        self.late.stop()
        self._settle()
        self._remove()
        self._forget_offer()

    # -- restoring after a crash --------------------------------------------------------
    def offer_restore(self) -> None:
        """Offer the newest autosave a session left behind when it did not close
        cleanly (non-blocking: Restore / Discard)."""
        if self._finished or self.offer is not None:
            return
        found = self._orphan()
        if found is None:
            return
        path, lock = found
        self._offered = found
        name, pixmap = _peek(path)
        project = _project_of(path)
        if project is not None:
            name = project.name
        when = time.strftime("%d %b %Y at %H:%M", time.localtime(path.stat().st_mtime))
        box = QMessageBox(self.window)
        box.setObjectName("restoreBox")
        box.setWindowTitle("Restore unsaved work")
        box.setIcon(QMessageBox.Icon.Question)
        box.setText(f"PencilStudio did not close properly. Restore the unsaved work on {name}?")
        box.setInformativeText(f"It was autosaved on {when}.")
        if pixmap is not None:
            box.setIconPixmap(pixmap.scaled(160, 160, Qt.AspectRatioMode.KeepAspectRatio))
        restore = box.addButton("Restore", QMessageBox.ButtonRole.AcceptRole)
        box.addButton(QMessageBox.StandardButton.Discard)
        box.setDefaultButton(restore)
        box.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)

        def answered(button) -> None:
            self.offer = None
            if button is restore:
                if self.files.unsaved:
                    self.files.ask("restoring", lambda: self._restore(path, lock))
                else:
                    self._restore(path, lock)
            else:
                self._offered = None
                _delete(path)
                lock.unlock()
                QTimer.singleShot(0, self.offer_restore)  # an older one, if any

        box.buttonClicked.connect(answered)
        self.offer = box
        box.open()

    def _orphan(self) -> tuple[Path, QLockFile] | None:
        """The newest autosave whose session is gone, with its lock now held by us."""
        folder = self.folder
        if not folder.is_dir():
            return None
        sessions = {p.stem for p in folder.glob(f"*{PROJECT_SUFFIX}")} | {
            p.stem for p in folder.glob("*.lock")
        }
        sessions.discard(self.session)
        found = []
        for session in sessions:
            lock = QLockFile(str(folder / f"{session}.lock"))
            lock.setStaleLockTime(0)
            if not lock.tryLock(0):  # a running editor's, or unreadable
                continue
            path = folder / f"{session}{PROJECT_SUFFIX}"
            if path.is_file():
                found.append((path.stat().st_mtime, path, lock))
            else:  # killed before its first autosave was complete
                _delete(path)
                lock.unlock()
        found.sort(key=lambda item: item[0], reverse=True)
        for _, _, lock in found[1:]:
            lock.unlock()  # offered at the next start
        return (found[0][1], found[0][2]) if found else None

    def _restore(self, path: Path, lock: QLockFile) -> None:
        self._settle()  # a running autosave of the document replaced now
        if not self.files.restore(path, _project_of(path)):
            self._forget_offer()  # said why; it is offered again next time
            return
        self._offered = None
        self._remove()  # our own autosave, if any, is of the document just replaced
        self.session, self._lock = path.stem, lock  # its file is our autosave now
        self._changes = self._written = 0
        _delete_temporaries(path)

    def _forget_offer(self) -> None:
        if self.offer is not None:
            self.offer.close()
            self.offer = None
        if self._offered is not None:
            self._offered[1].unlock()
            self._offered = None


def _delete(path: Path) -> None:
    for each in (path, path.with_suffix(_SIDECAR)):
        try:
            each.unlink(missing_ok=True)
        except OSError:
            pass  # a read-only folder: it is offered again, and can be discarded then
        _delete_temporaries(each)


def _project_of(path: Path) -> Path | None:
    """The project file the autosave ``path`` is of (its SESSION.json), if any."""
    try:
        project = json.loads(path.with_suffix(_SIDECAR).read_text(encoding="utf-8"))["project"]
    except (OSError, KeyError, TypeError, ValueError):
        return None
    return Path(project) if isinstance(project, str) and project else None


def _delete_temporaries(path: Path) -> None:
    """Half-written files a killed save left."""
    for tmp in temporaries(path):
        try:
            tmp.unlink()
        except OSError:
            pass


def _peek(path: Path) -> tuple[str, QPixmap | None]:
    """The photo's name and the thumbnail of an autosave, for the restore offer;
    a file that cannot be read shows as "a photo" (restoring it will say why)."""
    try:
        with zipfile.ZipFile(path) as z:
            info = z.getinfo(MANIFEST)
            if info.file_size > _PEEK_BYTES:
                return "a photo", None
            name = json.loads(z.read(info))["photo"]["name"]
            pixmap = None
            thumb = z.NameToInfo.get(THUMBNAIL_ENTRY)
            if thumb is not None and thumb.file_size <= _PEEK_BYTES:
                pixmap = QPixmap()
                if not pixmap.loadFromData(z.read(thumb)):
                    pixmap = None
    except (OSError, KeyError, TypeError, ValueError, zipfile.BadZipFile):
        return "a photo", None
    return (name if isinstance(name, str) and name else "a photo"), pixmap
