"""The undo history packs the steps far from the undo index, and undo stays exact."""

import numpy as np
import pytest
import shiboken6
from PySide6.QtCore import QPointF

from pencilstudio.gui import history
from pencilstudio.gui.history import NEAR, Packed


@pytest.mark.parametrize(
    "array",
    [
        np.random.default_rng(1).random((70, 90, 2), dtype=np.float32),
        (np.random.default_rng(2).random((64, 50)) > 0.7).astype(np.uint8),
        np.zeros((300, 400, 2), np.float32),
        np.arange(6000, dtype=np.float32).reshape(60, 100)[5:40:2, 3:77],  # a strided view
    ],
)
def test_packed_arrays_come_back_bit_for_bit(array):
    kept = Packed(array)
    out = kept.unpack()
    assert out.dtype == array.dtype and out.shape == array.shape
    np.testing.assert_array_equal(out, array)


def test_paint_packs_to_a_few_percent():
    layer = np.zeros((600, 800, 2), np.float32)
    layer[100:300, 200:500] = (0.7, 1.0)
    assert Packed(layer).nbytes < layer.nbytes / 50


def stroke(window, qtbot, ui, y):
    window.set_tool("min")
    canvas = window.canvas
    points = [canvas.to_widget(QPointF(x, y)) for x in (150, 400, 650)]
    ui.drag(canvas, points)


def states(window):
    """(step index, packed) of the steps that keep a patch."""
    return [(i, holder.packed) for i, holder in window.history.steps()]


def test_far_steps_are_packed_and_undo_and_redo_stay_exact(opened, qtbot, ui, monkeypatch):
    monkeypatch.setattr(history, "PACK_ABOVE", 0)
    w = opened
    w.brush.update(size=60, hardness=0.5, opacity=0.8)
    assert w.document.paint is None  # (made by the first stroke)
    paints = []
    for y in range(120, 620, 100):
        stroke(w, qtbot, ui, y)
        paints.append(w.document.paint.copy())
    paints.insert(0, np.zeros_like(paints[0]))
    steps = w.undo.count()
    assert steps == 5 and w.undo.index() == 5
    # the steps more than NEAR from the index get packed, the near ones stay arrays
    qtbot.waitUntil(lambda: [p for _, p in states(w)] == [True] * (steps - NEAR) + [False] * NEAR)
    raw, packed = w.history.held_bytes
    assert 0 < packed < raw  # (the packed steps take less than the two near ones)

    for i in range(steps, 0, -1):  # undo all, through packed steps
        w.undo.undo()
        np.testing.assert_array_equal(w.document.paint, paints[i - 1])
    assert not w.document.paint[..., 1].any()
    for i in range(1, steps + 1):
        w.undo.redo()
        np.testing.assert_array_equal(w.document.paint, paints[i])


def test_steps_that_come_near_the_index_are_unpacked(opened, qtbot, ui, monkeypatch):
    monkeypatch.setattr(history, "PACK_ABOVE", 0)
    w = opened
    w.brush.update(size=40, hardness=1.0, opacity=1.0)
    for y in range(150, 650, 100):
        stroke(w, qtbot, ui, y)
    qtbot.waitUntil(lambda: sum(p for _, p in states(w)) == 5 - NEAR)
    w.undo.undo()
    w.undo.undo()  # index 3: steps 1-4 are near
    qtbot.waitUntil(lambda: [p for _, p in states(w)] == [True] + [False] * 4)
    w.undo.undo()
    w.undo.undo()
    w.undo.undo()  # index 0: steps 0 and 1 near, the others far again
    qtbot.waitUntil(lambda: [p for _, p in states(w)] == [False, False, True, True, True])
    assert not w.document.paint[..., 1].any()


def test_small_histories_are_left_as_they_are(opened, qtbot, ui):
    w = opened
    w.brush.update(size=40)
    for y in range(150, 650, 100):
        stroke(w, qtbot, ui, y)
    qtbot.wait(3 * history.SETTLE_MS)
    assert not any(p for _, p in states(w))  # a few hundred kilobytes: not worth a job


def invert(window, qtbot):
    before = window.document.paint
    window.mask.invert_action.trigger()
    qtbot.waitUntil(lambda: window.document.paint is not before)


@pytest.mark.parametrize("wait", [False, True], ids=["burst", "one by one"])
def test_an_inverted_layer_far_away_is_packed_and_its_strokes_still_undo(
    opened, qtbot, ui, monkeypatch, wait
):
    """Invert keeps the old paint layer whole; far from the index it is packed, and
    the strokes made on it undo in the array it comes back as."""
    monkeypatch.setattr(history, "PACK_ABOVE", 0)
    w = opened
    w.brush.update(size=50, hardness=0.6, opacity=0.7)
    paints = []
    for step in range(6):
        if step == 2:
            invert(w, qtbot)
        else:
            stroke(w, qtbot, ui, 150 + 80 * step)
        paints.append(w.document.paint.copy())
    paints.insert(0, np.zeros_like(paints[0]))
    inverted = w.undo.command(2)
    assert inverted.text() == "Invert ρ"
    qtbot.waitUntil(lambda: not isinstance(inverted.other, np.ndarray))  # packed
    assert w.history.held_bytes[1] < inverted.other.shape[0] * inverted.other.shape[1]

    for i in range(6, 0, -1):
        w.undo.undo()
        if wait:  # the job unpacks what comes near
            qtbot.wait(2 * history.SETTLE_MS)
            qtbot.waitUntil(lambda: not w.history._busy)
            # near the index (1-4) the layer is an array again, far (5, 0) packed
            assert isinstance(inverted.other, np.ndarray) == (0 < w.undo.index() <= 4)
        np.testing.assert_array_equal(w.document.paint, paints[i - 1])
    for i in range(1, 7):
        w.undo.redo()
        np.testing.assert_array_equal(w.document.paint, paints[i])


def test_values_that_do_not_pack_are_not_tried_again(qtbot, monkeypatch):
    from PySide6.QtGui import QUndoStack

    from pencilstudio.core.brush import Patch
    from pencilstudio.gui.commands import PatchEdit
    from pencilstudio.gui.jobs import Jobs

    monkeypatch.setattr(history, "PACK_ABOVE", 0)
    stack, jobs = QUndoStack(), Jobs()
    kept = history.History(stack, jobs, stack)
    runs = []
    run = jobs.run
    monkeypatch.setattr(jobs, "run", lambda *a, **k: runs.append(1) or run(*a, **k))
    noise = np.random.default_rng(3).random((400, 400, 2), dtype=np.float32)  # packs to ~90 %
    for i in range(5):
        stack.push(PatchEdit(f"edit {i}", Patch.of_box([noise], (0, 400, 0, 400)), print))
    qtbot.waitUntil(lambda: len(runs) == 1 and not kept._busy)
    assert not any(p.packed for _, p in kept.steps())
    stack.undo()  # the index moves: the far steps are still the ones that would not pack
    qtbot.wait(3 * history.SETTLE_MS)
    assert len(runs) == 1
    zeros = np.zeros((400, 400, 2), np.float32)
    for i in range(3):
        stack.push(PatchEdit(f"zeros {i}", Patch.of_box([zeros], (0, 400, 0, 400)), print))
    qtbot.waitUntil(lambda: len(runs) == 2 and not kept._busy)
    assert [p.packed for _, p in kept.steps()] == [False] * 4 + [True, False, False]
    jobs.shutdown()
    shiboken6.delete(stack)  # (with its History, now rather than at exit)


def test_undo_and_redo_unpack_what_the_step_keeps_in_a_job_and_in_order(
    opened, qtbot, ui, monkeypatch
):
    """The Undo and Redo actions have a job unpack the step's packed layer and tiles
    (the window goes on painting meanwhile) instead of the GUI thread; an edit
    landing meanwhile goes after the undo, in order."""
    import threading

    monkeypatch.setattr(history, "PACK_ABOVE", 0)
    w = opened
    w.brush.update(size=50, hardness=0.6, opacity=0.7)
    paints = [np.zeros((*w.document.image.shape[:2], 2), np.float32)]
    stroke(w, qtbot, ui, 150)
    paints.append(w.document.paint.copy())
    invert(w, qtbot)
    paints.append(w.document.paint.copy())
    for y in (300, 420, 540):
        stroke(w, qtbot, ui, y)
        paints.append(w.document.paint.copy())
    first, inverted = w.undo.command(0), w.undo.command(1)
    qtbot.waitUntil(lambda: not isinstance(inverted.other, np.ndarray) and first.patch.packed)

    unpacking, unpack = [], history.Packed.unpack
    monkeypatch.setattr(
        history.Packed,
        "unpack",
        lambda self: unpacking.append(threading.current_thread()) or unpack(self),
    )
    w.history._timer.timeout.disconnect()  # (the history's own job stays out)
    for i in (4, 3, 2):
        w.undo_action.trigger()
        np.testing.assert_array_equal(w.document.paint, paints[i])
    order, result = [], w.history.jobs.result

    def landing(work, **options):  # a job's result lands while the layer is unpacked
        w.edits.apply(lambda: order.append(w.undo.index()))
        return result(work, **options)

    monkeypatch.setattr(w.history.jobs, "result", landing)
    w.undo_action.trigger()  # the invert: its old layer comes back from a job
    assert order == [1]  # (after the undo, not before it)
    np.testing.assert_array_equal(w.document.paint, paints[1])
    w.undo_action.trigger()  # the first stroke: its packed tiles too
    np.testing.assert_array_equal(w.document.paint, paints[0])
    assert unpacking and threading.main_thread() not in unpacking
    for i in range(1, 6):
        w.redo_action.trigger()
        np.testing.assert_array_equal(w.document.paint, paints[i])


def test_an_undo_burst_packs_the_steps_it_leaves_behind_as_it_goes(
    make_window, photo, qtbot, ui, monkeypatch
):
    """Each undo unpacks the step it comes to; the steps a burst leaves far behind
    are packed again while it goes on, not only once the stack settles (12 MP
    edits held 1 GB of arrays in a burst)."""
    monkeypatch.setattr(history, "PACK_ABOVE", 0)
    monkeypatch.setattr(history, "SETTLE_MS", 600_000)  # (the stack never settles here)
    w = make_window()
    ui.wait_frames(qtbot, w, lambda: w.open_photo(photo))
    w.brush.update(size=40, hardness=1.0, opacity=1.0)
    for y in range(150, 750, 100):
        stroke(w, qtbot, ui, y)
    w.history.update()  # (as the stack settles)
    qtbot.waitUntil(lambda: sum(p for _, p in states(w)) == 6 - NEAR)
    monkeypatch.setattr(history, "BURST_BYTES", 0)  # (none may wait)
    for _ in range(6):
        w.undo_action.trigger()  # (each unpacks the step in a job first)
    assert w.undo.index() == 0
    near_then_far = [False] * NEAR + [True] * (6 - NEAR)
    qtbot.waitUntil(lambda: [p for _, p in states(w)] == near_then_far, timeout=10000)


def test_an_undo_waits_for_the_packing_once_the_far_steps_hold_too_much(
    opened, qtbot, ui, monkeypatch
):
    """When the packing jobs fall behind a burst (other programs keep the cores
    busy), an undo packs the far steps in its own job first: memory stays put."""
    monkeypatch.setattr(history, "PACK_ABOVE", 0)
    w = opened
    w.brush.update(size=40, hardness=1.0, opacity=1.0)
    for y in range(150, 750, 100):
        stroke(w, qtbot, ui, y)
    w.history.update()
    qtbot.waitUntil(lambda: sum(p for _, p in states(w)) == 6 - NEAR)
    monkeypatch.setattr(history, "BURST_BYTES", 0)
    monkeypatch.setattr(w.history, "update", lambda: None)  # (the packing jobs never run)
    last = w.document.paint.copy()
    for _ in range(6):
        w.undo_action.trigger()
    assert w.undo.index() == 0
    # at once: behind the index packed (but the step the last undo left), near it arrays
    packed = [p for _, p in states(w)]
    assert packed[:NEAR] == [False] * NEAR and sum(packed[NEAR:]) >= 6 - NEAR - 1
    assert not w.document.paint[..., 1].any()
    for _ in range(6):
        w.redo_action.trigger()
    np.testing.assert_array_equal(w.document.paint, last)  # (through the packed steps)
