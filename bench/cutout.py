"""Cut-out borders at 12 MP: how far the border of a GrabCut selection lies from
the photo's edge, before and after the full-size refinement, and what it costs.

    python bench/cutout.py [--mp 12] [--repeat 3] [--out DIR]
    python bench/cutout.py --memory 12 48 [--against DIR]

Real photographs (scikit-image's chelsea, coffee, astronaut, scaled up to 12 MP
with bicubic interpolation) with a rectangle round an object, as a user draws it:
a cat's eye, a saucer, a rocket. For each border pixel of the cut, the distance
along the border's normal to the strongest edge of the photo (colour gradient)
within 8 px either side; pixels with no clear edge there (the gradient under the
photo's 90th percentile) are left out. A sharp synthetic blob (wavy red on noisy
green) has a known border: the distance from it. "before" is the cut as it was
(the border scaled up from the 1280 px refinement); "after" places it at full
size (``core.selection.refine_border``). Times are medians of ``--repeat`` runs,
the two methods in turn in the same process; the ratio is after / before.
With ``--out``, crops of the borders at 100 % (and 4x) are written there.

``--memory``: what one selection costs in memory, each in a fresh process on
coffee scaled to each size at a camera's 4:3 (8000 x 6000 at 48 MP), held as the
editor holds it (8 bits, as decoded): a
rectangle round the saucer, scribbles on it (``scribble_map`` and GrabCut), and
the salient object (``core.mask.foreground_from_saliency``). The figures are the
process's peak resident memory during the selection over what it held before
(the photo loaded, a first small selection made: the peak is reset through
``/proc/self/clear_refs``), and the peak of the arrays traced by ``tracemalloc``
(NumPy's, and OpenCV's results; not OpenCV's scratch). ``--against DIR`` measures
the package of another checkout (``git worktree add DIR main``) the same way.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path
from unittest import mock

import cv2
import numpy as np
from skimage import data

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


#: name -> (photo, rectangle (x, y, w, h) in the photo's own pixels)
CASES = {
    "chelsea, the eye": ("chelsea", (128, 72, 86, 80)),
    "coffee, the saucer": ("coffee", (70, 55, 415, 335)),
    "astronaut, the rocket": ("astronaut", (350, 0, 118, 290)),
}
REACH = 8  # px either side of the border searched for the edge


def scaled(name: str, mp: float) -> tuple[np.ndarray, float]:
    image = getattr(data, name)()
    h, w = image.shape[:2]
    s = (mp * 1e6 / (h * w)) ** 0.5
    big = cv2.resize(image, (round(w * s), round(h * s)), interpolation=cv2.INTER_CUBIC)
    return big.astype(np.float32) / 255, s


def blob(mp: float) -> tuple[np.ndarray, np.ndarray, tuple[int, int, int, int]]:
    """A sharp wavy blob and its signed distance (px, negative inside)."""
    w, h = round((mp * 1e6 * 4 / 3) ** 0.5), round((mp * 1e6 * 3 / 4) ** 0.5)
    rng = np.random.default_rng(0)
    yy, xx = np.mgrid[:h, :w].astype(np.float32)
    cx, cy, ax, ay = 0.52 * w, 0.48 * h, 0.3 * w, 0.27 * h
    angle = np.arctan2((yy - cy) / ay, (xx - cx) / ax)
    radius = np.hypot((xx - cx) / ax, (yy - cy) / ay)
    signed = (radius - 1 - 0.06 * np.sin(5 * angle) - 0.03 * np.sin(11 * angle + 1)) * ay
    share = np.clip(0.5 - signed, 0, 1)[..., None]  # one pixel of antialiasing
    image = np.empty((h, w, 3), np.float32)
    image[:] = (0.35, 0.55, 0.3)
    image += share * (np.array((0.85, 0.3, 0.25), np.float32) - image)
    image += rng.normal(0, 0.04, image.shape).astype(np.float32)
    return np.clip(image, 0, 1), signed, (w // 8, h // 8, 3 * w // 4, 3 * h // 4)


def border(mask: np.ndarray) -> np.ndarray:
    u8 = mask.astype(np.uint8)
    return (u8 - cv2.erode(u8, np.ones((3, 3), np.uint8))) > 0


def gradient(image: np.ndarray) -> np.ndarray:
    smooth = cv2.GaussianBlur(image, (0, 0), 1.0)
    gx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3)
    return np.sqrt((gx * gx + gy * gy).sum(axis=2))


def edge_offsets(mask: np.ndarray, grad: np.ndarray, strong: float) -> np.ndarray:
    """Per border pixel (every other one), the distance along the border's normal
    to the strongest gradient within REACH px; those with no strong edge left out."""
    smooth = cv2.GaussianBlur(mask.astype(np.float32), (0, 0), 3.0)
    nx = cv2.Sobel(smooth, cv2.CV_32F, 1, 0, ksize=3)
    ny = cv2.Sobel(smooth, cv2.CV_32F, 0, 1, ksize=3)
    ys, xs = np.nonzero(border(mask))
    ys, xs = ys[::2], xs[::2]
    norm = np.hypot(nx[ys, xs], ny[ys, xs])
    ok = norm > 1e-6
    ys, xs, norm = ys[ok], xs[ok], norm[ok]
    ux, uy = nx[ys, xs] / norm, ny[ys, xs] / norm
    t = np.arange(-REACH, REACH + 0.25, 0.5, dtype=np.float32)
    px = (xs[:, None] + t * ux[:, None]).astype(np.float32)
    py = (ys[:, None] + t * uy[:, None]).astype(np.float32)
    profile = cv2.remap(grad, px, py, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
    keep = profile.max(axis=1) > strong
    return np.abs(t[profile.argmax(axis=1)])[keep]


def before(image, rect):
    """The cut as it was: the border scaled up from the refinement size."""
    from pencilstudio.core import selection

    def scaled_up(image, soft, band):
        h, w = image.shape[:2]
        return cv2.resize(soft, (w, h), interpolation=cv2.INTER_LINEAR) > 0.5

    with mock.patch.object(selection, "refine_border", scaled_up):
        return selection.grabcut_select(image, rect=rect)


def after(image, rect):
    from pencilstudio.core import selection

    return selection.grabcut_select(image, rect=rect)


def timed(repeat: int, image, rect):
    times = {"before": [], "after": []}
    masks = {}
    for _ in range(repeat):
        for name, cut in (("before", before), ("after", after)):
            start = time.perf_counter()
            masks[name] = cut(image, rect)
            times[name].append(time.perf_counter() - start)
    return {k: statistics.median(v) for k, v in times.items()}, masks


def crop(image, masks, centre, half, path: Path) -> None:
    """The photo round ``centre`` with each mask's border in yellow, at 100 % and 4x."""
    y, x = centre
    u8 = (image * 255 + 0.5).astype(np.uint8)
    tiles = []
    for name, mask in masks.items():
        marked = u8.copy()
        marked[border(mask)] = (255, 230, 0)
        piece = marked[max(0, y - half) : y + half, max(0, x - half) : x + half]
        piece = cv2.resize(piece, None, fx=4, fy=4, interpolation=cv2.INTER_NEAREST)
        cv2.putText(piece, name, (8, 28), cv2.FONT_HERSHEY_SIMPLEX, 0.9, (255, 255, 255), 2)
        tiles.append(piece)
    cv2.imwrite(str(path), cv2.cvtColor(np.hstack(tiles), cv2.COLOR_RGB2BGR))


def status_mb(field: str) -> float:
    with open("/proc/self/status") as f:
        return next(int(line.split()[1]) / 1024 for line in f if line.startswith(field + ":"))


def one_selection(root: Path, kind: str, mp: float) -> dict:
    """In this (fresh) process, with ``root``'s package: one selection's memory."""
    import tracemalloc

    sys.path.insert(0, str(root))
    from pencilstudio.core import mask, selection

    cv2.setNumThreads(1)
    image = data.coffee()
    h, w = image.shape[:2]
    width, height = round((mp * 1e6 * 4 / 3) ** 0.5), round((mp * 1e6 * 3 / 4) ** 0.5)
    sx, sy = width / w, height / h  # (a camera's 4:3: 4000 x 3000, 8000 x 6000)
    x, y, rw, rh = round(70 * sx), round(55 * sy), round(415 * sx), round(335 * sy)
    strokes = [
        ("fg", [(x + rw * 0.3, y + rh * 0.5), (x + rw * 0.7, y + rh * 0.55)]),
        ("bg", [(10.0, 10.0), (width - 10.0, 12.0)]),
    ]

    def cut(image, scale):
        if kind == "saliency":
            return mask.foreground_from_saliency(image)
        if kind == "rectangle":
            rect = tuple(round(v * scale) for v in (x, y, rw, rh))
            return selection.grabcut_select(image, rect=rect)
        marks = [(k, [(a * scale, b * scale) for a, b in points]) for k, points in strokes]
        drawn = selection.scribble_map(image.shape[:2], marks, max(2, round(10 * scale)))
        return selection.grabcut_select(image, scribbles=drawn)

    cut(cv2.resize(image, None, fx=2 / sx, fy=2 / sy), 2 / sx)  # (what a first one loads)
    image = cv2.resize(image, (width, height), interpolation=cv2.INTER_CUBIC)
    with open("/proc/self/clear_refs", "w") as f:
        f.write("5")  # (the peak from here)
    before = status_mb("VmRSS")
    tracemalloc.start()
    start = time.perf_counter()
    result = cut(image, 1.0)
    seconds = time.perf_counter() - start
    return {
        "rss": status_mb("VmHWM") - before,
        "traced": tracemalloc.get_traced_memory()[1] / 2**20,
        "seconds": seconds,
        "pixels": int(np.count_nonzero(result)),
        "size": f"{width} x {height}",
    }


def measured(root: Path, kind: str, mp: float) -> dict:
    """:func:`one_selection` in a fresh process."""
    import json
    import subprocess

    cmd = [sys.executable, __file__, "--one", str(root), kind, str(mp)]
    run = subprocess.run(cmd, capture_output=True, text=True, check=True)
    return json.loads(run.stdout.splitlines()[-1])


def memory(sizes: list[float], against: Path | None) -> None:
    roots = {"this tree": ROOT} if against is None else {"against": against, "this tree": ROOT}
    print("\n## One selection's memory: peak resident and traced over the photo held, MB\n")
    names = " | ".join(f"{k}: RSS / traced / s" for k in roots)
    print(f"| selection | photo | {names} |" + (" RSS ratio | same mask |" if against else ""))
    print("|---|---|" + "---|" * len(roots) + ("---|---|" if against else ""))
    for mp in sizes:
        for kind in ("rectangle", "scribbles", "saliency"):
            got = {k: measured(root, kind, mp) for k, root in roots.items()}
            cells = " | ".join(
                f"{g['rss']:.0f} / {g['traced']:.0f} / {g['seconds']:.2f}" for g in got.values()
            )
            line = f"| {kind} | {mp:g} MP, {got['this tree']['size']} | {cells} |"
            if against:
                a, b = got["against"], got["this tree"]
                same = "yes" if a["pixels"] == b["pixels"] else "no (pixel counts differ)"
                line += f" {b['rss'] / max(a['rss'], 1):.2f} | {same} |"
            print(line, flush=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mp", type=float, default=12.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--out", type=Path)
    parser.add_argument("--memory", type=float, nargs="+", metavar="MP")
    parser.add_argument("--against", type=Path, metavar="DIR")
    parser.add_argument("--one", nargs=3, help=argparse.SUPPRESS)  # (root, kind, MP)
    args = parser.parse_args()
    if args.one:
        import json

        print(json.dumps(one_selection(Path(args.one[0]), args.one[1], float(args.one[2]))))
        return
    if args.memory:
        memory(args.memory, args.against)
        return
    cv2.setNumThreads(1)  # as in the editor
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)

    print(f"\n## Distance from the cut's border to the photo's edge, {args.mp:g} MP\n")
    print(
        "| photo | size | border px | before: median / p90 / within 2 px "
        "| after: median / p90 / within 2 px | before s | after s | ratio |"
    )
    print("|---|---|---|---|---|---|---|---|")
    for case, (name, rect) in CASES.items():
        image, s = scaled(name, args.mp)
        rect = tuple(round(v * s) for v in rect)
        seconds, masks = timed(args.repeat, image, rect)
        grad = gradient(image)
        strong = float(np.percentile(grad, 90))
        cells = []
        for key in ("before", "after"):
            d = edge_offsets(masks[key], grad, strong)
            cells.append(f"{np.median(d):.1f} / {np.percentile(d, 90):.1f} / {np.mean(d <= 2):.0%}")
        h, w = image.shape[:2]
        print(
            f"| {case} | {w} x {h} | {border(masks['after']).sum()} | {cells[0]} | {cells[1]} "
            f"| {seconds['before']:.2f} | {seconds['after']:.2f} "
            f"| {seconds['after'] / seconds['before']:.2f} |"
        )
        if args.out:
            ys, xs = np.nonzero(border(masks["after"]))
            for side, k in (
                ("left", np.argmin(xs)),
                ("top", np.argmin(ys)),
                ("right", np.argmax(xs)),
            ):
                centre = (ys[k], xs[k])
                crop(image, masks, centre, 60, args.out / f"cutout_{name}_{side}.png")

    image, signed, rect = blob(args.mp)
    seconds, masks = timed(args.repeat, image, rect)
    h, w = image.shape[:2]
    print(f"\n## A sharp blob of known border, {w} x {h}: distance from the true border, px\n")
    print("| method | median | p90 | max | s |")
    print("|---|---|---|---|---|")
    for key in ("before", "after"):
        # a border pixel's centre lies half a pixel inside the mask's edge
        d = np.abs(signed[border(masks[key])] + 0.5)
        print(
            f"| {key} | {np.median(d):.2f} | {np.percentile(d, 90):.2f} | {d.max():.1f} "
            f"| {seconds[key]:.2f} |"
        )
    if args.out:
        ys, xs = np.nonzero(border(signed < 0))
        k = int(np.argmax((xs - 0.52 * w) * 0.7 + (0.48 * h - ys)))  # upper right
        crop(image, masks, (ys[k], xs[k]), 40, args.out / "cutout_blob.png")


if __name__ == "__main__":
    main()
