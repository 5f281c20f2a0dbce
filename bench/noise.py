"""Noise-robust outlines (issue 10): contour quality under noise, the denoisers
compared, and what it costs at 12 MP.

    python bench/noise.py [--repeat 5] [--quick] [--picture docs/examples/noise_before_after.png]

Figures (outline strength D of Eq. 10, untextured, default parameters):

* disc: a dark disc on a light background with Gaussian noise of sigma 0.1 per
  RGB channel (the paper's Fig. 18 has variance 0.01): the share of D that lies
  in the true boundary band, 2 px either side.
* photos (scikit-image's astronaut, coffee, camera, chelsea, rocket) with sigma
  0.05 and 0.1: how much the mean D rises on the clean picture's flat half (the
  pixels where clean D is below its median), and how much of their clean strength
  the strongest 5 % of contours keep.

Prints medians; the 12 MP timings interleave the runs they compare.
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
from pencilstudio.core import noise  # noqa: E402
from pencilstudio.core.outline import gray, max_difference, min_difference  # noqa: E402
from pencilstudio.core.params import Params  # noqa: E402

PHOTOS = ("astronaut", "coffee", "camera", "chelsea", "rocket")
SIGMAS = (0.05, 0.1)


def photo(name: str) -> np.ndarray:
    from skimage import data

    a = getattr(data, name)()
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    return a.astype(np.float32) / 255


def add_noise(image: np.ndarray, sigma: float, seed: int = 0) -> np.ndarray:
    """Gaussian noise per channel, clipped to [0, 1] (skimage's random_noise does the same)."""
    grain = np.random.default_rng(seed).normal(0, sigma, image.shape).astype(np.float32)
    return np.clip(image + grain, 0, 1)


def camera_noise(image: np.ndarray, sigma: float, seed: int = 0) -> np.ndarray:
    """Noise as a camera leaves it: sigma per channel but correlated over a pixel or
    two (blurred at 0.8 px, as demosaicking and in-camera denoising do), then JPEG
    quality 85."""
    grain = np.random.default_rng(seed).normal(0, 1, image.shape).astype(np.float32)
    grain = cv2.GaussianBlur(grain, (0, 0), 0.8)
    rough = np.clip(image + grain * (sigma / grain.std()), 0, 1)
    bgr = cv2.cvtColor((rough * 255 + 0.5).astype(np.uint8), cv2.COLOR_RGB2BGR)
    _, jpeg = cv2.imencode(".jpg", bgr, [cv2.IMWRITE_JPEG_QUALITY, 85])
    return cv2.cvtColor(cv2.imdecode(jpeg, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB) / np.float32(255)


def disc_scene(size: int = 256, radius: float = 80, dark: float = 0.2, light: float = 0.85):
    """The dark disc (anti-aliased) and its boundary band, 2 px either side."""
    ss = 4
    y, x = (np.mgrid[: size * ss, : size * ss] + 0.5) / ss - size / 2
    inside = (x * x + y * y <= radius * radius).astype(np.float32)
    cover = cv2.resize(inside, (size, size), interpolation=cv2.INTER_AREA)
    g = light + (dark - light) * cover
    core = (cover > 0.5).astype(np.uint8)
    box = np.ones((5, 5), np.uint8)
    band = cv2.dilate(core, box) != cv2.erode(core, box)
    return np.repeat(g[..., None], 3, axis=2).astype(np.float32), band


def strength(image: np.ndarray, **params) -> np.ndarray:
    p = Params(texture="none", **params)
    sources = engine.sources_from(image, p.texture)
    return engine.render(sources, p, ("outline_strength",))["outline_strength"]


# ---------------------------------------------------------------------------
# figures of the issue


def band_share(d: np.ndarray, band: np.ndarray) -> float:
    return float(d[band].sum() / max(d.sum(), 1e-12))


def figures(outline, noisy=add_noise, sigmas=SIGMAS) -> dict:
    """The issue's figures for ``outline(image) -> D``, the photos made ``noisy``."""
    image, band = disc_scene()
    out = {"disc": band_share(outline(add_noise(image, 0.1)), band)}
    for name in PHOTOS:
        clean = photo(name)
        d0 = strength(clean, denoise="off")
        flat, top = d0 <= np.median(d0), d0 >= np.quantile(d0, 0.95)
        for sigma in sigmas:
            d = outline(noisy(clean, sigma))
            out[name, sigma] = (
                float(d[flat].mean() - d0[flat].mean()),
                float(d[top].mean() / d0[top].mean()),
            )
    return out


def print_photo_rows(rows: dict, sigmas) -> None:
    head = " | ".join(f"{name} {sigma}" for sigma in sigmas for name in PHOTOS)
    print(f"| outline | {head} |\n|---|" + "---|" * (len(PHOTOS) * len(sigmas)))
    for label, f in rows.items():
        cells = " | ".join(
            f"{f[name, sigma][0]:+.3f} / {f[name, sigma][1]:.2f}"
            for sigma in sigmas
            for name in PHOTOS
        )
        print(f"| {label} | {cells} |")


def print_figures() -> None:
    image, band = disc_scene()
    print("\n## Figures (D of Eq. 10, untextured; bare = denoise off)\n")
    clean = band_share(strength(image), band)
    rows = {
        "bare": figures(lambda im: strength(im, denoise="off")),
        "auto": figures(strength),
        "auto, round window": figures(lambda im: strength(im, neighborhood_shape="round")),
    }
    clean_round = band_share(strength(image, neighborhood_shape="round"), band)
    print("Dark disc on a light background, sigma 0.1: share of D in the boundary band")
    print(f"(2 px either side; on the clean picture {clean:.2f}, {clean_round:.2f} with the round")
    print("window; target >= 0.8)\n")
    print("| outline | share in band |\n|---|---|")
    for label, f in rows.items():
        print(f"| {label} | {f['disc']:.2f} |")
    print("\nPhotos: rise of mean D on the clean flat half (target <= 0.025) / strength kept")
    print("by the strongest 5 % of contours (target >= 0.85)\n")
    print_photo_rows({label: rows[label] for label in ("bare", "auto")}, SIGMAS)
    print("\nThe same with camera-like noise (correlated over ~1 px, then JPEG quality 85):\n")
    camera = {
        label: figures(outline, camera_noise, (0.04, 0.06))
        for label, outline in (
            ("bare", lambda im: strength(im, denoise="off")),
            ("auto", strength),
        )
    }
    print_photo_rows(camera, (0.04, 0.06))


# ---------------------------------------------------------------------------
# noise estimators compared


def laplacian_mad(g: np.ndarray) -> float:
    """Immerkaer's fine-scale high-pass, with a median: the finest scale only."""
    v = g[:-2] + g[2:] - 2 * g[1:-1]
    r = v[:, :-2] + v[:, 2:] - 2 * v[:, 1:-1]
    return float(np.median(np.abs(r))) / (6 * 0.6745)


def skimage_sigma():
    """scikit-image's estimate_sigma, or None without PyWavelets (which it imports
    only when called)."""
    try:
        from skimage.restoration import estimate_sigma

        estimate_sigma(np.zeros((8, 8), np.float32))
    except ImportError:
        return None
    return estimate_sigma


def print_estimators() -> None:
    print("\n## Noise estimates of the gray map, % (grey sigma of RGB noise s: 0.668 s)\n")
    estimate_sigma = skimage_sigma()
    if estimate_sigma is None:
        print("(scikit-image's estimate_sigma needs PyWavelets: `pip install PyWavelets`)\n")
    names = ["ours (flattest blocks)", "Laplacian MAD"]
    if estimate_sigma is not None:
        names.append("skimage estimate_sigma")
    cases = {
        "clean": lambda im: im,
        "white 0.02": lambda im: add_noise(im, 0.02),
        "white 0.05": lambda im: add_noise(im, 0.05),
        "camera 0.04": lambda im: camera_noise(im, 0.04),
    }
    print("| photo | " + " | ".join(cases) + " |\n|---|" + "---|" * len(cases))
    for name in PHOTOS:
        cells = []
        for make in cases.values():
            g = gray(np.ascontiguousarray(make(photo(name))))
            values = [noise.estimate_noise(g), laplacian_mad(g)]
            if estimate_sigma is not None:
                values.append(estimate_sigma(g))
            cells.append(" / ".join(f"{100 * v:.1f}" for v in values))
        print(f"| {name} | " + " | ".join(cells) + " |")
    print(f"\nEach cell: {' / '.join(names)}.")


# ---------------------------------------------------------------------------
# the denoisers compared (each with the same gate and strength ramp)


def _guided(g, level, r=2, k=1.5):
    size = (2 * r + 1, 2 * r + 1)
    mean = cv2.boxFilter(g, -1, size)
    var = cv2.boxFilter(g * g, -1, size) - mean * mean
    a = var / (var + (k * level) ** 2)
    b = mean - a * mean
    return cv2.boxFilter(a, -1, size) * g + cv2.boxFilter(b, -1, size)


def _domain_transform(g, level):
    return cv2.ximgproc.dtFilter(g, g, 4.0, 2.0 * level, mode=cv2.ximgproc.DTF_RF, numIters=3)


def _total_variation(g, level):
    from skimage.restoration import denoise_tv_chambolle

    return denoise_tv_chambolle(g, weight=0.6 * level).astype(np.float32)


def _nl_means(g, level):
    u8 = cv2.convertScaleAbs(g, alpha=255)
    return cv2.fastNlMeansDenoising(u8, None, 0.8 * level * 255, 5, 13).astype(np.float32) / 255


def _gaussian(g, level):
    return cv2.GaussianBlur(g, (0, 0), 1.0)


DENOISERS = {
    "bilateral 5 px (chosen)": noise.denoise_gray,
    "guided filter r 2": _guided,
    "domain transform": _domain_transform,
    "total variation (Chambolle)": _total_variation,
    "non-local means 5/13": _nl_means,
    "Gaussian 1 px (not edge-preserving)": _gaussian,
    "none (gate and ramp only)": lambda g, level: g,
}


def robust_outline(denoiser):
    def outline(image):
        g = gray(image)
        level = noise.noise_level(noise.estimate_noise(g), denoise="auto")
        smooth = g if level is None else denoiser(g, level)
        gate = noise.contour_gate(g, level, neighborhood=5)
        dmax, dmin = max_difference(smooth, 5), min_difference(smooth, 5)
        return noise.contour_strength(dmax, dmin, None, gate, level)

    return outline


def timed(func, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        func()
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def print_denoisers(big_gray: np.ndarray | None, repeat: int) -> None:
    print("\n## Denoisers of G compared (the same gate and strength ramp after each)\n")
    print("disc: share in band at sigma 0.1; rise: worst of the photos; keep: worst of the")
    print("photos (strongest 5 %); time: the filter alone on a 12 MP gray map at sigma 0.05.\n")
    print("| denoiser | disc | rise 0.05 / 0.1 | keep 0.05 / 0.1 | time 12 MP |")
    print("|---|---|---|---|---|")
    level = 0.033
    for label, denoiser in DENOISERS.items():
        f = figures(robust_outline(denoiser))
        rise = [max(f[n, s][0] for n in PHOTOS) for s in SIGMAS]
        keep = [min(f[n, s][1] for n in PHOTOS) for s in SIGMAS]
        seconds = "-"
        if big_gray is not None:
            slow = label.startswith(("total", "non-local"))
            t = timed(lambda d=denoiser: d(big_gray, level), 1 if slow else repeat)
            seconds = f"{t * 1000:.0f} ms"
        print(
            f"| {label} | {f['disc']:.2f} | {rise[0]:+.3f} / {rise[1]:+.3f} "
            f"| {keep[0]:.2f} / {keep[1]:.2f} | {seconds} |"
        )


# ---------------------------------------------------------------------------
# cost at 12 MP


def big_photo(sigma: float) -> np.ndarray:
    """coffee at 4000 x 3000 (cubic), with noise of sigma per channel (0: none)."""
    img = cv2.resize(photo("coffee"), (4000, 3000), interpolation=cv2.INTER_CUBIC)
    img = np.clip(img, 0, 1)
    return add_noise(img, sigma) if sigma else img


def stage_times(image: np.ndarray, params: Params) -> tuple[float, dict[str, float]]:
    per_stage: dict[str, float] = {}
    last = [time.perf_counter()]

    def tick(name, done, total):
        now = time.perf_counter()
        per_stage[name] = now - last[0]
        last[0] = now

    sources = engine.sources_from(image, params.texture)
    start = last[0] = time.perf_counter()
    engine.render(sources, params, ("drawing",), progress=tick)
    return time.perf_counter() - start, per_stage


NOISE_STAGES = ("noise", "noise_level", "denoised", "gate", "strength")


def print_costs(repeat: int) -> np.ndarray:
    print("\n## Cost at 12 MP (4000 x 3000), medians, auto and off interleaved\n")
    noisy, clean = big_photo(0.05), big_photo(0.0)
    g = gray(noisy)
    sigma = noise.estimate_noise(g)
    print(f"Estimate: {timed(lambda: noise.estimate_noise(g), repeat) * 1000:.0f} ms ", end="")
    print(f"(sigma {sigma:.4f} noisy, {noise.estimate_noise(gray(clean)):.4f} clean)", end="")
    t = timed(lambda: laplacian_mad(g), repeat)
    print(f"; Laplacian MAD of every pixel {t * 1000:.0f} ms", end="")
    estimate_sigma = skimage_sigma()
    if estimate_sigma is not None:
        t = timed(lambda: estimate_sigma(g), 1)
        print(f"; skimage estimate_sigma {t * 1000:.0f} ms ({estimate_sigma(g):.4f})")
    else:
        print("; skimage estimate_sigma needs PyWavelets (not installed)")
    print("\nMedians; the noise stages in ms (estimate, level, denoised gray map, gate, and")
    print("strength, which the gate and strength ramp join).\n")
    print("| photo | denoise | render s | " + " | ".join(NOISE_STAGES) + " |")
    print("|---|---|---|" + "---|" * len(NOISE_STAGES))
    added = {}
    for label, image in (("sigma 0.05", noisy), ("clean", clean)):
        runs: dict[str, list] = {"off": [], "auto": []}
        for _ in range(repeat):
            for mode in runs:
                runs[mode].append(stage_times(image, Params(denoise=mode)))
        stages = {}
        for mode, results in runs.items():
            total = statistics.median(r[0] for r in results)
            stages[mode] = {s: statistics.median(r[1][s] for r in results) for s in NOISE_STAGES}
            cells = " | ".join(f"{stages[mode][s] * 1000:.0f}" for s in NOISE_STAGES)
            print(f"| {label} | {mode} | {total:.2f} | {cells} |")
        added[label] = sum(stages["auto"].values()) - sum(stages["off"].values())
    print()
    for label, seconds in added.items():
        print(f"Auto adds {seconds * 1000:+.0f} ms to the noise stages of the {label} photo.")
    return g


# ---------------------------------------------------------------------------
# the README picture


def picture(path: Path, name: str = "coffee", sigma: float = 0.1, box=(0, 330, 90, 510)) -> None:
    """Noisy photo | drawing, denoise off | drawing, auto; below: D clean | D off | D auto;
    at 100 %, cropped to ``box`` (y0, y1, x0, x1)."""
    y0, y1, x0, x1 = box
    clean = np.ascontiguousarray(photo(name)[y0:y1, x0:x1])
    noisy = add_noise(clean, sigma)
    top, bottom = [noisy], [1 - strength(clean)]
    for mode in ("off", "auto"):
        params = Params(denoise=mode)
        sources = engine.sources_from(noisy, params.texture)
        layers = engine.render(sources, params, ("drawing", "outline_strength"))
        top.append(layers["drawing"])
        bottom.append(1 - layers["outline_strength"])
    gap = np.ones((clean.shape[0], 8, 3), np.float32)

    def row(tiles):
        tiles = [t if t.ndim == 3 else np.repeat(t[..., None], 3, axis=2) for t in tiles]
        return np.concatenate([tiles[0], gap, tiles[1], gap, tiles[2]], axis=1)

    grid = np.concatenate([row(top), np.ones((8, row(top).shape[1], 3)), row(bottom)])
    u8 = (np.clip(grid, 0, 1) * 255 + 0.5).astype(np.uint8)
    path.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(path), cv2.cvtColor(u8, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_PNG_COMPRESSION, 9])
    print(f"\nwrote {path}")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--quick", action="store_true", help="skip the 12 MP measurements")
    ap.add_argument("--picture", type=Path, help="write the before/after picture here")
    args = ap.parse_args()
    print_figures()
    print_estimators()
    big_gray = None if args.quick else print_costs(args.repeat)
    print_denoisers(big_gray, args.repeat)
    if args.picture is not None:
        picture(args.picture)


if __name__ == "__main__":
    main()
