"""The undo history keeps the tiles its steps replaced within a memory limit: past
it the oldest steps go, the rest undo and redo exactly."""

import gc
import weakref

import numpy as np
from PySide6.QtCore import QPointF

from pencilstudio.gui.history import MIN_LIMIT, default_limit


def stroke(window, ui, y, tool="min"):
    window.set_tool(tool)
    canvas = window.canvas
    ui.drag(canvas, [canvas.to_widget(QPointF(x, y)) for x in (150, 400, 650)])


def held(window):
    """What the steps keep, counted from the steps themselves."""
    stack = window.undo
    return sum(stack.command(i).nbytes for i in range(stack.count()))


def test_the_default_limit_is_a_quarter_of_physical_memory_and_at_least_512_mb():
    assert default_limit(8 << 30) == 2 << 30
    assert default_limit(1 << 30) == MIN_LIMIT == 512 << 20


def test_the_history_counts_the_tiles_the_steps_keep_as_they_swap(opened, ui):
    w = opened
    w.brush.update(size=60, hardness=1.0)
    stroke(w, ui, 200)  # on empty tiles: its step keeps nothing
    assert w.history.held == held(w) == 0
    stroke(w, ui, 210, tool="max")  # over the first: it keeps the tiles it painted over
    kept = w.history.held
    assert kept == held(w) > 0
    w.undo.undo()
    w.undo.undo()  # undone, the steps keep the painted tiles
    assert w.history.held == held(w) > kept
    w.undo.redo()
    w.undo.redo()
    assert w.history.held == held(w) == kept
    w.undo.undo()
    stroke(w, ui, 500)  # (the step to redo goes)
    assert w.history.held == held(w)


def test_past_the_limit_the_oldest_steps_go_and_the_rest_undo_exactly(opened, qtbot, ui):
    w = opened
    w.brush.update(size=80, hardness=1.0)
    messages = []
    w.history.message.connect(lambda text, ms: messages.append(text))
    stroke(w, ui, 300)
    first = w.undo.command(0).patch.tiles[0][0]  # (the layer)
    states = [w.document.paint.array()]
    tiles = []
    for k in range(6):  # each over the one before: each keeps the tiles it painted over
        tool = "max" if k % 2 == 0 else "min"
        # (the renders of it done: they hold the tiles of the state they rendered)
        ui.wait_frames(qtbot, w, lambda k=k, tool=tool: stroke(w, ui, 300 + 5 * (k % 2), tool))
        tiles.append(
            {key: weakref.ref(t) for key, t in w.undo.command(k + 1).patch.tiles[0][1].items()}
        )
        states.append(w.document.paint.array())
    step = w.history.held // 6
    assert step > 0 and not messages and w.history.floor == 0
    w.history.set_limit(3 * step + step // 2)  # room for three steps' tiles
    assert w.history.held <= w.history.limit and w.history.floor == 4
    assert len(messages) == 1 and "memory limit" in messages[0]
    gc.collect()
    assert all(ref() is None for ref in tiles[0].values())  # the oldest steps' tiles went
    assert all(ref() is not None for ref in tiles[-1].values())
    # undo goes down to the oldest step kept, no further
    for index in (6, 5, 4):  # (states[i]: the paint at undo index i + 1)
        assert w.undo_action.isEnabled()
        w.undo_action.trigger()
        np.testing.assert_array_equal(w.document.paint.array(), states[index - 1])
    assert w.undo.index() == 4 and not w.undo_action.isEnabled()
    assert w.document.paint is first
    for index in (5, 6, 7):
        w.redo_action.trigger()
        np.testing.assert_array_equal(w.document.paint.array(), states[index - 1])
    stroke(w, ui, 600)  # more steps: the oldest of them go in turn, one note only
    assert w.history.held <= w.history.limit and len(messages) == 1


def test_an_undo_into_a_step_that_went_changes_nothing(opened, ui):
    """The stack deletes a step the limit let go when an undo reaches it (as the
    Undo action never does): the document stays as it is."""
    w = opened
    w.brush.update(size=80, hardness=1.0)
    for k in range(4):
        stroke(w, ui, 300, tool="max" if k % 2 else "min")
    w.history.set_limit(1)  # (all but the last step done go)
    assert w.history.floor == 3
    kept = w.document.paint.array()
    w.undo.undo()  # the last step: undone
    before = w.document.paint.array()
    assert not np.array_equal(before, kept)
    w.undo.undo()  # a step that went: deleted, nothing changes
    np.testing.assert_array_equal(w.document.paint.array(), before)
    assert w.undo.count() == 3 and w.history.floor == 2
    w.undo.redo()
    np.testing.assert_array_equal(w.document.paint.array(), kept)


def test_the_limit_is_a_preference_kept_between_runs(make_window, settings, qtbot):
    from pencilstudio.gui.preferences import UNDO_LIMIT_KEY

    w = make_window()
    assert w.history.limit == default_limit() >> 20 << 20  # (whole megabytes)
    w.show_preferences()
    dialog = w.preferences
    assert dialog.undo_limit.value() == default_limit() >> 20
    dialog.undo_limit.setValue(700)
    dialog.accept()
    assert w.history.limit == 700 << 20
    assert int(settings.value(UNDO_LIMIT_KEY)) == 700
    assert make_window(settings=settings).history.limit == 700 << 20
