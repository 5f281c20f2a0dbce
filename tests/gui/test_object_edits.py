"""Depth-ordered objects in the editor: list edits, the object brush, rho from
the depth order, GrabCut, saliency, projects and layers, each with undo."""

import xml.etree.ElementTree as ET
import zipfile

import cv2
import numpy as np
import pytest
from PySide6.QtCore import QModelIndex, QPointF, Qt

W, H = 320, 240
BRIGHT = (110.0, 120.0, 60.0)  # disc centre x, y and radius
DARK = (190.0, 120.0, 50.0)


def disc(cx, cy, r):
    """Pixels whose centres lie within r: what a hard dab at (cx, cy) paints."""
    yy, xx = np.mgrid[:H, :W]
    return (xx + 0.5 - cx) ** 2 + (yy + 0.5 - cy) ** 2 <= r * r


def shapes_photo(path, background, shapes, noise, seed):
    """A photo of flat ``shapes`` ((mask, colour), later on top) on ``background``,
    with noise: small enough that the preview is the full-size render."""
    rng = np.random.default_rng(seed)
    image = np.full((H, W, 3), background, np.float32)
    for mask, colour in shapes:
        image[mask] = colour
    image += rng.normal(0, noise, image.shape).astype(np.float32)
    u8 = (np.clip(image, 0, 1) * 255 + 0.5).astype(np.uint8)
    cv2.imwrite(str(path), cv2.cvtColor(u8, cv2.COLOR_RGB2BGR))
    return path


@pytest.fixture(scope="module")
def discs_photo(tmp_path_factory):
    """A bright disc partly behind a dark one, on mid grey."""
    shapes = [(disc(*BRIGHT), (0.97, 0.9, 0.75)), (disc(*DARK), (0.1, 0.12, 0.3))]
    return shapes_photo(tmp_path_factory.mktemp("objects") / "discs.png", 0.5, shapes, 0.004, 1)


@pytest.fixture
def doc_window(window, qtbot, ui, discs_photo):
    ui.wait_frames(qtbot, window, lambda: window.open_photo(discs_photo))
    assert window.renderer.preview_is_full
    return window


def names(window):
    return [o.name for o in window.document.objects]


def px(layer):
    """A layer's pixels as an array."""
    return np.asarray(layer)


def labels(document):
    """The labels the document renders with (None: no visible object)."""
    return document.snapshot().sources.labels


def rows(window):
    lst = window.objects_panel.list
    return [lst.item(r).text() for r in range(lst.count())]


def dab(window, qtbot, ui, centre, radius, tool="object"):
    """One hard dab of the object brush; returns the frames it led to."""
    window.brush.update(size=2 * radius, hardness=1.0)
    window.set_tool(tool)
    point = window.canvas.to_widget(QPointF(*centre))
    return ui.wait_frames(qtbot, window, lambda: ui.drag(window.canvas, [point]))


def grabcut_gives(monkeypatch, masks):
    """GrabCut gives these masks, one a selection, in turn."""
    from pencilstudio.core import selection

    given = iter(masks)
    monkeypatch.setattr(selection, "grabcut_select", lambda image, **kwargs: next(given))


def select(objects, qtbot):
    """Draw a selection rectangle, and wait for GrabCut's mask to come (its cut-out
    is then worked out, and lands once no stroke is open)."""
    with qtbot.waitSignal(
        objects.busy, check_params_cb=lambda message: message == "", timeout=20000
    ):
        objects.select_from_canvas("rect", [QPointF(10, 10), QPointF(300, 220)])


def work_outs(monkeypatch) -> list:
    """The threads that cut-outs are worked out on, each time one is."""
    import threading

    from pencilstudio.gui import object_edits as object_edits

    threads, real = [], object_edits.cut_out_change

    def noted(*args):
        threads.append(threading.current_thread())
        return real(*args)

    monkeypatch.setattr(object_edits, "cut_out_change", noted)
    return threads


def test_add_rename_reorder_hide_remove_each_undo(doc_window, qtbot):
    w, objects, panel = doc_window, doc_window.objects, doc_window.objects_panel
    objects.add()
    objects.add()
    assert names(w) == ["Object 1", "Object 2"]
    assert rows(w) == ["Object 2", "Object 1"]  # the nearest on top
    assert objects.current == 1 and panel.list.currentRow() == 0
    colours = {o.colour for o in w.document.objects}
    assert len(colours) == 2

    panel.list.item(1).setText("Sky")  # what a double-click edit ends with
    assert names(w) == ["Sky", "Object 2"]
    qtbot.waitUntil(lambda: rows(w) == ["Object 2", "Sky"])
    w.undo.undo()
    assert names(w) == ["Object 1", "Object 2"] and rows(w) == ["Object 2", "Object 1"]
    w.undo.redo()
    assert names(w) == ["Sky", "Object 2"]

    first = w.document.objects[0]
    model = panel.list.model()
    assert model.moveRow(QModelIndex(), 1, QModelIndex(), 0)  # a drag of "Sky" to the top
    qtbot.waitUntil(lambda: names(w) == ["Object 2", "Sky"])
    assert rows(w) == ["Sky", "Object 2"]
    assert w.document.objects[1] is first  # the same record, its mask not copied
    assert w.undo.text(w.undo.index() - 1) == "Reorder objects"
    w.undo.undo()
    assert names(w) == ["Sky", "Object 2"] and rows(w) == ["Object 2", "Sky"]
    w.undo.redo()

    panel.list.item(0).setCheckState(Qt.CheckState.Unchecked)  # hide "Sky"
    assert [o.visible for o in w.document.objects] == [True, False]
    w.undo.undo()
    assert all(o.visible for o in w.document.objects)
    assert panel.list.item(0).checkState() == Qt.CheckState.Checked

    objects.set_current(0)
    assert panel.list.currentRow() == 1
    panel.remove_button.click()
    assert names(w) == ["Sky"]
    w.undo.undo()
    assert names(w) == ["Object 2", "Sky"]
    assert w.undo.count() == 5  # add, add, rename, reorder, remove (the undone hide is gone)


def test_the_arrows_and_the_context_menu_edit_the_selected_object(doc_window, qtbot):
    from PySide6.QtWidgets import QApplication, QLineEdit, QMenu, QToolButton

    w, objects, panel = doc_window, doc_window.objects, doc_window.objects_panel
    for name in ("Sky", "Tree", "Cat"):
        objects.add(name)
    up = panel.findChild(QToolButton, "raiseObject")
    down = panel.findChild(QToolButton, "lowerObject")
    assert rows(w) == ["Cat", "Tree", "Sky"] and rows(w)[panel.list.currentRow()] == "Cat"
    assert not up.isEnabled() and down.isEnabled()  # the nearest goes no nearer
    qtbot.mouseClick(down, Qt.MouseButton.LeftButton)
    assert rows(w) == ["Tree", "Cat", "Sky"] and rows(w)[panel.list.currentRow()] == "Cat"
    qtbot.mouseClick(down, Qt.MouseButton.LeftButton)
    assert rows(w) == ["Tree", "Sky", "Cat"] and not down.isEnabled()
    qtbot.mouseClick(up, Qt.MouseButton.LeftButton)
    assert rows(w) == ["Tree", "Cat", "Sky"]
    assert w.undo.text(w.undo.index() - 1) == "Reorder objects"

    # the context menu of a row: its object is selected, the menu offers the rest
    lst = panel.list
    lst.customContextMenuRequested.emit(lst.visualItemRect(lst.item(2)).center())  # "Sky"
    menu = panel.findChild(QMenu)
    qtbot.waitUntil(menu.isVisible)
    assert objects.current == 0 and w.document.objects[0].name == "Sky"
    texts = [a.text() for a in menu.actions() if not a.isSeparator()]
    assert texts == ["Rename…", "Colour…", "Hide", "Bring Nearer", "Send Farther", "Delete"]
    assert not panel.lower_action.isEnabled()  # "Sky" is the farthest
    menu.close()
    panel.hide_action.trigger()
    assert not w.document.objects[0].visible and panel.hide_action.text() == "Show"
    panel.raise_action.trigger()
    assert rows(w) == ["Tree", "Sky", "Cat"]
    panel.rename_action.trigger()
    editor = QApplication.focusWidget()
    assert isinstance(editor, QLineEdit) and editor.text() == "Sky"
    editor.setText("Clouds")
    qtbot.keyClick(editor, Qt.Key.Key_Return)
    qtbot.waitUntil(lambda: rows(w) == ["Tree", "Clouds", "Cat"])
    panel.delete_action.trigger()
    assert rows(w) == ["Tree", "Cat"]
    w.undo.undo()
    assert rows(w) == ["Tree", "Clouds", "Cat"]


def test_painting_an_object_changes_rho_and_the_drawing_along_its_boundary(
    window, qtbot, ui, discs_photo
):
    w = window
    before = ui.wait_frames(qtbot, w, lambda: w.open_photo(discs_photo))["preview"].image.copy()
    assert w.renderer.preview_is_full
    assert labels(w.document) is None
    shown = dab(w, qtbot, ui, BRIGHT[:2], BRIGHT[2])  # no object yet: the brush adds one
    assert names(w) == ["Object 1"]
    mask = w.document.objects[0].mask
    np.testing.assert_array_equal(px(mask), disc(*BRIGHT))
    frame = shown["preview"]
    rho = frame.layers["rho"]
    x_edge, y = int(BRIGHT[0] - BRIGHT[2]), int(BRIGHT[1])  # left rim of the bright disc
    # the nearer object is brighter: the minimal operator, contour inside the disc
    assert rho[y, x_edge] == 0.0 and rho[y, x_edge - 1] == 0.0
    assert rho[10, 10] == 1.0 and rho[y, int(BRIGHT[0])] == 1.0
    strength = frame.layers["outline_strength"]
    assert strength[y, x_edge + 1] > strength[y, x_edge - 2] + 0.2
    changed = np.argwhere((frame.image != before).any(axis=2))
    assert changed.size
    distance = np.hypot(changed[:, 1] + 0.5 - BRIGHT[0], changed[:, 0] + 0.5 - BRIGHT[1])
    assert np.abs(distance - BRIGHT[2]).max() < 2 * w.document.params.neighborhood + 2
    # the object the brush added and its first stroke: one step, named after the stroke
    assert w.undo.count() == 1 and w.undo.text(0) == "Paint “Object 1”"
    assert w.undo_action.text() == "&Undo Paint “Object 1”"

    ui.wait_frames(qtbot, w, w.undo_action.trigger)  # one Ctrl+Z: no empty object left
    assert w.document.objects == () and labels(w.document) is None and rows(w) == []
    ui.wait_frames(qtbot, w, w.undo.redo)
    assert names(w) == ["Object 1"] and rows(w) == ["Object 1"]
    np.testing.assert_array_equal(px(w.document.objects[0].mask), disc(*BRIGHT))

    dab(w, qtbot, ui, BRIGHT[:2], 20, tool="object_erase")
    assert not px(w.document.objects[0].mask)[disc(BRIGHT[0], BRIGHT[1], 19)].any()
    w.undo.undo()
    np.testing.assert_array_equal(px(w.document.objects[0].mask), disc(*BRIGHT))


def test_reordering_flips_the_side_of_the_shared_boundary(doc_window, qtbot, ui):
    w = doc_window
    dab(w, qtbot, ui, BRIGHT[:2], BRIGHT[2])
    w.objects.add()
    shown = dab(w, qtbot, ui, DARK[:2], DARK[2])
    bright_layer = w.document.objects[0].mask
    bright, dark = (px(o.mask) for o in w.document.objects)
    np.testing.assert_array_equal(dark, disc(*DARK))
    np.testing.assert_array_equal(bright, disc(*BRIGHT))  # painting over it took nothing
    # the part of the bright disc the dark one hides, erased from the bright object
    w.objects.set_current(0)
    shown = dab(w, qtbot, ui, DARK[:2], DARK[2], tool="object_erase")
    bright = px(bright_layer)
    np.testing.assert_array_equal(bright, disc(*BRIGHT) & ~disc(*DARK))
    # a point on the shared boundary: the dark disc's left rim, inside the bright one
    y, x = int(DARK[1]), int(DARK[0] - DARK[2])
    assert bright[y, x - 1] and dark[y, x]

    def sides(frame):
        d = frame.layers["outline_strength"]
        return frame.layers["rho"][y, x - 1 : x + 1], d[y, x - 2], d[y, x + 1]

    rho, on_bright, on_dark = sides(shown["preview"])
    assert (rho == 1.0).all()  # the darker object is nearer: D_M, contour on it
    assert on_dark > on_bright + 0.2

    shown = ui.wait_frames(qtbot, w, lambda: w.objects.move(1, 0))
    assert w.document.objects[1].mask is bright_layer
    rho, on_bright, on_dark = sides(shown["preview"])
    assert (rho == 0.0).all()  # now the brighter one is nearer: D_m, contour on it
    assert on_bright > on_dark + 0.2

    shown = ui.wait_frames(qtbot, w, w.undo.undo)
    assert (sides(shown["preview"])[0] == 1.0).all()


def test_grabcut_from_a_rectangle_is_one_undo_step(window, qtbot, ui, ellipse_photo):
    truth = ui.ellipse_truth()
    ui.wait_frames(qtbot, window, lambda: window.open_photo(ellipse_photo))

    window.set_tool("select")
    assert window.canvas.tool == "select" and window.canvas.overlay_visible
    corners = [window.canvas.to_widget(QPointF(*p)) for p in ((80, 45), (170, 100), (262, 186))]
    with qtbot.waitSignal(window.objects.cutDone, timeout=30000):
        ui.drag(window.canvas, corners)
        assert window.status.currentMessage() == "Cutting out the object…"
        assert window.document.objects == ()  # never computed on the GUI thread
    assert window.status.currentMessage() == ""
    assert names(window) == ["Object 1"] and window.undo.count() == 1
    mask = window.document.objects[0].mask
    iou = (px(mask) & truth).sum() / (px(mask) | truth).sum()
    assert iou > 0.9
    assert labels(window.document) is not None
    cut = px(mask)
    window.undo.undo()
    assert window.document.objects == () and labels(window.document) is None
    window.undo.redo()
    assert window.document.objects[0].mask is mask

    # a background scribble across the object's right half takes it out again
    scribble = [window.canvas.to_widget(QPointF(x, 115)) for x in range(200, 250, 5)]
    with qtbot.waitSignal(window.objects.cutDone, timeout=30000):
        ui.drag(window.canvas, scribble, modifiers=Qt.KeyboardModifier.ControlModifier)
    assert window.objects.marks and window.objects.marks[0][0] == "bg"
    assert names(window) == ["Object 1"]  # it went into the selected object
    again = px(window.document.objects[0].mask)
    assert not again[115, 200:250].any() and again[115, 120]
    assert window.undo.count() == 2
    window.undo.undo()
    np.testing.assert_array_equal(px(window.document.objects[0].mask), cut)


def test_from_saliency_starts_an_object_as_one_step(doc_window, qtbot):
    w = doc_window
    assert w.mask.auto_action.isEnabled()
    with qtbot.waitSignal(w.objects.cutDone, timeout=30000):
        w.objects_panel.salient_button.click()
    assert names(w) == ["Salient object"] and w.objects.current == 0
    assert px(w.document.objects[0].mask).any()
    assert not w.mask.auto_action.isEnabled()  # the objects decide rho now
    assert w.undo.count() == 1
    w.undo.undo()
    assert w.document.objects == () and w.mask.auto_action.isEnabled()


def test_overlay_tints_objects_in_their_colours(doc_window, qtbot, ui):
    w = doc_window
    dab(w, qtbot, ui, BRIGHT[:2], BRIGHT[2])
    w.objects.set_colour(0, (0, 0, 255))
    canvas = w.canvas
    inside = canvas.to_widget(QPointF(BRIGHT[0] + 20, BRIGHT[1])).toPoint()
    far = canvas.to_widget(QPointF(300, 20)).toPoint()
    assert canvas.overlay_visible
    tinted = canvas.grab().toImage()
    w.mask.overlay_action.trigger()
    plain = canvas.grab().toImage()
    assert tinted.pixelColor(inside).blue() - tinted.pixelColor(inside).red() > (
        plain.pixelColor(inside).blue() - plain.pixelColor(inside).red() + 40
    )
    assert tinted.pixelColor(far) == plain.pixelColor(far)


def test_projects_and_layers_keep_the_objects(doc_window, make_window, qtbot, ui, tmp_path):
    w = doc_window
    dab(w, qtbot, ui, BRIGHT[:2], BRIGHT[2])
    w.objects.add("Front")
    dab(w, qtbot, ui, DARK[:2], DARK[2])
    w.objects.add("Hidden")
    dab(w, qtbot, ui, (40, 40), 15)
    w.objects.set_visible(2, False)
    w.objects.move(0, 1)  # "Object 1" in the middle
    assert names(w) == ["Front", "Object 1", "Hidden"]
    target = tmp_path / "discs.pencil"
    with qtbot.waitSignal(w.files.saved, timeout=20000):
        w.files.write_project(target)

    again = make_window()
    ui.wait_frames(qtbot, again, lambda: again.open_photo(target))
    for a, b in zip(w.document.objects, again.document.objects, strict=True):
        assert (a.name, a.colour, a.visible) == (b.name, b.colour, b.visible)
        np.testing.assert_array_equal(a.mask, b.mask)
    np.testing.assert_array_equal(labels(again.document), labels(w.document))
    assert rows(again) == ["Hidden", "Object 1", "Front"]
    assert again.objects.current == 2

    layers = tmp_path / "discs.ora"
    with qtbot.waitSignal(w.files.exported, timeout=20000):
        w.files.export_layers(layers)
    with zipfile.ZipFile(layers) as z:
        elements = list(ET.fromstring(z.read("stack.xml")).iter("layer"))
        masks = [z.read(el.get("src")) for el in elements[:2]]
    # top first: the names moved with their masks; the hidden object is left out
    assert [el.get("name") for el in elements[:3]] == [
        "Object 1",
        "Front",
        "rho (1 = max operator)",
    ]
    for png, obj in zip(masks, reversed(w.document.objects[:2]), strict=True):
        mask = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED) > 0
        np.testing.assert_array_equal(mask, obj.mask)


def scene(shapes, visible=None):
    """A document on an empty photo with an object for each mask."""
    from pencilstudio.core.objects import SceneObject
    from pencilstudio.gui.document import Document

    doc = Document()
    doc.set_photo(np.zeros((H, W, 3), np.float32))
    visible = [True] * len(shapes) if visible is None else visible
    doc.set_objects(
        SceneObject(f"o{i}", (40 * i, 80, 200), v, m)
        for i, (m, v) in enumerate(zip(shapes, visible, strict=True))
    )
    doc.set_photo(doc.image, objects=doc.objects)  # (the masks as layers)
    return doc


class Labels:
    """The labels a render works out from a document's snapshots, tile by tile
    (``core.objects.tiled_labels``, as the render workers' feeds do)."""

    def __init__(self, doc):
        self.doc, self.derived = doc, None

    def update(self):
        from pencilstudio.core.objects import tiled_labels

        self.derived = tiled_labels(self.doc.snapshot().shown, self.derived)
        return self.derived

    def whole(self):
        from pencilstudio.core.objects import labels_from_masks

        objects = self.doc.objects
        return labels_from_masks([px(o.mask) for o in objects], [o.visible for o in objects])

    def check(self):
        derived = self.update()
        whole = self.whole()
        if whole is None:
            assert derived is None
        else:
            np.testing.assert_array_equal(derived.tiles.array(), whole)
        return derived


def tiles_of_box(box):
    from pencilstudio.core.tiles import tiles_of

    return set(tiles_of(box))


def test_a_cut_out_into_a_new_object_relabels_its_tiles_only_and_exactly(qapp):
    """The labels after a cut-out (and its undo and redo) are those of a whole
    rebuild, with objects behind it that it overlaps and a hidden one; only the
    tiles the cut-out changed are worked out again."""
    from PySide6.QtGui import QUndoStack

    from pencilstudio.core.objects import SceneObject, set_mask
    from pencilstudio.core.tiles import Layer
    from pencilstudio.gui.commands import ObjectsEdit

    doc = scene([disc(100, 100, 60), disc(200, 120, 50), disc(150, 60, 40)], [True, False, True])
    made = Labels(doc)
    made.check()
    new = (*doc.objects, SceneObject("cut", (9, 9, 9), True, Layer((H, W), bool)))
    patch = set_mask(new[3].mask, disc(150, 110, 45))
    old = doc.objects
    doc.set_objects(new, patch.box)
    assert made.check().changed <= tiles_of_box(patch.box)
    stack = QUndoStack()
    stack.push(ObjectsEdit(doc, "Cut out", old, new, patch))
    stack.undo()
    assert made.check().changed <= tiles_of_box(patch.box) and len(doc.objects) == 3
    stack.redo()
    assert made.check().tiles.array().max() == 3


def test_a_cut_out_is_worked_out_in_a_job_unless_edited_meanwhile(
    window, qtbot, ui, ellipse_photo, monkeypatch
):
    import threading

    threads = work_outs(monkeypatch)
    ui.wait_frames(qtbot, window, lambda: window.open_photo(ellipse_photo))
    window.set_tool("select")
    corners = [window.canvas.to_widget(QPointF(*p)) for p in ((80, 45), (170, 100), (262, 186))]
    with qtbot.waitSignal(window.objects.cutDone, timeout=30000):
        ui.drag(window.canvas, corners)
    assert len(threads) == 1 and threads[0] is not threading.main_thread()
    assert names(window) == ["Object 1"] and px(window.document.objects[0].mask).any()


def test_adding_an_empty_object_works_out_no_label_tile(doc_window, qtbot, ui):
    w = doc_window
    w.objects.add()
    dab(w, qtbot, ui, BRIGHT[:2], 30)
    made = Labels(w.document)
    assert made.check().tiles.array().max() == 1
    w.objects.add()
    assert len(w.document.objects) == 2 and not made.check().changed  # (nothing again)
    dab(w, qtbot, ui, DARK[:2], 20)  # into the new one, in front
    assert made.check().tiles.array().max() == 2
    w.undo.undo()
    w.undo.undo()
    assert len(w.document.objects) == 1 and made.check().tiles.array().max() == 1


def test_cut_outs_worked_out_again_in_a_job_still_land_in_the_order_they_came(
    doc_window, qtbot, ui, monkeypatch
):
    """Two cut-outs come while a stroke of the object brush is open: the first was
    worked out before the stroke edited the object, so it is worked out again (in a
    job) once the stroke is pushed; then they land, in the order they came."""
    import threading

    from PySide6.QtCore import QEvent

    threads = work_outs(monkeypatch)
    w = doc_window
    w.objects.add()
    target = w.document.objects[0].mask
    first, second = disc(110, 120, 60), disc(190, 120, 50)
    grabcut_gives(monkeypatch, [first, second])
    landed = []
    w.objects.cutDone.connect(lambda: landed.append(target.array()))
    w.brush.update(size=20, hardness=1.0)
    w.set_tool("object")
    at = [w.canvas.to_widget(QPointF(*p)) for p in ((40, 40), (60, 44))]
    left, none = Qt.MouseButton.LeftButton, Qt.MouseButton.NoButton
    ui.send_mouse(w.canvas, QEvent.Type.MouseButtonPress, at[0], left, left)
    select(w.objects, qtbot)
    select(w.objects, qtbot)
    ui.send_mouse(w.canvas, QEvent.Type.MouseMove, at[1], none, left)  # edits the object
    ui.send_mouse(w.canvas, QEvent.Type.MouseButtonRelease, at[1], left, none)
    qtbot.waitUntil(lambda: len(landed) == 2, timeout=20000)
    np.testing.assert_array_equal(landed[0], first)
    np.testing.assert_array_equal(px(target), second)  # the last to come, the last to land
    assert threading.main_thread() not in threads and len(threads) == 3  # (the first twice)
    texts = [w.undo.text(i) for i in range(w.undo.count())]
    assert texts == ["Add object “Object 1”", "Paint “Object 1”", *["Cut out “Object 1”"] * 2]
    w.undo.undo()
    np.testing.assert_array_equal(px(target), first)


def test_removing_or_hiding_an_object_relabels_the_tiles_it_and_those_in_front_hold(qapp):
    """Hiding the front object gives its pixels back to the objects behind: the
    labels are worked out again where it lay and where the objects in front of
    it lie (their ranks change), nowhere else."""
    import dataclasses

    shapes = [disc(100, 100, 60), disc(200, 120, 50), disc(150, 60, 40), disc(160, 150, 45)]
    doc = scene(shapes, [False, True, True, True])
    made = Labels(doc)
    made.check()
    objects = doc.objects
    doc.set_objects(objects[:2] + objects[3:])  # remove the third (rank 2 of 3 shown)
    where = set(objects[2].mask.keys()) | set(objects[3].mask.keys())
    assert made.check().changed <= where
    front = doc.objects[2]
    doc.set_objects(doc.objects[:2] + (dataclasses.replace(front, visible=False),))
    assert made.check().changed <= set(front.mask.keys())
    behind = px(doc.objects[1].mask) & disc(160, 150, 45)
    assert behind.any() and (made.derived.tiles.array()[behind] == 1).all()  # (given back)


def test_moving_an_object_in_depth_keeps_the_labels_exact_and_a_rename_keeps_them(
    doc_window, qtbot
):
    """A move (and its undo) makes the labels again where the objects whose ranks
    changed lie; a rename or a move past a hidden object changes no label."""
    w = doc_window
    shapes = [disc(100, 100, 60), disc(200, 120, 50), disc(150, 60, 40), disc(160, 150, 45)]
    for shape in shapes:
        w.objects.add()
        w.document.objects[-1].mask.write((0, H, 0, W), shape)
    w.document.masks_edited(None)
    w.objects.set_visible(1, False)
    made = Labels(w.document)
    made.check()
    for index, to in ((3, 0), (0, 2), (2, 3)):
        w.objects.move(index, to)
        made.check()
    for _ in range(3):
        w.undo.undo()
        made.check()
    revision = w.document.revision["labels"]
    w.objects.move(0, 1)  # past the hidden one: shown in the same order
    w.objects.rename(0, "renamed")
    assert not made.check().changed and w.document.revision["labels"] == revision


def test_the_first_empty_object_gets_labels_of_zeros(doc_window):
    w = doc_window
    assert labels(w.document) is None
    w.objects.add()
    made = labels(w.document)
    assert made.dtype == np.uint8 and made.shape == (H, W) and not made.any()


# -- objects are layers: one cut from inside another leaves it whole ----------------------

CUP, SPOON = (165.0, 125.0, 100.0, 80.0), (150.0, 120.0, 50.0, 11.0)  # centre x, y, semi-axes
CUP_RECT, SPOON_RECT = ((55, 35), (275, 210)), ((92, 100), (208, 140))  # corners to drag


def ellipse(cx, cy, ax, ay):
    yy, xx = np.mgrid[:H, :W]
    return ((xx + 0.5 - cx) / ax) ** 2 + ((yy + 0.5 - cy) / ay) ** 2 <= 1


@pytest.fixture(scope="module")
def cup_photo(tmp_path_factory):
    """A white cup on blue with a wooden spoon lying in it: the spoon is cut out from
    inside the cup."""
    shapes = [(ellipse(*CUP), (0.93, 0.9, 0.84)), (ellipse(*SPOON), (0.55, 0.38, 0.22))]
    path = tmp_path_factory.mktemp("objects") / "cup.png"
    return shapes_photo(path, (0.2, 0.3, 0.45), shapes, 0.02, 5)


def test_an_object_cut_from_inside_another_leaves_it_whole_so_hiding_removing_or_sending_it_back_gives_the_area_back(  # noqa: E501
    qapp, qtbot, monkeypatch
):
    """The document and its undo steps, without a window: the spoon's cut-out
    leaves the cup's mask as it was; hiding, removing or moving the spoon behind
    the cup gives its area back to the cup (never to the background), and each
    step undoes and redoes exactly."""
    from PySide6.QtGui import QUndoStack

    from pencilstudio.core.objects import labels_from_masks
    from pencilstudio.gui.commands import EditQueue
    from pencilstudio.gui.document import Document
    from pencilstudio.gui.jobs import Jobs
    from pencilstudio.gui.object_edits import Objects
    from pencilstudio.gui.painting import BrushSettings

    doc = Document()
    doc.set_photo(np.zeros((H, W, 3), np.float32))
    undo, jobs = QUndoStack(), Jobs()
    objects = Objects(doc, undo, BrushSettings(), jobs, EditQueue())
    made = Labels(doc)
    cup, spoon = ellipse(*CUP), ellipse(*SPOON)
    grabcut_gives(monkeypatch, [cup, spoon])
    try:
        with qtbot.waitSignal(objects.cutDone, timeout=20000):
            select(objects, qtbot)  # (no object selected: into a new one)
        objects.add("Spoon")
        with qtbot.waitSignal(objects.cutDone, timeout=20000):
            select(objects, qtbot)  # (into the spoon)
    finally:
        jobs.shutdown()
    assert [undo.text(i) for i in range(undo.count())] == [
        "Cut out “Object 1”",
        "Add object “Spoon”",
        "Cut out “Spoon”",
    ]
    cup_layer, spoon_layer = (o.mask for o in doc.objects)
    np.testing.assert_array_equal(px(cup_layer), cup)  # whole under the spoon
    np.testing.assert_array_equal(px(spoon_layer), spoon)
    both = labels_from_masks([cup, spoon])
    alone = cup.astype(np.uint8)
    assert (both[spoon] == 2).all()

    def shows(want):
        np.testing.assert_array_equal(labels(doc), want)
        np.testing.assert_array_equal(made.check().tiles.array(), want)  # (as a render's)
        np.testing.assert_array_equal(px(cup_layer), cup)

    shows(both)
    objects.set_visible(1, False)
    shows(alone)  # the spoon's area is the cup's again, not a hole
    undo.undo()
    shows(both)
    undo.redo()
    shows(alone)
    undo.undo()

    objects.remove(1)
    assert names_of(doc) == ["Object 1"]
    shows(alone)
    undo.undo()
    assert doc.objects[1].mask is spoon_layer
    shows(both)
    undo.redo()
    shows(alone)
    undo.undo()

    objects.move(1, 0)  # the spoon behind the cup: hidden by it
    assert doc.objects[0].mask is spoon_layer
    shows(2 * alone)
    undo.undo()
    shows(both)

    assert undo.index() == 3 and undo.text(3) == "Reorder objects"
    for _ in range(3):  # all the way back, and forward again: the same masks
        undo.undo()
    assert doc.objects == () and labels(doc) is None
    for _ in range(3):
        undo.redo()
    assert [o.mask for o in doc.objects] == [cup_layer, spoon_layer]
    shows(both)
    np.testing.assert_array_equal(px(spoon_layer), spoon)


def names_of(document):
    return [o.name for o in document.objects]


def test_in_the_window_hiding_deleting_or_lowering_a_spoon_cut_from_the_cup_gives_the_cup_its_area_back(  # noqa: E501
    window, qtbot, ui, cup_photo, tmp_path
):
    """As a user does it: a rectangle round the cup, Add, a rectangle round the spoon
    inside it; then hide the spoon (its row's tick), delete it, send it farther.
    Each time the drawing is the one of the cup alone, and undo brings back the
    drawing with the spoon, bit for bit. A layered file holds the cup whole."""
    from psd_tools import PSDImage
    from PySide6.QtWidgets import QToolButton

    w, panel = window, window.objects_panel
    ui.wait_frames(qtbot, w, lambda: w.open_photo(cup_photo))
    assert w.renderer.preview_is_full
    cup, spoon = ellipse(*CUP), ellipse(*SPOON)
    w.set_tool("select")

    def cut_out(corners):
        (x0, y0), (x1, y1) = corners
        points = [QPointF(x0, y0), QPointF((x0 + x1) / 2, (y0 + y1) / 2), QPointF(x1, y1)]
        points = [w.canvas.to_widget(p) for p in points]

        def drag():
            with qtbot.waitSignal(w.objects.cutDone, timeout=30000):
                ui.drag(w.canvas, points)

        return ui.wait_frames(qtbot, w, drag)["preview"]

    alone = cut_out(CUP_RECT)
    cup_mask = px(w.document.objects[0].mask)
    assert (cup_mask & cup).sum() / (cup_mask | cup).sum() > 0.95
    assert cup_mask[spoon].all()  # GrabCut took the spoon as part of the cup
    panel.add_button.click()
    both = cut_out(SPOON_RECT)
    assert rows(w) == ["Object 2", "Object 1"]
    spoon_mask = px(w.document.objects[1].mask)
    assert (spoon_mask & spoon).sum() / (spoon_mask | spoon).sum() > 0.9
    np.testing.assert_array_equal(px(w.document.objects[0].mask), cup_mask)  # left whole
    assert (labels(w.document)[spoon_mask] == 2).all()
    psd = tmp_path / "cup.psd"
    with qtbot.waitSignal(w.files.exported, timeout=20000):
        w.files.export_layers(psd)
    layers = {layer.name: layer for layer in PSDImage.open(psd)}
    for name, mask in (("Object 1", cup_mask), ("Object 2", spoon_mask)):
        assert layers[name].bbox == (0, 0, W, H)
        np.testing.assert_array_equal(layers[name].numpy()[..., 0] > 0.5, mask)  # each whole

    def step(action, frame, spoon_shown: bool):
        """Do ``action``: the drawing shown is ``frame``'s; the cup's mask is as it
        was cut; the spoon's area is the spoon's (nearer) or the cup's, never the
        background's."""
        shown = ui.wait_frames(qtbot, w, action)["preview"]
        np.testing.assert_array_equal(shown.image, frame.image)
        np.testing.assert_array_equal(shown.layers["rho"], frame.layers["rho"])
        assert any(np.array_equal(px(o.mask), cup_mask) for o in w.document.objects)
        got = labels(w.document)
        cup_rank = got[cup_mask & ~spoon_mask]
        assert cup_rank.min() == cup_rank.max() > 0 and not got[~cup_mask].any()
        under = got[spoon_mask]
        if spoon_shown:
            assert (under > cup_rank.max()).all()
        else:
            assert (under == cup_rank.max()).all()  # the cup's, not a hole

    undo, redo = w.undo_action.trigger, w.redo_action.trigger  # (as the Edit menu does)
    spoon_row = panel.list.item(0)
    ui.screenshot(w, "objects_cup_and_spoon")
    step(lambda: spoon_row.setCheckState(Qt.CheckState.Unchecked), alone, False)
    ui.screenshot(w, "objects_spoon_hidden")
    step(undo, both, True)
    step(redo, alone, False)
    step(undo, both, True)

    w.objects.set_current(1)
    step(panel.delete_action.trigger, alone, False)
    assert names(w) == ["Object 1"]
    step(undo, both, True)
    step(redo, alone, False)
    step(undo, both, True)

    w.objects.set_current(1)
    lower = panel.findChild(QToolButton, "lowerObject")
    step(lambda: qtbot.mouseClick(lower, Qt.MouseButton.LeftButton), alone, False)
    assert rows(w) == ["Object 1", "Object 2"]
    step(undo, both, True)
    assert rows(w) == ["Object 2", "Object 1"]


def objects_of_a_document(qapp):
    """An Objects controller on a document of an empty photo, with its undo stack."""
    from PySide6.QtGui import QUndoStack

    from pencilstudio.gui.commands import EditQueue
    from pencilstudio.gui.document import Document
    from pencilstudio.gui.object_edits import Objects
    from pencilstudio.gui.painting import BrushSettings

    doc = Document()
    doc.set_photo(np.zeros((H, W, 3), np.float32))
    brush = BrushSettings()
    brush.update(size=40, hardness=1.0)
    undo = QUndoStack()
    return Objects(doc, undo, brush, jobs=None, edits=EditQueue()), undo


def test_the_object_brush_with_no_object_adds_it_and_its_first_stroke_as_one_step(qapp):
    from pencilstudio.gui.history import History

    objects, undo = objects_of_a_document(qapp)
    doc = objects.document
    history = History(undo, 1 << 30)
    stroke = objects.start_stroke(erase=False)
    assert names_of(doc) == ["Object 1"] and objects.current == 0  # (painted into, live)
    stroke.to((100, 120))
    stroke.to((200, 120))
    assert objects.push_stroke(stroke)
    assert [undo.text(i) for i in range(undo.count())] == ["Paint “Object 1”"]
    painted = px(doc.objects[0].mask)
    assert painted[120, 100] and painted[120, 200]
    assert history.held == 0  # (the tiles it replaced were empty)
    kept = doc.objects[0].mask.nbytes
    undo.undo()  # one step: the object and its pixels
    assert doc.objects == () and objects.current == -1 and labels(doc) is None
    assert history.held == kept > 0  # the undone step keeps the painted tiles
    undo.redo()
    assert names_of(doc) == ["Object 1"]
    np.testing.assert_array_equal(px(doc.objects[0].mask), painted)
    np.testing.assert_array_equal(labels(doc), painted.astype(np.uint8))
    # a second stroke is a step of its own
    second = objects.start_stroke(erase=False)
    second.to((40, 40))
    objects.push_stroke(second)
    assert undo.count() == 2 and undo.text(1) == "Paint “Object 1”"


def test_an_object_brush_stroke_that_paints_nothing_leaves_no_object_and_no_step(qapp):
    objects, undo = objects_of_a_document(qapp)
    stroke = objects.start_stroke(erase=False)
    stroke.to((-100, -100))  # off the photo
    assert not objects.push_stroke(stroke)
    assert objects.document.objects == () and undo.count() == 0 and objects.current == -1
    assert objects.start_stroke(erase=True) is None  # nothing to erase from


def test_a_step_between_the_object_the_brush_added_and_its_stroke_keeps_them_apart(qapp):
    objects, undo = objects_of_a_document(qapp)
    doc = objects.document
    stroke = objects.start_stroke(erase=False)
    stroke.to((100, 120))
    objects.rename(0, "Cup")  # while the stroke drains
    assert objects.push_stroke(stroke)
    texts = [undo.text(i) for i in range(undo.count())]
    assert texts == ["Add object “Object 1”", "Rename “Object 1” to “Cup”", "Paint “Cup”"]
    undo.undo()
    assert names_of(doc) == ["Cup"] and not px(doc.objects[0].mask).any()
    undo.undo()
    undo.undo()
    assert doc.objects == ()
    for _ in range(3):
        undo.redo()
    assert names_of(doc) == ["Cup"] and px(doc.objects[0].mask)[120, 100]


def test_selections_drawn_in_quick_succession_run_one_at_a_time_and_land_in_order(
    doc_window, qtbot, monkeypatch
):
    """Each GrabCut holds arrays of the photo's size: a second selection drawn while
    the first is being cut out waits for it (it would start at once on another pool
    thread), then both land, in the order they were drawn."""
    import threading

    from pencilstudio.core import selection

    w = doc_window
    masks = [disc(110, 120, 60), disc(190, 120, 50)]
    started, release, returned = [], threading.Event(), []

    def grabcut(image, **kwargs):
        index = len(started)
        started.append((index, len(returned)))  # (and how many had ended by then)
        if index == 0:
            assert release.wait(20)
        returned.append(index)
        return masks[index]

    monkeypatch.setattr(selection, "grabcut_select", grabcut)
    landed, submitted, run = [], [], w.objects.jobs.run
    monkeypatch.setattr(
        w.objects.jobs, "run", lambda work, *a, **k: submitted.append(work) or run(work, *a, **k)
    )
    w.objects.cutDone.connect(lambda: landed.append([px(o.mask) for o in w.document.objects]))
    w.objects.select_from_canvas("rect", [QPointF(10, 10), QPointF(300, 220)])
    w.objects.clear_marks()
    w.objects.select_from_canvas("rect", [QPointF(20, 20), QPointF(290, 210)])
    # the second is not handed to the pool (its idle threads would start it at once)
    assert len(submitted) == 1 and w.objects.pending == 2
    qtbot.waitUntil(lambda: started == [(0, 0)], timeout=10000)
    release.set()
    qtbot.waitUntil(lambda: len(landed) == 2, timeout=20000)
    assert started == [(0, 0), (1, 1)]  # the second started once the first had ended
    np.testing.assert_array_equal(landed[0][0], masks[0])
    np.testing.assert_array_equal(landed[1][-1], masks[1])


def test_a_selection_under_way_when_another_photo_opens_lets_the_next_one_run(
    doc_window, qtbot, monkeypatch, discs_photo
):
    """The cut-out of the photo before is dropped (its job's outcome never comes):
    a selection on the new photo still runs and lands, and the busy note ends."""
    import threading

    from pencilstudio.core import selection

    w = doc_window
    release, calls = threading.Event(), []

    def grabcut(image, **kwargs):
        calls.append(1)
        if len(calls) == 1:
            assert release.wait(20)
        return disc(150, 120, 40)

    monkeypatch.setattr(selection, "grabcut_select", grabcut)
    w.objects.select_from_canvas("rect", [QPointF(10, 10), QPointF(300, 220)])
    qtbot.waitUntil(lambda: calls == [1], timeout=10000)
    w.open_photo(discs_photo)  # (the same file again: another photo for the document)
    with qtbot.waitSignal(w.objects.cutDone, timeout=20000):
        w.objects.select_from_canvas("rect", [QPointF(10, 10), QPointF(300, 220)])
    release.set()
    assert names(w) == ["Object 1"] and px(w.document.objects[0].mask).any()
