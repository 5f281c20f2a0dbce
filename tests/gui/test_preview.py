"""The preview looks like the full-resolution render, downscaled."""

import cv2
import numpy as np
import pytest
from skimage import data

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


def test_sync_region_matches_a_whole_downscale():
    rng = np.random.default_rng(0)
    full = rng.random((300, 400, 2), dtype=np.float32)
    small = preview.downscale(full, (150, 200)).copy()
    full[100:140, 50:90] = 0.25
    box = preview.sync_region(full, small, (100, 140, 50, 90))
    assert box == (50, 70, 25, 45)
    np.testing.assert_allclose(small, preview.downscale(full, (150, 200)), atol=1e-6)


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
    assert window.canvas.shown_level() == "preview" and window.renderer.preview_scale < 0.4
    seen = shown["preview"].image[..., 2::-1]
    h, w = seen.shape[:2]
    full = cv2.resize(shown["full"].image[..., 2::-1], (w, h), interpolation=cv2.INTER_AREA)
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


def test_paint_edits_reach_the_preview_once_when_it_is_sent(opened, monkeypatch):
    """Moves of a stroke while a preview render runs are shrunk to the preview's
    paint when the held request goes: overlapping boxes together, a distant one
    apart (their union would be mostly untouched)."""
    import pencilstudio.gui.renderer as renderer_module

    window, r = opened, opened.renderer
    assert not r.preview_is_full
    synced, sync = [], preview.sync_region
    monkeypatch.setattr(
        renderer_module.preview, "sync_region", lambda *a: synced.append(a[2]) or sync(*a)
    )
    doc = window.document
    layer = doc.ensure_paint()
    r.begin_gesture()
    r._preview_busy = True  # a preview render runs: the next request is held
    for x in (100, 120, 140, 500):
        layer[100:140, x : x + 40] = (0.0, 1.0)
        doc.paint_edited((100, 140, x, x + 40))
    assert synced == [] and r._preview_held
    r._on_preview_settled(r.latest["preview"])  # it ended: the held request goes
    assert synced == [(100, 140, 100, 180), (100, 140, 500, 540)]
    small, (sh, sw) = r._small["paint"], r._small["shape"]
    sy, sx = sh / layer.shape[0], sw / layer.shape[1]
    for x in (120, 160, 520):  # the painted middles are painted on the preview too
        assert small[round(120 * sy), round(x * sx), 1] == pytest.approx(1.0)
    assert small[round(120 * sy), round(320 * sx), 1] == 0.0  # and between them not
    r.end_gesture()


def test_a_layer_put_in_whole_is_shrunk_for_the_preview_by_a_job(opened, qtbot, monkeypatch):
    """Invert, Clear and their undo put in another paint layer: a job shrinks it for
    the preview (not the GUI thread), the preview waits for it, and what is painted
    on the layer meanwhile is in the preview all the same."""
    import threading

    import pencilstudio.gui.renderer as renderer_module

    window, r = opened, opened.renderer
    doc = window.document
    doc.ensure_paint()
    doc.paint_edited((0, 1, 0, 1))  # (the preview has its copy of the layer)
    release, threads = threading.Event(), []
    shrink = preview.downscale

    def held(array, shape):
        threads.append(threading.current_thread())
        assert release.wait(10)
        return shrink(array, shape)

    monkeypatch.setattr(renderer_module.preview, "downscale", held)
    sent = r.latest["preview"]
    layer = np.zeros_like(doc.paint)
    layer[..., 0], layer[..., 1] = 0.3, 1.0
    doc.replace_paint(layer)
    assert r.latest["preview"] == sent  # (held: its paint is being made)
    layer[100:140, 200:260] = (0.9, 1.0)  # painted while the job reads the layer
    doc.paint_edited((100, 140, 200, 260))
    release.set()
    qtbot.waitUntil(lambda: r.latest["preview"] > sent, timeout=5000)
    assert threads and threading.main_thread() not in threads
    small, (sh, sw) = r._small["paint"], r._small["shape"]
    sy, sx = sh / layer.shape[0], sw / layer.shape[1]
    assert small[round(120 * sy), round(230 * sx), 0] == pytest.approx(0.9)  # painted meanwhile
    assert small[round(300 * sy), round(100 * sx), 0] == pytest.approx(0.3)  # the new layer
    # as a whole shrink, but at the painted box's edges (a part's area weights)
    near = np.zeros((sh, sw), bool)
    near[int(100 * sy) - 2 : int(140 * sy) + 3, int(200 * sx) - 2 : int(260 * sx) + 3] = True
    np.testing.assert_allclose(small[~near], shrink(layer, (sh, sw))[~near], atol=1e-6)
