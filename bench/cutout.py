"""Cut-out borders at 12 MP: how far the border of a GrabCut selection lies from
the photo's edge, before and after the full-size refinement, and what it costs.

    python bench/cutout.py [--mp 12] [--repeat 3] [--out DIR]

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

from pencilstudio.core import selection  # noqa: E402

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
    with mock.patch.object(selection, "refine_border", lambda image, soft, band: soft > 0.5):
        return selection.grabcut_select(image, rect=rect)


def after(image, rect):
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


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--mp", type=float, default=12.0)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--out", type=Path)
    args = parser.parse_args()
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
