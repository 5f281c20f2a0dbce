"""The saturation modes on real photos: colour kept, colour gained, lightness, cost.

    python bench/saturation.py [--repeat 5] [--megapixels 12] [--picture PNG]

For each photograph, rendered with ``--texture none`` in the paper's mode (Eq. 6 on
HSL saturation) and the perceptual one (Eq. 6's factor on OKLab chroma), on the
drawing P:

* more colourful: the share of pixels whose OKLab chroma exceeds the photo's by 0.01;
* top tenth kept: over the photo's most colourful tenth of the pixels, the drawing's
  total chroma over the photo's;
* mean lightness: HSL (Eq. 2's) and OKLab L, photo -> drawing.

Then the cost: one-shot renders of a 12 MP photo in each mode, interleaved, medians.
``--picture`` writes the README's side-by-side (photo, paper, perceptual).
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import cv2
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pencilstudio import engine  # noqa: E402
from pencilstudio.api import as_image, render  # noqa: E402
from pencilstudio.core.color import lightness, rgb_to_oklab  # noqa: E402
from pencilstudio.core.params import Params  # noqa: E402

PHOTOS = (
    "astronaut",
    "coffee",
    "chelsea",
    "rocket",
    "hubble_deep_field",
    "retina",
    "immunohistochemistry",
    "stereo_motorcycle",
)
MODES = ("paper", "perceptual")
GAP = 8


def photograph(name: str) -> np.ndarray:
    from skimage import data

    image = getattr(data, name)()
    return as_image(image[0] if isinstance(image, tuple) else image)


def chroma(rgb: np.ndarray) -> np.ndarray:
    lab = rgb_to_oklab(rgb)
    return np.hypot(lab[..., 1], lab[..., 2])


def figures(photo: np.ndarray, drawing: np.ndarray) -> dict[str, float]:
    c0, c1 = chroma(photo), chroma(drawing)
    top = c0 >= np.quantile(c0, 0.9)
    return {
        "more": float(np.mean(c1 > c0 + 0.01)),
        "top": float(c1[top].sum() / c0[top].sum()),
        "hsl": float(lightness(drawing).mean()),
        "ok": float(rgb_to_oklab(drawing)[..., 0].mean()),
    }


def figure_table() -> None:
    print("texture none; P of Eq. 12; chroma and L in OKLab")
    print(
        f"{'photo':<21} {'more colourful':>16} {'top tenth kept':>16} "
        f"{'mean HSL L':>20} {'mean OKLab L':>20}"
    )
    print(f"{'':<21} {'paper  percept':>16} {'paper  percept':>16} {'photo paper percept':>20}")
    for name in PHOTOS:
        photo = photograph(name)
        got = {
            mode: figures(photo, render(photo, Params(texture="none", saturation=mode)).drawing)
            for mode in MODES
        }
        p, q = got["paper"], got["perceptual"]
        print(
            f"{name:<21} {p['more']:7.1%} {q['more']:7.1%}  {p['top']:7.1%} {q['top']:7.1%}  "
            f"{lightness(photo).mean():6.3f} {p['hsl']:5.3f} {q['hsl']:6.3f}  "
            f"{rgb_to_oklab(photo)[..., 0].mean():6.3f} {p['ok']:5.3f} {q['ok']:6.3f}"
        )


def big_photo(megapixels: float) -> np.ndarray:
    """scikit-image's coffee scaled to the size, with a little grain (float32 RGB)."""
    from skimage import data

    w = int(round((megapixels * 1e6 * 1.5) ** 0.5))
    h = int(round(w / 1.5))
    big = cv2.resize(data.coffee(), (w, h), interpolation=cv2.INTER_CUBIC).astype(np.float32)
    big += np.random.default_rng(0).normal(0, 3, big.shape).astype(np.float32)
    return np.clip(big, 0, 255) / 255


def cost_table(megapixels: float, repeat: int) -> None:
    """One-shot renders in each mode, interleaved; wall and CPU seconds (all threads)."""
    image = big_photo(megapixels)
    runs: dict[str, list[tuple[float, float]]] = {mode: [] for mode in MODES}
    tone: dict[str, list[float]] = {mode: [] for mode in MODES}
    for _ in range(repeat):
        for mode in MODES:  # interleaved: both modes see the same load
            params = Params(saturation=mode)
            sources = engine.sources_from(image, params.texture)
            last = [time.perf_counter()]

            def tick(name, done, total, mode=mode, last=last):
                now = time.perf_counter()
                if name == "tone":
                    tone[mode].append(now - last[0])
                last[0] = now

            wall, cpu = time.perf_counter(), time.process_time()
            engine.render(sources, params, ("drawing",), progress=tick)
            runs[mode].append((time.perf_counter() - wall, time.process_time() - cpu))
    h, w = image.shape[:2]
    print(f"\none-shot render of a {w}x{h} photo (hatching), medians of {repeat}")
    print(f"{'mode':<11} {'wall s':>7} {'cpu s':>7} {'tone stage s':>13}")
    for mode in MODES:
        wall, cpu = (statistics.median(v) for v in zip(*runs[mode], strict=True))
        print(f"{mode:<11} {wall:7.2f} {cpu:7.2f} {statistics.median(tone[mode]):13.3f}")
    pairs = list(zip(runs["paper"], runs["perceptual"], strict=True))
    extra = [(q[0] - p[0], q[1] - p[1], q[0] / p[0]) for p, q in pairs]
    wall, cpu, ratio = (statistics.median(v) for v in zip(*extra, strict=True))
    print(
        f"perceptual - paper, paired medians: {wall:+.3f} s wall ({ratio:.3f}x), {cpu:+.3f} s cpu"
    )


def picture(path: Path, names=("coffee", "astronaut", "hubble_deep_field")) -> None:
    """A row per photo: the photo, "paper", "perceptual" (default texture), 400 px wide."""
    from pencilstudio.io.images import save_image

    rows = []
    for name in names:
        photo = photograph(name)
        scale = 400 / photo.shape[1]
        photo = cv2.resize(photo, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
        cells = [photo] + [render(photo, Params(saturation=mode)).drawing for mode in MODES]
        rows.append(np.concatenate([_pad(c, 1) for c in cells], axis=1)[:, :-GAP])
    save_image(path, np.concatenate([_pad(r, 0) for r in rows])[:-GAP])
    print(f"wrote {path}")


def _pad(cell: np.ndarray, axis: int) -> np.ndarray:
    """The cell with GAP white pixels after it along the axis."""
    widths = [(0, 0)] * 3
    widths[axis] = (0, GAP)
    return np.pad(cell, widths, constant_values=1)


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--megapixels", type=float, default=12)
    ap.add_argument("--picture", type=Path, help="write the side-by-side PNG here")
    ap.add_argument("--no-cost", action="store_true", help="skip the 12 MP timing")
    args = ap.parse_args()
    figure_table()
    if not args.no_cost:
        cost_table(args.megapixels, args.repeat)
    if args.picture is not None:
        picture(args.picture)


if __name__ == "__main__":
    main()
