"""The panels as a newcomer reads them: names whole, labels readable, lists wide enough."""

import cv2
import numpy as np
from PySide6.QtGui import QImage


def grey(widget) -> np.ndarray:
    image = widget.grab().toImage().convertToFormat(QImage.Format.Format_Grayscale8)
    rows = np.array(image.constBits(), np.uint8).reshape(image.height(), image.bytesPerLine())
    return rows[:, : image.width()]


def test_the_texture_strip_shows_every_name_whole_at_1280_by_820(make_window, qtbot, ui, tmp_path):
    from pencilstudio.gui.panels.tone_panel import THUMB

    paper = tmp_path / "my-paper.png"
    cv2.imwrite(str(paper), np.full((64, 64), 200, np.uint8))
    window = make_window(size=(1280, 820))
    params = window.document.params
    window.tone.set_params(params.replace(texture=str(paper)))
    strip = window.tone.textures
    qtbot.waitUntil(lambda: strip.isVisible() and strip.viewport().width() > 200)
    ui.screenshot(window, "textures_1280")
    metrics = strip.fontMetrics()
    names = [strip.item(i).text() for i in range(strip.count())]
    assert names == ["Crosshatch", "Grain", "Hatching", "Tooth", "None", "my-paper"]
    for name in names:  # each on one line in its cell, nothing elided
        assert metrics.horizontalAdvance(name) + 8 <= strip.gridSize().width(), name
    assert strip.gridSize().height() < THUMB + 8 + 2 * metrics.height()  # one line each
    rows = strip.rows()
    assert strip.height() >= rows * strip.gridSize().height()  # every row in view

    # a name too long for any cell wraps to a second line
    long = tmp_path / "scanned-watercolour-paper-rough.png"
    cv2.imwrite(str(long), np.full((64, 64), 200, np.uint8))
    window.tone.set_params(params.replace(texture=str(long)))
    assert strip.gridSize().height() >= THUMB + 8 + 2 * metrics.height()


def test_the_plain_paper_thumbnail_is_framed(make_window):
    from pencilstudio.gui.panels.tone_panel import THUMB

    strip = make_window().tone.textures
    (plain,) = [strip.item(i) for i in range(strip.count()) if strip.item(i).text() == "None"]
    image = plain.icon().pixmap(THUMB, THUMB).toImage()
    assert image.pixelColor(0, THUMB // 2).lightness() < 200  # a frame, not white on white
    assert image.pixelColor(THUMB // 2, THUMB // 2).lightness() == 255


def test_the_curves_labels_stay_readable_over_the_histograms(qtbot):
    from pencilstudio.gui.panels.curve_plot import CurvePlot

    plot = CurvePlot()
    qtbot.addWidget(plot)
    plot.resize(200, 200)
    plot.set_kappa(0.15)
    qtbot.waitUntil(lambda: plot.curve_kappa == 0.15)
    plot.set_histogram(np.ones(64))  # histograms up to the top everywhere
    pixels = grey(plot)
    corner = pixels[150:190, 110:190]  # the bottom right, where "f(l), κ = ..." is
    assert (corner > 170).any()  # its letters
    letters = corner > 170
    rows = np.nonzero(letters.any(axis=1))[0]
    band = corner[rows.min() : rows.max() + 1]
    assert (band < 60).mean() > 0.5  # on the dark plate, not on the amber bars
    plot.shutdown()


def test_the_curve_plot_builds_its_line_once_per_curve_and_size(qtbot, monkeypatch):
    from pencilstudio.gui.panels import curve_plot

    plot = curve_plot.CurvePlot()
    qtbot.addWidget(plot)
    plot.resize(200, 200)
    plot.set_kappa(0.15)
    qtbot.waitUntil(lambda: plot.curve_kappa == 0.15)
    built = []
    real = curve_plot.QPolygonF
    monkeypatch.setattr(curve_plot, "QPolygonF", lambda *a: built.append(1) or real(*a))
    first = grey(plot)
    for _ in range(3):  # (a render's histogram, the slider moved back and forth)
        plot.set_histogram(np.ones(64))
        grey(plot)
    assert len(built) == 1
    plot.set_histogram(None)
    assert (grey(plot) == first).all()  # the same line as drawn at first
    plot.set_kappa(0.3)
    qtbot.waitUntil(lambda: plot.curve_kappa == 0.3)
    grey(plot)
    plot.resize(240, 240)
    grey(plot)
    assert len(built) == 3  # a new curve, a new size
    plot.shutdown()


def test_the_welcome_pages_recent_files_are_wide_enough_and_never_scroll_sideways(
    make_window, qtbot, ui, tmp_path
):
    window = make_window(size=(1280, 820))
    folder = tmp_path / "Pictures" / "Holidays 2024" / "Lake Garda, the second week by the water"
    paths = [str(folder / "sunset_from_the_terrace_of_the_hotel.jpg"), str(folder / "a.jpg")]
    window.welcome.set_recent(paths)
    recent = window.welcome.recent
    qtbot.waitUntil(recent.isVisible)
    ui.screenshot(window, "welcome_1280")
    assert recent.width() >= 480  # (was 285 on a page of about 900)
    assert not recent.horizontalScrollBar().isVisible()
    assert recent.item(0).text() == "sunset_from_the_terrace_of_the_hotel.jpg"
    assert recent.item(0).toolTip() == paths[0]
