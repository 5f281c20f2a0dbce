"""Presets in the editor, the colour choice of the Tone panel, and a fresh start per photo."""

import json
import subprocess
import sys

import numpy as np
from PySide6.QtWidgets import QMessageBox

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


def test_save_overwrite_and_delete(opened, monkeypatch, data_dir):
    presets = opened.presets
    opened.document.set_params(Params(kappa=0.3, gamma=1.0))
    monkeypatch.setattr(
        "pencilstudio.gui.presets.QInputDialog.getText", lambda *a, **k: ("My style", True)
    )
    presets.choose_name()
    mine = named(opened, "My style")
    assert mine.params == Params(kappa=0.3, gamma=1.0)
    assert mine.path.parent == data_dir / "presets"
    assert load_preset(mine.path).params == mine.params
    # the same name again: asked, then replaced
    opened.document.set_params(Params(kappa=0.4))
    asked = []
    monkeypatch.setattr(
        "pencilstudio.gui.presets.QMessageBox.question",
        lambda *a, **k: asked.append(a[2]) or Button.Yes,
    )
    presets.choose_name()
    assert "a preset named 'My style' exists" in asked[0]
    assert named(opened, "My style").params.kappa == 0.4
    assert [p.name for p in presets.presets].count("My style") == 1
    presets.confirm_delete(named(opened, "My style"))
    assert named(opened, "My style") is None and not mine.path.exists()


def test_bundled_name_is_refused(opened, monkeypatch):
    monkeypatch.setattr(
        "pencilstudio.gui.presets.QInputDialog.getText", lambda *a, **k: ("graphite", True)
    )
    opened.presets.choose_name()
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
