"""The renderer keeps the tiles of the view current: a tile rendered for a state an
edit has since changed never counts as the newest drawing.

The race is staged deterministically: the tile worker is held between tiles, the
edit lands, the worker goes on.
"""

import queue
import threading

from PySide6.QtCore import QObject, QThread, Slot

from pencilstudio import engine
from pencilstudio.core.brush import Brush, Stroke


class TileGate:
    """While armed, holds the tile worker after each box it renders (on its thread
    or its helper's): each held box puts an event in :attr:`held`, set to let it
    go on. (Only the tile worker's: a job's box, the photo's noise, goes by.)"""

    def __init__(self, monkeypatch):
        self.armed = False
        self.held: queue.Queue = queue.Queue()
        region = engine.Drawing.region

        def held(drawing, box, *args, **kwargs):
            layers = region(drawing, box, *args, **kwargs)
            if self.armed and (
                QThread.currentThread().objectName() == "render-full"
                or threading.current_thread().name.startswith("render-full-tile")
            ):
                go = threading.Event()
                self.held.put(go)
                assert go.wait(30)
            return layers

        monkeypatch.setattr(engine.Drawing, "region", held)

    def next(self) -> threading.Event:
        """The next box held (its event)."""
        return self.held.get(timeout=30)


class Landed(QObject):
    """The tile frames of ``generation`` that reached the GUI thread: connected
    after the renderer, each is here once the renderer has taken it."""

    def __init__(self, generation):
        super().__init__()
        self.generation, self.frames = generation, []

    @Slot(object)
    def take(self, frame):
        if frame.generation == self.generation:
            self.frames.append(frame)


def test_a_tile_of_the_state_before_a_saliency_toggle_never_counts_as_current(
    opened, qtbot, ui, monkeypatch
):
    """At 100 %, a tile made before "Estimate from saliency" is turned on (a global
    stage: rho changes over the whole photo) lands after the toggle: it is not put
    on the board as current, the view waits for its tile of the new state, and
    then every tile is that of the whole drawing with saliency."""
    w, r = opened, opened.renderer
    ui.look_at(qtbot, w, 600, 450)
    gate = TileGate(monkeypatch)
    gate.armed = True
    w._edit("gamma", "Change γ", gamma=w.document.params.gamma + 0.3)
    first = gate.next()  # a tile of the gamma edit is made, not yet passed on
    before = r.generation
    landed = Landed(before)
    r.threads["full"].frameReady.connect(landed.take)
    w.mask.auto_action.trigger()
    assert w.document.params.auto_mask and r.generation == before + 1
    first.set()
    second = gate.next()  # the first tile of the new state is held in turn
    qtbot.waitUntil(lambda: bool(landed.frames), timeout=30000)
    key = landed.frames[0].key
    assert not r.board.current(key, r.generation)
    assert not r.shows(r.generation, w.canvas.preview.generation)
    gate.armed = False
    second.set()
    ui.wait_frames(qtbot, w, lambda: None, edit=False)
    assert r.board.current(key, r.generation)
    assert ui.assert_tiles_are_the_drawing(w) >= 4


def test_a_stroke_elsewhere_leaves_the_tiles_a_slider_made_stale_stale(
    opened, qtbot, ui, monkeypatch
):
    """At 100 %, a gamma edit makes every tile of the view stale; a stroke of rho
    paint outside the view lands before the tiles of the new state do (a loaded
    machine's worker is slow): the tiles stay stale (they showed the drawing of
    the old gamma as current), and once made again they are the whole drawing."""
    w, r, doc = opened, opened.renderer, opened.document
    ui.look_at(qtbot, w, 300, 225)
    wanted = r.wanted()
    assert wanted and all(r.board.current(k, r.generation) for k in wanted)
    gate = TileGate(monkeypatch)
    gate.armed = True
    w._edit("gamma", "Change γ", gamma=doc.params.gamma + 0.3)
    first = gate.next()  # the worker holds after its first box of the gamma edit
    assert not any(r.board.current(k, r.generation) for k in wanted)
    far = (doc.shape[1] - 20, doc.shape[0] - 20)  # the photo's far corner, out of view
    doc.paint_edited(Stroke(doc.ensure_paint(), Brush(radius=6, target=0.0)).to(far))
    assert not any(r.board.current(k, r.generation) for k in wanted)
    gate.armed = False
    first.set()
    ui.wait_frames(qtbot, w, lambda: None, edit=False)
    assert all(r.board.current(k, r.generation) for k in wanted)
    assert ui.assert_tiles_are_the_drawing(w) >= 4


def test_the_tiles_of_a_view_are_worked_out_once_not_as_each_lands(opened, qtbot, ui, monkeypatch):
    """At 100 %, an edit's tiles land one by one, and each asks which tiles the view
    wants (to keep them on the board): the view's list is worked out once for the
    view, not again for each tile; a pan works it out anew."""
    from pencilstudio.gui import board, renderer

    w, r = opened, opened.renderer
    ui.look_at(qtbot, w, 300, 225)
    calls = []

    def counted(*args):
        calls.append(args)
        return board.keys_in(*args)

    monkeypatch.setattr(renderer, "keys_in", counted)
    ui.wait_frames(qtbot, w, lambda: w._edit("gamma", "Change γ", gamma=2.1))
    assert len(r.wanted()) >= 4 and len(calls) <= 1
    w.canvas.pan(-300, -200)
    assert r.wanted() == board.keys_in(w.document.shape, w.canvas.view_box(), 0)
    assert len(calls) <= 2
