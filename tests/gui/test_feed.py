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
