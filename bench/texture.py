"""Texture benchmark: the texture's three stages at 1, 4 and 12 MP vs cv2.pencilSketch.

    python bench/texture.py [--sizes 1 4 12] [--repeat 5] [--texture hatching]

The input is the real one: the photo lightness and the mapped lightness T_L* =
f(I_L) (Eq. 2, kappa = 0.15) of the engine benchmark's photograph (scikit-image's
coffee with film grain). Per size, the median of each stage: the stroke field
(orientation.stroke_field), the texture laid along it (texture.pencil_canvas; the
tile's corrector is cached, its first computation is timed apart) and the textured
lightness (texture.textured_lightness: the solve on the texture grid and T_L = J^m
at full size); their sum and its CPU time (all threads); the most iterations a
block of the solve took; the block-average error |<T_L> - <J>| over blocks of 16
texture-grid px (16 px up to 1024 px wide, 66 px at 12 MP); and the
distance to a tight solve (rtol 1e-6) in 8-bit levels. The peer, cv2.pencilSketch,
runs on the same 12 MP photo in the same process, so the ratio holds on a noisy
shared machine.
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
sys.path.insert(0, str(ROOT / "bench"))

from engine import photo  # noqa: E402

from pencilstudio.core import texture  # noqa: E402
from pencilstudio.core.color import lightness as hsl_lightness  # noqa: E402
from pencilstudio.core.grid import resample, texture_grid  # noqa: E402
from pencilstudio.core.orientation import stroke_field  # noqa: E402
from pencilstudio.core.tone import map_lightness  # noqa: E402
from pencilstudio.io.textures import load_texture  # noqa: E402


def timed(fn, repeat: int) -> tuple[list[float], list[float], object]:
    """Wall and CPU seconds (all threads) of each run, and the last result."""
    walls, cpus, result = [], [], None
    for _ in range(repeat):
        t, c = time.perf_counter(), time.process_time()
        result = fn()
        walls.append(time.perf_counter() - t)
        cpus.append(time.process_time() - c)
    return walls, cpus, result


def block_means(image: np.ndarray, n: int) -> np.ndarray:
    h, w = (image.shape[0] // n) * n, (image.shape[1] // n) * n
    return image[:h, :w].reshape(h // n, n, w // n, n).mean(axis=(1, 3), dtype=np.float64)


def on_grid(lightness: np.ndarray) -> np.ndarray:
    """A whole picture's lightness area-averaged onto its texture grid."""
    return resample(lightness, texture_grid(lightness.shape))


def measure(mp: float, tile: np.ndarray, repeat: int):
    """The photo at ``mp`` megapixels, its lightness, T_L*, and its table row."""
    bgr = photo(mp)
    rgb = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB).astype(np.float32) / 255
    lightness = hsl_lightness(rgb)
    target = map_lightness(lightness, 0.15)
    texture._TILES.clear()
    start = time.perf_counter()
    texture._tile(tile, 0.2)
    corrector = time.perf_counter() - start
    f_wall, f_cpu, field = timed(
        lambda: stroke_field(on_grid(lightness), texture_direction="follow", texture_angle=45.0),
        repeat,
    )
    c_wall, c_cpu, canvas = timed(
        lambda: texture.pencil_canvas(field, tile, smoothness=0.2), repeat
    )
    t_wall, t_cpu, result = timed(lambda: texture.textured_lightness(target, canvas, field), repeat)
    small = np.clip(resample(target, canvas.log_h.shape), 1 / 1024, 1 - 1 / 1024)
    iterations = max(texture.solve_exponent(small, canvas)[1])
    tight = texture.textured_lightness(target, canvas, field, rtol=1e-6, max_iter=1000)
    # blocks of 16 texture-grid px: the scale at which the tone is kept
    n = max(16, round(16 * target.shape[1] / canvas.log_h.shape[1]))
    blocks = np.abs(block_means(result, n) - block_means(target, n))
    levels = np.abs(result - tight) * 255
    medians = [statistics.median(t) * 1000 for t in (f_wall, c_wall, t_wall)]
    cpu = sum(statistics.median(c) for c in (f_cpu, c_cpu, t_cpu)) * 1000
    h, w = target.shape
    row = (
        f"| {mp:g} | {w}x{h} | {medians[0]:.0f} | {medians[1]:.0f} | {medians[2]:.0f} "
        f"| {sum(medians):.0f} | {cpu:.0f} | {corrector * 1000:.0f} | {iterations} "
        f"| {n} px: {blocks.mean():.4f} / {blocks.max():.3f} "
        f"| {levels.max():.2f} / {levels.mean():.4f} |"
    )
    return bgr, lightness, target, row


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--sizes", type=float, nargs="+", default=[1, 4, 12])
    parser.add_argument("--repeat", type=int, default=5)
    parser.add_argument("--texture", default="hatching")
    args = parser.parse_args()
    tile = load_texture(args.texture)
    print(f"texture {args.texture!r} {tile.shape}, lambda 0.2, rtol {texture.RTOL:g}\n")
    print(
        "| MP | size | strokes ms | canvas ms | textured ms | sum ms | cpu ms "
        "| corrector ms (once) | iters | block err mean / max | vs tight max / mean (8-bit) |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    bgr = lightness = target = None
    for mp in args.sizes:
        bgr, lightness, target, row = measure(mp, tile, args.repeat)
        print(row)

    def ours():
        f = stroke_field(on_grid(lightness), texture_direction="follow", texture_angle=45.0)
        texture.textured_lightness(target, texture.pencil_canvas(f, tile, smoothness=0.2), f)

    # Interleaved, so that both see the same load on a shared machine.
    peer, mine = [], []
    for _ in range(max(1, min(3, args.repeat))):
        peer += timed(lambda: cv2.pencilSketch(bgr, sigma_s=60, sigma_r=0.07), 1)[0]
        mine += timed(ours, 2)[0]
    h, w = bgr.shape[:2]
    print(
        f"\ncv2.pencilSketch {w}x{h}: median {statistics.median(peer):.3f} s "
        f"({len(peer)} runs); the three texture stages median {statistics.median(mine):.3f} s "
        f"({len(mine)} runs, interleaved); ratio pencilSketch / ours = "
        f"{statistics.median(peer) / statistics.median(mine):.1f}x"
    )


if __name__ == "__main__":
    main()
