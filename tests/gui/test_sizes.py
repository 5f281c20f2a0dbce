"""The editor renders photos of every size at full size: each side of the sizes the
engine switches on (tests/core/test_sizes.py has the whole sweep), a screen's and
a panorama's. Full HD failed here as in the command line ("Rendering failed")."""

import cv2
import numpy as np
import pytest

from pencilstudio import engine
from pencilstudio.gui.worker import to_bgrx


def write_photo(path, shape):
    h, w = shape
    y, x = np.mgrid[:h, :w].astype(np.float32)
    rgb = np.stack([x / max(w - 1, 1), y / max(h - 1, 1), 0.5 + 0 * x], axis=-1)
    cv2.imwrite(str(path), cv2.cvtColor((rgb * 255 + 0.5).astype(np.uint8), cv2.COLOR_RGB2BGR))
    return path


@pytest.mark.parametrize("shape", [(1, 1), (4, 1), (100, 8), (1080, 1920), (50, 4000)], ids=str)
def test_the_editor_renders_the_drawing_at_full_size(make_window, qtbot, ui, tmp_path, shape):
    window = make_window()
    renderer = window.renderer
    frames, failures = {}, []
    renderer.frameReady.connect(lambda frame: frames.__setitem__(frame.channel, frame))
    renderer.failed.connect(failures.append)
    path = write_photo(tmp_path / "photo.png", shape)
    assert window.open_photo(path)
    params = window.document.params
    sources = engine.sources_from(window.document.image, params.texture)
    fresh = engine.render(sources, params, ("drawing",))["drawing"]

    def done():
        frame = frames.get("preview")
        return bool(failures) or (frame is not None and frame.generation == renderer.generation)

    qtbot.waitUntil(done, timeout=30000)
    assert not failures
    if renderer.preview_is_full:  # the preview is the full-size drawing
        drawing = frames["preview"].layers["drawing"]
        assert drawing.shape == (*shape, 3)
        assert np.array_equal(drawing, fresh)  # the engine's, bit for bit
        return
    # zoomed in, the tiles on screen are the engine's drawing, bit for bit
    window.canvas.actual_size()
    qtbot.waitUntil(lambda: bool(failures) or ui.showing_newest(window), timeout=30000)
    assert not failures
    assert ui.assert_tiles_are_the_drawing(window, to_bgrx(fresh)) > 0
