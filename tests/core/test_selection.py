import numpy as np
import pytest

from pencilstudio.core.selection import (
    BACKGROUND,
    FOREGROUND,
    UNKNOWN,
    grabcut_select,
    refine_border,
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


def whole_band(image, soft, band):
    """The reference for :func:`refine_border`: the whole band's box at once (the
    soft mask at full size, whole arrays of the box), as it was first written."""
    import math

    import cv2

    from pencilstudio.core import selection as sel
    from pencilstudio.core.grid import image_box

    window, tile = 2 * band, sel._TILE
    h, w = soft.shape
    inside = (soft > 0.5).astype(np.uint8)
    out = inside.astype(bool)
    square = np.ones((3, 3), np.uint8)
    ys, xs = np.nonzero(cv2.dilate(inside, square) != cv2.erode(inside, square))
    if ys.size == 0:
        return out
    m = band + window + 1
    y0, y1 = max(0, ys.min() - m), min(h, ys.max() + m + 1)
    x0, x1 = max(0, xs.min() - m), min(w, xs.max() + m + 1)
    part = inside[y0:y1, x0:x1]
    fg = cv2.distanceTransform(part, cv2.DIST_L2, 3) > band
    bg = cv2.distanceTransform(1 - part, cv2.DIST_L2, 3) > band
    unknown = ~(fg | bg)
    prior, result = soft[y0:y1, x0:x1], out[y0:y1, x0:x1]
    decided = np.zeros(part.shape, bool)
    height, width = part.shape
    pad = window + 2 + math.ceil(3 * sel._SHARE_SIGMA)
    for ty in range(0, height, tile):
        for tx in range(0, width, tile):
            todo = unknown[ty : ty + tile, tx : tx + tile]
            if not todo.any():
                continue
            py0, px0 = max(0, ty - pad), max(0, tx - pad)
            py1, px1 = min(height, ty + tile + pad), min(width, tx + tile + pad)
            s = np.s_[py0:py1, px0:px1]
            colour = image_box(image, (y0 + py0, y0 + py1, x0 + px0, x0 + px1))
            share, trusted = sel._colour_share(colour, prior[s], fg[s], bg[s], window, 0.03)
            inner = np.s_[ty - py0 : ty - py0 + todo.shape[0], tx - px0 : tx - px0 + todo.shape[1]]
            result[ty : ty + tile, tx : tx + tile][todo] = share[inner][todo] > 0.5
            decided[ty : ty + tile, tx : tx + tile] = trusted[inner] & todo
    smooth = cv2.GaussianBlur(result.astype(np.float32), (0, 0), sel._BORDER_SIGMA)
    result[decided] = smooth[decided] > 0.5
    for side, sure in ((True, fg), (False, bg)):
        piece = unknown & (result == side)
        count, pieces = cv2.connectedComponents(piece.astype(np.uint8), connectivity=8)
        touching = cv2.dilate(sure.astype(np.uint8), square).astype(bool)
        anchored = np.zeros(count, bool)
        anchored[pieces[touching & piece]] = True
        anchored[0] = True
        result[~anchored[pieces]] = not side
    return out


def blotchy(seed, h, w, factor):
    """A photo of two colours (8-bit, 16-bit or floats by ``seed``) after a soft
    mask of islands and holes at ``1 / factor`` of its size, a little off it."""
    import cv2

    rng = np.random.default_rng(seed)
    sh, sw = round(h / factor), round(w / factor)
    noise = cv2.GaussianBlur(rng.random((sh, sw)).astype(np.float32), (0, 0), rng.uniform(1, 5))
    soft = ((noise - noise.mean()) / noise.std() * rng.uniform(0.3, 1.5) + 0.5).astype(np.float32)
    full = cv2.resize(soft, (w, h), interpolation=cv2.INTER_LINEAR)
    truth = cv2.GaussianBlur(full, (0, 0), 3) > rng.uniform(0.4, 0.6)
    img = np.where(truth[..., None], rng.random(3), rng.random(3)).astype(np.float32)
    img = np.clip(img + rng.normal(0, 0.05, img.shape).astype(np.float32), 0, 1)
    kind = seed % 3
    if kind:
        top = 255 if kind == 1 else 65535
        img = (img * top + 0.5).astype(np.uint8 if kind == 1 else np.uint16)
    return img, soft, full


@pytest.mark.parametrize("seed", range(6))
def test_refine_border_by_squares_is_the_whole_band_at_once(seed):
    # a soft mask smaller than the photo is brought up only where the band is,
    # and the squares' smoothing and pieces are joined: the same cut as the
    # whole band's box worked at once (the borders of the photo, seams of the
    # squares, islands and holes)
    h, w = (430, 610) if seed % 2 else (600, 450)
    img, soft, full = blotchy(seed, h, w, factor=1 + seed)
    band = 2 + seed
    expected = whole_band(img, full, band)
    assert np.array_equal(refine_border(img, soft, band=band), expected)
    assert np.array_equal(refine_border(img, full, band=band), expected)


@pytest.mark.parametrize(
    "kwargs",
    [
        {"rect": (150, 40, 420, 330)},
        {"rect": (0, 120, 420, 307)},  # (the cut meets the photo's bottom edge)
        {"marks": [("fg", [(250.0, 200.0), (420.0, 260.0)]), ("fg", [(300.0, 150.0)])]},
    ],
)
def test_a_cut_out_is_its_whole_band_cut(monkeypatch, kwargs):
    # the whole cut-out, with the refinement at a quarter of the photo's size
    import cv2
    from skimage.data import coffee

    from pencilstudio.core import selection

    img = cv2.resize(coffee(), (640, 427), interpolation=cv2.INTER_AREA)
    if "marks" in kwargs:
        kwargs = {"scribbles": scribble_map(img.shape[:2], kwargs["marks"], 6)}
    seen, real = {}, selection.refine_border

    def noted(image, soft, band):
        seen.update(soft=soft, band=band)
        return real(image, soft, band=band)

    monkeypatch.setattr(selection, "refine_border", noted)
    mask = grabcut_select(img, work_size=80, **kwargs)
    assert seen["soft"].shape == (214, 320)  # (the soft mask stays at the refinement size)
    full = cv2.resize(seen["soft"], (640, 427), interpolation=cv2.INTER_LINEAR)
    assert np.array_equal(mask, whole_band(img, full, seen["band"]))
    assert 0.01 < mask.mean() < 0.5
