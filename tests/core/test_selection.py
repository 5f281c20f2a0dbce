import numpy as np

from pencilstudio.core.selection import (
    BACKGROUND,
    FOREGROUND,
    UNKNOWN,
    grabcut_select,
    scribble_map,
)


def photo(h=240, w=320):
    rng = np.random.default_rng(0)
    img = np.empty((h, w, 3), np.float32)
    img[:] = (0.2, 0.45, 0.25)
    img += rng.normal(0, 0.03, img.shape).astype(np.float32)
    yy, xx = np.mgrid[:h, :w]
    obj = (yy - 120) ** 2 / 70**2 + (xx - 170) ** 2 / 90**2 < 1
    img[obj] = (0.85, 0.3, 0.2)
    return np.clip(img, 0, 1), obj


def iou(a, b):
    return (a & b).sum() / (a | b).sum()


def test_rectangle_cuts_the_object_out():
    img, obj = photo()
    mask = grabcut_select(img, rect=(70, 40, 200, 165), work_size=160)
    assert mask.shape == obj.shape and mask.dtype == bool
    assert iou(mask, obj) > 0.95


def test_scribbles_cut_the_object_out():
    img, obj = photo()
    marks = np.full(obj.shape, UNKNOWN, np.int8)
    marks[115:125, 140:200] = FOREGROUND
    marks[5:15, :] = BACKGROUND
    mask = grabcut_select(img, scribbles=marks, work_size=160)
    assert iou(mask, obj) > 0.9


def test_rectangle_over_the_whole_photo_still_cuts_the_object_out():
    img, obj = photo()
    mask = grabcut_select(img, rect=(0, 0, 320, 240), work_size=160)
    assert iou(mask, obj) > 0.95


def test_the_same_selection_gives_the_same_mask_every_time():
    from concurrent.futures import ThreadPoolExecutor

    from skimage.data import astronaut

    img = astronaut().astype(np.float32) / 255
    first = grabcut_select(img, rect=(120, 20, 300, 480))
    again = grabcut_select(img, rect=(120, 20, 300, 480))
    with ThreadPoolExecutor(1) as pool:
        elsewhere = pool.submit(grabcut_select, img, rect=(120, 20, 300, 480)).result()
    assert np.array_equal(first, again) and np.array_equal(first, elsewhere)


def test_scribble_map_draws_strokes_and_dots():
    marks = [("fg", [(2.0, 5.0), (12.0, 5.0)]), ("bg", [(16.0, 2.0)])]
    out = scribble_map((10, 20), marks, 1)
    assert out.dtype == np.int8
    assert (out[5, 2:13] == FOREGROUND).all()
    assert out[2, 16] == BACKGROUND
    assert out[8, 8] == UNKNOWN
    assert set(np.unique(out)) == {UNKNOWN, BACKGROUND, FOREGROUND}
