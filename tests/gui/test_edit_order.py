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
from pencilstudio.core.brush import Brush, Stroke, TiledStroke
from pencilstudio.core.objects import ObjectStroke, labels_from_masks
from pencilstudio.core.tiles import Layer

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
        self.calls = 0  # on other threads

    def __call__(self, *args, **kwargs):
        if threading.current_thread() is not threading.main_thread() and self.when(*args, **kwargs):
            self.calls += 1
            self.entered.set()
            assert self.gate.wait(20)
        return self.func(*args, **kwargs)

    def release(self):
        self.gate.set()


class Points(list):
    """Points queued, and ``by_stroke``: each stroke's, in the order they began."""

    def __init__(self):
        super().__init__()
        self.by_stroke: dict[int, list] = {}


def record_points(monkeypatch):
    """The points the strokes queue, in image pixels: those the canvas sent, less
    the moves that came while a stroke's work was behind (they fold into the
    newest; ``test_moves_that_come_while_the_work_is_behind_fold_into_one_segment``)."""
    points = Points()
    queue = TiledStroke.queue

    def recorded(stroke, point):
        p = (float(point[0]), float(point[1]))
        points.append(p)
        points.by_stroke.setdefault(id(stroke), []).append(p)
        return queue(stroke, point)

    monkeypatch.setattr(TiledStroke, "queue", recorded)
    return points


def mouse(ui, window, kind, image_point):
    widget_point = window.canvas.to_widget(QPointF(*image_point))
    button, buttons = (NONE, LEFT) if kind == Move else (LEFT, LEFT if kind == Press else NONE)
    ui.send_mouse(window.canvas, kind, widget_point, button, buttons)


def px(layer):
    """A layer's pixels as an array."""
    return np.asarray(layer)


def labels(document):
    """The labels the document renders with (None: no visible object)."""
    return document.snapshot().sources.labels


def undo_all(window):
    while window.undo.canUndo():
        window.undo.undo()


def redo_all(window):
    while window.undo.canRedo():
        window.undo.redo()


def hold_rho(monkeypatch) -> Held:
    """The invert job's rho render (in bands), held until released."""
    held = Held(engine.Drawing.bands, when=lambda drawing, outputs, **kw: outputs == ("rho",))
    monkeypatch.setattr(engine.Drawing, "bands", lambda self, *a, **k: held(self, *a, **k))
    return held


def rho_of(snapshot) -> np.ndarray:
    """The full-resolution rho of a document's snapshot."""
    drawing = engine.Drawing(snapshot.sources, snapshot.params)
    w = drawing.shape[1]
    return np.concatenate(
        [
            np.ones((y1 - y0, w), np.float32) if band["rho"] is None else band["rho"]
            for y0, y1, band in drawing.bands(("rho",))
        ]
    )


def assert_inverts(window, before):
    """The paint layer is 1 - rho of ``before`` (the state the step before left)
    at full coverage."""
    final = window.document.paint.array()
    assert (final[..., 1] == 1).all()
    np.testing.assert_array_equal(final[..., 0], 1 - rho_of(before))


def test_two_inverts_asked_in_quick_succession_run_in_turn_and_give_the_rho_back(
    opened, qtbot, ui, monkeypatch
):
    """The second Invert starts from what the first left, once it has landed: the
    rho comes back (bit for bit: 1 - (1 - r) in float32), and only one job holds a
    layer's worth of rho at a time."""
    w = opened
    w.brush.update(size=300, hardness=0.3, opacity=0.7)
    w.set_tool("min")
    ui.drag(w.canvas, [w.canvas.to_widget(QPointF(*p)) for p in ((300, 300), (700, 500))])
    start = w.document.snapshot()
    rho = rho_of(start)
    assert 0 < rho.min() < 0.5 < rho.max()  # (a soft stroke: values in between)
    held = hold_rho(monkeypatch)
    w.mask.invert_action.trigger()
    w.mask.invert_action.trigger()  # before the first has landed
    assert held.entered.wait(20)
    assert held.calls == 1  # the second waits its turn
    held.release()
    qtbot.waitUntil(lambda: w.undo.count() == 3 and not w.jobs.busy, timeout=20000)
    assert held.calls == 2
    assert [w.undo.text(i) for i in range(w.undo.count())][1:] == ["Invert ρ", "Invert ρ"]
    np.testing.assert_array_equal(rho_of(w.document.snapshot()), 1 - (1 - rho))
    np.testing.assert_allclose(rho_of(w.document.snapshot()), rho, rtol=0, atol=6e-8)
    w.undo.undo()  # the second
    assert_inverts(w, start)


def test_an_invert_under_way_lands_through_a_tone_edit_and_is_made_again_after_an_outline_one(
    opened, qtbot, ui, monkeypatch
):
    """Kappa and gamma leave rho as it was: an Invert under way when they change
    lands as made. A new outline window changes the rho from the saliency, so the
    Invert made before it is made again from the new one."""
    w = opened
    w.brush.update(size=200, hardness=0.5)
    w.set_tool("min")
    ui.drag(w.canvas, [w.canvas.to_widget(QPointF(*p)) for p in ((300, 300), (500, 400))])
    w.mask.auto_action.trigger()  # (rho from the saliency: the outline window shapes it)
    start = w.document.snapshot()
    held = hold_rho(monkeypatch)
    w.mask.invert_action.trigger()
    assert held.entered.wait(20)
    params = w.document.params
    w._edit("kappa", "Change κ", kappa=params.kappa * 1.5)
    w._edit("gamma", "Change γ", gamma=params.gamma + 0.5)
    held.release()
    qtbot.waitUntil(lambda: not w.jobs.busy and w.undo.text(w.undo.index() - 1) == "Invert ρ")
    assert held.calls == 1
    assert_inverts(w, start)

    w.undo.undo()
    held = hold_rho(monkeypatch)
    w.mask.invert_action.trigger()
    assert held.entered.wait(20)
    w._edit("neighborhood", "Change n", neighborhood=params.neighborhood + 4)
    after = w.document.snapshot()
    held.release()
    qtbot.waitUntil(lambda: not w.jobs.busy and w.undo.text(w.undo.index() - 1) == "Invert ρ")
    assert held.calls == 2
    assert_inverts(w, after)


def test_an_undo_while_an_invert_is_under_way_is_what_it_inverts(opened, qtbot, ui, monkeypatch):
    """An undo that lands before the Invert's result: the Invert inverts the state
    the undo left (the stroke undone does not come back inverted)."""
    w = opened
    w.brush.update(size=200, hardness=0.5)
    w.set_tool("min")
    ui.drag(w.canvas, [w.canvas.to_widget(QPointF(*p)) for p in ((300, 300), (500, 400))])
    held = hold_rho(monkeypatch)
    w.mask.invert_action.trigger()
    assert held.entered.wait(20)  # it holds the rho of the state with the stroke
    w.undo.undo()  # the stroke
    held.release()
    qtbot.waitUntil(lambda: w.undo.count() == 1 and not w.jobs.busy, timeout=20000)
    assert w.undo.text(0) == "Invert ρ"
    final = w.document.paint.array()
    assert (final[..., 1] == 1).all() and not final[..., 0].any()  # 1 - 1: no stroke in it
    w.undo.undo()
    assert not px(w.document.paint).any()
    w.undo.redo()
    np.testing.assert_array_equal(w.document.paint, final)


def test_an_invert_under_way_when_another_photo_opens_never_lands_on_it(
    opened, qtbot, ui, monkeypatch, ellipse_photo
):
    w = opened
    held = hold_rho(monkeypatch)
    w.mask.invert_action.trigger()
    w.mask.invert_action.trigger()  # and one waiting its turn
    assert held.entered.wait(20)
    ui.wait_frames(qtbot, w, lambda: w.open_photo(ellipse_photo))
    held.release()
    qtbot.waitUntil(lambda: not w.jobs.busy, timeout=20000)
    assert w.undo.count() == 0 and w.document.paint is None and held.calls == 1
    before = w.document.snapshot()
    w.mask.invert_action.trigger()  # the queue was reset: an Invert on this photo runs
    qtbot.waitUntil(lambda: w.undo.count() == 1, timeout=20000)
    assert_inverts(w, before)


def test_invert_arriving_during_a_rho_stroke_waits_inverts_the_stroke_and_undo_never_lies(
    opened, qtbot, ui, monkeypatch
):
    held = hold_rho(monkeypatch)
    w = opened
    w.brush.update(size=60, hardness=0.5, opacity=0.6)
    w.set_tool("min")
    points = record_points(monkeypatch)

    w.mask.invert_action.trigger()
    assert held.entered.wait(20)  # the invert job holds the rho of the state before
    mouse(ui, w, Press, (300, 300))
    mouse(ui, w, Move, (400, 330))
    held.release()
    qtbot.waitUntil(lambda: w.edits.waiting == 1, timeout=20000)  # it arrived mid-stroke
    paint = w.document.paint  # the layer the stroke paints
    assert not px(paint)[0:200, 0:200, 1].any()  # not applied under the open stroke
    mouse(ui, w, Move, (600, 360))
    mouse(ui, w, Release, (600, 360))
    qtbot.waitUntil(lambda: not w.painter.busy, timeout=20000)  # painted and pushed
    assert w.edits.waiting == 0
    qtbot.waitUntil(lambda: w.undo.count() == 2 and not w.jobs.busy, timeout=20000)
    assert held.calls == 2  # the invert was made again, of the stroke too
    assert [w.undo.text(i) for i in range(w.undo.count())] == ["Paint ρ → 0", "Invert ρ"]
    final = w.document.paint.array()
    assert (final[..., 1] == 1).all()  # inverted everywhere, after the stroke

    # the stroke alone, painted on an empty layer, is what undoing the invert leaves
    alone = Layer(paint.shape, np.float32)
    stroke = Stroke(alone, Brush(radius=30, hardness=0.5, opacity=0.6, target=0.0))
    for p in list(points):  # (a copy: replaying queues points too)
        stroke.to(p)
    w.undo.undo()
    assert w.document.paint is paint
    np.testing.assert_array_equal(px(paint), px(alone))
    # what the invert inverted: the stroke with it (painted after it was asked)
    np.testing.assert_array_equal(final[..., 0], 1 - rho_of(w.document.snapshot()))
    w.undo.undo()
    assert not px(paint).any()  # everything undone: nothing painted, at any opacity
    redo_all(w)
    np.testing.assert_array_equal(w.document.paint, final)


def test_undo_pressed_during_a_stroke_waits_for_it(opened, qtbot, ui):
    w = opened
    w.tone.kappa.setValue(0.3)
    w.brush.update(size=40, hardness=1.0)
    w.set_tool("max")
    mouse(ui, w, Press, (200, 200))
    mouse(ui, w, Move, (260, 200))
    w.undo_action.trigger()  # Ctrl+Z with the button still down
    assert w.edits.waiting == 1 and w.undo.index() == 1
    qtbot.waitUntil(lambda: w.painter.queued == 0, timeout=20000)
    assert px(w.document.paint)[200, 230, 1] == 1.0  # the stroke goes on meanwhile
    assert w.edits.waiting == 1
    mouse(ui, w, Release, (260, 200))
    qtbot.waitUntil(lambda: not w.painter.busy, timeout=20000)
    assert w.undo.count() == 2 and w.undo.index() == 1  # pushed, then undone
    assert not px(w.document.paint).any() and w.document.params.kappa == pytest.approx(0.3)
    w.undo.redo()
    assert px(w.document.paint)[200, 230, 1] == 1.0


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
    points = record_points(monkeypatch)
    mouse(ui, w, Press, (40, 40))  # a stroke on the same object, across the ellipse
    mouse(ui, w, Move, (160, 120))
    with qtbot.waitSignal(w.objects.busy, timeout=30000):  # the cut-out ended ...
        held.release()
    qtbot.waitUntil(lambda: w.edits.waiting == 1, timeout=20000)  # ... mid-stroke: it waits
    mouse(ui, w, Move, (300, 200))
    with qtbot.waitSignal(w.objects.cutDone, timeout=1000):
        mouse(ui, w, Release, (300, 200))
    texts = [w.undo.text(i) for i in range(w.undo.count())]
    assert texts == ["Add object “Object 1”", "Paint “Object 1”", "Cut out “Object 1”"]
    final = mask.array()
    assert 0 < final.sum() < final.size

    alone = [Layer(mask.shape, bool)]
    stroke = ObjectStroke(alone[0], radius=15, hardness=1.0, erase=False)
    for p in list(points):  # (a copy: replaying queues points too)
        stroke.to(p)
    w.undo.undo()
    np.testing.assert_array_equal(px(mask), px(alone[0]))  # the stroke alone
    w.undo.undo()
    assert not px(mask).any()  # back to "Add object": empty
    w.undo.undo()
    assert w.document.objects == () and labels(w.document) is None
    redo_all(w)
    assert w.document.objects[0].mask is mask
    np.testing.assert_array_equal(px(mask), final)
    np.testing.assert_array_equal(labels(w.document), final.astype(np.uint8))


def test_paint_edited_while_the_preview_is_shrunk_for_a_resize_reaches_it(
    opened, qtbot, ui, monkeypatch
):
    """A resize has the preview worker shrink the photo and the paint (from a
    snapshot); a stroke painted meanwhile is in the new preview all the same."""
    from pencilstudio.gui import feed

    window, r = opened, opened.renderer
    window.brush.update(size=80, hardness=1.0)
    window.set_tool("min")
    ui.drag(window.canvas, [window.canvas.to_widget(QPointF(300, 300))])  # a layer to shrink
    old_shape = r.shape
    shrunk, gate = threading.Event(), threading.Event()
    shrink = feed.shrink_image

    def held_after(array, shape):
        out = shrink(array, shape)
        if threading.current_thread() is not threading.main_thread():
            shrunk.set()  # the worker shrinks the photo for the new size
            assert gate.wait(20)
        return out

    frames = []
    r.frameReady.connect(frames.append)
    monkeypatch.setattr(feed, "shrink_image", held_after)
    window.resize(1300, 900)
    assert shrunk.wait(20) and r.shape != old_shape
    ui.drag(window.canvas, [window.canvas.to_widget(QPointF(800, 500))])
    gate.set()

    def shown():
        return next(
            (
                f
                for f in reversed(frames)
                if f.channel == "preview" and f.generation == r.generation
            ),
            None,
        )

    qtbot.waitUntil(
        lambda: shown() is not None and shown().image.shape[:2] == r.shape, timeout=10000
    )
    rho, scale = shown().layers["rho"], r.shape[1] / window.document.shape[1]
    for x, y in ((300, 300), (800, 500)):  # both strokes, painted rho -> 0
        assert rho[round(y * scale), round(x * scale)] == pytest.approx(0.0, abs=1e-6)


# -- strokes painted in slices: the undo step waits for the queue to drain ----------------


class HeldWork:
    """Holds the strokes' queued work while held (their ``run`` does nothing), so
    a test can act while a released stroke still drains."""

    def __init__(self, monkeypatch):
        from pencilstudio.core.brush import TiledStroke

        self.held = True
        run = TiledStroke.run

        def held_run(stroke, deadline=None):
            return None if self.held else run(stroke, deadline)

        monkeypatch.setattr(TiledStroke, "run", held_run)

    def release(self):
        self.held = False


@pytest.fixture
def one_tile_slices(monkeypatch):
    """Each slice of stroke work does one tile."""
    from pencilstudio.gui import painting

    monkeypatch.setattr(painting, "SLICE_SECONDS", 0.0)


def test_a_slice_of_stroke_work_holds_the_event_loop_a_dozen_milliseconds(
    opened, qtbot, ui, monkeypatch
):
    """A big brush's work is done in slices of about 12 ms, the event loop running
    between them (a timer, the paint of the slice before, the next move): here a
    clock that moves 1 ms for each tile painted, and only then."""
    import types

    from pencilstudio.core import brush
    from pencilstudio.gui import painting

    clock = [0.0]
    fake = types.SimpleNamespace(perf_counter=lambda: clock[0])
    monkeypatch.setattr(brush, "time", fake)
    monkeypatch.setattr(painting, "time", fake)
    paint_tile, run_slice, slices = Stroke._paint_tile, painting.Painter._slice, []

    def one_ms(stroke, key, work):
        clock[0] += 0.001
        return paint_tile(stroke, key, work)

    def timed(painter):
        start = clock[0]
        run_slice(painter)
        slices.append(round((clock[0] - start) * 1000))

    monkeypatch.setattr(Stroke, "_paint_tile", one_ms)
    monkeypatch.setattr(painting.Painter, "_slice", timed)
    w = opened
    w.brush.update(size=900, hardness=0.4, opacity=0.7)
    w.set_tool("min")
    mouse(ui, w, Press, (500, 400))
    mouse(ui, w, Move, (700, 500))
    mouse(ui, w, Release, (700, 500))
    with qtbot.waitSignal(w.painter.strokeFinished, timeout=20000):
        pass
    assert sum(slices) > 60 and max(slices) <= 12  # (tiles, ms of work: many slices)


def test_a_big_stroke_is_painted_in_slices_bit_for_bit_and_pushed_once_drained(
    opened, qtbot, ui, monkeypatch, one_tile_slices
):
    w = opened
    w.brush.update(size=600, hardness=0.4, opacity=0.7)
    w.set_tool("min")
    points = record_points(monkeypatch)
    announced = []
    w.document.paintChanged.connect(announced.append)
    mouse(ui, w, Press, (500, 400))
    assert w.painter.queued > 10  # the press returned with its dab queued
    for p in ((560, 430), (640, 420)):
        qtbot.waitUntil(lambda: w.painter.queued == 0, timeout=20000)
        mouse(ui, w, Move, p)
    mouse(ui, w, Move, (700, 500))
    mouse(ui, w, Release, (700, 500))
    assert w.painter.busy and w.undo.count() == 0 and w.edits.stroke_open
    with qtbot.waitSignal(w.painter.strokeFinished, timeout=20000):
        pass
    assert not w.painter.busy and not w.edits.stroke_open and w.painter.queued == 0
    assert [w.undo.text(i) for i in range(w.undo.count())] == ["Paint ρ → 0"]
    assert len(announced) > 20  # a box a slice
    assert len(points) == 4
    alone = Layer(w.document.paint.shape, np.float32)
    stroke = Stroke(alone, Brush(radius=300, hardness=0.4, opacity=0.7, target=0.0))
    for p in list(points):  # (a copy: replaying queues points too)
        stroke.to(p)
    final = w.document.paint.array()
    np.testing.assert_array_equal(final.view(np.uint32), px(alone).view(np.uint32))
    w.undo.undo()
    assert not px(w.document.paint).any()
    w.undo.redo()
    np.testing.assert_array_equal(px(w.document.paint).view(np.uint32), final.view(np.uint32))


def test_a_job_result_arriving_while_a_stroke_drains_waits_and_lands_after_it(
    opened, qtbot, ui, monkeypatch, one_tile_slices
):
    held = hold_rho(monkeypatch)
    w = opened
    w.brush.update(size=400, hardness=0.5, opacity=0.6)
    w.set_tool("min")
    points = record_points(monkeypatch)
    w.mask.invert_action.trigger()
    assert held.entered.wait(20)  # the invert job holds the rho of the state before
    work = HeldWork(monkeypatch)
    mouse(ui, w, Press, (300, 300))
    mouse(ui, w, Move, (500, 330))
    mouse(ui, w, Release, (500, 330))  # released, nothing painted yet
    held.release()
    qtbot.waitUntil(lambda: w.edits.waiting == 1, timeout=20000)  # it arrived: it waits
    paint = w.document.paint
    assert w.painter.busy and w.undo.count() == 0
    assert not px(paint)[..., 1].any()  # neither the stroke nor the invert yet
    work.release()
    qtbot.waitUntil(
        lambda: w.undo.count() == 2 and not w.painter.busy and not w.jobs.busy, timeout=20000
    )
    assert w.edits.waiting == 0 and held.calls == 2  # made again, of the stroke too
    assert [w.undo.text(i) for i in range(w.undo.count())] == ["Paint ρ → 0", "Invert ρ"]
    final = w.document.paint.array()
    assert (final[..., 1] == 1).all()

    alone = Layer(paint.shape, np.float32)
    stroke = Stroke(alone, Brush(radius=200, hardness=0.5, opacity=0.6, target=0.0))
    for p in list(points):  # (a copy: replaying queues points too)
        stroke.to(p)
    w.undo.undo()  # the invert
    assert w.document.paint is paint
    np.testing.assert_array_equal(px(paint), px(alone))
    np.testing.assert_array_equal(final[..., 0], 1 - rho_of(w.document.snapshot()))
    w.undo.undo()  # the stroke
    assert not px(paint).any()
    redo_all(w)
    np.testing.assert_array_equal(w.document.paint, final)


def test_a_stroke_pressed_while_the_last_drains_queues_behind_it(
    opened, qtbot, ui, monkeypatch, one_tile_slices
):
    w = opened
    w.brush.update(size=300, hardness=0.3, opacity=0.8)
    points = record_points(monkeypatch)
    work = HeldWork(monkeypatch)
    w.set_tool("min")
    mouse(ui, w, Press, (400, 400))
    mouse(ui, w, Move, (600, 450))
    mouse(ui, w, Release, (600, 450))
    w.set_tool("max")  # across the first, whose tiles are not painted yet
    mouse(ui, w, Press, (500, 300))
    mouse(ui, w, Move, (520, 600))
    mouse(ui, w, Release, (520, 600))
    assert w.painter.busy and w.undo.count() == 0
    work.release()
    qtbot.waitUntil(lambda: not w.painter.busy, timeout=20000)
    texts = [w.undo.text(i) for i in range(w.undo.count())]
    assert texts == ["Paint ρ → 0", "Paint ρ → 1"]

    first, second = points.by_stroke.values()
    assert first == [(400, 400), (600, 450)] and second == [(500, 300), (520, 600)]
    expected = Layer(w.document.paint.shape, np.float32)
    for target, stroke_points in ((0.0, list(first)), (1.0, list(second))):
        stroke = Stroke(expected, Brush(radius=150, hardness=0.3, opacity=0.8, target=target))
        for p in stroke_points:
            stroke.to(p)
        if target == 0.0:
            only_first = expected.array()
    np.testing.assert_array_equal(
        px(w.document.paint).view(np.uint32), px(expected).view(np.uint32)
    )
    w.undo.undo()
    np.testing.assert_array_equal(px(w.document.paint).view(np.uint32), only_first.view(np.uint32))
    w.undo.undo()
    assert not px(w.document.paint).any()


def test_another_photo_drops_the_strokes_still_draining(
    opened, qtbot, ui, monkeypatch, tmp_path, one_tile_slices
):
    """Opening a file paints the queue whole first (Document.settle); a photo
    change that does not, as an autosave's restore, drops what still drains."""
    w = opened
    w.tone.kappa.setValue(0.3)
    with qtbot.waitSignal(w.files.saved, timeout=20000):
        w.files.write_project(tmp_path / "before.pencil")  # (no paint in it)
    w.brush.update(size=500, hardness=0.5)
    w.set_tool("min")
    work = HeldWork(monkeypatch)
    mouse(ui, w, Press, (400, 400))
    mouse(ui, w, Move, (600, 450))
    mouse(ui, w, Release, (600, 450))
    old_paint = w.document.paint
    waited = []
    w.edits.apply(lambda: waited.append(1))  # an edit that waits for the stroke
    assert w.painter.busy and w.edits.waiting == 1
    assert w.files.restore(tmp_path / "before.pencil")
    assert w.document.params.kappa == pytest.approx(0.3)
    assert not w.painter.busy and w.painter.queued == 0
    assert not w.edits.stroke_open and w.edits.waiting == 0
    assert w.document.paint is None
    work.release()
    # the next stroke paints the new photo: had the old one still been queued, it
    # would be painted and pushed first (strokes drain oldest first)
    with qtbot.waitSignal(w.painter.strokeFinished, timeout=20000):
        mouse(ui, w, Press, (100, 100))
        mouse(ui, w, Release, (100, 100))
    assert w.undo.count() == 1 and px(w.document.paint)[100, 100, 1] == 1.0
    assert not px(old_paint).any() and not waited


def test_an_object_stroke_is_painted_in_slices_and_pushed_once_drained(
    opened, qtbot, ui, monkeypatch, one_tile_slices
):
    w = opened
    w.objects.add()
    mask = w.document.objects[0].mask
    w.brush.update(size=400, hardness=0.5)
    w.set_tool("object")
    points = record_points(monkeypatch)
    mouse(ui, w, Press, (300, 300))
    assert w.painter.queued > 3
    mouse(ui, w, Move, (700, 500))
    mouse(ui, w, Release, (700, 500))
    assert w.painter.busy and w.undo.count() == 1  # ("Add object" only)
    qtbot.waitUntil(lambda: not w.painter.busy, timeout=20000)
    texts = [w.undo.text(i) for i in range(w.undo.count())]
    assert texts == ["Add object “Object 1”", "Paint “Object 1”"]
    alone = [Layer(mask.shape, bool)]
    stroke = ObjectStroke(alone[0], radius=200, hardness=0.5, erase=False)
    for p in list(points):  # (a copy: replaying queues points too)
        stroke.to(p)
    assert px(alone[0]).sum() > 100000
    np.testing.assert_array_equal(px(mask), px(alone[0]))
    np.testing.assert_array_equal(labels(w.document), labels_from_masks([px(mask)]))
    w.undo.undo()
    assert not px(mask).any() and not labels(w.document).any()


def test_saving_while_a_stroke_drains_saves_it_whole(opened, qtbot, ui, tmp_path, one_tile_slices):
    from pencilstudio.io.project import load_project

    w = opened
    w.brush.update(size=500, hardness=0.5)
    w.set_tool("min")
    mouse(ui, w, Press, (400, 400))
    mouse(ui, w, Move, (600, 450))
    mouse(ui, w, Release, (600, 450))
    assert w.painter.busy and w.undo.count() == 0
    with qtbot.waitSignal(w.files.saved, timeout=20000):
        w.files.write_project(tmp_path / "drained.pencil")
    assert not w.painter.busy and w.undo.count() == 1 and w.undo.isClean()
    project = load_project(tmp_path / "drained.pencil")
    np.testing.assert_array_equal(project.rho_paint, w.document.paint)
    assert px(w.document.paint)[420, 500, 1] == 1.0


def test_moves_that_come_while_the_work_is_behind_fold_into_one_segment(
    opened, qtbot, ui, monkeypatch, one_tile_slices
):
    w = opened
    w.brush.update(size=400, hardness=0.5)
    w.set_tool("max")
    points = record_points(monkeypatch)
    work = HeldWork(monkeypatch)
    mouse(ui, w, Press, (300, 300))
    for k in range(1, 11):
        mouse(ui, w, Move, (300 + 20 * k, 300 + 5 * k))
    mouse(ui, w, Release, (500, 350))
    assert points == [(300, 300)]  # the dab; the moves wait for it, folded
    work.release()
    qtbot.waitUntil(lambda: not w.painter.busy, timeout=20000)
    assert points == [(300, 300), (500, 350)]  # one segment to the newest
    expected = Layer(w.document.paint.shape, np.float32)
    stroke = Stroke(expected, Brush(radius=200, hardness=0.5, target=1.0))
    for p in list(points):  # (a copy: replaying queues points too)
        stroke.to(p)
    np.testing.assert_array_equal(
        px(w.document.paint).view(np.uint32), px(expected).view(np.uint32)
    )
