"""The window: opening photos, errors, settings, export, closing."""

import numpy as np
import pytest
from PySide6.QtCore import QMimeData, QPointF, Qt, QUrl
from PySide6.QtGui import QDropEvent
from PySide6.QtWidgets import QApplication, QPushButton


def test_without_a_photo_it_offers_open_recent_and_the_sample(window, qtbot, ui, small_photo):
    assert window.pages.currentWidget() is window.welcome
    assert not window.export_action.isEnabled()
    assert window.welcome.recent.isHidden()
    ui.screenshot(window, "welcome")
    sample = window.welcome.findChild(QPushButton, "sampleButton")
    ui.wait_frames(qtbot, window, lambda: qtbot.mouseClick(sample, Qt.MouseButton.LeftButton))
    assert window.pages.currentWidget() is window.canvas
    assert window.document.path.name == "sample.jpg"
    assert window.canvas.preview is not None
    ui.screenshot(window, "sample")
    # the sample is not a recent file of the user's; an opened photo is
    assert window.store.recent() == []
    ui.wait_frames(qtbot, window, lambda: window.open_photo(small_photo))
    assert window.store.recent() == [str(small_photo.resolve())]


def test_recent_files_are_offered_on_the_next_start(make_window, qtbot, ui, small_photo):
    first = make_window()
    ui.wait_frames(qtbot, first, lambda: first.open_photo(small_photo))
    first.close()
    second = make_window()
    recent = second.welcome.recent
    assert recent.isVisibleTo(second) and recent.count() == 1
    ui.wait_frames(qtbot, second, lambda: recent.itemClicked.emit(recent.item(0)))
    assert second.document.path == small_photo


def test_open_renders_a_preview_and_100_percent_the_view_at_full_size(opened, qtbot, ui):
    r = opened.renderer
    assert not r.preview_is_full
    h, w = opened.document.image.shape[:2]
    assert (w, h) == (1200, 900)
    assert r.shape[1] < w
    assert opened.canvas.shown_tiles() == []  # fitted: drawn from the preview alone
    assert not r.board.tiles and r.latest["full"] == 0  # nothing asked at full size
    ui.wait_frames(qtbot, opened, opened.canvas.actual_size, edit=False)
    assert opened.canvas.shown_tiles()
    assert "1200 × 900" in opened.status.size.text()
    assert "full size" in opened.status.timing.text()


def test_broken_file_says_why_and_keeps_the_document(opened, tmp_path):
    broken = tmp_path / "broken.jpg"
    broken.write_bytes(b"\xff\xd8 this is not a JPEG")
    before = opened.document.image
    assert not opened.open_photo(broken)
    box = opened.last_error
    assert box is not None and box.isVisible()
    assert "broken.jpg" in box.text()
    assert opened.document.image is before
    assert opened.windowTitle().startswith("coffee.png")
    box.close()


def test_oversized_photo_says_whose_limit_and_the_way_out_and_keeps_the_document(
    opened, small_photo
):
    from pencilstudio.gui.main_window import EDITOR_MAX_PIXELS
    from pencilstudio.io.images import MAX_PIXELS

    assert opened.files.max_pixels == EDITOR_MAX_PIXELS
    cli = f"{MAX_PIXELS / 1e6:.3g} MP"
    opened.files.max_pixels = 50_000  # (the limit as it may become: the text follows it)
    before = opened.document.image
    assert not opened.open_photo(small_photo)
    assert opened.last_error.text() == (
        "astronaut.png is 240 x 240 pixels (0.0576 MP), more than the editor opens (0.05 MP): "
        f"make it smaller in another program, or draw it from the command line, which takes "
        f"up to {cli} (more with --max-pixels): pencilstudio render astronaut.png -o drawing.png"
    )
    assert opened.document.image is before
    opened.last_error.close()


def test_the_editor_opens_what_the_command_line_draws(opened):
    from pencilstudio.io.images import MAX_PIXELS

    assert opened.files.max_pixels == MAX_PIXELS == 100_000_000


def test_a_photo_past_both_limits_says_the_command_line_takes_it_with_a_larger_one(
    opened, small_photo, monkeypatch
):
    from pencilstudio.io import images

    monkeypatch.setattr(images, "MAX_PIXELS", 50_000)  # (as a 115 MP photo is to 100 MP)
    opened.files.max_pixels = 50_000
    before = opened.document.image
    assert not opened.open_photo(small_photo)
    assert opened.last_error.text() == (
        "astronaut.png is 240 x 240 pixels (0.0576 MP), more than the editor opens (0.05 MP): "
        "make it smaller in another program, or draw it from the command line with a larger "
        "limit: pencilstudio render astronaut.png --max-pixels 57600 -o drawing.png"
    )
    assert opened.document.image is before
    opened.last_error.close()


def test_an_oversized_project_says_whose_limit_too(opened, qtbot, small_photo, tmp_path):
    project = tmp_path / "big.pencil"
    with qtbot.waitSignal(opened.files.saved, timeout=10000):
        opened.files.write_project(project)
    opened.files.max_pixels = 1_000_000  # the opened photo: 1200 x 900
    assert not opened.open_photo(project)
    text = opened.last_error.text()
    assert text.startswith(
        "big.pencil is 1200 x 900 pixels (1.08 MP), more than the editor opens (1 MP)"
    )
    assert "pencilstudio render big.pencil" in text
    opened.last_error.close()


def test_dropping_a_photo_opens_it(window, qtbot, ui, small_photo):
    mime = QMimeData()
    mime.setUrls([QUrl.fromLocalFile(str(small_photo))])
    event = QDropEvent(
        QPointF(50, 50),
        Qt.DropAction.CopyAction,
        mime,
        Qt.MouseButton.LeftButton,
        Qt.KeyboardModifier.NoModifier,
    )
    ui.wait_frames(qtbot, window, lambda: window.dropEvent(event))
    assert window.document.path == small_photo


def test_panel_values_and_layout_persist(make_window, settings, qtbot):
    first = make_window()
    first.tone.kappa.setValue(0.3)
    first.outline.neighborhood.setValue(9)
    first.brush.update(size=123)
    first.docks["outline"].hide()
    first.close()
    second = make_window()
    assert second.docks["outline"].isHidden() and not second.docks["tone"].isHidden()
    assert second.document.params.kappa == 0.3
    assert second.document.params.neighborhood == 9
    assert second.tone.kappa.value() == 0.3
    assert second.brush.size == 123 and second.mask.size.value() == 123
    assert settings.fileName().endswith("settings.ini")


def test_export_writes_the_full_size_drawing(opened, qtbot, ui, tmp_path):
    from pencilstudio.io.images import load_image

    target = tmp_path / "drawing.png"
    with qtbot.waitSignal(opened.files.exported, timeout=20000):
        opened.files.export_drawing(target)
    saved = load_image(target)
    assert saved.shape == opened.document.image.shape
    full = ui.fresh_drawing(opened.document)[..., 2::-1].astype(np.float32) / 255
    assert np.abs(saved - full).max() <= 1 / 255 + 1e-6


def test_export_layers_writes_a_layered_file(opened, qtbot, tmp_path):
    target = tmp_path / "drawing.ora"
    with qtbot.waitSignal(opened.files.exported, timeout=20000):
        opened.files.export_layers(target)
    assert target.stat().st_size > 1000


@pytest.mark.parametrize("name", ["drawing.png", "drawing.tif", "drawing.psd", "drawing.ora"])
def test_exports_render_in_bands_as_the_command_line_does(
    opened, qtbot, tmp_path, monkeypatch, name
):
    """An export renders its own bands, not the full-size cache's whole photo (a
    48 MP photo's float layers): the file is the engine's of the document's state."""
    from pencilstudio import engine
    from pencilstudio.io.layers import write_layers

    def borrowed():
        raise AssertionError("an export borrowed the full-size pipeline")

    monkeypatch.setattr(opened.renderer, "full_pipeline", borrowed)
    monkeypatch.setattr(engine, "WHOLE_PIXELS", 0)  # in bands, even this photo
    state = opened.document.snapshot()
    target, expected = tmp_path / name, tmp_path / f"engine-{name}"
    layered = name.endswith((".psd", ".ora"))
    with qtbot.waitSignal(opened.files.exported, timeout=30000):
        (opened.files.export_layers if layered else opened.files.export_drawing)(target)
    if layered:
        stack = engine.layer_stack(state.sources, state.params, objects=state.objects)
        write_layers(expected, stack)
    else:
        engine.save_drawing(expected, state.sources, state.params)
    assert target.read_bytes() == expected.read_bytes()


def test_export_failure_is_reported(opened, qtbot, tmp_path):
    target = tmp_path / "missing-folder" / "drawing.png"
    opened.files.export_drawing(target)
    qtbot.waitUntil(lambda: opened.last_error is not None, timeout=20000)
    assert "missing-folder" in opened.last_error.text()
    opened.last_error.close()


def test_closing_during_a_render_leaves_no_thread(make_window, qtbot, photo):
    window = make_window()
    window.open_photo(photo)
    window.canvas.actual_size()
    full = window.renderer.threads["full"]
    qtbot.waitUntil(lambda: full.running_generation is not None, timeout=10000)
    window.close()
    assert all(not t.isRunning() for t in window.renderer.threads.values())
    QApplication.processEvents()  # queued frames of the closed window go nowhere


def test_a_saved_project_reopens_as_it_was(opened, make_window, qtbot, ui, tmp_path):
    from PySide6.QtCore import QPointF

    opened.tone.kappa.setValue(0.3)
    opened.brush.update(size=80, hardness=1.0)
    opened.set_tool("min")
    points = [
        opened.canvas.to_widget(QPointF(400, 400)),
        opened.canvas.to_widget(QPointF(700, 420)),
    ]
    shown = ui.wait_frames(qtbot, opened, lambda: ui.drag(opened.canvas, points))
    assert "•" in opened.windowTitle()  # edited, not saved
    target = tmp_path / "coffee.pencil"
    with qtbot.waitSignal(opened.files.saved, timeout=20000):
        opened.files.write_project(target)
    assert opened.undo.isClean() and "•" not in opened.windowTitle()
    assert opened.windowTitle().startswith("coffee.pencil")

    again = make_window()
    reopened = ui.wait_frames(qtbot, again, lambda: again.open_photo(target))
    assert again.document.params == opened.document.params
    assert again.tone.kappa.value() == 0.3
    np.testing.assert_array_equal(again.document.paint, opened.document.paint)
    np.testing.assert_array_equal(reopened["preview"].image, shown["preview"].image)
    for window in (opened, again):  # the same tiles at 100 %
        ui.look_at(qtbot, window, 550, 410)
    mine, theirs = ui.shown_tiles(opened), ui.shown_tiles(again)
    assert mine.keys() == theirs.keys()
    for box, tile in mine.items():
        np.testing.assert_array_equal(tile.image, theirs[box].image)
    assert again.document.project_path == target
    assert again.store.recent()[0] == str(target.resolve())


def test_a_project_made_with_the_old_textures_says_so_once(window, qtbot, ui, tmp_path):
    import json
    import zipfile

    import cv2
    from skimage import data

    from pencilstudio.io.project import Project, load_project, save_project

    ok, jpeg = cv2.imencode(".jpg", cv2.resize(data.coffee(), (300, 200)))
    new, old = tmp_path / "new.pencil", tmp_path / "old.pencil"
    save_project(new, Project(jpeg.tobytes(), "cup.jpg"))
    with zipfile.ZipFile(new) as source, zipfile.ZipFile(old, "w") as target:
        for info in source.infolist():  # as saved before the manifest named the textures
            data_ = source.read(info)
            if info.filename == "manifest.json":
                manifest = json.loads(data_)
                del manifest["textures"]
                data_ = json.dumps(manifest).encode()
            target.writestr(info, data_)
    ui.wait_frames(qtbot, window, lambda: window.open_photo(old))
    assert "old.pencil was made with the earlier pencil textures" in window.status.currentMessage()
    window.status.clearMessage()
    ui.wait_frames(qtbot, window, lambda: window.open_photo(new))
    assert window.status.currentMessage() == ""
    # saved again, it is a project of today's textures
    with qtbot.waitSignal(window.files.saved, timeout=20000):
        window.files.write_project(old)
    assert load_project(old).textures > 1


def test_a_damaged_project_says_why_and_keeps_the_document(opened, tmp_path):
    damaged = tmp_path / "damaged.pencil"
    damaged.write_bytes(b"PK\x03\x04 not really a zip")
    before = opened.document.image
    assert not opened.open_photo(damaged)
    assert "damaged.pencil" in opened.last_error.text()
    assert opened.document.image is before
    opened.last_error.close()


def test_about_names_the_paper_and_the_licences(window):
    window.about_action.trigger()
    text = window.about_box.text.text()
    assert "Feature-preserving color pencil drawings" in text and "MIT" in text
    window.about_box.close()


def test_the_toolbar_stays_put_as_the_undo_text_changes(opened, qtbot):
    from PySide6.QtWidgets import QToolBar

    bar = opened.findChild(QToolBar, "toolsBar")

    def places():
        return [(a.text(), bar.widgetForAction(a).geometry()) for a in bar.actions()]

    before = places()
    opened.objects.add("A long name for the object in front")
    opened.objects.rename(0, "An even longer name for the object in front of the rest")
    undo = bar.widgetForAction(opened.undo_action)
    assert undo.text() == "Undo" and opened.undo_action.isEnabled()
    assert [g for _, g in places()] == [g for _, g in before]
    # the step is named where there is room for it: the Edit menu and the tooltip
    assert "An even longer name" in opened.undo_action.text()
    assert "An even longer name" in undo.toolTip()
    opened.undo.undo()
    assert "An even longer name" in opened.redo_action.toolTip()
    assert bar.widgetForAction(opened.redo_action).text() == "Redo"


def test_without_a_photo_nothing_that_needs_one_can_be_used(window, qtbot, ui, small_photo):
    needs_photo = [
        window.mask.auto_action,
        window.mask.clear_action,
        window.mask.invert_action,
        window.mask.overlay_action,
        *window.view_actions.values(),
        *window.mask.tool_actions.values(),
    ]
    assert not any(action.isEnabled() for action in needs_photo)
    for control in (window.tone.kappa, window.tone.textures, window.outline.gamma):
        assert not control.isEnabled()
    assert not window.presets.panel.list.isEnabled()  # a click would change the settings
    assert window.presets.panel.save.isEnabled()  # managing presets needs no photo
    window.mask.auto_action.trigger()
    window.view_actions["rho"].trigger()
    assert window.undo.count() == 0 and not window.document.params.auto_mask
    ui.screenshot(window, "welcome_disabled")
    ui.wait_frames(qtbot, window, lambda: window.open_photo(small_photo))
    assert all(action.isEnabled() for action in needs_photo)
    assert window.tone.kappa.isEnabled() and window.presets.panel.list.isEnabled()


def test_saliency_rho_belongs_to_the_photo_not_to_the_settings(
    make_window, settings, qtbot, ui, photo, small_photo
):
    window = make_window()
    ui.wait_frames(qtbot, window, lambda: window.open_photo(photo))
    rho = window.status.rho
    assert rho.isHidden()
    window.presets.set_new_photo(window.presets.default_name, keep=True)
    window.tone.kappa.setValue(0.3)
    ui.wait_frames(qtbot, window, window.mask.auto_action.trigger)
    assert window.document.params.auto_mask
    assert rho.isVisibleTo(window) and rho.text() == "ρ from saliency"
    # the next photo keeps the settings, not the mask of the photo before
    window.undo.setClean()  # (no question about saving)
    ui.wait_frames(qtbot, window, lambda: window.open_photo(small_photo))
    assert window.document.params.kappa == 0.3 and not window.document.params.auto_mask
    assert rho.isHidden() and not window.mask.auto_action.isChecked()
    ui.wait_frames(qtbot, window, window.mask.auto_action.trigger)
    window.close()
    assert "auto_mask" not in settings.allKeys() and "params/auto_mask" not in settings.allKeys()
    again = make_window()
    assert not again.document.params.auto_mask and not again.mask.auto_action.isChecked()


def test_at_1280_x_820_the_mask_and_outline_panels_fit_without_scrolling(
    make_window, qtbot, ui, small_photo
):
    from PySide6.QtWidgets import QScrollArea, QTabBar, QToolButton

    window = make_window((1280, 820))
    ui.wait_frames(qtbot, window, lambda: window.open_photo(small_photo))
    for name in ("Sky", "Cat", "Cushion", "Table"):
        window.objects.add(name)
    tabs = next(t for t in window.findChildren(QTabBar) if t.count() == 3)
    assert [tabs.tabText(i) for i in range(3)] == ["Tone", "Mask ρ", "Presets"]
    assert tabs.tabText(tabs.currentIndex()) == "Tone"  # in front at first
    window.mask.tool_actions["max"].trigger()  # a mask tool brings its panel forward
    qtbot.waitUntil(lambda: tabs.tabText(tabs.currentIndex()) == "Mask ρ")
    scroll = window.docks["mask"].findChild(QScrollArea)
    qtbot.waitUntil(lambda: scroll.viewport().width() == window.mask.width())  # laid out
    ui.screenshot(window, "mask_1280")
    for name in ("mask", "outline"):
        scroll = window.docks[name].findChild(QScrollArea)
        assert scroll.verticalScrollBar().maximum() == 0, name
    assert window.outline.isVisible()  # the Outline panel stays in view below
    panel = window.objects_panel
    view = window.docks["mask"].findChild(QScrollArea).viewport()
    for widget in (
        window.mask.size,
        window.mask.opacity,
        panel.list,
        panel.add_button,
        panel.remove_button,
        panel.findChild(QToolButton, "lowerObject"),
        panel.salient_button,
        panel.findChild(QToolButton, "tool_select"),
    ):
        corner = widget.mapTo(view, widget.rect().bottomRight())
        assert widget.isVisible() and view.rect().contains(corner), widget.objectName()


@pytest.mark.parametrize("name", ["drawing.psd", "drawing.ora", "drawing.png"])
def test_exports_show_their_progress(opened, qtbot, tmp_path, ui, name):
    bar, seen = opened.status.progress, []
    # an edit, rendered before the export (which renders on its own, beside the
    # full-size render: that one's progress would take the bar after the export's)
    ui.wait_frames(qtbot, opened, lambda: opened.tone.kappa.setValue(0.3))
    opened.files.progressed.connect(  # (on the GUI thread, after the status bar took it)
        lambda *step: seen.append((*step, bar.isVisible())), Qt.ConnectionType.QueuedConnection
    )
    with qtbot.waitSignal(opened.files.exported, timeout=30000):
        if name.endswith(".png"):
            opened.files.export_drawing(tmp_path / name)
        else:
            opened.files.export_layers(tmp_path / name)
    qtbot.waitUntil(lambda: seen[-1][1:3] == (1, 1))  # the last one delivered
    assert seen[0][:3] == (f"Exporting {name}…", 0, 0)  # a busy bar at once
    running = [s for s in seen[:-1] if s[1] < s[2] or s[2] == 0]
    assert running and all(visible for *_, visible in running[1:])
    if name != "drawing.png":  # each layer written is a step
        layers = [s for s in seen if s[0].endswith(": layers")]
        assert [s[1] for s in layers] == list(range(1, layers[0][2] + 1))
    assert any(": tone" in s[0] or ": drawing" in s[0] for s in seen)  # the render's stages
    assert seen[-1][1:3] == (1, 1) and not bar.isVisible()  # gone at the end


def test_one_bad_stored_setting_costs_that_value_only_with_a_note(make_window, settings):
    settings.setValue("params/kappa", 0.3)
    settings.setValue("params/gamma", 99.0)  # out of range
    settings.setValue("params/neighborhood", "wide")  # of another type
    settings.setValue("params/saturation", "vivid")  # from another version
    settings.setValue("brush/hardness", "nan")
    window = make_window()
    params = window.document.params
    assert params.kappa == 0.3  # kept
    assert (params.gamma, params.neighborhood, params.saturation) == (2.0, 5, "paper")
    assert window.brush.hardness == 0.5
    note = window.status.currentMessage()
    assert "The saved gamma 99.0 could not be used: it is 2.0" in note
    assert "neighborhood 'wide'" in note and "saturation 'vivid'" in note and "hardness" in note
    assert "kappa" not in note and "\n" not in note


def test_the_settings_of_discarded_work_do_not_come_back(make_window, qtbot, ui, photo, tmp_path):
    from PySide6.QtWidgets import QMessageBox

    def close_discarding(window):
        assert not window.close()
        box = window.files.prompt
        qtbot.waitUntil(box.isVisible)
        box.button(QMessageBox.StandardButton.Discard).click()
        assert not window.isVisible()

    first = make_window()
    ui.wait_frames(qtbot, first, lambda: first.open_photo(photo))
    first.tone.kappa.setValue(0.323)
    qtbot.waitUntil(lambda: first.document.params.kappa == 0.323)
    close_discarding(first)
    second = make_window()
    assert second.document.params.kappa == 0.15 and second.tone.kappa.value() == 0.15

    # saved, then changed and discarded: the next start has the saved settings
    ui.wait_frames(qtbot, second, lambda: second.open_photo(photo))
    second.tone.kappa.setValue(0.2)
    qtbot.waitUntil(lambda: second.document.params.kappa == 0.2)
    with qtbot.waitSignal(second.files.saved, timeout=10000):
        second.files.write_project(tmp_path / "kept.pencil")
    second.tone.kappa.setValue(0.323)
    qtbot.waitUntil(lambda: second.document.params.kappa == 0.323)
    close_discarding(second)
    assert make_window().document.params.kappa == 0.2
