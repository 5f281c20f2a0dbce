"""Editing: sliders, brush strokes, undo and redo, stale renders."""

import numpy as np
import pytest
from PySide6.QtCore import QPointF, Qt
from PySide6.QtGui import QKeySequence

from pencilstudio.core.noise import estimate_noise
from pencilstudio.core.outline import gray
from pencilstudio.gui.board import meets
from pencilstudio.gui.panels.outline_panel import noise_text
from pencilstudio.io.images import load_image


def drag_slider(slider, values):
    """A slider drag as the user makes it: press, move through values, release."""
    slider.sliderPressed.emit()
    for value in values:
        slider.setValue(value)
    slider.sliderReleased.emit()


def test_kappa_drag_moves_the_curve_and_the_preview_as_one_undo_step(opened, qtbot, ui):
    r = opened.renderer
    plot = opened.tone.plot
    curve_before = plot.curve.copy()
    light_before = opened.canvas.preview.array.mean()
    ui.wait_frames(
        qtbot, opened, lambda: drag_slider(opened.tone.kappa, [0.2, 0.25, 0.3, 0.35, 0.4])
    )
    assert opened.document.params.kappa == pytest.approx(0.4)
    qtbot.waitUntil(lambda: plot.curve_kappa == pytest.approx(0.4), timeout=5000)
    assert (plot.curve[1:-1] < curve_before[1:-1]).all()  # a larger kappa is darker
    assert plot.hist_out is not None and plot.hist_in is not None
    assert opened.canvas.preview.array.mean() < light_before
    assert r.latest["preview"] == r.generation
    ui.screenshot(opened, "kappa_drag")
    assert opened.undo.count() == 1
    ui.wait_frames(qtbot, opened, opened.undo.undo)
    assert opened.document.params.kappa == pytest.approx(0.15)
    assert opened.tone.kappa.value() == pytest.approx(0.15)
    assert opened.canvas.preview.array.mean() == pytest.approx(light_before, abs=0.5)
    opened.undo.redo()
    assert opened.document.params.kappa == pytest.approx(0.4)


def test_two_drags_are_two_steps(opened):
    drag_slider(opened.outline.gamma, [2.5, 3.0])
    drag_slider(opened.outline.gamma, [3.5])
    drag_slider(opened.tone.kappa, [0.2])
    assert opened.undo.count() == 3
    opened.undo.undo()
    opened.undo.undo()
    assert opened.document.params.gamma == pytest.approx(3.0)
    assert opened.outline.gamma.value() == pytest.approx(3.0)


def test_neighborhood_takes_odd_values_only(opened):
    spin = opened.outline.neighborhood
    spin.stepUp()
    assert opened.document.params.neighborhood == 7
    spin.lineEdit().selectAll()
    spin.lineEdit().insert("10")
    spin.interpretText()
    spin.editingFinished.emit()
    assert opened.document.params.neighborhood % 2 == 1


def test_preview_neighborhood_is_scaled_to_look_like_the_full_render(opened):
    r = opened.renderer
    scale = r.preview_scale
    assert scale < 1
    opened.outline.neighborhood.setValue(11)
    request = r.threads["preview"]._pending or r.threads["preview"]._base
    assert request.params.neighborhood < 11
    assert request.params.neighborhood % 2 == 1


def test_a_noisy_photo_is_measured_and_the_noise_setting_undoes(window, qtbot, ui, noisy_photo):
    panel = window.outline
    shown = ui.wait_frames(qtbot, window, lambda: window.open_photo(noisy_photo))
    qtbot.waitUntil(lambda: panel.noise_estimate.text() != noise_text(None), timeout=5000)
    sigma = estimate_noise(gray(load_image(noisy_photo)))
    assert 0.03 < sigma < 0.04
    assert panel.noise_estimate.text() == f"Measured noise: {100 * sigma:.1f} %"
    robust = shown["preview"].layers["outline_strength"].mean()
    ui.screenshot(window, "noise_auto")

    mode = panel.noise_mode
    off = ui.wait_frames(qtbot, window, lambda: mode.setCurrentIndex(mode.findText("Off")))
    assert window.document.params.denoise == "off"
    assert off["preview"].layers["outline_strength"].mean() > 1.5 * robust  # the grain draws
    assert panel.noise_strength.isHidden()

    mode.setCurrentIndex(mode.findText("Strength"))  # starts from the measured level
    assert not panel.noise_strength.isHidden()
    assert window.document.params.denoise == pytest.approx(sigma, abs=5e-4)
    panel.noise_strength.setValue(6.0)
    assert window.document.params.denoise == pytest.approx(0.06)
    ui.screenshot(window, "noise_strength")
    assert window.undo.count() == 3  # Off, Strength, 6 %
    window.undo.undo()
    assert mode.currentText() == "Strength" and panel.noise_strength.value() == pytest.approx(
        100 * sigma, abs=0.05
    )
    window.undo.undo()
    assert window.document.params.denoise == "off" and mode.currentText() == "Off"
    window.undo.undo()
    assert window.document.params.denoise == "auto" and mode.currentText() == "Auto"
    assert panel.noise_strength.isHidden()
    for _ in range(3):
        window.undo.redo()
    assert panel.noise_strength.value() == pytest.approx(6.0)


def test_a_clean_photo_measures_low_noise(opened, qtbot):
    estimate = opened.outline.noise_estimate
    qtbot.waitUntil(lambda: estimate.text().startswith("Measured noise: low"), timeout=5000)


def test_the_window_shape_is_one_undo_step(opened, qtbot, ui):
    shape = opened.outline.shape
    ui.wait_frames(qtbot, opened, lambda: shape.setCurrentIndex(shape.findData("round")))
    assert opened.document.params.neighborhood_shape == "round"
    opened.undo.undo()
    assert opened.document.params.neighborhood_shape == "square"
    assert shape.currentData() == "square"


def paint_stroke(window, qtbot, ui, points, tool="min"):
    window.set_tool(tool)
    canvas = window.canvas
    widget_points = [canvas.to_widget(QPointF(*p)) for p in points]
    return ui.wait_frames(qtbot, window, lambda: ui.drag(canvas, widget_points))


def tile_frames(window) -> list:
    """The tile frames the renderer passes on from now (a list that fills)."""
    frames = []
    window.renderer.frameReady.connect(lambda f: f.key is not None and frames.append(f))
    return frames


def rho_at(frames, y: int, x: int) -> float:
    """rho at the photo pixel (y, x), from the last of ``frames`` (tiles) over it."""
    frame = next(f for f in reversed(frames) if meets(f.box, (y, y + 1, x, x + 1)))
    rho = frame.layers["rho"]
    return 1.0 if rho is None else float(rho[y - frame.box[0], x - frame.box[2]])


def test_a_stroke_changes_rho_and_the_drawing_only_near_it(opened, qtbot, ui):
    """At 100 %: the tiles the stroke touched are rendered again, from their stages
    after rho; the others stay as they were; undo brings the drawing back."""
    opened.brush.update(size=40, hardness=1.0, opacity=1.0)
    ui.look_at(qtbot, opened, 500, 310)
    board = opened.renderer.board
    before = dict(board.tiles)
    images = {k: t.image.copy() for k, t in before.items()}
    frames = tile_frames(opened)
    shown = paint_stroke(opened, qtbot, ui, [(300, 300), (500, 320), (700, 300)])
    stroke = (300 - 21, 321 + 21, 300 - 21, 700 + 21)
    assert frames and all(meets(f.box, stroke) for f in frames)
    assert all(set(f.computed) <= {"rho", "strength", "outline", "drawing"} for f in frames)
    for key, tile in before.items():
        assert (board.tiles[key] is tile) != meets(tile.box, stroke)  # only those redone
    assert rho_at(frames, 310, 500) == 0.0 and rho_at(frames, 265, 500) == 1.0
    ui.assert_tiles_are_the_drawing(opened)
    assert opened.undo.count() == 1 and opened.undo.text(0).startswith("Paint")
    preview = shown["preview"]
    assert set(preview.computed) <= {"rho", "strength", "outline", "drawing"}
    ui.screenshot(opened, "stroke")

    ui.wait_frames(qtbot, opened, opened.undo.undo)
    assert (opened.document.paint.array()[..., 1] == 0).all()
    for key, image in images.items():
        np.testing.assert_array_equal(board.tiles[key].image, image)
    ui.wait_frames(qtbot, opened, opened.undo.redo)
    assert rho_at(frames, 310, 500) == 0.0
    ui.assert_tiles_are_the_drawing(opened)


def test_eraser_clear_and_invert(opened, qtbot, ui):
    opened.brush.update(size=60, hardness=1.0)
    paint_stroke(opened, qtbot, ui, [(200, 200), (400, 200)])
    paint_stroke(opened, qtbot, ui, [(300, 200)], tool="erase")
    paint = opened.document.paint.array()
    assert paint[200, 300, 1] == 0.0 and paint[200, 220, 1] == 1.0
    ui.wait_frames(qtbot, opened, opened.mask.clear_action.trigger)
    assert (opened.document.paint.array()[..., 1] == 0).all()
    ui.look_at(qtbot, opened, 600, 450)
    frames = tile_frames(opened)
    ui.wait_frames(qtbot, opened, opened.mask.invert_action.trigger)
    assert frames and all((f.layers["rho"] == 0).all() for f in frames)
    ui.assert_tiles_are_the_drawing(opened)
    assert opened.undo.count() == 4
    opened.undo.undo()
    assert (opened.document.paint.array()[..., 1] == 0).all()


def tiles(layer):
    """Position -> tile object of a layer (to see what a step swapped)."""
    return {key: layer.get(key) for key in layer.keys()}


def same(a, b) -> bool:
    return a.keys() == b.keys() and all(a[k] is b[k] for k in a)


def test_invert_is_a_step_of_tiles_and_undo_and_redo_stay_exact(opened, qtbot, ui):
    """Invert replaces every tile of the paint layer; undo puts the very tiles
    back (no pixel copied), the strokes before it still undo, and the drawings
    match."""
    w = opened
    w.brush.update(size=50, hardness=0.5, opacity=0.7)
    ui.look_at(qtbot, w, 420, 300)  # (at 100 %: the strokes below are in view)

    def drawn():
        return {box: t.image.copy() for box, t in ui.shown_tiles(w).items()}

    paint_stroke(w, qtbot, ui, [(200, 200), (420, 260)])
    drawing = drawn()
    layer = w.document.paint
    painted, before = layer.array(), tiles(layer)
    frames = tile_frames(w)
    ui.wait_frames(qtbot, w, w.mask.invert_action.trigger)
    inverted = layer.array()
    assert w.document.paint is layer and (inverted[..., 1] == 1).all()
    assert w.undo.text(w.undo.index() - 1) == "Invert ρ"
    # painted toward 0 at opacity 0.7 (rho 0.3): 0.7 now
    assert inverted[230, 310, 0] == pytest.approx(0.7, abs=1e-5)
    assert rho_at(frames, 230, 310) == pytest.approx(0.7, abs=1e-5)
    paint_stroke(w, qtbot, ui, [(600, 400), (650, 420)], tool="max")
    last, after = drawn(), layer.array()

    ui.wait_frames(qtbot, w, w.undo.undo)  # the second stroke, in the inverted layer
    ui.wait_frames(qtbot, w, w.undo.undo)  # the invert
    assert same(tiles(layer), before)
    np.testing.assert_array_equal(layer.array(), painted)
    assert drawn().keys() == drawing.keys()
    for box, image in drawn().items():
        np.testing.assert_array_equal(image, drawing[box])
    w.undo.undo()
    assert not layer.array().any()
    w.undo.redo()
    ui.wait_frames(qtbot, w, w.undo.redo)
    ui.wait_frames(qtbot, w, w.undo.redo)
    np.testing.assert_array_equal(layer.array(), after)
    for box, image in drawn().items():
        np.testing.assert_array_equal(image, last[box])
    ui.assert_tiles_are_the_drawing(w)


def test_tiles_at_the_corners_and_borders_are_the_whole_drawing_with_paint_and_objects(
    opened, qtbot, ui
):
    """With rho paint and two overlapping objects reaching the photo's borders, the
    tiles on screen at 100 % over each corner, the middle of each border and the
    centre hold the bits of the same boxes of the drawing rendered whole."""
    w = opened
    h, wd = w.document.shape[:2]
    ui.look_at(qtbot, w, 150, 150)
    w.brush.update(size=160, hardness=0.5, opacity=0.7)
    paint_stroke(w, qtbot, ui, [(0, 40), (200, 120), (420, 60)])
    w.objects.add()
    paint_stroke(w, qtbot, ui, [(20, 0), (160, 200), (300, 420)], tool="object")
    w.objects.add()
    paint_stroke(w, qtbot, ui, [(240, 60), (120, 260), (0, 300)], tool="object")
    assert len(w.document.objects) == 2 and w.document.paint is not None
    fresh = ui.fresh_drawing(w.document)
    checked = 0
    for x in (0, wd / 2, wd):
        for y in (0, h / 2, h):
            ui.look_at(qtbot, w, x, y)
            checked += ui.assert_tiles_are_the_drawing(w, fresh)
    assert checked >= 9


def test_invert_with_paint_and_objects_is_1_minus_the_whole_rho(opened, qtbot, ui, monkeypatch):
    """Invert, its rho made in bands of tile rows (four here) straight into tiles,
    gives the layer of the whole rho rendered at once and inverted: value 1 - rho
    at full coverage, over rho paint and two overlapping objects reaching the
    borders; the tiles on screen are then the drawing rendered whole."""
    from pencilstudio import engine

    w = opened
    monkeypatch.setattr(engine, "BAND_PIXELS", 2 * 128 * w.document.shape[1])
    w.brush.update(size=160, hardness=0.5, opacity=0.7)
    ui.look_at(qtbot, w, 150, 150)
    paint_stroke(w, qtbot, ui, [(0, 40), (200, 120), (420, 60)])
    w.objects.add()
    paint_stroke(w, qtbot, ui, [(20, 0), (160, 200), (300, 420)], tool="object")
    w.objects.add()
    paint_stroke(w, qtbot, ui, [(240, 60), (120, 260), (0, 300)], tool="object")
    state = w.document.snapshot()
    rho = engine.render(state.sources, state.params, ("rho",))["rho"]
    assert rho is not None and rho.min() == 0 and ((0 < rho) & (rho < 1)).any()  # (both shape it)
    ui.wait_frames(qtbot, w, w.mask.invert_action.trigger)
    layer = w.document.paint.array()
    np.testing.assert_array_equal(layer[..., 0], 1.0 - rho)
    assert (layer[..., 1] == 1.0).all()
    ui.look_at(qtbot, w, 150, 150)
    assert ui.assert_tiles_are_the_drawing(w) > 0


def test_brush_size_keys_and_overlay_key(opened, qtbot):
    opened.brush.update(size=40)
    opened.mask.grow_action.trigger()
    assert opened.brush.size == 50 and opened.mask.size.value() == 50
    opened.mask.shrink_action.trigger()
    assert opened.brush.size == 40
    assert opened.mask.overlay_action.shortcut() == QKeySequence("M")
    assert opened.mask.grow_action.shortcut() == QKeySequence("]")
    assert opened.canvas.overlay_visible and opened.mask.overlay.isChecked()  # at first
    opened.mask.overlay_action.trigger()
    assert not opened.canvas.overlay_visible and not opened.mask.overlay.isChecked()
    assert opened.canvas.overlay_opacity == pytest.approx(0.5)
    opened.mask.overlay_opacity.setValue(80)
    assert opened.canvas.overlay_opacity == pytest.approx(0.8)


def test_m_and_the_toolbar_toggle_agree_whatever_tool_is_chosen(
    opened, make_window, settings, qtbot
):
    from PySide6.QtWidgets import QToolBar

    w = opened
    button = w.findChild(QToolBar, "toolsBar").widgetForAction(w.mask.overlay_action)
    w.activateWindow()
    qtbot.waitUntil(w.isActiveWindow)
    w.canvas.setFocus()

    def shown():
        states = {w.canvas.overlay_visible, button.isChecked(), w.mask.overlay.isChecked()}
        assert len(states) == 1  # the canvas, the toolbar and the panel say the same
        return states.pop()

    assert shown()
    qtbot.keyClick(w.canvas, "m")
    assert not shown()
    qtbot.keyClick(w.canvas, "b")  # a rho brush leaves the overlay as M left it
    assert w.canvas.tool == "brush" and not shown()
    assert "M shows" in w.status.currentMessage()
    qtbot.keyClick(w.canvas, "m")  # M shows it, as the README says
    assert shown()
    qtbot.keyClick(w.canvas, "n")
    qtbot.keyClick(w.canvas, "s")
    assert shown()
    qtbot.keyClick(w.canvas, "m")
    w.close()
    assert not make_window(settings=settings).mask.overlay_action.isChecked()  # remembered


def test_estimate_from_saliency_is_an_undoable_parameter(opened, qtbot, ui):
    ui.look_at(qtbot, opened, 600, 450)
    frames = tile_frames(opened)
    shown = ui.wait_frames(qtbot, opened, opened.mask.auto_action.trigger)
    assert opened.document.params.auto_mask
    assert "saliency" in shown["preview"].computed
    assert "saliency_map" in frames[0].computed  # (once, by the first tile of the state)
    assert all("saliency_map" not in f.computed for f in frames[1:])
    ui.assert_tiles_are_the_drawing(opened)
    ui.screenshot(opened, "saliency")
    opened.undo.undo()
    assert not opened.document.params.auto_mask
    assert not opened.mask.auto_action.isChecked()


def test_a_stale_render_is_dropped(opened, qtbot):
    import threading

    r = opened.renderer
    thread = r.threads["preview"]
    raw, shown = [], []
    thread.frameReady.connect(lambda f: raw.append(f.generation))
    r.frameReady.connect(lambda f: shown.append((f.channel, f.generation)))
    # hold the kappa 0.3 render at its start until the newer edit has reached the worker
    gate = threading.Event()
    real_run = thread.pipeline.run

    def held_run(*args, **kwargs):
        gate.wait(10)
        return real_run(*args, **kwargs)

    thread.pipeline.run = held_run
    try:
        opened.tone.kappa.setValue(0.3)
        stale = r.generation
        qtbot.waitUntil(lambda: thread.running_generation == stale, timeout=5000)
        opened.tone.kappa.setValue(0.35)  # while the kappa 0.3 render runs
        qtbot.waitUntil(lambda: opened.document.params.kappa == 0.35, timeout=5000)
        qtbot.waitUntil(
            lambda: thread.pending_generation == r.generation, timeout=5000
        )  # the newer request waits
    finally:
        gate.set()
    newest = r.generation
    # (both lists fill from queued calls of one signal: wait for each, or the renderer's
    # slot may have run and the test's not yet)
    qtbot.waitUntil(lambda: ("preview", newest) in shown and newest in raw, timeout=10000)
    assert ("preview", stale) not in shown
    assert stale not in raw  # cancelled at its first stage boundary, never finished
    assert raw[-1] == newest


@pytest.mark.parametrize("view", ["tone", "outline", "outline_strength", "rho"])
def test_view_switch_shows_each_layer(opened, qtbot, ui, view):
    drawing = opened.canvas.preview.array.copy()
    shown = ui.wait_frames(qtbot, opened, lambda: opened.view_actions[view].trigger())
    assert shown["preview"].view == view
    assert opened.outline.view.currentData() == view
    assert not np.array_equal(opened.canvas.preview.array, drawing)
    ui.screenshot(opened, f"view_{view}")


def test_texture_choice(opened, qtbot, ui):
    textures = opened.tone.textures
    none = next(
        textures.item(i)
        for i in range(textures.count())
        if textures.item(i).data(Qt.ItemDataRole.UserRole) == "none"
    )
    shown = ui.wait_frames(qtbot, opened, lambda: textures.itemClicked.emit(none))
    assert opened.document.params.texture == "none"
    assert "texture" in shown["preview"].computed


def test_texture_strength_drag_is_one_undo_step_and_keeps_the_strokes(opened, qtbot, ui):
    drawing = opened.canvas.preview.array.copy()
    shown = ui.wait_frames(
        qtbot, opened, lambda: drag_slider(opened.tone.strength, [0.8, 0.5, 0.2])
    )
    assert opened.document.params.texture_strength == pytest.approx(0.2)
    computed = shown["preview"].computed
    assert "texture" in computed and "strokes" not in computed and "canvas" not in computed
    assert not np.array_equal(opened.canvas.preview.array, drawing)
    assert opened.undo.count() == 1
    opened.undo.undo()
    assert opened.document.params.texture_strength == 1.0
    assert opened.tone.strength.value() == pytest.approx(1.0)


def test_stroke_direction_and_angle_are_edits(opened, qtbot, ui):
    tone = opened.tone
    fixed = tone.direction.findData("fixed")
    shown = ui.wait_frames(qtbot, opened, lambda: tone.direction.setCurrentIndex(fixed))
    assert opened.document.params.texture_direction == "fixed"
    assert "strokes" in shown["preview"].computed
    tone.angle.setValue(30)
    assert opened.document.params.texture_angle == 30.0
    assert opened.undo.count() == 2
    opened.undo.undo()
    opened.undo.undo()
    assert opened.document.params.texture_direction == "follow"
    assert tone.direction.currentData() == "follow" and tone.angle.value() == 45


def test_without_a_texture_its_controls_are_off(opened, qtbot, ui):
    tone = opened.tone
    controls = (tone.strength, tone.direction, tone.angle)
    assert all(c.isEnabled() for c in controls)
    tone.textureChosen.emit("none")
    assert not any(c.isEnabled() for c in controls)
    opened.undo.undo()
    assert all(c.isEnabled() for c in controls)


def test_the_tone_panel_fits_the_default_window_with_an_own_texture(
    make_window, qtbot, ui, small_photo, tmp_path
):
    from PIL import Image

    own = tmp_path / "my own paper texture.png"
    Image.fromarray(np.full((64, 64), 200, np.uint8)).save(own)
    window = make_window((1280, 820))
    ui.wait_frames(qtbot, window, lambda: window.open_photo(small_photo))
    window.tone.textureChosen.emit(str(own))
    qtbot.waitUntil(lambda: window.tone.textures.count() == 6, timeout=5000)
    strip = window.tone.textures
    assert strip.horizontalScrollBar().maximum() == 0
    cell = strip.gridSize().width()
    metrics = strip.fontMetrics()
    for i in range(strip.count() - 1):  # the bundled names are shown whole
        item = strip.item(i)
        assert metrics.horizontalAdvance(item.text()) < cell, item.text()
        assert strip.visualItemRect(item).bottom() < strip.viewport().height()
    scroll = window.docks["tone"].widget()
    assert scroll.verticalScrollBar().maximum() == 0  # the whole panel shows
    ui.screenshot(window, "tone_own_texture")


def test_during_a_drag_previews_are_paced_to_the_renders(opened, qtbot):
    import threading

    r = opened.renderer
    thread = r.threads["preview"]
    sent, rendered = [], []
    submit = thread.submit
    thread.submit = lambda request: (sent.append(request.generation), submit(request))
    thread.frameReady.connect(lambda frame: rendered.append(frame.generation))
    # the drag's first preview renders slower than the hand moves: it is held
    running, gate = threading.Event(), threading.Event()
    real_run = thread.pipeline.run

    def held_run(*args, **kwargs):
        if not running.is_set():
            running.set()
            gate.wait(10)
        return real_run(*args, **kwargs)

    thread.pipeline.run = held_run
    slider = opened.tone.kappa
    slider.sliderPressed.emit()
    try:
        slider.setValue(0.2)
        # (served events: the request may wait for the settling of the render before,
        # which only this thread can take in)
        qtbot.waitUntil(running.is_set, timeout=10000)
        for value in (0.21, 0.22, 0.23, 0.24, 0.25):  # while it renders
            slider.setValue(value)
        assert len(sent) == 1  # held back, not sent to cancel the running render
    finally:
        gate.set()
    slider.sliderReleased.emit()
    qtbot.waitUntil(lambda: bool(rendered) and rendered[-1] == r.generation, timeout=10000)
    # a request was sent only once the previous one had finished: none was cancelled
    assert sent == rendered and len(sent) == 2
    assert opened.document.params.kappa == pytest.approx(0.25)
    assert opened.undo.count() == 1


def test_the_curve_is_solved_off_the_gui_thread(window, qtbot):
    plot = window.tone.plot
    plot.set_kappa(0.271)
    assert plot.kappa == 0.271 and plot.curve_kappa != 0.271  # not solved in the call
    qtbot.waitUntil(lambda: plot.curve_kappa == 0.271, timeout=5000)
    from pencilstudio.core.tone import curve_coefficients, lightness_curve

    a, b = curve_coefficients(0.271)
    assert plot.curve[64] == pytest.approx(lightness_curve(0.5, a, b))


def test_typing_a_number_is_not_taken_by_the_single_key_shortcuts(opened, qtbot):
    from PySide6.QtTest import QTest

    spin = opened.outline.neighborhood
    spin.setFocus()
    spin.selectAll()
    QTest.keyClicks(spin, "13")
    QTest.keyClick(spin, Qt.Key.Key_Return)
    assert opened.document.params.neighborhood == 13
    assert opened.renderer.view == "drawing"  # "1" and "3" are also view shortcuts
    opened.canvas.setFocus()
    QTest.keyClick(opened.canvas, Qt.Key.Key_3)
    assert opened.renderer.view == "outline"


def test_a_bad_texture_file_says_why_and_changes_nothing(opened, tmp_path):
    bad = tmp_path / "texture.png"
    bad.write_bytes(b"not an image")
    before = opened.document.params
    opened.tone.textureChosen.emit(str(bad))
    assert "texture.png" in opened.last_error.text()
    assert opened.document.params == before
    assert opened.undo.count() == 0
    current = opened.tone.textures.currentItem()
    assert current.data(Qt.ItemDataRole.UserRole) == before.texture
    opened.last_error.close()


def test_an_own_texture_is_chosen_in_a_dialog_that_remembers_its_folder(
    opened, qtbot, ui, tmp_path
):
    from PIL import Image

    own = tmp_path / "paper.png"
    Image.fromarray(np.full((64, 64), 200, np.uint8)).save(own)
    button = opened.tone.texture_file
    qtbot.mouseClick(button, Qt.MouseButton.LeftButton)  # returns: the dialog does not block
    ui.answer_file(qtbot, own)
    assert opened.document.params.texture == str(own)
    qtbot.mouseClick(button, Qt.MouseButton.LeftButton)
    assert ui.file_dialog(qtbot).directory().absolutePath() == str(tmp_path)
    ui.answer_file(qtbot, None)
    assert opened.document.params.texture == str(own) and opened.undo.count() == 1


def test_at_100_percent_a_gamma_drag_redraws_the_tiles_from_their_fusion(opened, qtbot, ui):
    """No pause before the full resolution: each value's tiles are asked for at
    once (paced to the renders while the hand moves), and each tile of a new gamma
    recomputes the fusion alone."""
    r = opened.renderer
    ui.look_at(qtbot, opened, 600, 450)
    frames = tile_frames(opened)
    gamma = opened.outline.gamma
    ui.wait_frames(qtbot, opened, lambda: drag_slider(gamma, [2.2, 2.4, 2.6]))
    assert r.latest["full"] == r.generation
    assert frames and all(f.computed == ("drawing",) for f in frames)
    assert {f.key for f in frames if f.generation == r.generation} == set(r.wanted())
    ui.assert_tiles_are_the_drawing(opened)


def test_clear_empties_the_layer_and_undo_brings_its_tiles_back(opened, qtbot, ui):
    """After an invert the paint covers everything: Clear leaves every tile empty
    (the step keeps the tiles it replaced, no copy), undo puts them back, and the
    strokes before still undo."""
    w = opened
    w.brush.update(size=50, hardness=0.5, opacity=0.7)
    paint_stroke(w, qtbot, ui, [(200, 200), (420, 260)])
    layer = w.document.paint
    ui.wait_frames(qtbot, w, w.mask.invert_action.trigger)
    kept, inverted = layer.array(), tiles(layer)
    ui.look_at(qtbot, w, 300, 230)
    frames = tile_frames(w)
    ui.wait_frames(qtbot, w, w.mask.clear_action.trigger)
    assert len(layer) == 0 and w.undo.text(w.undo.index() - 1) == "Clear ρ paint"
    assert frames and all(f.layers["rho"] is None or (f.layers["rho"] == 1).all() for f in frames)
    assert not w.document.snapshot().sources.rho_paint.any()
    w.undo.undo()
    assert same(tiles(layer), inverted)
    np.testing.assert_array_equal(layer.array(), kept)
    w.undo.undo()
    w.undo.undo()
    assert w.document.paint is layer and len(layer) == 0
    for _ in range(3):
        w.undo.redo()
    assert len(layer) == 0


def test_the_first_rho_one_stroke_where_rho_is_one_everywhere_says_why_nothing_changes(
    opened, qtbot, ui
):
    tip = opened.mask.tool_actions["max"].toolTip()
    assert "ρ is 1 everywhere until saliency or objects lower it" in tip
    opened.status.clearMessage()
    paint_stroke(opened, qtbot, ui, [(300, 300), (500, 320)], tool="max")
    hint = opened.status.currentMessage()
    assert hint.startswith("ρ is 1 everywhere") and "paint ρ → 0 where the background is" in hint
    opened.status.clearMessage()
    paint_stroke(opened, qtbot, ui, [(300, 400), (500, 420)], tool="max")
    assert opened.status.currentMessage() == ""  # once


def test_no_rho_one_hint_where_something_lowers_rho(opened, qtbot, ui):
    ui.wait_frames(qtbot, opened, lambda: opened.mask.auto_action.setChecked(True))
    opened.status.clearMessage()
    paint_stroke(opened, qtbot, ui, [(300, 300), (500, 320)], tool="max")
    assert not opened.status.currentMessage().startswith("ρ is 1")
