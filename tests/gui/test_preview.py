"""The preview looks like the full-resolution render, downscaled."""

import cv2
import numpy as np
import pytest
from PySide6.QtCore import QPointF
from skimage import data

from pencilstudio import engine
from pencilstudio.core.params import Params
from pencilstudio.core.pipeline import Pipeline, Sources
from pencilstudio.gui import preview


def test_preview_shape_fits_the_view_in_steps_and_never_upscales():
    assert preview.preview_shape((3000, 4000, 3), (1000, 700)) == (768, 1024)
    assert preview.preview_shape((3000, 4000, 3), (1010, 700)) == (768, 1024)
    assert preview.preview_shape((3000, 4000, 3), (1100, 900)) == (960, 1280)
    assert preview.preview_shape((400, 600, 3), (1000, 700)) == (400, 600)


@pytest.mark.parametrize(
    "n, scale, expected",
    [(1, 0.5, 1), (3, 0.1, 3), (5, 0.5, 3), (9, 0.5, 5), (9, 0.25, 3), (15, 0.5, 9), (5, 1.0, 5)],
)
def test_scaled_neighborhood_reaches_as_far_and_keeps_outlines(n, scale, expected):
    assert preview.scaled_neighborhood(n, scale) == expected


def test_preview_params_scale_what_is_measured_in_pixels():
    p = Params(neighborhood=9, smoothness=0.2)
    q = preview.preview_params(p, 0.5)
    assert q.neighborhood == 5
    # the texture is laid over a grid of one size for any picture: nothing to scale
    assert q.replace(neighborhood=9) == p
    assert preview.preview_params(p, 1.0) is p
    assert preview.preview_params(p.replace(denoise=0.04), 0.5).denoise == pytest.approx(0.02)
    assert preview.preview_params(p, 0.5).denoise == "auto"


@pytest.mark.parametrize(
    "full, small", [((300, 400), (150, 200)), ((900, 1200), (576, 768)), ((1333, 2000), (512, 768))]
)
def test_sync_region_matches_a_whole_downscale(full, small):
    rng = np.random.default_rng(0)
    layer = rng.random((*full, 2), dtype=np.float32)
    shrunk = preview.downscale(layer, small).copy()
    box = (full[0] // 3, full[0] // 3 + 40, full[1] // 8, full[1] // 8 + 40)
    layer[box[0] : box[1], box[2] : box[3]] = 0.25
    region = preview.sync_region(layer, shrunk, box)
    np.testing.assert_array_equal(shrunk, preview.downscale(layer, small))
    y0, y1, x0, x1 = region  # (the box, grown to where the pixel edges meet)
    assert y0 <= box[0] * small[0] / full[0] and y1 >= box[1] * small[0] / full[0]
    assert x0 <= box[2] * small[1] / full[1] and x1 >= box[3] * small[1] / full[1]


@pytest.mark.parametrize(
    "full, small",
    [((1200, 1600), (768, 1024)), ((853, 2000), (283, 768)), ((1201, 1333), (283, 419))],
)
def test_a_whole_layer_is_shrunk_into_the_preview_in_bands(full, small, monkeypatch):
    # (a whole paint layer read at once is 8 bytes a pixel: 800 MB at 100 MP)
    from pencilstudio.core.tiles import Tiles

    rng = np.random.default_rng(1)
    layer = rng.random((*full, 2), dtype=np.float32)
    tiles = Tiles.from_array(layer)
    reads = []
    read = Tiles.read
    monkeypatch.setattr(Tiles, "read", lambda t, box: reads.append(box) or read(t, box))
    shrunk = np.zeros((*small, 2), np.float32)
    assert preview.sync_region(tiles, shrunk, (0, full[0], 0, full[1])) == (
        0,
        small[0],
        0,
        small[1],
    )
    np.testing.assert_array_equal(shrunk, preview.downscale(layer, small))
    largest = max((y1 - y0) * (x1 - x0) for y0, y1, x0, x1 in reads)
    assert largest <= full[0] * full[1] / 4  # (where no edges meet: strips of a channel)


def local_std(image, n=9):
    x = cv2.cvtColor(np.asarray(image), cv2.COLOR_RGB2GRAY).astype(np.float64)
    mean, square = cv2.blur(x, (n, n)), cv2.blur(x * x, (n, n))
    return float(np.sqrt(np.maximum(square - mean * mean, 0.0)).mean())


@pytest.mark.parametrize("scale", [0.5, 0.25])
def test_preview_is_close_to_the_downscaled_full_render(scale, generate_texture):
    image = data.astronaut().astype(np.float32) / 255  # 512 x 512
    texture = generate_texture("hatching")
    params = Params(neighborhood=9)
    full = Pipeline(0).run(Sources(image, texture), params)
    shape = (round(512 * scale),) * 2
    small = preview.downscale(image, shape)
    scaled = Pipeline(0).run(Sources(small, texture), preview.preview_params(params, scale))
    naive = Pipeline(0).run(Sources(small, texture), params)

    def error(result, layer):
        return np.abs(result[layer] - preview.downscale(np.asarray(full[layer]), shape)).mean()

    assert error(scaled, "outline_strength") < 0.5 * error(naive, "outline_strength")
    assert error(scaled, "drawing") < 0.7 * error(naive, "drawing")
    assert error(scaled, "drawing") < 0.035


def test_a_large_photo_at_fit_shows_its_texture_as_it_will_look_at_that_size(generate_texture):
    """The preview of a 2.8 MP photo at a 1024 px canvas has the texture of the
    full-size drawing shrunk to that size (issue 13, item 11)."""
    flat = np.full((1365, 2048, 3), 0.25, np.float32)  # T_L* about 0.5
    texture = generate_texture("hatching")
    full = Pipeline(0).run(Sources(flat, texture), Params(), ("drawing",))["drawing"]
    shape = preview.preview_shape(flat.shape, (1024, 700))
    scale = shape[1] / flat.shape[1]
    small = preview.downscale(flat, shape)
    seen = Pipeline(0).run(
        Sources(small, texture), preview.preview_params(Params(), scale), ("drawing",)
    )["drawing"]
    expected = local_std(preview.downscale(np.asarray(full), shape))
    assert expected > 0.02  # the texture is there at Fit
    assert local_std(seen) == pytest.approx(expected, rel=0.15)


def test_the_editor_at_fit_shows_the_texture_of_the_full_size_drawing(
    make_window, qtbot, ui, tmp_path
):
    """In the window, on a 4.3 MP photo at Fit: the canvas draws the preview, whose
    texture is the full-size drawing's shrunk to its size (issue 13, item 11)."""
    yy, xx = np.mgrid[:1800, :2400].astype(np.float32)
    grey = 0.2 + 0.15 * (xx / 2400) + 0.1 * (yy / 1800)  # smooth: what shows is texture
    path = tmp_path / "wall.png"
    cv2.imwrite(str(path), (np.dstack([grey] * 3) * 255 + 0.5).astype(np.uint8))
    window = make_window((1000, 700))
    shown = ui.wait_frames(qtbot, window, lambda: window.open_photo(path), timeout=60000)
    assert window.canvas.shown_tiles() == [] and window.renderer.preview_scale < 0.4
    seen = shown["preview"].image[..., 2::-1]
    h, w = seen.shape[:2]
    drawing = ui.fresh_drawing(window.document)[..., 2::-1]  # (the engine's, full size)
    full = cv2.resize(drawing, (w, h), interpolation=cv2.INTER_AREA)
    expected = local_std(full)
    assert expected > 3  # levels: the texture shows at this size
    assert local_std(seen) == pytest.approx(expected, rel=0.2)
    # the same strokes in the same places, not a texture of its own
    assert texture_correlation(seen, full) > 0.8
    ui.screenshot(window, "fit_texture")


def texture_correlation(a, b):
    """Correlation of two pictures' fine detail (what a 2-pixel blur takes away)."""
    a, b = (cv2.cvtColor(np.asarray(x), cv2.COLOR_RGB2GRAY).astype(np.float32) for x in (a, b))
    a, b = (x - cv2.GaussianBlur(x, (0, 0), 2) for x in (a, b))
    return float(np.corrcoef(a.ravel(), b.ravel())[0, 1])


def test_strokes_and_whole_layer_edits_reach_the_preview_shrunk_off_the_gui_thread(
    opened, qtbot, ui, monkeypatch
):
    """The preview worker shrinks what changed of the paint (a stroke's tiles, every
    tile after an Invert or its undo), never the GUI thread, and the preview shows
    it: the preview's rho is the full-size rho at its size."""
    import threading

    window, r = opened, opened.renderer
    assert not r.preview_is_full
    threads, sync = [], preview.sync_regions
    monkeypatch.setattr(
        preview, "sync_regions", lambda *a: threads.append(threading.current_thread()) or sync(*a)
    )
    window.brush.update(size=120, hardness=1.0, opacity=0.7)
    window.set_tool("min")
    canvas = window.canvas
    points = [canvas.to_widget(QPointF(x, 300)) for x in (200, 500, 800)]
    scale = r.shape[1] / window.document.shape[1]

    def rho_at(shown, x, y):
        return shown["preview"].layers["rho"][round(y * scale), round(x * scale)]

    shown = ui.wait_frames(qtbot, window, lambda: ui.drag(canvas, points))
    assert rho_at(shown, 500, 300) == pytest.approx(0.3, abs=1e-5)
    shown = ui.wait_frames(qtbot, window, window.mask.invert_action.trigger)
    assert rho_at(shown, 500, 300) == pytest.approx(0.7, abs=1e-5)
    state = window.document.snapshot()
    full = engine.render(state.sources, state.params, ("rho",))["rho"]
    small = shown["preview"].layers["rho"]
    np.testing.assert_allclose(small, preview.downscale(full, small.shape), atol=1e-6)
    shown = ui.wait_frames(qtbot, window, window.undo.undo)
    assert rho_at(shown, 500, 300) == pytest.approx(0.3, abs=1e-5)
    assert threads and threading.main_thread() not in threads
