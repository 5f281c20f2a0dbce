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


def sharp_blob(h=1800, w=2400):
    """A red blob with a wavy, sharp border on noisy green, larger than the
    refinement size (the long side over 4 x work_size): where a border scaled up
    from the small copies misses the edge by several pixels."""
    rng = np.random.default_rng(1)
    yy, xx = np.mgrid[:h, :w].astype(np.float32)
    cx, cy, ax, ay = w * 0.52, h * 0.48, w * 0.3, h * 0.27
    angle = np.arctan2((yy - cy) / ay, (xx - cx) / ax)
    radius = np.hypot((xx - cx) / ax, (yy - cy) / ay)
    truth = radius < 1 + 0.06 * np.sin(5 * angle) + 0.03 * np.sin(11 * angle + 1)
    img = np.empty((h, w, 3), np.float32)
    img[:] = (0.35, 0.55, 0.3)
    img[truth] = (0.85, 0.3, 0.25)
    img += rng.normal(0, 0.04, img.shape).astype(np.float32)
    return np.clip(img, 0, 1), truth


def test_the_border_follows_the_photos_edge_at_full_size():
    import cv2

    img, truth = sharp_blob()
    h, w = truth.shape
    mask = grabcut_select(img, rect=(w // 8, h // 8, 3 * w // 4, 3 * h // 4))
    # how far each wrongly cut pixel lies from the true border
    inside = cv2.distanceTransform(truth.astype(np.uint8), cv2.DIST_L2, 5)
    outside = cv2.distanceTransform((~truth).astype(np.uint8), cv2.DIST_L2, 5)
    off = np.maximum(inside, outside)[mask != truth]
    border = truth.astype(np.uint8) - cv2.erode(truth.astype(np.uint8), np.ones((3, 3), np.uint8))
    assert off.max(initial=0) <= 2.0, f"a pixel {off.max():.1f} px from the edge"
    assert off.size < 0.2 * border.sum()  # (a wrong pixel on at most one border pixel in 5)


def test_refine_border_keeps_the_mask_where_the_colours_do_not_differ():
    from pencilstudio.core.selection import refine_border

    img = np.full((60, 60, 3), 0.5, np.float32)
    soft = np.zeros((60, 60), np.float32)
    soft[20:40, 20:40] = 1.0
    assert np.array_equal(refine_border(img, soft, band=4), soft > 0.5)
    assert not refine_border(img, np.zeros_like(soft), band=4).any()


def test_an_8_bit_photo_cuts_out_as_its_floats_do():
    # the editor keeps a photo as decoded: the cut-out is the one of its floats
    from skimage.data import astronaut

    u8 = astronaut()[:301, :457]  # (sizes whose working copies meet no grid edge)
    floats = u8.astype(np.float32) / np.float32(255)
    rect = (100, 20, 250, 260)
    marks = np.full(u8.shape[:2], UNKNOWN, np.int8)
    marks[150:160, 200:260] = FOREGROUND
    for kwargs in ({"rect": rect}, {"scribbles": marks}):
        expected = grabcut_select(floats, work_size=160, **kwargs)
        assert np.array_equal(grabcut_select(u8, work_size=160, **kwargs), expected)
