"""Snapshots of the document (autosave, save, export, invert, every render) are
tile tables: taken without copying a pixel, and never changed by the edits that
follow."""

import dataclasses
import zipfile

import numpy as np
import pytest
from PySide6.QtCore import QEvent, QPointF, Qt

from pencilstudio.core.brush import Brush, Stroke
from pencilstudio.core.objects import ObjectStroke, SceneObject
from pencilstudio.core.tiles import Layer
from pencilstudio.gui.document import Document
from pencilstudio.io.images import load_image


@pytest.fixture
def doc(qapp):
    d = Document()
    rng = np.random.default_rng(0)
    d.set_photo(rng.random((300, 420, 3), dtype=np.float32))
    d.ensure_paint()
    d.set_objects([SceneObject("a", (200, 30, 30), True, Layer((300, 420), bool))])
    return d


def stroke(doc, points, radius=20):
    s = Stroke(doc.paint, Brush(radius=radius, target=0.0))
    for p in points:
        doc.paint_edited(s.to(p))
    return s.finish()


def object_stroke(doc, points, radius=15):
    s = ObjectStroke(doc.objects[0].mask, radius, 1.0, False)
    for p in points:
        doc.masks_edited(s.to(p))
    return s.finish()


def state(doc):
    return doc.paint.array(), [o.mask.array() for o in doc.objects]


def check(snap, kept):
    paint, masks = kept
    np.testing.assert_array_equal(snap.sources.rho_paint, paint)
    assert len(snap.objects) == len(masks)
    for o, mask in zip(snap.objects, masks, strict=True):
        np.testing.assert_array_equal(o.mask, mask)


def test_a_snapshot_is_the_document_as_it_was_whatever_follows(doc):
    stroke(doc, [(50, 50), (200, 80)])
    object_stroke(doc, [(100, 100), (300, 200)])
    kept = state(doc)
    snap = doc.snapshot()
    # edits go on before a job reads it: strokes over the same tiles, an undo,
    # a list edit, a layer's every tile replaced
    patch = stroke(doc, [(60, 60), (210, 90), (380, 250)])
    object_stroke(doc, [(120, 110)])
    patch.swap()
    patch.swap()
    doc.set_objects([*doc.objects, dataclasses.replace(doc.objects[0], name="b")])
    doc.paint.swap({key: None for key in list(doc.paint.keys())})
    assert not np.array_equal(doc.paint.array(), kept[0])
    check(snap, kept)
    assert snap.photo_name == "" and len(snap.scene) == 1


def test_a_snapshot_copies_no_pixel_and_a_write_after_it_copies_one_tile(doc):
    stroke(doc, [(20, 20), (400, 280)], radius=40)  # across most tiles
    layer = doc.paint
    snap = doc.snapshot()
    assert len(snap.paint) == len(layer) > 6
    assert all(snap.paint.table[k] is layer.get(k) for k in layer.keys())  # (shared)
    stroke(doc, [(30, 30)], radius=5)  # one tile
    after = doc.snapshot()
    assert after.paint.changed(snap.paint) == {(0, 0)}


def test_an_undo_swaps_tile_references_back(doc):
    stroke(doc, [(20, 20), (300, 200)])
    painted = {k: doc.paint.get(k) for k in doc.paint.keys()}
    patch = stroke(doc, [(20, 200), (400, 20)], radius=60)
    assert set(doc.paint.keys()) > set(painted)
    patch.swap()  # undo: the very tiles of before the stroke, no pixel copied
    assert set(doc.paint.keys()) == set(painted)
    assert all(doc.paint.get(k) is t for k, t in painted.items())


LEFT, NONE = Qt.MouseButton.LeftButton, Qt.MouseButton.NoButton


def test_an_invert_asked_while_a_released_stroke_still_paints_inverts_it_whole(
    opened, qtbot, ui, monkeypatch
):
    """Invert takes its snapshot once the strokes still painted in slices are done
    (as a save does): the end of a big stroke is in the inverted layer."""
    from pencilstudio.gui import painting

    monkeypatch.setattr(painting, "SLICE_SECONDS", 0.0)  # (a tile a slice)
    w = opened
    w.brush.update(size=500, hardness=0.5)
    w.set_tool("min")
    canvas = w.canvas
    ui.send_mouse(canvas, QEvent.Type.MouseButtonPress, canvas.to_widget(QPointF(200, 300)))
    ui.send_mouse(canvas, QEvent.Type.MouseMove, canvas.to_widget(QPointF(900, 400)), NONE, LEFT)
    ui.send_mouse(canvas, QEvent.Type.MouseButtonRelease, canvas.to_widget(QPointF(900, 400)))
    assert w.painter.busy and w.painter.queued > 5  # released, most of it still to paint
    w.invert_rho()
    qtbot.waitUntil(lambda: w.undo.count() == 2, timeout=20000)
    assert [w.undo.text(i) for i in range(2)] == ["Paint ρ → 0", "Invert ρ"]
    paint = w.document.paint.array()
    assert paint[400, 900, 0] == pytest.approx(1.0)  # the stroke's end, inverted
    w.undo.undo()
    assert w.document.paint.array()[400, 900, 1] == pytest.approx(1.0)


@pytest.mark.parametrize("kind", ["project", "drawing", "layers"])
def test_a_save_or_export_right_after_undoing_an_invert_writes_that_state(
    opened, qtbot, ui, tmp_path, kind
):
    """A save or an export takes its snapshot at once after an undo put every tile
    of the paint layer back, and writes that state, whatever is painted while its
    job writes."""
    from pencilstudio.io.project import load_project

    w, doc = opened, opened.document
    w.brush.update(size=80, hardness=1.0)
    w.set_tool("min")
    canvas = w.canvas
    ui.drag(canvas, [canvas.to_widget(QPointF(x, 300)) for x in (100, 400)])
    painted = doc.paint.array()
    w.invert_rho()
    qtbot.waitUntil(lambda: w.undo.index() == 2, timeout=20000)
    w.undo.undo()  # (every tile put back)
    np.testing.assert_array_equal(doc.paint.array(), painted)
    files = w.files
    path = tmp_path / {"project": "a.pencil", "drawing": "a.png", "layers": "a.ora"}[kind]
    signal = files.saved if kind == "project" else files.exported
    write = {
        "project": files.write_project,
        "drawing": files.export_drawing,
        "layers": files.export_layers,
    }[kind]
    with qtbot.waitSignal(signal, timeout=30000):
        write(path)
        ui.drag(canvas, [canvas.to_widget(QPointF(x, 500)) for x in (100, 400)])  # meanwhile
    if kind == "project":
        np.testing.assert_array_equal(load_project(path).rho_paint, painted)
        return
    # the file is the one written of that state when nothing follows
    w.undo.undo()  # (the stroke made meanwhile)
    np.testing.assert_array_equal(doc.paint.array(), painted)
    again = path.with_stem("again")
    with qtbot.waitSignal(signal, timeout=30000):
        write(again)
    assert contents(again) == contents(path)


def contents(path):
    """A drawing's pixels, or each entry of a layered file (not the zip's dates)."""
    if path.suffix == ".png":
        return load_image(path).tobytes()
    with zipfile.ZipFile(path) as z:
        return {name: z.read(name) for name in z.namelist()}


def test_a_snapshot_reads_the_texture_once_for_each_setting(doc, monkeypatch):
    """Every edit's snapshot takes the texture; it is read (the file system asked)
    once for each texture setting and photo, not for each snapshot."""
    from pencilstudio.io import textures

    reads = []
    real = textures.load_texture
    monkeypatch.setattr(textures, "load_texture", lambda spec: reads.append(spec) or real(spec))
    first = doc.snapshot().texture
    for gamma in (1.5, 1.7, 1.9):
        doc.set_params(doc.params.replace(gamma=gamma))
        assert doc.snapshot().texture is first
    assert reads == [doc.params.texture]
    other = "crosshatch" if doc.params.texture != "crosshatch" else "hatching"
    doc.set_params(doc.params.replace(texture=other))  # (checked as it is set)
    assert doc.snapshot().texture is real(other)
    assert doc.snapshot().texture is real(other)
    assert reads.count(other) == 2
    doc.set_photo(doc.image)
    doc.snapshot()
    assert reads.count(other) == 3  # (another photo: read afresh)
