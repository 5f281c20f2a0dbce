"""The benchmarks' driver of the real window (bench/interactive.py): it waits for
events as the editor's own loop does, so that what it times is not slowed by it."""

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "bench"))

from interactive import ASK_S, Bench  # noqa: E402


class _Turns:
    """The application, counting the turns of the event loop served through it."""

    def __init__(self, app) -> None:
        self.app, self.turns = app, 0

    def processEvents(self, *args) -> None:  # noqa: N802 (Qt's name)
        self.turns += 1
        self.app.processEvents(*args)


def test_a_pause_waits_for_events_and_wakes_at_its_end(opened, qapp):
    """Nothing happening, the loop turns at the wakes that let it ask (every ASK_S)
    and at the pause's end, not 2,000 times a second; the pause lasts its time."""
    app = _Turns(qapp)
    bench = Bench(app, opened)
    start = time.perf_counter()
    bench.pause(0.3)
    assert time.perf_counter() - start >= 0.3
    assert app.turns <= 3 * 0.3 / ASK_S  # (before: 0.3 / 0.0005 at most, about 500)
    app.turns = 0
    end = time.perf_counter() + 0.2
    bench.spin(lambda: time.perf_counter() >= end)
    assert 0 < app.turns <= 3 * 0.2 / ASK_S
