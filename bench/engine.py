"""Engine benchmark: stage times, full CLI renders and peak memory vs cv2.pencilSketch.

    python bench/engine.py [--sizes 1 4 12] [--repeat 3]
    python bench/engine.py --scale [--sizes 0.3 1 12 48 100] [--peer-upto 12]

Prints medians. The peer, cv2.pencilSketch, runs on the same file in the same
session, so the ratios hold on a noisy shared machine. ``--scale`` prints only
the command line's table (time and peak memory per size), the peer run up to
``--peer-upto`` megapixels (it takes about 0.4 s a megapixel).
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pencilstudio import engine  # noqa: E402
from pencilstudio.core.params import Params  # noqa: E402
from pencilstudio.core.pipeline import Pipeline  # noqa: E402

PEER = (
    "import cv2, sys; img = cv2.imread(sys.argv[1]); "
    "_, colour = cv2.pencilSketch(img, sigma_s=60, sigma_r=0.07, shade_factor=0.05); "
    "cv2.imwrite(sys.argv[2], colour)"
)
# Each command runs under a small launcher, which reports its time and peak memory: a
# child forked straight from this (large) process would inherit its size in ru_maxrss
# and pay to copy its page tables.
LAUNCH = (
    "import resource, subprocess, sys, time; t = time.perf_counter(); "
    "subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL); "
    "print(time.perf_counter() - t, resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)"
)


def photo(megapixels: float) -> np.ndarray:
    """A real photograph (scikit-image's coffee) scaled to the size, BGR uint8."""
    from skimage import data

    img = cv2.cvtColor(data.coffee(), cv2.COLOR_RGB2BGR)
    w = int(round((megapixels * 1e6 * 1.5) ** 0.5))
    h = int(round(w / 1.5))
    big = cv2.resize(img, (w, h), interpolation=cv2.INTER_CUBIC)
    noise = np.random.default_rng(0).normal(0, 3, big.shape)  # film grain, like a real photo
    return np.clip(big + noise, 0, 255).astype(np.uint8)


def timed(cmd: list[str], repeat: int) -> tuple[float, int]:
    """Median wall time of a command and its largest peak RSS in KiB."""
    times, rss = [], 0
    for _ in range(repeat):
        out = subprocess.run(
            [sys.executable, "-c", LAUNCH, *cmd], capture_output=True, text=True, check=True
        )
        seconds, peak = out.stdout.split()
        times.append(float(seconds))
        rss = max(rss, int(peak))
    return statistics.median(times), rss


def stage_times(img: np.ndarray, repeat: int) -> dict[str, float]:
    rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB).astype(np.float32) / 255
    params = Params()
    per_stage: dict[str, list[float]] = {}
    for _ in range(repeat):
        last = [time.perf_counter()]

        def tick(name, done, total, last=last):
            now = time.perf_counter()
            per_stage.setdefault(name, []).append(now - last[0])
            last[0] = now

        sources = engine.sources_from(rgb, params.texture)
        engine.render(sources, params, ("drawing",), progress=tick)
    return {k: statistics.median(v) for k, v in per_stage.items()}


def cached_gamma(img: np.ndarray, repeat: int) -> tuple[float, float]:
    rgb = cv2.cvtColor(img, cv2.COLOR_BGR2RGB).astype(np.float32) / 255
    params = Params()
    src = engine.sources_from(rgb, params.texture)
    pipe = Pipeline(cache_bytes=4 << 30)
    t = time.perf_counter()
    engine.render(src, params, ("drawing",), pipeline=pipe)
    full = time.perf_counter() - t
    again = []
    for i in range(repeat):
        t = time.perf_counter()
        engine.render(src, params.replace(gamma=1.0 + 0.1 * (i + 1)), ("drawing",), pipeline=pipe)
        again.append(time.perf_counter() - t)
    return full, statistics.median(again)


def render_command(src: Path, out: Path) -> list[str]:
    return [sys.executable, "-m", "pencilstudio", "render", str(src), "-o", str(out), "-q"]


def scale_table(sizes: list[float], repeat: int, peer_upto: float) -> None:
    """`pencilstudio render` to a JPEG at each size: median wall time, largest peak
    RSS, and the ratio to cv2.pencilSketch on the same photo (up to ``peer_upto``)."""
    tmp = Path(tempfile.mkdtemp())
    print("\n## `pencilstudio render` at each size (medians; peak RSS of the render)\n")
    print("| MP | size | time s | peak RSS MB | pencilSketch script s | ratio |")
    print("|---|---|---|---|---|---|")
    for mp in sizes:
        img = photo(mp)
        src = tmp / f"photo_{mp:g}mp.jpg"
        cv2.imwrite(str(src), img, [cv2.IMWRITE_JPEG_QUALITY, 92])
        h, w = img.shape[:2]
        del img
        ours, rss = timed(render_command(src, tmp / "drawing.jpg"), repeat)
        peer = ratio = "-"
        if mp <= peer_upto:
            peer_cmd = [sys.executable, "-c", PEER, str(src), str(tmp / "peer.jpg")]
            seconds, _ = timed(peer_cmd, repeat)
            peer, ratio = f"{seconds:.2f}", f"{ours / seconds:.2f}"
        row = f"| {mp:g} | {w}x{h} | {ours:.2f} | {rss / 1024:.0f} | {peer} | {ratio} |"
        print(row, flush=True)
        src.unlink()


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", type=float, nargs="+", default=None)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--scale", action="store_true", help="the command line's scale table only")
    ap.add_argument("--peer-upto", type=float, default=12.0, metavar="MP")
    args = ap.parse_args()
    if args.scale:
        scale_table(args.sizes or [0.3, 1, 12, 48, 100], args.repeat, args.peer_upto)
        return
    args.sizes = args.sizes or [1, 4, 12]
    tmp = Path(tempfile.mkdtemp())
    rows, stage_rows = [], {}
    for mp in args.sizes:
        img = photo(mp)
        src = tmp / f"photo_{mp:g}mp.jpg"
        cv2.imwrite(str(src), img, [cv2.IMWRITE_JPEG_QUALITY, 92])
        ours_cmd = render_command(src, tmp / "drawing.jpg")
        peer_cmd = [sys.executable, "-c", PEER, str(src), str(tmp / "peer.jpg")]
        ours, ours_rss = timed(ours_cmd, args.repeat)
        peer, _ = timed(peer_cmd, args.repeat)
        full, gamma = cached_gamma(img, args.repeat)
        stage_rows[mp] = stage_times(img, args.repeat)
        rows.append(
            (
                mp,
                img.shape[1],
                img.shape[0],
                ours,
                peer,
                ours / peer,
                full,
                gamma,
                gamma / full,
                ours_rss / 1024,
            )
        )
    print("\n## Full render from the command line vs cv2.pencilSketch (medians)\n")
    print("Both run as fresh processes on the same JPEG; peak RSS is that of the render.\n")
    print(
        "| MP | size | `pencilstudio render` s | pencilSketch script s | ratio | in-process s "
        "| gamma re-render s | re-render / full | peak RSS MB |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for mp, w, h, ours, peer, ratio, full, gamma, gratio, rss in rows:
        print(
            f"| {mp:g} | {w}x{h} | {ours:.2f} | {peer:.2f} | {ratio:.2f} | {full:.2f} "
            f"| {gamma * 1000:.0f} ms | {gratio * 100:.1f} % | {rss:.0f} |"
        )
    print("\n## Stage times, ms (medians, one-shot pipeline)\n")
    names = list(next(iter(stage_rows.values())))
    print("| stage | " + " | ".join(f"{mp:g} MP" for mp in stage_rows) + " |")
    print("|---|" + "---|" * len(stage_rows))
    for name in names:
        cells = " | ".join(f"{stage_rows[mp].get(name, 0) * 1000:.0f}" for mp in stage_rows)
        print(f"| {name} | {cells} |")


if __name__ == "__main__":
    main()
