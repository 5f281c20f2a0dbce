"""Snapshots of the document (autosave, invert) copy only what changed since the
last one, and never hand out an array that is still written."""

import dataclasses
import weakref

import numpy as np
import pytest

from pencilstudio.core.brush import Brush, Stroke
from pencilstudio.core.objects import SceneObject
from pencilstudio.gui.document import Document


@pytest.fixture
def doc(qapp):
    d = Document()
    rng = np.random.default_rng(0)
    d.set_photo(rng.random((300, 420, 3), dtype=np.float32))
    d.ensure_paint()
    mask = np.zeros((300, 420), bool)
    d.set_objects([SceneObject(name="a", mask=mask, colour=(200, 30, 30), visible=True)])
    return d


def stroke(doc, points, radius=20):
    s = Stroke(doc.paint, Brush(radius=radius, target=0.0))
    for p in points:
        doc.paint_edited(s.to(p))
    s.finish()


def check(doc, snap):
    np.testing.assert_array_equal(snap.sources.rho_paint, doc.paint)
    for o, kept in zip(doc.objects, snap.objects, strict=True):
        np.testing.assert_array_equal(kept.mask, o.mask)
        assert kept.mask is not o.mask and not kept.mask.flags.writeable
    assert snap.sources.rho_paint is not doc.paint
    assert not snap.sources.rho_paint.flags.writeable


def test_a_snapshot_is_the_document_as_it_was(doc):
    stroke(doc, [(50, 50), (200, 80)])
    first = doc.snapshot()
    check(doc, first)
    kept = first.sources.rho_paint.copy()
    stroke(doc, [(300, 200), (350, 250)])  # edits go on while a job holds it
    np.testing.assert_array_equal(first.sources.rho_paint, kept)
    second = doc.snapshot()  # the first is still held: a copy of its own
    assert second.sources.rho_paint is not first.sources.rho_paint
    check(doc, second)
    np.testing.assert_array_equal(first.sources.rho_paint, kept)


def test_the_next_snapshot_reuses_the_last_copy_and_copies_the_edited_tiles(doc):
    stroke(doc, [(60, 60)])
    snap = doc.snapshot()
    array = snap.sources.rho_paint
    # a mark in the copy where nothing will be edited: a whole copy would lose it
    array.flags.writeable = True
    array[290, 5] = 7.0
    paint, mask = weakref.ref(array), weakref.ref(snap.objects[0].mask)
    del snap, array  # the autosave is written
    stroke(doc, [(300, 150), (380, 240)])
    doc.objects[0].mask[10:40, 200:260] = True
    doc.masks_edited((10, 40, 200, 260))
    again = doc.snapshot()
    assert again.sources.rho_paint is paint() and again.objects[0].mask is mask()  # reused
    kept = again.sources.rho_paint
    assert kept[290, 5, 0] == 7.0  # only the edited tiles were copied
    kept.flags.writeable = True
    kept[290, 5] = doc.paint[290, 5]
    kept.flags.writeable = False
    check(doc, again)


def test_undoing_a_list_edit_or_replacing_a_layer_is_seen(doc):
    snap = doc.snapshot()
    del snap
    # pixels swapped back by an undo of a list edit: announced by set_objects only
    doc.objects[0].mask[100:150, 100:150] = True
    doc.set_objects(doc.objects)
    check(doc, doc.snapshot())
    # the paint layer replaced whole (invert)
    doc.replace_paint(np.full_like(doc.paint, 0.5))
    check(doc, doc.snapshot())
    # a new object, and another photo
    obj = SceneObject(name="b", mask=np.ones((300, 420), bool), colour=(0, 0, 200), visible=True)
    doc.set_objects([*doc.objects, obj])
    check(doc, doc.snapshot())
    doc.set_photo(np.zeros((300, 420, 3), np.float32), paint=np.ones((300, 420, 2), np.float32))
    snap = doc.snapshot()
    assert (snap.sources.rho_paint == 1).all() and snap.objects == ()
    assert dataclasses.replace(snap).photo_name == ""


def test_while_a_job_holds_the_last_copy_the_next_takes_only_the_edited_tiles(doc):
    stroke(doc, [(60, 60)])
    held = doc.snapshot()
    held_paint, held_mask = held.sources.rho_paint, held.objects[0].mask
    stroke(doc, [(300, 150), (380, 240)])
    doc.objects[0].mask[10:40, 200:260] = True
    doc.masks_edited((10, 40, 200, 260))
    paint, mask = doc.paint.copy(), doc.objects[0].mask.copy()
    second = doc.snapshot()  # (on the GUI thread: the edited tiles copied, no more)
    assert second.paint.base is held_paint and second.masks[0].base is held_mask
    tiles = sum(t.size for _, t in second.paint.tiles)
    assert 0 < tiles < doc.paint.size // 2
    # edits go on before a job reads it: it is still the document as it was
    stroke(doc, [(100, 250), (20, 280)])
    doc.objects[0].mask[:] = False
    doc.masks_edited(None)
    np.testing.assert_array_equal(second.sources.rho_paint, paint)
    np.testing.assert_array_equal(second.objects[0].mask, mask)
    assert not second.sources.rho_paint.flags.writeable
    assert second.sources.rho_paint is not held_paint
    np.testing.assert_array_equal(held.sources.rho_paint, held_paint)  # never written


def test_tiles_edited_while_a_copy_was_held_are_copied_into_it_once_it_is_free(doc):
    stroke(doc, [(60, 60)])
    held = doc.snapshot()
    kept = weakref.ref(held.sources.rho_paint)
    stroke(doc, [(300, 150), (380, 240)])  # edited while held
    doc.snapshot()  # (handed out beside it, and let go)
    del held  # the job is done
    stroke(doc, [(100, 250)])  # edited since
    again = doc.snapshot()
    assert again.sources.rho_paint is kept()  # the same copy, brought up to date
    check(doc, again)


def test_a_layer_replaced_with_its_copy_is_not_copied_again(doc):
    """Clear puts in an empty layer and an empty copy of it: the next snapshot (an
    autosave) starts from that copy, and copies only what was edited since."""
    layer = np.zeros_like(doc.paint)
    copy = np.zeros_like(doc.paint)
    copy.flags.writeable = False
    old = doc.paint
    doc.snapshot()  # (a mirror of the old layer)
    doc.replace_paint(layer, copy)
    assert id(old) not in doc._mirrors  # (its copy goes now)
    made = weakref.ref(copy)
    del copy
    snap = doc.snapshot()
    assert snap.sources.rho_paint is made()
    check(doc, snap)
    del snap
    stroke(doc, [(60, 60)])
    again = doc.snapshot()
    assert again.sources.rho_paint is made()  # brought up to date in place
    check(doc, again)
    with pytest.raises(ValueError, match="read-only"):
        doc.replace_paint(layer.copy(), layer.copy())


class HeldJobs:
    """Jobs whose work and landing the test runs, in the order it chooses."""

    def __init__(self):
        self.queued = []

    def run(self, work, done, failed):
        self.queued.append((work, done))


def check_the_jobs_copy(doc, made):
    """The next snapshot hands out the job's copy (``made``, a weak reference), up to date."""
    snap = doc.snapshot()
    assert snap.sources.rho_paint is made()
    check(doc, snap)


def put_back(jobs, value=0.25):
    """A document on ``jobs`` whose paint layer was just put in whole (as an undo
    of invert puts the layer before back, with no copy for snapshots)."""
    doc = Document(jobs=jobs)
    doc.set_photo(np.zeros((300, 420, 3), np.float32))
    doc.ensure_paint()
    doc.replace_paint(np.full_like(doc.paint, value))
    return doc


def test_a_layer_put_back_by_undo_is_copied_by_a_job_edits_meanwhile_included(qtbot):
    """Undo or redo of invert puts a whole layer back: a job copies it for the next
    snapshot (an autosave), not the GUI thread then; edits made while the job
    reads it are in that snapshot all the same."""
    jobs = HeldJobs()
    doc = put_back(jobs)
    assert not jobs.queued  # (not at once: an undo burst goes on)
    qtbot.waitUntil(lambda: len(jobs.queued) == 1, timeout=2000)
    work, done = jobs.queued.pop()
    stroke(doc, [(60, 60)])  # painted before the job reads this tile...
    (copy,) = work()
    stroke(doc, [(300, 200), (380, 250)])  # ... and after
    done([copy])
    made = weakref.ref(copy)
    del copy  # (the job is done with it)
    check_the_jobs_copy(doc, made)


def test_a_snapshot_before_the_job_has_copied_the_layer_copies_it_itself(qtbot):
    jobs = HeldJobs()
    doc = put_back(jobs)
    qtbot.waitUntil(lambda: len(jobs.queued) == 1, timeout=2000)
    work, done = jobs.queued.pop()
    snap = doc.snapshot()  # the autosave came first
    check(doc, snap)
    (late,) = work()
    done([late])  # (too late: dropped)
    late = weakref.ref(late)
    del snap
    stroke(doc, [(60, 60)])
    again = doc.snapshot()
    assert late() is None or again.sources.rho_paint is not late()
    check(doc, again)
    # an undo burst: only the layer that stays is copied
    for value in (0.5, 0.75, 1.0):
        doc.replace_paint(np.full_like(doc.paint, value))
    qtbot.waitUntil(lambda: len(jobs.queued) == 1, timeout=2000)
    qtbot.wait(400)
    assert len(jobs.queued) == 1
    work, done = jobs.queued.pop()
    done(work())
    check(doc, doc.snapshot())


def test_copy_now_copies_in_a_job_at_once_then_calls_back_edits_meanwhile_included(qtbot):
    """An invert or autosave asked right after a layer was put back whole waits for
    a job's copy (copy_now) instead of copying the layer on the GUI thread."""
    jobs = HeldJobs()
    doc = Document(jobs=jobs)
    doc.set_photo(np.zeros((300, 420, 3), np.float32))
    doc.ensure_paint()
    assert doc.copies_ready()  # (a new layer's copy is an empty one)
    doc.replace_paint(np.full_like(doc.paint, 0.25))
    assert not doc.copies_ready()  # (put back whole)
    called = []
    doc.copy_now(lambda: called.append(doc.copies_ready()))
    doc.copy_now(lambda: called.append("second"))  # (asked again meanwhile: one job)
    assert len(jobs.queued) == 1 and not called  # at once, not after the timer
    work, done = jobs.queued.pop()
    (copy,) = work()
    stroke(doc, [(300, 200), (380, 250)])  # painted while the job read the layer
    made = weakref.ref(copy)
    done([copy])
    del copy
    assert called == [True, "second"] and not jobs.queued
    check_the_jobs_copy(doc, made)


def test_a_copy_now_of_the_last_photo_calls_nothing_back(qtbot):
    jobs = HeldJobs()
    doc = put_back(jobs)
    called = []
    doc.copy_now(lambda: called.append(1))
    doc.set_photo(np.zeros((200, 100, 3), np.float32))  # another photo before it lands
    work, done = jobs.queued.pop()
    done(work())
    assert not called
    doc.ensure_paint()
    doc.replace_paint(np.full_like(doc.paint, 0.5))
    doc.copy_now(lambda: called.append(2))  # (the dropped job does not hold the next)
    assert len(jobs.queued) == 1


def test_an_opened_projects_layers_and_new_masks_are_copied_by_a_job(qtbot):
    jobs = HeldJobs()
    doc = Document(jobs=jobs)
    paint = np.full((300, 420, 2), 0.5, np.float32)
    mask = np.zeros((300, 420), bool)
    mask[50:100, 60:200] = True
    obj = SceneObject(name="a", mask=mask, colour=(200, 30, 30), visible=True)
    doc.set_photo(np.zeros((300, 420, 3), np.float32), paint=paint, objects=(obj,))
    qtbot.waitUntil(lambda: len(jobs.queued) == 1, timeout=2000)
    work, done = jobs.queued.pop()
    copies = work()
    done(copies)
    made = [weakref.ref(c) for c in copies]
    del copies
    snap = doc.snapshot()
    assert {id(snap.sources.rho_paint), id(snap.objects[0].mask)} == {id(m()) for m in made}
    check(doc, snap)
    del snap
    new = SceneObject(name="b", mask=~mask, colour=(0, 0, 200), visible=True)
    doc.set_objects([*doc.objects, new])
    qtbot.waitUntil(lambda: len(jobs.queued) == 1, timeout=2000)
    work, done = jobs.queued.pop()
    (copy,) = work()  # (the new mask only: the others have their copies)
    done([copy])
    made = weakref.ref(copy)
    del copy
    snap = doc.snapshot()
    assert snap.objects[1].mask is made()
    check(doc, snap)


def test_an_invert_right_after_undoing_one_waits_for_the_jobs_copy(opened, qtbot, monkeypatch):
    """Undoing an invert puts the layer before back whole; an invert asked then
    takes its snapshot once a job has copied that layer, not by copying it on the
    GUI thread, and inverts the same state."""
    w, doc = opened, opened.document
    ready = []
    take = doc.snapshot
    monkeypatch.setattr(doc, "snapshot", lambda: (ready.append(doc.copies_ready()), take())[1])
    w.invert_rho()
    qtbot.waitUntil(lambda: w.undo.index() == 1, timeout=20000)
    first = doc.paint.copy()
    w.undo.undo()
    assert not doc.copies_ready()
    w.invert_rho()
    assert ready == [True]  # (not yet: the copy is being made)
    qtbot.waitUntil(lambda: w.undo.index() == 1 and w.undo.text(0) == "Invert ρ", timeout=20000)
    qtbot.waitUntil(lambda: not w.edits.waiting and len(ready) == 2, timeout=20000)
    assert ready == [True, True]
    np.testing.assert_array_equal(doc.paint, first)


def test_a_big_stroke_since_the_last_snapshot_is_copied_by_a_job(qtbot, monkeypatch):
    """The tiles a big brush stroke edited are too many to copy on the GUI thread
    (60-120 ms for a whole paint layer at 12 MP): an invert or autosave then waits
    for a job's copy of the layer, as after an undo put a layer back whole."""
    import pencilstudio.gui.document as document

    jobs = HeldJobs()
    doc = Document(jobs=jobs)
    doc.set_photo(np.zeros((300, 420, 3), np.float32))
    doc.ensure_paint()
    tile = 128 * 128 * doc.paint.nbytes // (300 * 420)  # (bytes of one tile of it)
    monkeypatch.setattr(document, "GUI_COPY_BYTES", 4 * tile)
    stroke(doc, [(60, 60)])  # 1 tile
    assert doc.copies_ready()
    check(doc, doc.snapshot())
    stroke(doc, [(20, 150), (400, 150)], radius=40)  # across 8 tiles
    assert not doc.copies_ready()
    called = []
    doc.copy_now(lambda: called.append(doc.copies_ready()))
    work, done = jobs.queued.pop()
    (copy,) = work()
    stroke(doc, [(300, 260)])  # painted while the job read the layer: 1 tile
    made = weakref.ref(copy)
    done([copy])
    del copy
    assert called == [True] and not jobs.queued
    check_the_jobs_copy(doc, made)


@pytest.mark.parametrize("kind", ["project", "drawing", "layers"])
def test_a_save_or_export_right_after_undoing_an_invert_waits_for_the_jobs_copy(
    opened, qtbot, monkeypatch, tmp_path, kind
):
    """A save or an export takes its snapshot once a job has copied a layer put
    back whole, not by copying it on the GUI thread, and writes that state."""
    from pencilstudio.io.project import load_project

    w, doc = opened, opened.document
    doc.ensure_paint()
    stroke(doc, [(100, 100), (400, 300)], radius=40)
    painted = doc.paint.copy()
    w.invert_rho()
    qtbot.waitUntil(lambda: w.undo.index() == 1, timeout=20000)
    w.undo.undo()  # (the layer before is back whole)
    np.testing.assert_array_equal(doc.paint, painted)
    ready = []
    take = doc.snapshot
    monkeypatch.setattr(doc, "snapshot", lambda: (ready.append(doc.copies_ready()), take())[1])
    assert not doc.copies_ready()
    files = w.files
    path = tmp_path / {"project": "a.pencil", "drawing": "a.png", "layers": "a.ora"}[kind]
    signal = files.saved if kind == "project" else files.exported
    with qtbot.waitSignal(signal, timeout=30000):
        if kind == "project":
            files.write_project(path)
        elif kind == "drawing":
            files.export_drawing(path)
        else:
            files.export_layers(path)
    assert ready == [True] and path.exists()
    if kind == "project":
        np.testing.assert_array_equal(load_project(path).rho_paint, painted)
