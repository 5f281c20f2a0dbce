"""Batch benchmark: ``pencilstudio render --out-dir`` over many photos, by --jobs.

    python bench/batch.py [--photos 20] [--megapixels 4] [--jobs 1 2] [--repeat 3]
                          [--trees PATH ...]

For each source tree (this one by default; give an older checkout to compare) and
--jobs value: the median wall time of the whole batch, the time per photo, the most
threads seen at once in the command's process tree (sampled every 20 ms from /proc,
Linux only), the batch's time over cv2.pencilSketch's on one of the photos in this
process (the peer, timed before each batch, so the ratio holds on a busy machine),
and what Ctrl-C does to the largest --jobs: the time from SIGINT, sent once the
first photo is reported, to the exit, and how many drawings were written after it.
The runs are interleaved, so a busy spell hits every row alike.
"""

from __future__ import annotations

import argparse
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
PICTURES = ("astronaut", "coffee", "chelsea", "rocket", "camera", "hubble_deep_field")


def photos(folder: Path, count: int, megapixels: float) -> list[Path]:
    """``count`` JPEGs of scikit-image's photographs at the size, each with its own grain."""
    from skimage import data

    w = int(round((megapixels * 1e6 * 1.5) ** 0.5))
    h = int(round(w / 1.5))
    paths = []
    for i in range(count):
        img = getattr(data, PICTURES[i % len(PICTURES)])()
        if img.ndim == 2:
            img = np.stack([img] * 3, axis=-1)
        big = cv2.resize(img[..., :3], (w, h), interpolation=cv2.INTER_CUBIC)
        grain = np.random.default_rng(i).normal(0, 3, big.shape)
        bgr = cv2.cvtColor(np.clip(big + grain, 0, 255).astype(np.uint8), cv2.COLOR_RGB2BGR)
        path = folder / f"photo{i:02d}.jpg"
        cv2.imwrite(str(path), bgr, [cv2.IMWRITE_JPEG_QUALITY, 92])
        paths.append(path)
    return paths


def _tree(root: int) -> list[int]:
    """``root`` and its descendants (by the parent ids in /proc/*/stat)."""
    parents: dict[int, list[int]] = {}
    for entry in os.scandir("/proc"):
        if not entry.name.isdigit():
            continue
        try:
            with open(f"/proc/{entry.name}/stat") as f:
                ppid = int(f.read().rsplit(")", 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        parents.setdefault(ppid, []).append(int(entry.name))
    found, todo = [], [root]
    while todo:
        pid = todo.pop()
        found.append(pid)
        todo += parents.get(pid, [])
    return found


def _threads(pids: list[int]) -> int:
    total = 0
    for pid in pids:
        try:
            total += len(os.listdir(f"/proc/{pid}/task"))
        except OSError:
            pass
    return total


def _command(tree: Path, inputs: list[Path], out: Path, jobs: int, *flags: str):
    cmd = [sys.executable, "-m", "pencilstudio", "render", *map(str, inputs)]
    cmd += ["--out-dir", str(out), "--jobs", str(jobs), *flags]
    # run from the tree: python -m puts the working folder first on the path
    return cmd, {"env": {**os.environ, "PYTHONPATH": str(tree)}, "cwd": tree}


def batch(tree: Path, inputs: list[Path], out: Path, jobs: int) -> tuple[float, int]:
    """Wall time of one batch and the most threads its process tree had at once."""
    cmd, where = _command(tree, inputs, out, jobs, "-q")
    most = 0
    start = time.perf_counter()
    process = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, **where)
    done = threading.Event()

    def sample() -> None:
        nonlocal most
        while not done.wait(0.02):
            most = max(most, _threads(_tree(process.pid)))

    sampler = threading.Thread(target=sample)
    sampler.start()
    err = process.communicate()[1]
    seconds = time.perf_counter() - start
    done.set()
    sampler.join()
    if process.returncode != 0:
        raise SystemExit(f"the batch failed ({process.returncode}): {err.strip()}")
    return seconds, most


def stop(tree: Path, inputs: list[Path], out: Path, jobs: int) -> tuple[float, int]:
    """Ctrl-C once the first photo is reported: seconds to the exit, drawings written since."""
    cmd, where = _command(tree, inputs, out, jobs)
    process = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, **where)
    process.stderr.readline()
    before = _drawings(out)
    start = time.perf_counter()
    process.send_signal(signal.SIGINT)
    process.communicate()
    seconds = time.perf_counter() - start
    if process.returncode != 130:
        raise SystemExit(f"the batch exited {process.returncode} after Ctrl-C, not 130")
    return seconds, _drawings(out) - before


def _drawings(folder: Path) -> int:
    return sum(not p.name.startswith(".") for p in folder.iterdir())


def peer(path: Path) -> float:
    img = cv2.imread(str(path))
    start = time.perf_counter()
    cv2.pencilSketch(img, sigma_s=60, sigma_r=0.07, shade_factor=0.05)
    return time.perf_counter() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--photos", type=int, default=20)
    parser.add_argument("--megapixels", type=float, default=4.0)
    parser.add_argument("--jobs", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--trees", type=Path, nargs="+", default=[ROOT])
    args = parser.parse_args()
    print(f"load before: {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores")
    with tempfile.TemporaryDirectory() as tmp:
        inputs = photos(Path(tmp), args.photos, args.megapixels)
        rows = {(tree, jobs): [] for tree in args.trees for jobs in args.jobs}
        stops = {tree: [] for tree in args.trees}
        for _ in range(args.repeat):
            for tree, jobs in rows:
                sketch = peer(inputs[0])
                out = Path(tmp) / f"out-{len(os.listdir(tmp))}"
                seconds, threads = batch(tree, inputs, out, jobs)
                rows[tree, jobs].append((seconds, threads, seconds / sketch))
            for tree in args.trees:
                out = Path(tmp) / f"out-{len(os.listdir(tmp))}"
                stops[tree].append(stop(tree, inputs, out, max(args.jobs)))
        print(f"{args.photos} photos of {args.megapixels:g} MP, median of {args.repeat}")
        print("| tree | --jobs | batch s | s / photo | most threads | batch / pencilSketch |")
        print("|---|---|---|---|---|---|")
        for (tree, jobs), runs in rows.items():
            seconds = statistics.median(r[0] for r in runs)
            threads = max(r[1] for r in runs)
            ratio = statistics.median(r[2] for r in runs)
            print(
                f"| {tree.name} | {jobs} | {seconds:.1f} | {seconds / args.photos:.2f} "
                f"| {threads} | {ratio:.1f} |"
            )
        print(f"\nCtrl-C under --jobs {max(args.jobs)}, after the first photo (median, most)")
        print("| tree | to the exit, s | drawings written after it |")
        print("|---|---|---|")
        for tree, runs in stops.items():
            seconds = statistics.median(r[0] for r in runs)
            print(f"| {tree.name} | {seconds:.2f} | {max(r[1] for r in runs)} |")
    print(f"load after: {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
