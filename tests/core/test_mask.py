import numpy as np
import pytest

from pencilstudio.core.mask import compose_rho, foreground_from_saliency, rho_from_labels
from pencilstudio.core.outline import max_difference, min_difference, outline_strength


def disc_scene(bright_inside=True, size=64, radius=18):
    yy, xx = np.mgrid[:size, :size]
    inside = (yy - size / 2) ** 2 + (xx - size / 2) ** 2 < radius**2
    g = np.where(inside, 0.9, 0.15) if bright_inside else np.where(inside, 0.15, 0.9)
    return g.astype(np.float32), inside.astype(np.uint8)


def share_inside(d, inside):
    return d[inside == 1].sum() / d.sum()


def test_bright_object_gets_minimal_operator_and_contour_inside():
    g, fg = disc_scene(bright_inside=True)
    rho = rho_from_labels(g, fg, 5)
    assert rho.dtype == np.float32
    assert set(np.unique(rho)) == {0.0, 1.0}
    d_default = outline_strength(max_difference(g, 5), min_difference(g, 5), None)
    d = outline_strength(max_difference(g, 5), min_difference(g, 5), rho)
    assert share_inside(d_default, fg) < 0.05  # the paper's rho = 1 puts it outside
    assert share_inside(d, fg) > 0.95
    # rho = 0 only in a band around the boundary
    assert rho[32, 32] == 1 and rho[0, 0] == 1


def test_dark_object_keeps_maximal_operator():
    g, fg = disc_scene(bright_inside=False)
    rho = rho_from_labels(g, fg, 5)
    assert np.all(rho == 1)
    d = outline_strength(max_difference(g, 5), min_difference(g, 5), rho)
    assert share_inside(d, fg) > 0.95


def test_nearer_object_owns_the_contour_between_objects():
    # a bright disc (label 2, nearer) overlapping a mid square (label 1) on dark paper
    g = np.full((80, 80), 0.1, np.float32)
    labels = np.zeros((80, 80), np.uint8)
    g[10:60, 10:60], labels[10:60, 10:60] = 0.5, 1
    yy, xx = np.mgrid[:80, :80]
    disc = (yy - 50) ** 2 + (xx - 50) ** 2 < 15**2
    g[disc], labels[disc] = 0.95, 2
    rho = rho_from_labels(g, labels, 5)
    d = outline_strength(max_difference(g, 5), min_difference(g, 5), rho)
    # at the disc/square boundary the strength lies on the disc
    band = (np.abs(np.sqrt((yy - 50) ** 2 + (xx - 50) ** 2) - 15) < 3) & (labels >= 1)
    band &= (yy < 58) & (xx < 58)
    assert d[band & disc].sum() / d[band].sum() > 0.95


def test_labels_shape_checked():
    with pytest.raises(ValueError, match="match"):
        rho_from_labels(np.zeros((4, 4), np.float32), np.zeros((5, 4), np.uint8), 3)


def test_compose_rho():
    auto = np.full((4, 4), 0.0, np.float32)
    paint = np.zeros((4, 4, 2), np.float32)
    paint[0, 0] = (1.0, 1.0)
    paint[1, 1] = (1.0, 0.5)
    out = compose_rho(auto, paint)
    assert out[0, 0] == 1 and out[1, 1] == 0.5 and out[2, 2] == 0
    assert compose_rho(None, None) is None
    np.testing.assert_array_equal(compose_rho(None, paint)[2, 2], 1.0)


def test_saliency_finds_a_bright_blob():
    img = np.full((120, 160, 3), 0.35, np.float32)
    img += np.random.default_rng(0).normal(0, 0.02, img.shape).astype(np.float32)
    yy, xx = np.mgrid[:120, :160]
    blob = (yy - 60) ** 2 + (xx - 90) ** 2 < 25**2
    img[blob] = (0.95, 0.6, 0.2)
    fg = foreground_from_saliency(np.clip(img, 0, 1))
    assert fg.shape == (120, 160) and fg.dtype == np.uint8
    iou = (fg.astype(bool) & blob).sum() / (fg.astype(bool) | blob).sum()
    assert iou > 0.9


def test_saliency_foreground_is_the_same_every_time():
    from skimage.data import astronaut

    img = astronaut().astype(np.float32) / 255
    first = foreground_from_saliency(img)
    assert np.array_equal(first, foreground_from_saliency(img))


@pytest.mark.parametrize("shape", [(1, 1), (3, 1), (64, 64), (300, 400)])
def test_saliency_of_a_flat_photo_finds_no_foreground(shape):
    """Nothing stands out, so GrabCut has no foreground seed (it raised an assertion)."""
    fg = foreground_from_saliency(np.full((*shape, 3), 0.5, np.float32))
    assert fg.shape == shape and not fg.any()


def test_the_salient_foreground_in_bands_is_the_whole_one_brought_up():
    # brought to full size a band of rows at a time: the numbers of one bilinear
    # resize of the whole soft mask (no array of the photo's size in floats)
    import cv2
    from skimage.data import coffee

    from pencilstudio.core.grid import shrink_image
    from pencilstudio.core.mask import saliency_map, saliency_size

    img = cv2.resize(coffee(), (450, 700), interpolation=cv2.INTER_AREA)  # (3 bands)
    soft = saliency_map(shrink_image(img, saliency_size(img.shape)))
    whole = cv2.resize(soft, (450, 700), interpolation=cv2.INTER_LINEAR) > 0.5
    fg = foreground_from_saliency(img)
    assert fg.dtype == np.uint8 and 0.05 < fg.mean() < 0.9
    assert np.array_equal(fg, whole)
