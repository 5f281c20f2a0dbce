"""The canvas: zoom, pan, before/after, which copy it paints from."""

import cv2
import numpy as np
import pytest
from PySide6.QtCore import QEvent, QPointF, Qt
from PySide6.QtGui import QKeySequence
from PySide6.QtTest import QTest
from skimage import data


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


def test_zoomed_out_it_paints_from_the_downscaled_copy(opened):
    canvas = opened.canvas
    small = canvas._after["preview"]
    assert small.width < opened.document.image.shape[1]
    assert canvas.shown_level() == "preview"
    canvas.set_zoom(1.0)
    assert canvas.shown_level() == "full"
    # an edit makes the full frame stale until it is re-rendered: show the preview
    canvas._after["preview"].generation += 1
    assert canvas.shown_level() == "preview"


def test_before_after_split_line_is_draggable(opened, ui):
    canvas = opened.canvas
    opened.compare_action.trigger()
    assert canvas.compare
    shot = canvas.grab().toImage()
    x = round(canvas.split * canvas.width())
    y = canvas.height() // 2 + 40
    left = shot.pixelColor(x - 60, y)
    # left of the line is the photo, right the drawing: the drawing is lighter
    photo = canvas._before["preview"].image.pixelColor(*_image_pixel(canvas, x - 60, y))
    assert abs(left.red() - photo.red()) <= 3
    ui.drag(canvas, [QPointF(x, y), QPointF(x - 200, y)])
    assert canvas.split == pytest.approx((x - 200) / canvas.width(), abs=0.01)
    ui.screenshot(opened, "compare")
    opened.compare_action.trigger()
    assert not canvas.compare


def _image_pixel(canvas, x, y):
    p = canvas.to_image(QPointF(x, y))
    scale = canvas._before["preview"].width / canvas.image_size[0]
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


def test_resizing_the_window_re_renders_the_preview_only(opened, qtbot):
    r = opened.renderer
    generation = r.generation
    full = opened.canvas._after["full"]
    old = r.shape
    opened.resize(1300, 900)
    qtbot.waitUntil(lambda: r.shape != old, timeout=5000)
    qtbot.waitUntil(
        lambda: opened.canvas._after["preview"].array.shape[:2] == r.shape, timeout=10000
    )
    assert r.generation == generation  # nothing changed but the size
    assert opened.canvas._after["full"] is full
    opened.canvas.set_zoom(1.0)
    assert opened.canvas.shown_level() == "full"


def test_mid_zooms_paint_from_a_half_size_copy(make_window, qtbot, ui, photo):
    window = make_window(size=(700, 500))
    shown = ui.wait_frames(qtbot, window, lambda: window.open_photo(photo))
    canvas = window.canvas
    preview_width = canvas._after["preview"].width
    assert preview_width < 600  # so a 600-wide half lies between it and the full 1200
    half = shown["full"].halves[0]
    assert half.shape[:2] == (450, 600)
    full = shown["full"].image.astype(np.float32)
    np.testing.assert_allclose(half[10, 10], full[20:22, 20:22].mean(axis=(0, 1)), atol=1)
    for zoom, level in ((preview_width / 1200, "preview"), (0.45, "half"), (0.8, "full")):
        canvas.set_zoom(zoom)
        assert canvas.shown_level() == level, zoom
    # a stroke patches the half-size copy too
    window.brush.update(size=60, hardness=1.0)
    window.set_tool("min")
    canvas.set_zoom(0.45)
    point = canvas.to_widget(QPointF(600, 450))
    shown = ui.wait_frames(qtbot, window, lambda: ui.drag(canvas, [point]))
    patched = shown["full"].halves[1]
    assert patched[225, 300, 3] == 255  # overlay alpha: rho is 0 there
    assert patched[20, 20, 3] == 0


def test_painted_rho_shows_distinctly_from_the_automatic_value(opened, qtbot, ui):
    """Every stroke shows in the overlay, even rho -> 1 over the default rho = 1:
    blue toward 1, orange toward 0; the automatic zeros (saliency) lighter."""
    canvas = opened.canvas
    opened.brush.update(size=100, hardness=1.0, opacity=1.0)
    shown = ui.wait_frames(qtbot, opened, opened.mask.auto_action.trigger)
    auto = shown["full"].overlay[..., 3]
    assert 0 < auto.max() <= 130  # the salient contour band, at half strength
    for tool, (x, y) in (("max", (250, 250)), ("min", (950, 650))):
        opened.set_tool(tool)
        shown = ui.wait_frames(
            qtbot, opened, lambda p=(x, y): ui.drag(canvas, [canvas.to_widget(QPointF(*p))])
        )
    ui.screenshot(opened, "rho_paint_overlay")
    overlay = shown["full"].overlay.astype(int)  # premultiplied BGRA, full size
    b, g, r, a = overlay[250, 250]
    assert a == 255 and b > 200 and r < 60  # painted toward 1: blue, in full
    b, g, r, a = overlay[650, 950]
    assert a == 255 and r == 255 and b < 60  # painted toward 0: orange, in full
    untouched = np.ones(overlay.shape[:2], bool)
    untouched[150:350, 150:350] = untouched[550:750, 850:1050] = False
    assert overlay[..., 3][untouched].max() <= 130  # nothing else at full strength
    assert np.array_equal(overlay[..., 3][untouched], auto[untouched])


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
    assert r.preview_is_full and "full" not in window.canvas._after
    generation = r.generation
    window.resize(800, 600)
    qtbot.waitUntil(lambda: not r.preview_is_full, timeout=5000)
    qtbot.waitUntil(
        lambda: (
            "full" in window.canvas._after and window.canvas._after["full"].generation == generation
        ),
        timeout=20000,
    )
    window.canvas.set_zoom(1.0)
    assert window.canvas.shown_level() == "full"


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
    canvas.set_before("preview", white)
    canvas.set_frame("preview", 1, white, np.zeros((300, 400, 4), np.uint8))
    canvas.fit()
    canvas.compare = True
    pixels = grey(canvas)
    x = round(canvas.split * canvas.width())
    for label in (pixels[8:26, x + 8 : x + 50], pixels[8:26, x - 58 : x - 8]):  # After, Before
        assert (label < 120).mean() > 0.4  # a dark plate under it
        assert (label > 200).any()  # and its white letters
