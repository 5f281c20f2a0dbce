"""A small plot of the lightness curve f(l) of Eq. 2 over the lightness histograms."""

from __future__ import annotations

import numpy as np
from PySide6.QtCore import QPointF, QRectF, QSize, Qt
from PySide6.QtGui import QColor, QPainter, QPainterPath, QPen, QPolygonF
from PySide6.QtWidgets import QSizePolicy, QWidget

from pencilstudio.core.tone import curve_coefficients, lightness_curve
from pencilstudio.gui.jobs import Jobs, Latest

SAMPLES = 129
_INPUT = QColor(150, 150, 160, 110)
_OUTPUT = QColor(240, 170, 60, 120)
_CURVE = QColor(250, 250, 250)


def mapped_histogram(hist_in: np.ndarray, a: float, b: float, bins: int = 64) -> np.ndarray:
    """The histogram of ``f(l)`` from the histogram of ``l`` (each bin moved by f)."""
    n = hist_in.size
    centres = (np.arange(n) + 0.5) / n
    target = np.minimum((lightness_curve(centres, a, b) * bins).astype(int), bins - 1)
    out = np.bincount(target, weights=hist_in, minlength=bins)
    return out / max(out.max(), 1e-12)


class CurvePlot(QWidget):
    """f(l) against the identity, with the input (grey) and output (amber)
    lightness histograms behind it."""

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("curvePlot")
        # Eq. 3 takes tens of ms to solve: never on the GUI thread
        self._jobs = Jobs(self, threads=1)
        self._solver = Latest(self._jobs, curve_coefficients, self._on_coefficients)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Fixed)
        self.setMinimumSize(160, 160)
        self.kappa: float | None = None
        self.curve_kappa: float | None = None  # the kappa the drawn curve is for
        self.curve = np.linspace(0.0, 1.0, SAMPLES)
        self.hist_in: np.ndarray | None = None
        self.hist_out: np.ndarray | None = None
        self._coefficients: tuple[float, float] | None = None
        self._paths: dict[str, tuple] = {}

    def sizeHint(self) -> QSize:
        return QSize(260, 190)

    def heightForWidth(self, width: int) -> int:
        return width

    def set_kappa(self, kappa: float) -> None:
        """Show the curve for ``kappa`` (drawn once its coefficients are solved)."""
        if kappa == self.kappa:
            return
        self.kappa = kappa
        self._solver.submit(kappa)
        self.update()

    def shutdown(self) -> None:
        self._jobs.shutdown()

    def _on_coefficients(self, kappa: float, coefficients: tuple[float, float]) -> None:
        if kappa != self.kappa:
            return  # (the newest: an older kappa's curve would only flicker)
        self._coefficients = coefficients
        self.curve = lightness_curve(np.linspace(0.0, 1.0, SAMPLES), *coefficients)
        self.curve_kappa = kappa
        self._remap()
        self.update()

    def set_histogram(self, hist_in: np.ndarray | None) -> None:
        """Normalised histogram of the photo's lightness (any number of bins)."""
        self.hist_in = hist_in
        self._remap()
        self.update()

    def _remap(self) -> None:
        if self.hist_in is None or self._coefficients is None:
            self.hist_out = None
        else:
            self.hist_out = mapped_histogram(self.hist_in, *self._coefficients)

    def _plot_rect(self) -> QRectF:
        m = 8
        side = min(self.width(), self.height()) - 2 * m
        return QRectF((self.width() - side) / 2, m, side, side)

    def paintEvent(self, event) -> None:
        p = QPainter(self)
        try:
            self._paint(p)
        finally:
            p.end()

    def _paint(self, p: QPainter) -> None:
        r = self._plot_rect()
        p.fillRect(r, QColor(30, 30, 32))
        p.setPen(QPen(QColor(70, 70, 74), 1))
        for i in range(1, 4):
            x = r.left() + r.width() * i / 4
            y = r.top() + r.height() * i / 4
            p.drawLine(QPointF(x, r.top()), QPointF(x, r.bottom()))
            p.drawLine(QPointF(r.left(), y), QPointF(r.right(), y))
        p.setPen(Qt.PenStyle.NoPen)
        for key, hist, colour in (("in", self.hist_in, _INPUT), ("out", self.hist_out, _OUTPUT)):
            if hist is not None:
                p.setBrush(colour)
                p.drawPath(self._histogram_path(key, hist, r))
        p.setRenderHint(QPainter.RenderHint.Antialiasing)  # the lines only
        p.setPen(QPen(QColor(140, 140, 150), 1, Qt.PenStyle.DashLine))
        p.drawLine(r.bottomLeft(), r.topRight())
        p.setPen(QPen(_CURVE, 2))
        p.drawPolyline(self._curve_polygon(r))
        if self.kappa is not None:
            bottom_right = Qt.AlignmentFlag.AlignRight | Qt.AlignmentFlag.AlignBottom
            _text(p, r, bottom_right, f"f(l), κ = {self.kappa:.3f}")
        _text(p, r, Qt.AlignmentFlag.AlignLeft | Qt.AlignmentFlag.AlignTop, "output")
        p.setPen(QPen(QColor(90, 90, 96), 1))
        p.setBrush(Qt.BrushStyle.NoBrush)
        p.drawRect(r)

    def _curve_polygon(self, r: QRectF) -> QPolygonF:
        """The curve's line in ``r`` (built once per curve: the plot repaints with
        every render's histogram and every move of the slider)."""
        cached = self._paths.get("curve")
        if cached is not None and cached[0] is self.curve and cached[1] == r:
            return cached[2]
        xs = r.left() + np.linspace(0.0, 1.0, self.curve.size) * r.width()
        ys = r.bottom() - self.curve * r.height()
        polygon = QPolygonF([QPointF(x, y) for x, y in zip(xs.tolist(), ys.tolist(), strict=True)])
        self._paths["curve"] = (self.curve, QRectF(r), polygon)
        return polygon

    def _histogram_path(self, key: str, hist: np.ndarray, r: QRectF) -> QPainterPath:
        """The filled outline of a histogram in ``r`` (built once per histogram)."""
        cached = self._paths.get(key)
        if cached is not None and cached[0] is hist and cached[1] == r:
            return cached[2]
        n = hist.size
        xs = r.left() + r.width() * np.repeat(np.arange(n + 1), 2)[1:-1] / n
        ys = r.bottom() - np.repeat(hist, 2) * r.height() * 0.9
        path = QPainterPath(QPointF(r.left(), r.bottom()))
        for x, y in zip(xs.tolist(), ys.tolist(), strict=True):
            path.lineTo(x, y)
        path.lineTo(r.right(), r.bottom())
        path.closeSubpath()
        self._paths[key] = (hist, QRectF(r), path)
        return path


def _text(p: QPainter, r: QRectF, align: Qt.AlignmentFlag, text: str) -> None:
    """A label in a corner of the plot, on a plate: the histograms (the drawing's
    is tallest at the light end, bottom right) do not run through its letters."""
    box = p.boundingRect(r.adjusted(6, 4, -6, -4), align, text).adjusted(-3, -1, 3, 1)
    p.fillRect(box, QColor(30, 30, 32, 215))
    p.setPen(QColor(200, 200, 205))
    p.drawText(box, Qt.AlignmentFlag.AlignCenter, text)
