"""Opening a photo decodes it off the GUI thread: the window keeps painting."""

import threading

import numpy as np
from PySide6.QtCore import QTimer

import pencilstudio.io.images as images
from pencilstudio.errors import PencilError


def held_loader(monkeypatch, result, release: threading.Event):
    """Replace the photo decoder by one that waits for ``release`` on its calling thread."""
    calls = []

    def load(path, **kwargs):
        calls.append(threading.current_thread())
        release.wait(10)  # stands in for decoding a large photo
        if isinstance(result, Exception):
            raise result
        return result

    monkeypatch.setattr(images, "load_image", load)
    return calls


def test_a_slow_photo_opens_while_the_event_loop_runs(window, small_photo, monkeypatch):
    image = np.full((48, 64, 3), 0.5, np.float32)
    release = threading.Event()
    calls = held_loader(monkeypatch, image, release)
    ticks = []

    def tick():  # the GUI thread serves events while the photo decodes
        ticks.append(1)
        if len(ticks) == 5:
            release.set()

    timer = QTimer(interval=5)
    timer.timeout.connect(tick)
    timer.start()
    try:
        assert window.open_photo(small_photo)
    finally:
        timer.stop()
    assert len(calls) == 1 and calls[0] is not threading.main_thread()
    assert calls[0].name.startswith("pencilstudio-job")  # decoded on a job thread
    assert len(ticks) >= 5 and release.is_set()
    assert window.document.image.shape == (48, 64, 3)


def test_a_failure_on_the_loading_thread_is_reported(opened, small_photo, monkeypatch):
    release = threading.Event()
    release.set()
    held_loader(monkeypatch, PencilError("cannot open astronaut.png: it is damaged"), release)
    before = opened.document.image
    assert not opened.open_photo(small_photo)
    assert "damaged" in opened.last_error.text()
    assert opened.document.image is before
    opened.last_error.close()
