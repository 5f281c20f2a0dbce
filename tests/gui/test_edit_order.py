"""Edits apply in order: a background job's result, or an undo, that arrives while
a brush stroke is open waits for the stroke to end and is then its own undo step.

Each race is staged deterministically: the job is held, a stroke starts, the job
is released (its result arrives mid-stroke), the stroke ends.
"""

import threading

import numpy as np
import pytest
from PySide6.QtCore import QEvent, QPointF, Qt

import pencilstudio.core.selection as selection
from pencilstudio import engine
from pencilstudio.core.brush import Brush, Stroke
from pencilstudio.core.objects import ObjectStroke

Press, Move, Release = (
    QEvent.Type.MouseButtonPress,
    QEvent.Type.MouseMove,
    QEvent.Type.MouseButtonRelease,
)
LEFT, NONE = Qt.MouseButton.LeftButton, Qt.MouseButton.NoButton


class Held:
    """Wraps a function so that its calls on other threads wait for release()."""

    def __init__(self, func, when=lambda *args, **kwargs: True):
        self.func, self.when = func, when
        self.entered, self.gate = threading.Event(), threading.Event()

    def __call__(self, *args, **kwargs):
        if threading.current_thread() is not threading.main_thread() and self.when(*args, **kwargs):
            self.entered.set()
            assert self.gate.wait(20)
        return self.func(*args, **kwargs)

    def release(self):
        self.gate.set()


def record_points(window):
    """The stroke's points in image pixels, as the painter receives them."""
    points = []
    window.canvas.strokeStarted.connect(lambda p: points.append((p.x(), p.y())))
    window.canvas.strokeMoved.connect(lambda p: points.append((p.x(), p.y())))
    return points


def mouse(ui, window, kind, image_point):
    widget_point = window.canvas.to_widget(QPointF(*image_point))
    button, buttons = (NONE, LEFT) if kind == Move else (LEFT, LEFT if kind == Press else NONE)
    ui.send_mouse(window.canvas, kind, widget_point, button, buttons)


def undo_all(window):
    while window.undo.canUndo():
        window.undo.undo()


def redo_all(window):
    while window.undo.canRedo():
        window.undo.redo()


def test_invert_arriving_during_a_rho_stroke_waits_and_undo_never_lies(
    opened, qtbot, ui, monkeypatch
):
    held = Held(engine.render, when=lambda sources, params, outputs, **kw: outputs == ("rho",))
    monkeypatch.setattr(engine, "render", held)
    w = opened
    w.brush.update(size=60, hardness=0.5, opacity=0.6)
    w.set_tool("min")
    points = record_points(w)

    w.mask.invert_action.trigger()
    assert held.entered.wait(20)  # the invert job holds the rho of the state before
    mouse(ui, w, Press, (300, 300))
    mouse(ui, w, Move, (400, 330))
    held.release()
    qtbot.waitUntil(lambda: w.edits.waiting == 1, timeout=20000)  # it arrived mid-stroke
    paint = w.document.paint  # the layer the stroke paints
    assert not paint[0:200, 0:200, 1].any()  # not applied under the open stroke
    mouse(ui, w, Move, (600, 360))
    mouse(ui, w, Release, (600, 360))
    assert w.edits.waiting == 0
    assert [w.undo.text(i) for i in range(w.undo.count())] == ["Paint ρ → 0", "Invert ρ"]
    final = w.document.paint.copy()
    assert (final[..., 1] == 1).all()  # inverted everywhere, after the stroke

    # the stroke alone, painted on an empty layer, is what undoing the invert leaves
    alone = np.zeros_like(paint)
    stroke = Stroke(alone, Brush(radius=30, hardness=0.5, opacity=0.6, target=0.0))
    for p in points:
        stroke.to(p)
    w.undo.undo()
    assert w.document.paint is paint
    np.testing.assert_array_equal(paint, alone)
    w.undo.undo()
    assert not paint.any()  # everything undone: nothing painted, at any opacity
    redo_all(w)
    np.testing.assert_array_equal(w.document.paint, final)


def test_undo_pressed_during_a_stroke_waits_for_it(opened, ui):
    w = opened
    w.tone.kappa.setValue(0.3)
    w.brush.update(size=40, hardness=1.0)
    w.set_tool("max")
    mouse(ui, w, Press, (200, 200))
    mouse(ui, w, Move, (260, 200))
    w.undo_action.trigger()  # Ctrl+Z with the button still down
    assert w.edits.waiting == 1 and w.undo.index() == 1
    assert w.document.paint[200, 230, 1] == 1.0  # the stroke goes on meanwhile
    mouse(ui, w, Release, (260, 200))
    assert w.undo.count() == 2 and w.undo.index() == 1  # pushed, then undone
    assert not w.document.paint.any() and w.document.params.kappa == pytest.approx(0.3)
    w.undo.redo()
    assert w.document.paint[200, 230, 1] == 1.0


@pytest.fixture
def ellipse_window(window, qtbot, ui, ellipse_photo):
    ui.wait_frames(qtbot, window, lambda: window.open_photo(ellipse_photo))
    return window


def test_a_cut_out_arriving_during_an_object_stroke_waits_and_undo_never_lies(
    ellipse_window, qtbot, ui, monkeypatch
):
    held = Held(selection.grabcut_select)
    monkeypatch.setattr(selection, "grabcut_select", held)
    w = ellipse_window
    w.objects.add()
    mask = w.document.objects[0].mask
    w.set_tool("select")
    corners = [w.canvas.to_widget(QPointF(*p)) for p in ((80, 45), (170, 100), (262, 186))]
    ui.drag(w.canvas, corners)
    assert held.entered.wait(20)  # GrabCut into "Object 1" is under way

    w.brush.update(size=30, hardness=1.0)
    w.set_tool("object")
    points = record_points(w)
    mouse(ui, w, Press, (40, 40))  # a stroke on the same object, across the ellipse
    mouse(ui, w, Move, (160, 120))
    with qtbot.waitSignal(w.objects.busy, timeout=30000):  # the cut-out ended ...
        held.release()
    assert w.edits.waiting == 1  # ... mid-stroke: it waits
    mouse(ui, w, Move, (300, 200))
    with qtbot.waitSignal(w.objects.cutDone, timeout=1000):
        mouse(ui, w, Release, (300, 200))
    texts = [w.undo.text(i) for i in range(w.undo.count())]
    assert texts == ["Add object “Object 1”", "Paint “Object 1”", "Cut out “Object 1”"]
    final = mask.copy()
    assert 0 < final.sum() < final.size

    alone = [np.zeros_like(mask)]
    stroke = ObjectStroke(alone, 0, radius=15, hardness=1.0, erase=False)
    for p in points:
        stroke.to(p)
    w.undo.undo()
    np.testing.assert_array_equal(mask, alone[0])  # the stroke alone
    w.undo.undo()
    assert not mask.any()  # back to "Add object": empty
    w.undo.undo()
    assert w.document.objects == () and w.document.labels is None
    redo_all(w)
    assert w.document.objects[0].mask is mask
    np.testing.assert_array_equal(mask, final)
    np.testing.assert_array_equal(w.document.labels, final.astype(np.uint8))


def test_paint_edited_while_the_preview_is_shrunk_for_a_resize_reaches_it(
    opened, qtbot, ui, monkeypatch
):
    """A resize shrinks the photo and the paint in a job; a stroke painted after the
    job read the paint is in the new preview's paint once it lands."""
    import pencilstudio.gui.renderer as renderer_module
    from pencilstudio.gui import preview

    window, r = opened, opened.renderer
    window.brush.update(size=80, hardness=1.0)
    window.set_tool("min")
    ui.drag(window.canvas, [window.canvas.to_widget(QPointF(300, 300))])  # a layer to shrink
    old_shape, layer = r._small["shape"], window.document.paint
    shrunk, gate = threading.Event(), threading.Event()
    downscale = preview.downscale

    def held_after(array, shape):
        out = downscale(array, shape)
        if threading.current_thread() is not threading.main_thread() and array is layer:
            shrunk.set()  # the job has the paint of before the second stroke
            assert gate.wait(20)
        return out

    monkeypatch.setattr(renderer_module.preview, "downscale", held_after)
    window.resize(1300, 900)
    assert shrunk.wait(20)
    ui.drag(window.canvas, [window.canvas.to_widget(QPointF(800, 500))])
    assert window.document.paint is layer and r._small["shape"] == old_shape
    gate.set()
    qtbot.waitUntil(lambda: r._small["shape"] != old_shape, timeout=10000)
    small, scale = r._small["paint"], r._small["shape"][1] / layer.shape[1]
    for x, y in ((300, 300), (800, 500)):  # both strokes, painted rho -> 0
        value, painted = small[round(y * scale), round(x * scale)]
        assert painted == pytest.approx(1.0) and value == pytest.approx(0.0)
    assert small[round(100 * scale), round(1100 * scale), 1] == 0.0  # and nothing else
