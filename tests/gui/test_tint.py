"""The object tint and the preview labels are redone in the changed box only,
and equal the whole recomputation."""

import numpy as np
import pytest
from PySide6.QtCore import QPointF

from pencilstudio.gui.preview import nearest, object_tint, preview_region

COLOURS = [(230, 60, 40), (40, 200, 90), (30, 80, 240)]


def blobs(shape, seed):
    """Depth labels 0-3 in blocky regions, with outlines everywhere."""
    rng = np.random.default_rng(seed)
    coarse = rng.integers(0, 4, (shape[0] // 7 + 1, shape[1] // 7 + 1)).astype(np.uint8)
    return np.kron(coarse, np.ones((7, 7), np.uint8))[: shape[0], : shape[1]].copy()


def test_the_tint_is_each_objects_colour_premultiplied_stronger_on_its_outline():
    labels = np.zeros((9, 12), np.uint8)
    labels[2:7, 2:6], labels[2:7, 6:10] = 1, 3
    tint = object_tint(labels, COLOURS)
    assert tint.dtype == np.uint8 and tint.shape == (9, 12, 4)
    r, g, b = COLOURS[0]
    np.testing.assert_array_equal(tint[4, 3], np.round(np.multiply((b, g, r, 255), 0.45)))
    np.testing.assert_array_equal(tint[2, 3], (b, g, r, 255))  # its outline
    r, g, b = COLOURS[2]
    np.testing.assert_array_equal(tint[4, 6], (b, g, r, 255))  # where it meets object 1
    np.testing.assert_array_equal(tint[4, 8], np.round(np.multiply((b, g, r, 255), 0.45)))
    assert not tint[0].any() and not tint[:, 11].any()  # the background stays clear


@pytest.mark.parametrize(
    "box", [(10, 40, 20, 70), (0, 13, 0, 9), (50, 90, 100, 121), (0, 90, 0, 121)]
)
def test_a_box_update_of_the_tint_equals_the_whole_tint(box):
    labels = blobs((90, 121), 0)
    before = object_tint(labels, COLOURS)
    y0, y1, x0, x1 = box
    changed = labels.copy()
    changed[y0:y1, x0:x1] = blobs((y1 - y0, x1 - x0), 1)
    updated = object_tint(changed, COLOURS, box, into=before)
    np.testing.assert_array_equal(updated, object_tint(changed, COLOURS))
    assert not np.array_equal(updated, before)
    assert before is not updated and np.array_equal(before, object_tint(labels, COLOURS))


@pytest.mark.parametrize(
    "full, small", [((300, 400), (77, 103)), ((90, 121), (90, 121)), ((64, 64), (64, 32))]
)
def test_the_preview_labels_of_a_box_equal_the_whole_resize(full, small):
    labels = blobs(full, 2)
    whole = nearest(labels, small)
    # the nearest full-size pixel of every preview pixel
    rows = np.arange(small[0]) * full[0] // small[0]
    cols = np.arange(small[1]) * full[1] // small[1]
    np.testing.assert_array_equal(whole, labels[np.ix_(rows, cols)])
    assert whole.flags.c_contiguous  # (the tint and OpenCV walk it by rows)
    box = (full[0] // 3, full[0] // 2 + 1, full[1] // 5, full[1] - 3)
    region = preview_region(full, small, box)
    y0, y1, x0, x1 = region
    np.testing.assert_array_equal(nearest(labels, small, region), whole[y0:y1, x0:x1])
    # every preview pixel showing a pixel of the box is inside the region
    inside = np.zeros(full, bool)
    inside[box[0] : box[1], box[2] : box[3]] = True
    shows = inside[np.ix_(rows, cols)]
    assert shows[y0:y1, x0:x1].sum() == shows.sum() > 0


def test_object_strokes_keep_the_preview_tint_as_a_rebuild_makes_it(window, qtbot, ui, photo):
    """On a photo larger than the preview: each object stroke's tint, made by the
    preview worker in its box, is the tint of the labels made from scratch."""
    ui.wait_frames(qtbot, window, lambda: window.open_photo(photo))
    r = window.renderer
    assert not r.preview_is_full
    tints = []
    r.tintReady.connect(tints.append)
    window.objects.add()
    window.brush.update(size=90, hardness=1.0)
    window.set_tool("object")
    canvas = window.canvas
    for k, (x, y) in enumerate([(300, 300), (700, 420), (330, 330)]):
        points = [canvas.to_widget(QPointF(x + 25 * j, y + 9 * j)) for j in range(4)]
        ui.wait_frames(qtbot, window, lambda p=points: ui.drag(canvas, p))
        if k == 1:
            window.objects.add()
    small = nearest(window.document.snapshot().sources.labels, r.shape)
    colours = [o.colour for o in window.document.objects if o.visible]
    np.testing.assert_array_equal(tints[-1], object_tint(small, colours))
    assert (small == 2).any() and (small == 1).any()
    assert len(tints) > 4  # (made again for each stroke, in its box)


def test_zoomed_in_each_tile_draws_the_tint_at_full_size_and_strokes_redo_it(
    window, qtbot, ui, photo
):
    """The preview's tint, magnified at 100 %, draws every border in steps of its
    pixels (4-8 px on a 12 MP photo): zoomed in, each tile on screen carries the
    tint of the full-size labels over its box, made again where a stroke paints."""
    ui.wait_frames(qtbot, window, lambda: window.open_photo(photo))
    canvas = window.canvas
    ui.look_at(qtbot, window, 500, 400)
    window.objects.add()
    window.brush.update(size=90, hardness=1.0)
    window.set_tool("object")

    def tints_are_the_labels():
        labels = window.document.snapshot().sources.labels
        colours = [o.colour for o in window.document.objects if o.visible]
        whole = object_tint(labels, colours)
        tiles = canvas.shown_tiles()
        for tile in tiles:
            y0, y1, x0, x1 = tile.box
            np.testing.assert_array_equal(tile.tint, whole[y0:y1, x0:x1], err_msg=str(tile.box))
        return labels, len(tiles)

    for k, (x, y) in enumerate([(400, 350), (560, 420)]):
        points = [canvas.to_widget(QPointF(x + 25 * j, y + 9 * j)) for j in range(4)]
        ui.wait_frames(qtbot, window, lambda p=points: ui.drag(canvas, p))
        if k == 0:
            window.objects.add()
    labels, shown = tints_are_the_labels()
    assert shown > 0 and (labels == 1).any() and (labels == 2).any()
    window.objects.remove(0)
    window.objects.remove(0)  # no objects: no tint
    ui.wait_frames(qtbot, window, lambda: None, edit=False)
    assert canvas.shown_tiles() and all(t.tint is None for t in canvas.shown_tiles())
