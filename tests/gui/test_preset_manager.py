"""Presets in the editor, the colour choice of the Tone panel, and a fresh start per photo."""

import json
import subprocess
import sys

import numpy as np
from PySide6.QtCore import Qt, QTimer
from PySide6.QtWidgets import QApplication, QMessageBox

from pencilstudio.core.params import Params
from pencilstudio.io.presets import BUNDLED, Preset, load_preset, save_preset

Button = QMessageBox.StandardButton


def named(window, name):
    return window.presets.named(name)


def click(window, name):
    panel = window.presets.panel
    item = panel.list.item(panel.presets.index(named(window, name)))
    panel.list.itemClicked.emit(item)


def test_colour_choice_is_an_undo_step(opened):
    combo = opened.tone.saturation
    assert combo.currentData() == "paper"
    combo.activated.emit(combo.findData("perceptual"))
    assert opened.document.params.saturation == "perceptual"
    opened.undo.undo()
    assert opened.document.params.saturation == "paper"
    assert combo.currentData() == "paper"  # the panel follows the document
    opened.undo.redo()
    assert combo.currentData() == "perceptual"


def test_panel_shows_every_preset_with_a_thumbnail(window, qtbot, photo, ui):
    panel = window.presets.panel
    assert [p.name for p in panel.presets] == [p.name for p in BUNDLED]
    with qtbot.waitSignal(window.presets.thumbnailsShown, timeout=20000):
        window.open_photo(photo)  # drawn again for the photo
    thumbs = [panel.list.item(i).icon().pixmap(112, 84).toImage() for i in range(len(BUNDLED))]
    pixels = [
        np.array(
            [[t.pixelColor(x, y).getRgb()[:3] for x in range(0, 112, 8)] for y in range(0, 84, 8)]
        )
        for t in thumbs
    ]
    assert all(p.std() > 10 for p in pixels)  # drawings, not blank tiles
    graphite = pixels[[p.name for p in BUNDLED].index("Graphite")]
    assert np.abs(graphite[..., 0] - graphite[..., 2]).max() <= 2  # grey
    assert len({p.tobytes() for p in pixels}) == len(BUNDLED)  # each its own look
    window.docks["presets"].raise_()
    ui.screenshot(window, "presets")


def test_applying_a_preset_is_one_undo_step(opened):
    opened.document.set_params(opened.document.params.replace(auto_mask=True))
    before = opened.document.params
    click(opened, "Graphite")
    graphite = named(opened, "Graphite")
    assert opened.document.params == graphite.apply(before)
    assert opened.document.params.auto_mask is True  # a per-photo field: kept
    assert opened.tone.saturation.currentData() == "grey"
    assert opened.presets.panel.selected() == graphite  # the settings match it
    click(opened, "Soft colour")  # right after: still a step of its own
    assert opened.undo.count() == 2
    opened.undo.undo()
    assert opened.document.params == graphite.apply(before)
    opened.undo.undo()
    assert opened.document.params == before
    assert opened.presets.panel.selected() == named(opened, "Paper (Wang et al. 2023)")
    opened.document.set_params(before.replace(kappa=0.2))
    assert opened.presets.panel.selected() is None  # no preset matches


def answer(window, text=None, button=None):
    """Answer the preset dialog on screen (window-modal, not blocking): type ``text``
    and accept, or click ``button`` (a standard button or a label)."""
    dialog = window.presets.dialog
    assert dialog.isVisible() and dialog.windowModality() == Qt.WindowModality.WindowModal
    if text is not None:
        dialog.setTextValue(text)
        dialog.accept()
        return
    found = (
        dialog.button(button)
        if isinstance(button, Button)
        else next(b for b in dialog.buttons() if b.text() == button)
    )
    found.click()


def returns_at_once(call) -> None:
    """``call()`` shows its dialog and returns: it runs no event loop of its own. (A
    blocking ``exec()`` would run the timer, which closes the dialog and says so.)"""
    blocked = []

    def unblock():
        widget = QApplication.activeModalWidget()
        blocked.append((widget.objectName() or type(widget).__name__) if widget else "?")
        if widget is not None:
            widget.reject()

    timer = QTimer()
    timer.setSingleShot(True)
    timer.timeout.connect(unblock)
    timer.start(0)
    call()
    timer.stop()
    assert blocked == [], f"{blocked[0]} blocked the editor (exec)"


def test_preset_dialogs_never_block_the_editor(opened, qtbot, ui, tmp_path):
    presets = opened.presets
    returns_at_once(presets.choose_name)
    assert presets.dialog.objectName() == "presetNameDialog"
    returns_at_once(lambda: answer(opened, "Mine"))
    returns_at_once(presets.choose_name)  # the same name: asked to replace it
    returns_at_once(lambda: answer(opened, "Mine"))
    assert presets.dialog.objectName() == "replacePresetBox"
    answer(opened, button=Button.No)
    returns_at_once(lambda: presets.confirm_delete(named(opened, "Mine")))
    assert presets.dialog.objectName() == "deletePresetBox"
    answer(opened, button=Button.No)
    assert named(opened, "Mine") is not None
    save_preset(tmp_path / "mine.json", Preset("Mine", Params(kappa=0.05)))
    returns_at_once(presets.choose_import)
    returns_at_once(lambda: ui.answer_file(qtbot, tmp_path / "mine.json"))
    assert presets.dialog.objectName() == "replacePresetBox"
    answer(opened, button="Cancel")
    assert named(opened, "Mine").params.kappa != 0.05


def test_save_overwrite_and_delete(opened, data_dir):
    presets = opened.presets
    opened.document.set_params(Params(kappa=0.3, gamma=1.0))
    presets.choose_name()
    answer(opened, "My style")
    mine = named(opened, "My style")
    assert mine.params == Params(kappa=0.3, gamma=1.0)
    assert mine.path.parent == data_dir / "presets"
    assert load_preset(mine.path).params == mine.params
    # the same name again: asked, then replaced
    opened.document.set_params(Params(kappa=0.4))
    presets.choose_name()
    answer(opened, "my style")
    assert presets.dialog.text() == "A preset named 'My style' exists. Replace it?"
    answer(opened, button=Button.Yes)
    assert named(opened, "My style").params.kappa == 0.4
    assert [p.name for p in presets.presets].count("my style") == 1
    presets.confirm_delete(named(opened, "My style"))
    answer(opened, button=Button.Yes)
    assert named(opened, "My style") is None and not mine.path.exists()


def test_bundled_name_is_refused(opened):
    opened.presets.choose_name()
    answer(opened, "graphite")
    assert "'graphite' is a bundled preset" in opened.last_error.text()
    assert [p.name for p in opened.presets.presets] == [p.name for p in BUNDLED]


def test_import_export(opened, qtbot, ui, tmp_path):
    presets = opened.presets
    save_preset(tmp_path / "friend.json", Preset("From a friend", Params(kappa=0.05)))
    presets.choose_import()
    ui.answer_file(qtbot, tmp_path / "friend.json")
    assert named(opened, "From a friend").params.kappa == 0.05
    presets.choose_export(named(opened, "Graphite"))
    dialog = ui.file_dialog(qtbot)
    assert dialog.directory().absolutePath() == str(tmp_path)  # where the last preset came from
    ui.answer_file(qtbot, tmp_path / "out")
    back = load_preset(tmp_path / "out.json")
    assert back.name == "Graphite" and back.params == named(opened, "Graphite").params


def test_import_of_a_taken_name_renames_or_replaces(opened, qtbot, ui, tmp_path):
    presets = opened.presets
    said = []
    presets.message.connect(lambda text, ms: said.append(text))
    save_preset(tmp_path / "g.json", Preset("Graphite", Params(kappa=0.05)))
    presets.choose_import()
    ui.answer_file(qtbot, tmp_path / "g.json")  # a bundled name: a free one, said
    assert (
        said[-1]
        == "Imported the preset “Graphite” as “Graphite (2)”: a bundled preset has its name"
    )
    assert named(opened, "Graphite").bundled and named(opened, "Graphite (2)").params.kappa == 0.05
    presets.choose_import()
    ui.answer_file(qtbot, tmp_path / "g.json")
    assert (
        presets.dialog.text() == "A preset named 'Graphite (2)' exists: replace it, or keep both?"
    )
    answer(opened, button="Keep Both")
    assert (
        said[-1]
        == "Imported the preset “Graphite” as “Graphite (3)”: a bundled preset has its name"
    )
    save_preset(tmp_path / "m.json", Preset("Mine", Params(kappa=0.1)))
    for _ in range(2):
        presets.choose_import()
        ui.answer_file(qtbot, tmp_path / "m.json")
    answer(opened, button="Keep Both")
    assert said[-1] == "Imported the preset “Mine” as “Mine (2)”, beside yours of that name"
    save_preset(tmp_path / "g.json", Preset("Graphite (2)", Params(kappa=0.2)))
    presets.choose_import()
    ui.answer_file(qtbot, tmp_path / "g.json")
    answer(opened, button="Replace")
    assert said[-1] == "Imported the preset “Graphite (2)”"
    assert named(opened, "Graphite (2)").params.kappa == 0.2
    own = [p.name for p in presets.presets if not p.bundled]
    assert own == ["Graphite (2)", "Graphite (3)", "Mine", "Mine (2)"]


def test_a_shadowed_preset_is_said_not_listed(window, data_dir):
    (data_dir / "presets").mkdir(parents=True)
    save_preset(data_dir / "presets" / "g.json", Preset("GRAPHITE", Params(kappa=0.05)))
    said = []
    window.presets.message.connect(lambda text, ms: said.append(text))
    window.presets.reload()
    assert [p.name for p in window.presets.presets] == [p.name for p in BUNDLED]
    assert said == [
        f"preset {data_dir / 'presets' / 'g.json'} is left out: its name 'GRAPHITE' is that "
        "of a bundled preset, which the name picks; rename one of them"
    ]


def test_broken_import_changes_nothing(opened, qtbot, ui, tmp_path):
    (tmp_path / "foreign.json").write_text(json.dumps({"layers": [1, 2]}))
    before = list(opened.presets.presets)
    opened.presets.choose_import()
    ui.answer_file(qtbot, tmp_path / "foreign.json")
    assert opened.last_error.text() == (
        f"cannot read preset {tmp_path / 'foreign.json'}: it is not a PencilStudio preset"
    )
    assert opened.presets.presets == before


def test_preset_with_a_missing_texture_changes_nothing(opened, tmp_path):
    params = opened.document.params
    lost = Preset("Lost", Params(texture=str(tmp_path / "gone.png")))
    assert not opened.presets.apply(lost)
    assert "gone.png" in opened.last_error.text()
    assert opened.document.params == params and opened.undo.count() == 0


def test_new_photo_starts_from_the_default_preset(opened, photo, small_photo, settings):
    opened.document.set_params(opened.document.params.replace(kappa=0.4, gamma=5.0))
    assert opened.open_photo(small_photo)
    assert opened.document.params == Params()  # Paper (Wang et al. 2023), not kappa 0.4
    opened.show_preferences()
    dialog = opened.preferences
    dialog.start.setCurrentText("Graphite")
    dialog.accept()
    assert opened.open_photo(photo)
    assert opened.document.params == named(opened, "Graphite").apply(Params())
    assert opened.tone.saturation.currentData() == "grey"


def test_keep_settings_is_remembered(make_window, photo, small_photo, settings):
    window = make_window()
    window.show_preferences()
    window.preferences.keep.setChecked(True)
    assert not window.preferences.start.isEnabled()
    window.preferences.accept()
    assert window.open_photo(photo)
    window.document.set_params(window.document.params.replace(kappa=0.4))
    assert window.open_photo(small_photo)
    assert window.document.params.kappa == 0.4  # kept
    window.close()
    again = make_window(settings=settings)
    again.show_preferences()
    assert again.preferences.keep.isChecked()  # remembered


def test_projects_open_with_their_own_settings(opened, tmp_path):
    from pencilstudio.io.project import Project, save_project

    own = Params(kappa=0.33, saturation="perceptual")
    photo_bytes = opened.document.photo_bytes
    save_project(tmp_path / "p.pencil", Project(photo_bytes, "coffee.png", own))
    assert opened.open_photo(tmp_path / "p.pencil")
    assert opened.document.params == own


def test_data_folder_is_the_editors(monkeypatch, tmp_path):
    """The command line finds the folder Qt gives the editor (AppDataLocation)."""
    from pencilstudio.paths import data_dir

    monkeypatch.delenv("PENCILSTUDIO_DATA_DIR")
    monkeypatch.setenv("XDG_DATA_HOME", str(tmp_path))  # (Linux)
    code = (
        "from PySide6.QtCore import QCoreApplication as A, QStandardPaths as S; a = A([]); "
        "a.setOrganizationName('PencilStudio'); a.setApplicationName('PencilStudio'); "
        "print(S.writableLocation(S.StandardLocation.AppDataLocation))"
    )
    qt = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert qt.stdout.strip() == str(data_dir())
