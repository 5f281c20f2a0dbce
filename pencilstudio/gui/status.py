"""The status bar: render progress per stage, image size, zoom, last render time.

A save or an export owns the progress bar while it runs: a preview render's
stages and frames landing meanwhile do not take it over or hide it."""

from __future__ import annotations

from PySide6.QtWidgets import QLabel, QProgressBar, QStatusBar

from pencilstudio.gui.worker import Frame

_CHANNEL = {"preview": "Preview", "full": "Full size"}


class StatusBar(QStatusBar):
    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("statusBar")
        self.stage = QLabel()
        self.stage.setObjectName("stage")
        self.progress = QProgressBar()
        self.progress.setObjectName("progress")
        self.progress.setMaximumWidth(120)
        self.progress.setMaximumHeight(14)
        self.progress.setTextVisible(False)
        self.progress.hide()
        self._work = False  # a save or an export is running
        self.size = QLabel()
        self.zoom = QLabel()
        self.timing = QLabel()
        self.timing.setObjectName("timing")
        self.rho = QLabel()
        self.rho.setObjectName("rhoSource")
        self.rho.hide()
        self.warning = QLabel()  # stays until what it warns of is over (autosave)
        self.warning.setObjectName("warning")
        self.warning.setStyleSheet("color: #b00020;")
        self.warning.hide()
        self.addWidget(self.stage)
        self.addWidget(self.progress)
        for label in (self.warning, self.rho, self.timing, self.size, self.zoom):
            label.setContentsMargins(10, 0, 6, 0)
            self.addPermanentWidget(label)
        self.zoom.setMinimumWidth(50)
        self._times: dict[str, float] = {}
        self._failed: set[str] = set()  # channels whose newest render failed

    def show_progress(self, channel: str, stage: str, done: int, total: int) -> None:
        """A render's progress: which one, its stage."""
        if not self._work:
            self._show(f"{_CHANNEL[channel]}: {stage}", done, total)

    def show_work(self, what: str, done: int, total: int) -> None:
        """How far a save or an export is, a bar while it runs; a total of 0:
        running, length unknown; ``done == total``: it ended."""
        self._work = not (total and done >= total)
        self._show(what, done, total)

    def _show(self, what: str, done: int, total: int) -> None:
        if total and done >= total:
            self.stage.clear()
            self.progress.hide()
            return
        self.stage.setText(f"{what} ({done}/{total})" if total else what)
        # (a progress bar repaints at once when its value moves, and that paints the
        # whole window's pending updates then, the canvas's too: with its updates
        # off meanwhile it is painted with them, when the loop gets to it)
        self.progress.setUpdatesEnabled(False)
        self.progress.setRange(0, total)
        self.progress.setValue(done)
        self.progress.setUpdatesEnabled(True)
        self.progress.show()

    def show_failed(self, channel: str) -> None:
        """A render failed: its progress goes, and the stage says so (until a
        frame of that channel comes, or another photo)."""
        self._failed.add(channel)
        if not self._work:
            self.stage.setText(f"{_CHANNEL[channel]} could not be made")
            self.progress.hide()

    def set_warning(self, text: str, tip: str = "") -> None:
        """A warning that stays in view until it is set to "" (a failing autosave)."""
        self.warning.setText(f"⚠ {text}" if text else "")
        self.warning.setToolTip(tip)
        self.warning.setVisible(bool(text))

    def show_frame(self, frame: Frame) -> None:
        self._times[frame.channel] = frame.seconds
        self._failed.discard(frame.channel)
        parts = [f"{_CHANNEL[c].lower()} {_format(s)}" for c, s in self._times.items()]
        self.timing.setText("Render: " + " · ".join(parts))
        # (a tile's progress comes after it and keeps or ends the bar: hidden and
        # shown again for each tile, the bar laid the status bar out twice a tile)
        if not self._work and frame.key is None:
            failed = "".join(f" · {_CHANNEL[c].lower()} could not be made" for c in self._failed)
            self.stage.setText(f"{_CHANNEL[frame.channel]} ready{failed}")
            self.progress.hide()

    def set_image_size(self, width: int, height: int) -> None:
        self.size.setText(f"{width} × {height} px ({width * height / 1e6:.1f} MP)")
        self._times.clear()
        self._failed.clear()
        self.timing.clear()

    def set_rho_source(self, source: str | None) -> None:
        """Say where rho comes from when it is not the default: "saliency" or None."""
        if source == "saliency":
            self.rho.setText("ρ from saliency")
            self.rho.setToolTip(
                "The operator mask ρ is estimated from the photo's salient region\n"
                "(Mask ▸ Estimate from saliency turns it off)"
            )
        self.rho.setVisible(source is not None)

    def set_zoom(self, zoom: float) -> None:
        self.zoom.setText(f"{zoom * 100:.0f}%")


def _format(seconds: float) -> str:
    return f"{seconds * 1000:.0f} ms" if seconds < 1 else f"{seconds:.1f} s"
