"""The canvas: zoom, pan, before/after, what it paints from (the preview, the tiles)."""

import contextlib

import cv2
import numpy as np
import pytest
from PySide6.QtCore import QEvent, QPoint, QPointF, Qt
from PySide6.QtGui import QKeySequence, QRegion
from PySide6.QtTest import QTest
from skimage import data

from pencilstudio.gui.canvas import BACKGROUND


def test_fit_and_actual_size(opened):
    canvas = opened.canvas
    rect = canvas.image_rect()
    assert rect.width() <= canvas.width() and rect.height() <= canvas.height()
    assert max(rect.width() / canvas.width(), rect.height() / canvas.height()) > 0.9
    opened.actual_action.trigger()
    assert canvas.zoom == pytest.approx(1.0)
    assert "100%" in opened.status.zoom.text()
    opened.fit_action.trigger()
    assert canvas.image_rect() == rect


def test_ctrl_wheel_zooms_about_the_cursor(opened, ui):
    canvas = opened.canvas
    anchor = QPointF(canvas.width() * 0.3, canvas.height() * 0.6)
    under = canvas.to_image(anchor)
    zoom = canvas.zoom
    ui.wheel(canvas, anchor, 2)
    assert canvas.zoom == pytest.approx(zoom * 2**0.5)  # a notch is 2^(1/4)
    after = canvas.to_image(anchor)
    assert after.x() == pytest.approx(under.x()) and after.y() == pytest.approx(under.y())
    ui.wheel(canvas, anchor, -2)
    assert canvas.zoom == pytest.approx(zoom)


def test_zoom_shortcuts(opened):
    zoom = opened.canvas.zoom
    assert QKeySequence("Ctrl+=") in opened.zoom_in_action.shortcuts()
    assert opened.zoom_out_action.shortcut() == QKeySequence("Ctrl+-")
    opened.zoom_in_action.trigger()
    assert opened.canvas.zoom > zoom
    opened.zoom_out_action.trigger()
    opened.zoom_out_action.trigger()
    assert opened.canvas.zoom < zoom


def test_middle_drag_and_space_drag_pan(opened, qtbot, ui):
    canvas = opened.canvas
    opened.set_tool("min")  # the brush is on: plain left-drag would paint
    start = canvas.to_image(QPointF(100, 100))
    ui.drag(canvas, [QPointF(200, 200), QPointF(260, 230)], Qt.MouseButton.MiddleButton)
    moved = canvas.to_image(QPointF(100, 100))
    assert moved.x() == pytest.approx(start.x() - 60 / canvas.zoom)
    assert moved.y() == pytest.approx(start.y() - 30 / canvas.zoom)
    canvas.setFocus()
    QTest.keyPress(canvas, Qt.Key.Key_Space)
    ui.drag(canvas, [QPointF(200, 200), QPointF(150, 200)])
    QTest.keyRelease(canvas, Qt.Key.Key_Space)
    again = canvas.to_image(QPointF(100, 100))
    assert again.x() == pytest.approx(moved.x() + 50 / canvas.zoom)
    assert opened.document.paint is None  # nothing was painted


def test_zoomed_out_it_paints_the_preview_and_zoomed_in_the_tiles_of_the_view(opened, qtbot, ui):
    canvas, r = opened.canvas, opened.renderer
    assert canvas.preview.width < opened.document.image.shape[1]
    assert canvas.shown_tiles() == [] and r.wanted() == []  # at Fit, nothing at full size
    ui.wait_frames(qtbot, opened, lambda: canvas.set_zoom(1.0), edit=False)
    tiles = canvas.shown_tiles()
    y0, y1, x0, x1 = canvas.view_box()
    covered = np.zeros((y1 - y0, x1 - x0), bool)
    for tile in tiles:  # the view, covered by tiles of level 0
        a0, a1, b0, b1 = tile.box
        assert tile.key[0] == 0 and tile.image.shape[:2] == (a1 - a0, b1 - b0)
        covered[max(a0, y0) - y0 : min(a1, y1) - y0, max(b0, x0) - x0 : min(b1, x1) - x0] = True
    assert covered.all() and len(tiles) == len(r.wanted())
    assert ui.assert_tiles_are_the_drawing(opened) == len(tiles)
    # an edit makes the tiles stale until they are rendered again: the preview shows
    canvas.preview.generation += 1
    assert canvas.shown_tiles() == []


def test_zoomed_in_at_once_the_tiles_show_as_they_land_before_any_preview(window, qtbot, photo, ui):
    """100 % pressed as the photo opens: the tiles of the view reach the screen as
    they land, though no preview is made yet (its worker lent to the test here), and
    the window once the preview follows shows the same pixels over them."""
    canvas, r = window.canvas, window.renderer
    held = contextlib.ExitStack()
    held.enter_context(r.threads["preview"].borrow())  # no preview render starts meanwhile
    try:
        window.open_photo(photo)
        canvas.actual_size()
        qtbot.waitUntil(
            lambda: r.wanted() and all(r.board.current(k, r.generation) for k in r.wanted()),
            timeout=20000,
        )
        assert canvas.preview is None
        assert {t.key for t in canvas.shown_tiles()} == set(r.wanted())
        early = canvas.grab().toImage()
    except BaseException:
        held.close()
        raise
    ui.wait_frames(qtbot, window, held.close)
    assert canvas.preview is not None
    assert ui.assert_tiles_are_the_drawing(window) == len(r.wanted())
    assert canvas.grab().toImage() == early  # the tiles were the drawing, painted
    assert early.pixelColor(canvas.width() // 2, canvas.height() // 2) != BACKGROUND


def test_zoomed_in_before_the_first_preview_the_tiles_go_first(window, qtbot, photo, ui):
    """100 % pressed before the photo's first preview is made: the preview stops (here
    before it starts, its worker lent to the test) and follows the tiles of the view,
    which lie over it (they wait for the test here until the preview has settled)."""
    canvas, r = window.canvas, window.renderer
    order = []
    r.frameReady.connect(lambda frame: order.append(frame.channel))
    with r.threads["full"].borrow():
        with qtbot.waitSignal(r.threads["preview"].settled, timeout=20000):
            with r.threads["preview"].borrow():
                window.open_photo(photo)
                canvas.actual_size()
        assert order == []  # no preview while the tiles wait
    ui.wait_frames(qtbot, window, lambda: None)
    assert order == ["full"] * len(r.wanted()) + ["preview"]
    assert ui.assert_tiles_are_the_drawing(window) == len(r.wanted())


def test_zoomed_in_an_edit_renders_the_tiles_in_view_before_the_preview_under_them(
    opened, qtbot, ui
):
    """The tiles cover the view: the preview of the same edit waits for them, so that
    the cores go to what is seen first (and at Fit, the preview goes at once)."""
    ui.look_at(qtbot, opened, 600, 450)
    r, order = opened.renderer, []
    r.frameReady.connect(lambda frame: order.append((frame.channel, frame.generation)))
    ui.wait_frames(qtbot, opened, lambda: opened.tone.kappa.setValue(0.3))
    channels = [c for c, g in order if g == r.generation]
    assert channels == ["full"] * len(r.wanted()) + ["preview"]
    assert ui.assert_tiles_are_the_drawing(opened) == len(r.wanted())
    opened.canvas.fit()
    order.clear()
    ui.wait_frames(qtbot, opened, lambda: opened.tone.kappa.setValue(0.2))
    assert [c for c, g in order if g == r.generation] == ["preview"]


def test_before_after_split_line_is_draggable(opened, ui):
    canvas = opened.canvas
    opened.compare_action.trigger()
    assert canvas.compare
    shot = canvas.grab().toImage()
    x = round(canvas.split * canvas.width())
    y = canvas.height() // 2 + 40
    left = shot.pixelColor(x - 60, y)
    # left of the line is the photo, right the drawing: the drawing is lighter
    photo = canvas.before_image.pixelColor(*_image_pixel(canvas, x - 60, y))
    assert abs(left.red() - photo.red()) <= 3
    ui.drag(canvas, [QPointF(x, y), QPointF(x - 200, y)])
    assert canvas.split == pytest.approx((x - 200) / canvas.width(), abs=0.01)
    ui.screenshot(opened, "compare")
    opened.compare_action.trigger()
    assert not canvas.compare


def _image_pixel(canvas, x, y):
    p = canvas.to_image(QPointF(x, y))
    scale = canvas.before_image.width() / canvas.image_size[0]
    return int(p.x() * scale), int(p.y() * scale)


def test_brush_cursor_follows_the_brush_size(opened, ui):
    canvas = opened.canvas
    opened.set_tool("max")
    opened.brush.update(size=200)
    assert canvas.brush_radius == 100
    ui.send_mouse(
        canvas,
        QEvent.Type.MouseMove,
        QPointF(300, 300),
        Qt.MouseButton.NoButton,
        Qt.MouseButton.NoButton,
    )
    shot = canvas.grab().toImage()
    r = 100 * canvas.zoom
    ring = shot.pixelColor(round(300 + r), 300)
    inside = shot.pixelColor(300 + round(r / 2), 300)
    assert ring != inside


def test_overlay_tints_where_rho_is_zero(opened, qtbot, ui):
    canvas = opened.canvas
    opened.brush.update(size=200, hardness=1.0)
    opened.set_tool("min")
    points = [canvas.to_widget(QPointF(600, 450))]
    ui.wait_frames(qtbot, opened, lambda: ui.drag(canvas, points))
    assert canvas.overlay_visible  # shown until M hides it
    centre = canvas.to_widget(QPointF(600, 450)).toPoint()
    far = canvas.to_widget(QPointF(100, 100)).toPoint()
    with_overlay = canvas.grab().toImage()
    opened.mask.overlay_action.trigger()
    without = canvas.grab().toImage()
    tinted = with_overlay.pixelColor(centre)
    plain = without.pixelColor(centre)
    assert tinted.red() - tinted.blue() > plain.red() - plain.blue() + 20
    assert with_overlay.pixelColor(far) == without.pixelColor(far)


def test_at_100_percent_the_split_shows_the_photo_at_full_resolution(opened, qtbot, ui):
    canvas = opened.canvas
    ui.wait_frames(qtbot, opened, lambda: canvas.set_zoom(1.0), edit=False)
    opened.compare_action.trigger()
    canvas.split = 0.75
    opened.mask.overlay_action.setChecked(False)
    shot = canvas.grab().toImage()
    image = opened.document.image
    for wx, wy in ((40, 60), (canvas.width() * 0.5, canvas.height() * 0.4)):
        p = canvas.to_image(QPointF(wx, wy))
        colour = shot.pixelColor(round(wx), round(wy))
        expected = image[int(p.y()), int(p.x())].astype(int)  # (as decoded: 8 bits)
        assert abs(colour.red() - expected[0]) <= 1 and abs(colour.blue() - expected[2]) <= 1
    ui.screenshot(opened, "compare_100")


def test_resizing_the_window_re_renders_the_preview_only(opened, qtbot, ui):
    r = opened.renderer
    ui.wait_frames(qtbot, opened, lambda: opened.canvas.set_zoom(1.0), edit=False)
    generation, tiles = r.generation, dict(r.board.tiles)
    old = r.shape
    opened.resize(1300, 900)
    qtbot.waitUntil(lambda: r.shape != old, timeout=5000)
    qtbot.waitUntil(lambda: opened.canvas.preview.array.shape[:2] == r.shape, timeout=10000)
    assert r.generation == generation  # nothing changed but the size
    assert all(r.board.tiles.get(k) is t for k, t in tiles.items())  # the tiles stay
    ui.wait_frames(qtbot, opened, lambda: None, edit=False)  # (those the larger view shows besides)
    assert len(opened.canvas.shown_tiles()) > len(tiles)


def test_mid_zooms_paint_from_tiles_of_a_coarser_level(make_window, qtbot, ui, photo):
    """Between the preview's scale and 1/2, tiles are drawn shrunk by 2: each the
    area average of the same box of the full-size drawing; a stroke redoes those
    it touches."""
    from pencilstudio.gui.worker import shrunk

    window = make_window(size=(700, 500))
    ui.wait_frames(qtbot, window, lambda: window.open_photo(photo))
    canvas = window.canvas
    assert canvas.preview.width / 1200 < 0.45 * 0.98  # so that 0.45 lies past the preview
    ui.wait_frames(qtbot, window, lambda: canvas.set_zoom(0.45), edit=False)
    tiles = canvas.shown_tiles()
    assert tiles and {t.key[0] for t in tiles} == {1}
    fresh = ui.fresh_drawing(window.document)
    for tile in tiles:
        y0, y1, x0, x1 = tile.box
        assert y1 - y0 <= 512 and tile.image.shape[0] == -(-(y1 - y0) // 2)
        np.testing.assert_array_equal(tile.image, shrunk(fresh[y0:y1, x0:x1].copy(), 1))
    window.brush.update(size=60, hardness=1.0)
    window.set_tool("min")
    point = canvas.to_widget(QPointF(600, 450))
    ui.wait_frames(qtbot, window, lambda: ui.drag(canvas, [point]))
    touched = next(
        t for t in canvas.shown_tiles() if t.box[0] <= 450 < t.box[1] and t.box[2] <= 600 < t.box[3]
    )
    y, x = (450 - touched.box[0]) // 2, (600 - touched.box[2]) // 2
    assert touched.overlay[y, x, 3] == 255  # overlay alpha: rho is 0 there
    assert all(t.overlay[..., 3].max() == 0 for t in canvas.shown_tiles() if t.box[1] < 400)


def tile_at(window, qtbot, ui, x: float, y: float):
    return ui.look_at(qtbot, window, x, y)


def test_painted_rho_shows_distinctly_from_the_automatic_value(opened, qtbot, ui):
    """Every stroke shows in the overlay, even rho -> 1 over the default rho = 1:
    blue toward 1, orange toward 0; the automatic zeros (saliency) lighter."""
    canvas = opened.canvas
    opened.brush.update(size=100, hardness=1.0, opacity=1.0)
    ui.wait_frames(qtbot, opened, opened.mask.auto_action.trigger)
    places = {"max": (250, 250), "min": (950, 650)}
    auto = {tool: tile_at(opened, qtbot, ui, *p) for tool, p in places.items()}
    assert 0 < max(t.overlay[..., 3].max() for t in auto.values()) <= 130  # at half strength
    for tool, (x, y) in places.items():
        opened.set_tool(tool)
        tile_at(opened, qtbot, ui, x, y)
        point = [canvas.to_widget(QPointF(x, y))]
        ui.wait_frames(qtbot, opened, lambda p=point: ui.drag(canvas, p))
    ui.screenshot(opened, "rho_paint_overlay")
    for tool, (x, y) in places.items():
        tile = tile_at(opened, qtbot, ui, x, y)
        overlay = tile.overlay.astype(int)  # premultiplied BGRA, full size
        b, g, r, a = overlay[y - tile.box[0], x - tile.box[2]]
        if tool == "max":
            assert a == 255 and b > 200 and r < 60  # painted toward 1: blue, in full
        else:
            assert a == 255 and r == 255 and b < 60  # painted toward 0: orange, in full
        yy, xx = np.mgrid[tile.box[0] : tile.box[1], tile.box[2] : tile.box[3]]
        untouched = (abs(yy - y) > 100) | (abs(xx - x) > 100)
        before = auto[tool].overlay[..., 3]
        assert overlay[..., 3][untouched].max() <= 130  # nothing else at full strength
        assert np.array_equal(overlay[..., 3][untouched], before[untouched])


def test_shrinking_a_window_that_showed_the_whole_photo_brings_the_full_size_drawing(
    make_window, qtbot, ui, tmp_path
):
    """The preview was the whole photo, so no full-size render ran; once the window is
    too small for it, the full-size drawing comes for 100 % (found by bench/soak.py)."""
    path = tmp_path / "cat.png"
    cv2.imwrite(str(path), cv2.resize(data.chelsea()[..., ::-1], (640, 430)))
    window = make_window(size=(1700, 1100))
    ui.wait_frames(qtbot, window, lambda: window.open_photo(path))
    r = window.renderer
    ui.wait_frames(qtbot, window, lambda: window.canvas.set_zoom(1.0), edit=False)
    assert r.preview_is_full and r.wanted() == [] and not r.board.tiles
    window.resize(800, 600)
    qtbot.waitUntil(lambda: not r.preview_is_full, timeout=5000)
    ui.wait_frames(qtbot, window, lambda: None, edit=False)
    assert window.canvas.shown_tiles() and ui.assert_tiles_are_the_drawing(window)


def grey(widget) -> np.ndarray:
    """The widget as painted, grey levels 0-255."""
    image = (
        widget.grab().toImage().convertToFormat(widget.grab().toImage().Format.Format_Grayscale8)
    )
    return np.array(image.constBits(), np.uint8).reshape(image.height(), image.bytesPerLine())[
        :, : image.width()
    ]


def test_the_split_views_labels_read_on_a_light_drawing(qtbot):
    from pencilstudio.gui.canvas import Canvas

    canvas = Canvas()
    qtbot.addWidget(canvas)
    canvas.resize(400, 300)
    canvas.set_image_size(400, 300)
    white = np.full((300, 400, 4), 255, np.uint8)
    canvas.set_before(white)
    canvas.set_preview(1, white, np.zeros((300, 400, 4), np.uint8))
    canvas.fit()
    canvas.compare = True
    pixels = grey(canvas)
    x = round(canvas.split * canvas.width())
    for label in (pixels[8:26, x + 8 : x + 50], pixels[8:26, x - 58 : x - 8]):  # After, Before
        assert (label < 120).mean() > 0.4  # a dark plate under it
        assert (label > 200).any()  # and its white letters


def test_a_preview_of_a_box_repaints_the_box_and_the_tiles_its_generation_hides(opened, qtbot, ui):
    """Zoomed in, a stroke's preview (of its box) repaints that box and the tiles of
    the view it now shows through (stale for it), not every tile in view."""
    canvas = opened.canvas
    ui.wait_frames(qtbot, opened, lambda: canvas.set_zoom(1.0), edit=False)
    # (nothing else in flight to paint the canvas: a late tile, the photo's picture)
    qtbot.waitUntil(lambda: not opened.renderer.rendering and not canvas.pending)
    tiles = sorted(canvas.shown_tiles(), key=lambda t: t.box)
    assert len(tiles) >= 4
    regions = _paint_regions(qtbot, canvas)
    preview, overlay = canvas.preview, canvas._overlay
    generation = preview.generation
    scale = preview.width / canvas.image_size[0]
    y0, _, x0, _ = tiles[0].box  # (the preview's pixels in the first tile)
    box = (int(y0 * scale) + 2, int(y0 * scale) + 6, int(x0 * scale) + 2, int(x0 * scale) + 6)
    for tile in tiles[1:]:
        tile.generation = generation + 1  # (left alone by the edit: still current)
    hidden, far = tiles[0], tiles[-1]
    canvas.set_preview(generation + 1, preview.array, overlay.array, box)
    qtbot.waitUntil(lambda: bool(regions))
    painted = regions[-1].boundingRect()
    assert painted.contains(canvas._widget_rect(hidden.box).intersected(canvas.rect()))
    assert not painted.intersects(canvas._widget_rect(far.box, -2))  # (its 1 px border)
    assert {t.key for t in canvas.shown_tiles()} == {t.key for t in tiles[1:]}
    drawn = _on_screen(canvas)  # (as the parts repainted left it)
    canvas.repaint()
    assert _on_screen(canvas) == drawn


def _paint_regions(qtbot, canvas):
    """The regions of the canvas's paint events from now on (a list that grows)."""
    from PySide6.QtCore import QObject

    regions = []

    class Paints(QObject):
        def eventFilter(self, obj, event):
            if obj is canvas and event.type() == QEvent.Type.Paint:
                regions.append(QRegion(event.region()))
            return False

    canvas._paints = Paints(canvas)  # (kept with it)
    canvas.installEventFilter(canvas._paints)
    return regions


@pytest.mark.parametrize("kind", ["rect", "fg"])
def test_a_selection_drag_repaints_what_its_pens_cover(opened, qtbot, ui, kind):
    """Each move of a selection's drag repaints its rectangle, old and new (or a
    scribble's new segment), not the canvas; the screen is what a whole repaint
    draws."""
    canvas = opened.canvas
    ui.wait_frames(qtbot, opened, lambda: canvas.set_zoom(1.0), edit=False)
    opened.set_tool("select")
    regions = _paint_regions(qtbot, canvas)
    mods = Qt.KeyboardModifier.ShiftModifier if kind == "fg" else Qt.KeyboardModifier(0)
    QTest.mousePress(canvas, Qt.MouseButton.LeftButton, mods, QPoint(100, 100))
    canvas.repaint()  # (what the tool's change asked for, now)
    for x, y in ((300, 260), (340, 300)):
        regions.clear()
        QTest.mouseMove(canvas, QPoint(x, y))
        qtbot.waitUntil(lambda: bool(regions))
        painted = regions[-1]
        assert painted.contains(QPoint(x, y)) and painted.contains(QPoint(x - 3, y + 3))
        assert not painted.contains(QPoint(500, 450))  # (off the selection)
    if kind == "fg":
        assert not painted.contains(QPoint(200, 180))  # (on the segment before)
    drawn = _on_screen(canvas)  # (the backing store: as the parts repainted left it)
    canvas.repaint()
    assert _on_screen(canvas) == drawn
    QTest.mouseRelease(canvas, Qt.MouseButton.LeftButton, mods, QPoint(340, 300))


def _on_screen(widget):
    """What the window shows of ``widget`` now (no paint event: grab() repaints)."""
    top = widget.mapTo(widget.window(), QPoint(0, 0))
    screen = widget.window().screen()
    grabbed = screen.grabWindow(
        widget.window().winId(), top.x(), top.y(), widget.width(), widget.height()
    )
    return grabbed.toImage()


def test_a_brush_cursor_move_repaints_from_the_picture_not_the_tiles(
    opened, qtbot, ui, monkeypatch
):
    """Zoomed in with the brush, a mouse move repaints its cursor over the picture
    as last drawn (1:1), drawing no tile or preview again; the screen is what a
    whole repaint draws, and a tile that lands is drawn again where it lies."""
    canvas = opened.canvas
    ui.wait_frames(qtbot, opened, lambda: canvas.set_zoom(0.7), edit=False)
    opened.set_tool("min")
    opened.brush.update(size=300)
    canvas.repaint()
    drawn = []
    draw = type(canvas)._draw_picture
    monkeypatch.setattr(canvas, "_draw_picture", lambda *a: (drawn.append(a), draw(canvas, *a)))
    regions = _paint_regions(qtbot, canvas)
    for x, y in ((200, 200), (260, 240), (330, 300)):
        regions.clear()
        QTest.mouseMove(canvas, QPoint(x, y))
        qtbot.waitUntil(lambda: bool(regions))
    assert drawn == [] and _on_screen(canvas) == canvas.grab().toImage()
    tile = canvas.shown_tiles()[0]
    canvas.board.put(tile)  # (landed again)
    qtbot.waitUntil(lambda: bool(drawn))
    shown = _on_screen(canvas)
    canvas._redraw()
    canvas.repaint()
    assert _on_screen(canvas) == shown


def test_tiles_landing_together_repaint_those_tiles_only(opened, qtbot, ui, monkeypatch):
    """Zoomed in, tiles that land between two paints (an edit's, passed on together,
    round the view's centre) are drawn again, and no tile between them; the screen
    is what a whole repaint draws."""
    canvas = opened.canvas
    ui.wait_frames(qtbot, opened, lambda: canvas.set_zoom(1.0), edit=False)
    tiles = sorted(canvas.shown_tiles(), key=lambda t: t.box)
    assert len(tiles) >= 4
    canvas.repaint()
    drawn = []
    draw = type(canvas)._draw_picture
    monkeypatch.setattr(canvas, "_draw_picture", lambda *a: (drawn.append(a[3]), draw(canvas, *a)))
    first, last = tiles[0], tiles[-1]  # (opposite corners of the view)
    canvas.board.put(first)
    canvas.board.put(last)
    qtbot.waitUntil(lambda: bool(drawn))
    shown = [a for a in drawn if not isinstance(a, type(canvas.preview))]
    assert {id(a) for a in shown} == {id(first.images["image"]), id(last.images["image"])}
    painted = _on_screen(canvas)
    canvas._redraw()
    canvas.repaint()
    assert _on_screen(canvas) == painted


def test_a_whole_preview_landing_under_its_tiles_draws_none_of_them_again(
    opened, qtbot, ui, monkeypatch
):
    """Zoomed in, an edit's tiles land before its preview (of the whole photo); the
    preview landing under them repaints what they leave of the view (here a tile
    the edit has not made yet: the preview shows there now), not the tiles drawn
    over the old preview and the new; the screen is what a whole repaint draws."""
    canvas = opened.canvas
    ui.wait_frames(qtbot, opened, lambda: canvas.set_zoom(1.0), edit=False)
    tiles = canvas.shown_tiles()
    assert len(tiles) >= 4
    preview, overlay = canvas.preview, canvas._overlay
    for tile in tiles[1:]:
        tile.generation = preview.generation + 1  # (the edit's, landed)
    canvas.repaint()
    drawn = []
    draw = type(canvas)._draw_picture
    monkeypatch.setattr(canvas, "_draw_picture", lambda *a: (drawn.append(a[3]), draw(canvas, *a)))
    canvas.set_preview(preview.generation + 1, preview.array, overlay.array)
    canvas.repaint()
    assert drawn and all(isinstance(a, type(canvas.preview)) for a in drawn)  # (the preview's)
    painted = _on_screen(canvas)
    canvas._redraw()
    canvas.repaint()
    assert _on_screen(canvas) == painted


def test_the_canvas_is_pending_until_what_landed_is_painted(opened, qtbot, ui):
    """A tile landing leaves part of the picture waiting for a paint (pending) until
    the canvas paints; a preview landing under tiles that cover the view asks for
    none, so nothing waits for a paint that never comes."""
    canvas = opened.canvas
    ui.wait_frames(qtbot, opened, lambda: canvas.set_zoom(1.0), edit=False)
    canvas.repaint()
    assert not canvas.pending
    tiles = canvas.shown_tiles()
    canvas.board.put(tiles[0])
    assert canvas.pending
    qtbot.waitUntil(lambda: not canvas.pending)
    covered = QRegion()
    for tile in tiles:
        tile.generation = canvas.preview.generation + 1  # (an edit's, landed)
        covered += canvas._widget_rect(tile.box)
    assert covered.contains(canvas.rect())  # (the view within the photo)
    preview, overlay = canvas.preview, canvas._overlay
    canvas.set_preview(preview.generation + 1, preview.array, overlay.array)
    assert not canvas.pending
