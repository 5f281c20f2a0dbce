import tracemalloc

import cv2
import numpy as np
import pytest

from pencilstudio.core.grid import image_box, shrink_image


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16])
@pytest.mark.parametrize(
    ("shape", "small"),
    [
        ((600, 800), (192, 256)),  # the rows' pixel edges meet every 8 small rows
        ((283, 424), (97, 133)),  # ... the columns' nowhere, the rows' nowhere: at once
        ((283, 800), (97, 256)),  # ... the columns' every 8
        ((480, 640), (480, 640)),  # the same size: the floats
    ],
)
def test_an_integer_photo_shrinks_to_the_numbers_of_its_floats(dtype, shape, small):
    top = np.iinfo(dtype).max
    photo = np.random.default_rng(0).integers(0, top + 1, (*shape, 3), dtype=dtype)
    floats = photo.astype(np.float32) / np.float32(top)
    expected = cv2.resize(floats, small[::-1], interpolation=cv2.INTER_AREA)
    got = shrink_image(photo, small)
    assert got.dtype == np.float32 and got.shape == (*small, 3)
    assert np.array_equal(got, expected)


def test_a_float_photo_shrinks_as_opencv_shrinks_it():
    photo = np.random.default_rng(1).random((300, 400, 3), dtype=np.float32)
    expected = cv2.resize(photo, (133, 100), interpolation=cv2.INTER_AREA)
    assert np.array_equal(shrink_image(photo, (100, 133)), expected)


def shrink_with_peak(photo, small):
    """shrink_image's result, and the most memory it held at once (bytes)."""
    tracemalloc.start()
    try:
        got = shrink_image(photo, small)
        return got, tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_a_box_of_an_integer_photo_is_its_floats():
    photo = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3) * 4
    box = image_box(photo, (1, 3, 2, 5))
    assert box.dtype == np.float32
    assert np.array_equal(box, photo[1:3, 2:5].astype(np.float32) / np.float32(255))


def test_a_large_band_is_shrunk_from_strips_of_rows_to_the_same_numbers(monkeypatch):
    """A band of more than _BAND_BYTES in floats is read a strip of rows at a time:
    at 48 MP a fifth of the photo was 115 MB of floats at once (a selection's
    working copies, a preview's paint)."""
    from pencilstudio.core import grid

    monkeypatch.setattr(grid, "_BAND_BYTES", 1 << 20)
    photo = np.random.default_rng(2).integers(0, 256, (2048, 800, 3), dtype=np.uint8)
    small = (97, 256)  # the columns' edges meet every 8 small columns: 8 bands
    band = 2048 * 100 * 3 * 4  # one band's floats, 2.4 MB
    expected = cv2.resize(photo.astype(np.float32) / 255, small[::-1], interpolation=cv2.INTER_AREA)
    got, peak = shrink_with_peak(photo, small)
    assert np.array_equal(got, expected)
    assert peak < band  # (it was the band whole, and the result)


@pytest.mark.parametrize("channels", [(), (3,), (2,)])
def test_a_photo_whose_pixel_edges_meet_nowhere_is_shrunk_from_strips_of_rows(channels):
    """One band (the grids' edges meet nowhere inside) is read a strip of rows at a
    time: a channel of a 100 MP photo in floats is 400 MB, and the editor's preview,
    its selections and its presets each shrank one or two such at once."""
    shape, small = (2048, 800), (283, 111)  # (gcd 1 both ways: one band)
    photo = np.random.default_rng(3).integers(0, 256, (*shape, *channels), dtype=np.uint8)
    expected = cv2.resize(photo.astype(np.float32) / 255, small[::-1], interpolation=cv2.INTER_AREA)
    plane = shape[0] * shape[1] * 4  # one channel of it in floats: 6.5 MB
    got, peak = shrink_with_peak(photo, small)
    assert np.array_equal(got, expected)
    assert peak < plane  # (it was two channels of it and a copy)


def test_a_box_of_the_area_average_has_opencvs_bits_at_any_sizes():
    """shrink_box (its table of taps per grid cell) gives cv2.resize's numbers for
    every pair of sizes where neither scale is whole, on boxes anywhere."""
    from pencilstudio.core.grid import _integral, shrink_box

    rng = np.random.default_rng(4)
    for _ in range(300):
        h, w = (int(s) for s in rng.integers(3, 400, 2))
        gh, gw = int(rng.integers(2, h)), int(rng.integers(2, w))
        if _integral(h / gh) or _integral(w / gw):
            continue
        photo = rng.random((h, w), dtype=np.float32)
        whole = cv2.resize(photo, (gw, gh), interpolation=cv2.INTER_AREA)
        y0, x0 = int(rng.integers(0, gh)), int(rng.integers(0, gw))
        y1, x1 = int(rng.integers(y0, gh)) + 1, int(rng.integers(x0, gw)) + 1
        got = shrink_box(photo, (0, 0), (h, w), (gh, gw), (y0, y1, x0, x1))
        assert got.tobytes() == whole[y0:y1, x0:x1].tobytes(), (h, w, gh, gw)
