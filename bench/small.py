"""Small photos: `pencilstudio render` against cv2.pencilSketch, one photo and a batch.

    python bench/small.py [--megapixels 0.3] [--count 20] [--repeat 7]

The same photos (scikit-image's, scaled to the size, with film grain, as JPEGs)
drawn by a fresh ``pencilstudio render`` process and by a fresh Python process
looping cv2.pencilSketch over them (read, sketch, write PNG): one photo, then
``--count`` photos in one process each. The two are timed in turn, ``--repeat``
times; medians and their ratio are printed, and the median of the turns' ratios,
with the load the machine had.
PencilStudio's cache folder is a temporary one, filled by an untimed first run
(as any run after the first on a machine finds it: the texture tile's
preparation kept there); one photo is also timed with it empty each time (the
first run after installing).

Then where one photo's time goes: the same pairing for a Python that does
nothing and one that imports numpy and OpenCV (the floor of both processes), and
the command line's imports (``python -X importtime``, medians over the runs, of
Python's start, numpy, OpenCV, Pillow and PencilStudio, each with the standard
library modules it imports; PencilStudio's modules compiled first, as installing
the wheel compiles them).
"""

from __future__ import annotations

import argparse
import compileall
import os
import shutil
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


def seconds(cmd: list[str], cache: Path | None = None) -> float:
    """Seconds of a run of ``cmd``; ``cache``: PencilStudio's cache folder, emptied first."""
    env = None
    if cache is not None:
        shutil.rmtree(cache, ignore_errors=True)
        env = {**os.environ, "PENCILSTUDIO_CACHE_DIR": str(cache)}
    start = time.perf_counter()
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    return time.perf_counter() - start


def pair(
    ours: list[str], peer: list[str], repeat: int, cache: Path | None = None
) -> tuple[float, float, float]:
    """Median seconds of the two commands, run in turn (``cache``: as :func:`seconds`),
    and the median of each turn's ratio (which the machine's load, changing from
    turn to turn, moves less than the ratio of the medians)."""
    mine, theirs = [], []
    for _ in range(repeat):
        mine.append(seconds(ours, cache))
        theirs.append(seconds(peer))
    ratios = [a / b for a, b in zip(mine, theirs, strict=True)]
    return statistics.median(mine), statistics.median(theirs), statistics.median(ratios)


#: the floors of a Python process: starting, and importing what both sides need
FLOORS = {"python": "pass", "python + numpy + OpenCV": "import numpy, cv2"}


#: who pays for an import: the package that asked for it (the standard library's
#: modules count for the package that imported them)
PACKAGES = {"numpy": "numpy", "cv2": "OpenCV", "PIL": "Pillow", "pencilstudio": "PencilStudio"}
#: what Python imports before the command runs
STARTUP = {"_frozen_importlib_external", "zipimport", "encodings", "_signal", "io", "site", "runpy"}


def imports(cmd: list[str], repeat: int) -> dict[str, float]:
    """Median seconds ``cmd`` (a Python command) spends importing, per package:
    each module's own time (``-X importtime``) goes to the nearest of it and the
    modules that imported it that is numpy, OpenCV, Pillow or PencilStudio; the
    rest is Python's start (site, runpy) or the standard library's modules a
    function imported as it ran."""
    runs = []
    for _ in range(repeat):
        done = subprocess.run(
            [cmd[0], "-X", "importtime", *cmd[1:]], capture_output=True, text=True, check=True
        )
        rows = []  # (depth, module, own seconds), children before their importer
        for line in done.stderr.splitlines():
            if line.startswith("import time:") and "cumulative" not in line:
                own, _, name = line.split(":", 1)[1].split("|")
                depth = (len(name) - len(name.lstrip())) // 2
                rows.append((depth, name.strip(), int(own) / 1e6))
        groups: dict[str, float] = {}
        for i, (depth, name, own) in enumerate(rows):
            chain = [name]
            for later_depth, later, _ in rows[i + 1 :]:
                if later_depth < depth:
                    chain.append(later)
                    depth = later_depth
            owners = [PACKAGES[m.split(".")[0]] for m in chain if m.split(".")[0] in PACKAGES]
            if owners:
                group = owners[0]
            elif chain[-1].split(".")[0] in STARTUP:
                group = "Python's start"
            else:  # imported by a function as it ran, not by a module
                group = "the standard library, at run time"
            groups[group] = groups.get(group, 0.0) + own
        runs.append(groups)
    return {k: statistics.median(run.get(k, 0.0) for run in runs) for k in runs[0]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megapixels", type=float, default=0.3)
    parser.add_argument("--count", type=int, default=20)
    parser.add_argument("--repeat", type=int, default=7)
    args = parser.parse_args()
    folder = Path(tempfile.mkdtemp(prefix="pencilstudio-small-"))
    try:
        measure(args, folder)
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def measure(args: argparse.Namespace, folder: Path) -> None:
    """Write the photos into ``folder``, time, print the tables."""
    out = folder / "out"
    out.mkdir()
    paths = photos(folder, args.megapixels, args.count)
    cli = [sys.executable, "-m", "pencilstudio", "render", "-q"]
    peer = [sys.executable, "-c", PEER]
    os.chdir(ROOT)  # `-m pencilstudio` is this checkout
    os.environ["PENCILSTUDIO_CACHE_DIR"] = str(folder / "cache")  # not the user's
    # its modules compiled, as installing the wheel compiles them (a Python run with
    # PYTHONDONTWRITEBYTECODE would otherwise compile them in every process)
    compileall.compile_dir(ROOT / "pencilstudio", quiet=1)
    one = [*cli, str(paths[0]), "-o", str(out / "one.png")]
    one_peer = [*peer, str(paths[0]), str(out / "one_peer.png")]
    subprocess.run(one, check=True)  # fills the cache
    rows = [("one photo", *pair(one, one_peer, args.repeat))]
    empty = folder / "empty-cache"
    rows.append(("one photo, empty cache", *pair(one, one_peer, args.repeat, empty)))
    batch = [*cli, *map(str, paths), "--out-dir", str(out)]
    batch_peer = [*peer, *(x for p in paths for x in (str(p), str(out / f"{p.stem}_peer.png")))]
    rows.append((f"{args.count} photos", *pair(batch, batch_peer, args.repeat)))
    floors = [
        (name, *pair([sys.executable, "-c", code], one_peer, args.repeat))
        for name, code in FLOORS.items()
    ]
    groups = imports(one, args.repeat)

    h, w = cv2.imread(str(paths[0])).shape[:2]
    print(f"\n{w}x{h} ({w * h / 1e6:.2f} MP) JPEGs; load average {os.getloadavg()[0]:.1f}\n")
    print("| run | `pencilstudio render` s | cv2.pencilSketch loop s | ratio | of each turn |")
    print("|---|---|---|---|---|")
    for name, a, b, turns in rows:
        print(f"| {name} | {a:.3f} | {b:.3f} | {a / b:.2f} | {turns:.2f} |")
    print("\n| a process that does only this | s | one photo's cv2.pencilSketch s | ratio |")
    print("|---|---|---|---|")
    for name, a, b, _ in floors:
        print(f"| {name} | {a:.3f} | {b:.3f} | {a / b:.2f} |")
    print("\n| one photo's `pencilstudio render`, importing | s |")
    print("|---|---|")
    for name, seconds in sorted(groups.items(), key=lambda item: -item[1]):
        print(f"| {name} | {seconds:.3f} |")
    print(f"| all its imports | {sum(groups.values()):.3f} |")


if __name__ == "__main__":
    main()
