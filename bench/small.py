"""Small photos: `pencilstudio render` against cv2.pencilSketch, one photo and a batch.

    python bench/small.py [--megapixels 0.3] [--count 20] [--repeat 5]

The same photos (scikit-image's, scaled to the size, with film grain, as JPEGs)
drawn by a fresh ``pencilstudio render`` process and by a fresh Python process
looping cv2.pencilSketch over them (read, sketch, write PNG): one photo, then
``--count`` photos in one process each. The two are timed in turn, ``--repeat``
times; medians and their ratio are printed, with the load the machine had.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
NAMES = ("astronaut", "coffee", "chelsea", "rocket", "camera", "motorcycle", "immunohistochemistry")
PEER = """
import sys, cv2
for src, dst in zip(sys.argv[1::2], sys.argv[2::2]):
    img = cv2.imread(src)
    _, colour = cv2.pencilSketch(img, sigma_s=60, sigma_r=0.07, shade_factor=0.05)
    cv2.imwrite(dst, colour)
"""


def photos(folder: Path, megapixels: float, count: int) -> list[Path]:
    """``count`` JPEGs of about ``megapixels``: scikit-image's photos, scaled, each
    with its own grain."""
    from skimage import data

    paths = []
    for i in range(count):
        name = NAMES[i % len(NAMES)]
        picture = data.stereo_motorcycle()[0] if name == "motorcycle" else getattr(data, name)()
        if picture.ndim == 2:
            picture = np.repeat(picture[..., None], 3, axis=2)
        bgr = cv2.cvtColor(picture[..., :3], cv2.COLOR_RGB2BGR)
        h, w = bgr.shape[:2]
        s = (megapixels * 1e6 / (h * w)) ** 0.5
        big = cv2.resize(bgr, (round(w * s), round(h * s)), interpolation=cv2.INTER_AREA)
        grain = np.random.default_rng(i).normal(0, 3, big.shape)
        path = folder / f"photo{i:02d}.jpg"
        cv2.imwrite(str(path), np.clip(big + grain, 0, 255).astype(np.uint8))
        paths.append(path)
    return paths


def seconds(cmd: list[str]) -> float:
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return time.perf_counter() - start


def pair(ours: list[str], peer: list[str], repeat: int) -> tuple[float, float]:
    """Median seconds of the two commands, run in turn."""
    mine, theirs = [], []
    for _ in range(repeat):
        mine.append(seconds(ours))
        theirs.append(seconds(peer))
    return statistics.median(mine), statistics.median(theirs)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megapixels", type=float, default=0.3)
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="pencilstudio-small-"))
    out = folder / "out"
    out.mkdir()
    paths = photos(folder, args.megapixels, args.count)
    env_python = [sys.executable]
    cli = [*env_python, "-m", "pencilstudio", "render", "-q"]
    peer = [*env_python, "-c", PEER]
    os.chdir(ROOT)  # `-m pencilstudio` is this checkout
    rows = []
    one = paths[:1]
    ours, theirs = pair(
        [*cli, str(one[0]), "-o", str(out / "one.png")],
        [*peer, str(one[0]), str(out / "one_peer.png")],
        args.repeat,
    )
    rows.append(("one photo", ours, theirs))
    ours, theirs = pair(
        [*cli, *map(str, paths), "--out-dir", str(out)],
        [*peer, *(x for p in paths for x in (str(p), str(out / f"{p.stem}_peer.png")))],
        args.repeat,
    )
    rows.append((f"{args.count} photos", ours, theirs))
    h, w = cv2.imread(str(paths[0])).shape[:2]
    print(f"\n{w}x{h} ({w * h / 1e6:.2f} MP) JPEGs; load average {os.getloadavg()[0]:.1f}\n")
    print("| run | `pencilstudio render` s | cv2.pencilSketch loop s | ratio |")
    print("|---|---|---|---|")
    for name, a, b in rows:
        print(f"| {name} | {a:.3f} | {b:.3f} | {a / b:.2f} |")


if __name__ == "__main__":
    main()
