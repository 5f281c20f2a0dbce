"""File dialogs that never block the editor: window-modal, answered through a
callback, each kind of file starting in the folder last used for it.

A dialog run in a nested event loop (``QFileDialog.getOpenFileName``) holds the
editor's own loop while it is open; these are shown with ``open()`` and the
window goes on painting and rendering behind them.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from pathlib import Path

from PySide6.QtCore import Qt
from PySide6.QtWidgets import QFileDialog, QFileSystemModel, QLineEdit, QWidget

from pencilstudio.gui.settings import Store

#: the kinds of file whose folders are remembered apart
KINDS = ("photos", "projects", "exports", "presets", "textures")


def first_suffix(name_filter: str) -> str:
    """The first extension of a filter such as ``"JPEG (*.jpg *.jpeg)"`` ("" for ``*``)."""
    match = re.search(r"\*\.(\w+)", name_filter)
    return match.group(1) if match else ""


def choose_file(
    parent: QWidget,
    store: Store,
    kind: str,
    title: str,
    filters: str,
    done: Callable[[str], None],
    *,
    save: bool = False,
    name: str = "",
    fallback: Path | None = None,
) -> QFileDialog:
    """Ask for a file to open (or, with ``save``, a file to write, suggesting ``name``).

    It starts in the folder last used for ``kind`` (one of :data:`KINDS`; else
    ``fallback``, else the home folder) and remembers the folder of the file chosen.
    ``done(path)`` runs once one is chosen; nothing when the dialog is cancelled. A
    name typed without an extension gets the chosen type's.
    """
    if kind not in KINDS:
        raise ValueError(f"unknown kind of file {kind!r}")
    dialog = QFileDialog(parent, title, store.folder(kind, fallback), filters)
    dialog.setObjectName(f"{kind}Dialog")
    dialog.setAttribute(Qt.WidgetAttribute.WA_DeleteOnClose)
    dialog.setWindowModality(Qt.WindowModality.WindowModal)
    if save:
        dialog.setAcceptMode(QFileDialog.AcceptMode.AcceptSave)
        dialog.setFileMode(QFileDialog.FileMode.AnyFile)
        dialog.setDefaultSuffix(first_suffix(filters))
        dialog.filterSelected.connect(lambda f: dialog.setDefaultSuffix(first_suffix(f)))
        if name:
            dialog.selectFile(name)
    else:
        dialog.setFileMode(QFileDialog.FileMode.ExistingFile)
    # Qt's own dialog (a native one has neither): the list of completions of a typed
    # folder stays open once the dialog has gone into it, over "Files of type"
    edit = dialog.findChild(QLineEdit, "fileNameEdit")
    model = dialog.findChild(QFileSystemModel)
    if edit is not None and edit.completer() is not None and model is not None:
        model.rootPathChanged.connect(lambda _: edit.completer().popup().hide())

    def chosen(path: str) -> None:
        store.set_folder(kind, Path(path).parent)
        done(path)

    dialog.fileSelected.connect(chosen)
    dialog.open()
    return dialog
