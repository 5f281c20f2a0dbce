"""The feed: a document's snapshot as the arrays a worker renders from."""

import cv2
import numpy as np

from pencilstudio.gui.document import Document
from pencilstudio.gui.feed import Feed


def photo_document(qapp) -> Document:
    rng = np.random.default_rng(0)
    doc = Document()
    doc.set_photo(rng.integers(0, 256, (283, 424, 3), dtype=np.uint8))
    return doc


def test_at_full_size_a_decoded_photo_is_rendered_from_as_it_is(qapp):
    # (a float copy of the whole photo would be 4x its bytes: 137 MB more at 12 MP)
    doc = photo_document(qapp)
    sources, changed = Feed().sources(doc.snapshot())
    assert sources.image is doc.image and changed == "all"


def test_at_the_previews_size_the_photo_is_its_floats_shrunk(qapp):
    doc = photo_document(qapp)
    feed = Feed()
    shrunk = []
    feed.shrunk.connect(shrunk.append)
    sources, _ = feed.sources(doc.snapshot(), (97, 133), generation=3)
    floats = doc.image.astype(np.float32) / np.float32(255)
    expected = cv2.resize(floats, (133, 97), interpolation=cv2.INTER_AREA)
    assert np.array_equal(sources.image, expected)
    assert shrunk[0][0] == 3 and shrunk[0][1] is sources.image


def shrinks_seen(monkeypatch) -> list:
    """The preview boxes the preview's paint is shrunk into, as they are shrunk."""
    from pencilstudio.gui import preview

    shrunk, shrink = [], preview.shrink_into
    monkeypatch.setattr(
        preview,
        "shrink_into",
        lambda out, box, *a, **k: shrunk.append(box) or shrink(out, box, *a, **k),
    )
    return shrunk


def test_paint_changed_in_many_runs_is_shrunk_into_the_preview_once(qapp, monkeypatch):
    """Where the grids' pixel edges meet nowhere inside (283 rows into 97, 424 columns
    into 133), the region of every run of a stroke's tiles grows to the whole layer:
    a diagonal stroke's runs are shrunk once, not once a run, to the same pixels."""
    doc, feed, shape = photo_document(qapp), Feed(), (97, 133)
    feed.sources(doc.snapshot(), shape)
    layer, rng = doc.ensure_paint(), np.random.default_rng(2)
    for i in range(3):  # tiles (0, 0), (1, 1), (2, 2): three runs
        box = (i * 128 + 10, i * 128 + 20, i * 128 + 10, i * 128 + 60)
        layer.write(box, rng.random((10, 50, 2), dtype=np.float32))
    doc.paint_edited((10, 276, 10, 316))
    shrunk = shrinks_seen(monkeypatch)
    sources, changed = feed.sources(doc.snapshot(), shape)
    assert shrunk == [(0, 97, 0, 133)] and changed == (0, 97, 0, 133)
    expected = cv2.resize(layer.array(), (133, 97), interpolation=cv2.INTER_AREA)
    np.testing.assert_array_equal(sources.rho_paint, expected)


def test_paint_runs_far_apart_are_each_shrunk_alone(qapp, monkeypatch):
    """Where the edges meet often (300 x 400 into 150 x 200), runs far apart are
    shrunk each on its own, not the box around them."""
    doc, feed, shape = Document(), Feed(), (150, 200)
    doc.set_photo(np.zeros((300, 400, 3), np.uint8))
    feed.sources(doc.snapshot(), shape)
    layer = doc.ensure_paint()
    layer.write((0, 10, 0, 10), np.ones((10, 10, 2), np.float32))
    layer.write((290, 300, 390, 400), np.ones((10, 10, 2), np.float32))
    doc.paint_edited((0, 300, 0, 400))
    shrunk = shrinks_seen(monkeypatch)
    sources, _ = feed.sources(doc.snapshot(), shape)
    assert len(shrunk) == 2 and sum((b[1] - b[0]) * (b[3] - b[2]) for b in shrunk) < 150 * 200 / 4
    expected = cv2.resize(layer.array(), (200, 150), interpolation=cv2.INTER_AREA)
    np.testing.assert_array_equal(sources.rho_paint, expected)
