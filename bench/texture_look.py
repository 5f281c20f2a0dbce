"""How the pencil textures look, in numbers: contrast, scale, direction, structure.

    python bench/texture_look.py [--textures hatching grain] [--photos astronaut coffee]

For each bundled texture (default parameters otherwise):

* flat-target local std: a flat grey photo whose mapped tone T_L* is 0.45 / 0.60 /
  0.75, rendered at 0.25 MP; the drawing's local standard deviation (9 x 9 px
  windows, averaged) against a scanned graphite texture's 0.046 / 0.038 / 0.026;
* scale: the same at 4 MP, shrunk to 0.25 MP, over the 0.25 MP render (1 = the
  texture is a fixed fraction of the picture);
* block tone: the largest |16 px block mean of T_L - T_L*| on the flat targets;
* direction: on the photographs, the largest share of the texture's gradient
  energy in one 45-degree band of directions (25 % if even), mean and worst;
* smooth areas: on the photos' smooth mid/dark pixels, the drawing's local std over
  the photo's (how much contrast the texture adds where the photo has none).

And for scikit-image's photographs, with the default texture and without: the
structure correlation (Sobel-magnitude correlation of photo and drawing luma,
1 = every edge kept in proportion); the grain, the std of HSL lightness around
its 16 px block means, of what the texture adds (textured minus untextured
drawing: the texture seen at 100 %), of the drawing and of the untextured one
(the last two are mostly the photo's own detail); the 16 px block error of T_L against
T_L*; and the smooth-area ratio.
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
from pencilstudio.core import tone  # noqa: E402
from pencilstudio.core.color import lightness  # noqa: E402
from pencilstudio.core.params import Params  # noqa: E402
from pencilstudio.core.pipeline import Pipeline  # noqa: E402
from pencilstudio.io.textures import bundled_textures  # noqa: E402

TONES = (0.45, 0.60, 0.75)
GRAPHITE = (0.046, 0.038, 0.026)  # a scanned graphite texture at its scan scale
SMALL = (408, 612)  # 0.25 MP, 3:2
LARGE = (1633, 2449)  # 4 MP
PHOTOS = (
    "astronaut",
    "camera",
    "chelsea",
    "coffee",
    "rocket",
    "hubble_deep_field",
    "stereo_motorcycle",
    "retina",
    "coins",
)


# ----------------------------------------------------------------------------- measures


def local_std(image: np.ndarray, window: int = 9) -> np.ndarray:
    """Standard deviation of ``image`` in ``window`` x ``window`` boxes, per pixel."""
    x = image.astype(np.float64)
    mean = cv2.blur(x, (window, window), borderType=cv2.BORDER_REFLECT)
    square = cv2.blur(x * x, (window, window), borderType=cv2.BORDER_REFLECT)
    return np.sqrt(np.maximum(square - mean * mean, 0.0))


def block_means(image: np.ndarray, n: int = 16) -> np.ndarray:
    h, w = (image.shape[0] // n) * n, (image.shape[1] // n) * n
    return image[:h, :w].reshape(h // n, n, w // n, n).mean(axis=(1, 3), dtype=np.float64)


def grain(image: np.ndarray, n: int = 16) -> float:
    """Std of ``image`` around its ``n`` px block means."""
    h, w = (image.shape[0] // n) * n, (image.shape[1] // n) * n
    blocks = image[:h, :w].reshape(h // n, n, w // n, n).astype(np.float64)
    return float(np.sqrt(np.mean((blocks - blocks.mean(axis=(1, 3), keepdims=True)) ** 2)))


def luma(rgb: np.ndarray) -> np.ndarray:
    return cv2.cvtColor(np.ascontiguousarray(rgb, np.float32), cv2.COLOR_RGB2GRAY)


def sobel_magnitude(grey: np.ndarray) -> np.ndarray:
    gx = cv2.Sobel(grey, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(grey, cv2.CV_32F, 0, 1, ksize=3)
    return np.sqrt(gx * gx + gy * gy)


def structure_correlation(photo: np.ndarray, drawing: np.ndarray) -> float:
    """Pearson correlation of the Sobel magnitudes of the two lumas."""
    a = sobel_magnitude(luma(photo)).ravel().astype(np.float64)
    b = sobel_magnitude(luma(drawing)).ravel().astype(np.float64)
    return float(np.corrcoef(a, b)[0, 1])


def band_share(texture_part: np.ndarray, band: int = 45) -> float:
    """Largest share of the gradient energy of ``texture_part`` whose gradient
    direction lies in one ``band``-degree window (directions modulo 180)."""
    gx = cv2.Sobel(texture_part, cv2.CV_64F, 1, 0, ksize=3)
    gy = cv2.Sobel(texture_part, cv2.CV_64F, 0, 1, ksize=3)
    energy = gx * gx + gy * gy
    angle = np.degrees(np.arctan2(gy, gx)) % 180.0
    hist = np.bincount(angle.astype(int).ravel() % 180, weights=energy.ravel(), minlength=180)
    window = np.convolve(np.concatenate([hist, hist[: band - 1]]), np.ones(band), "valid")
    return float(window.max() / max(hist.sum(), 1e-30))


def smooth_contrast(photo: np.ndarray, drawing: np.ndarray, mapped: np.ndarray) -> float | None:
    """Drawing local std over photo local std on the photo's smooth mid/dark pixels:
    in 9 x 9 windows the photo's std is under 0.01 (also over 33 x 33, so the area
    is large) and T_L* under 0.8. None when the photo has no such area (under 2 %)."""
    grey = luma(photo)
    smooth = (local_std(grey) < 0.01) & (local_std(grey, 33) < 0.01) & (mapped < 0.8)
    if smooth.mean() < 0.02:
        return None
    ours = local_std(luma(drawing))[smooth].mean()
    theirs = max(local_std(grey)[smooth].mean(), 1e-4)
    return float(ours / theirs)


# ----------------------------------------------------------------------------- renders


def stages(image: np.ndarray, params: Params, names=("drawing",), tile=None) -> dict:
    """The drawing and any stage's output, from one cached pipeline run (``tile``:
    a texture array instead of ``params.texture``)."""
    pipe = Pipeline(cache_bytes=4 << 30)
    sources = engine.sources_from(image, params.texture if tile is None else tile)
    out = dict(pipe.run(sources, params, ("drawing",)))
    keys = pipe.stage_keys(sources, params)
    for name in names:
        if name not in out:
            out[name] = pipe.cached(keys[name])
    return out


def flat_photo(mapped: float, shape: tuple[int, int], kappa: float) -> np.ndarray:
    """A grey photo whose mapped lightness f(I_L) (Eq. 2) is ``mapped``."""
    a, b = tone.curve_coefficients(kappa)
    grid = np.linspace(0.0, 1.0, 20001)
    level = float(np.interp(mapped, tone.lightness_curve(grid, a, b), grid))
    return np.full((*shape, 3), level, np.float32)


def flat_std(params: Params, shape, mapped: float, shrink_to=None, tile=None):
    """(local std of the drawing's luma, largest 16 px block error |T_L - T_L*|)."""
    image = flat_photo(mapped, shape, params.kappa)
    out = stages(image, params, ("lightness", "texture"), tile)
    grey = luma(out["drawing"])
    block = np.abs(block_means(out["texture"]) - block_means(out["lightness"])).max()
    if shrink_to is not None:
        grey = cv2.resize(grey, shrink_to[::-1], interpolation=cv2.INTER_AREA)
    return float(local_std(grey).mean()), float(block)


def photograph(name: str) -> np.ndarray:
    from skimage import data

    from pencilstudio.api import as_image

    picture = getattr(data, name)()
    return as_image(picture[0] if isinstance(picture, tuple) else picture)


# ----------------------------------------------------------------------------- report


def texture_rows(names, photos, params: Params) -> None:
    print(
        "| texture | flat local std 0.45 / 0.60 / 0.75 (graphite 0.046 / 0.038 / 0.026) "
        "| worst off | 4 MP shrunk / 0.25 MP | block err max | 45° band share mean / max "
        "| smooth std ratio mean / max |"
    )
    print("|---|---|---|---|---|---|---|")
    images = {name: photograph(name) for name in photos}
    for texture in names:
        p = params.replace(texture=texture)
        small = [flat_std(p, SMALL, t) for t in TONES]
        large = [flat_std(p, LARGE, t, shrink_to=SMALL)[0] for t in TONES]
        stds = [s for s, _ in small]
        off = max(abs(s / g - 1) for s, g in zip(stds, GRAPHITE, strict=True))
        ratio = [big / s for big, s in zip(large, stds, strict=True)]
        bands, smooth = [], []
        for image in images.values():
            out = stages(image, p, ("lightness", "texture"))
            bands.append(band_share(np.asarray(out["texture"]) - out["lightness"]))
            s = smooth_contrast(image, out["drawing"], out["lightness"])
            if s is not None:
                smooth.append(s)
        cells = " / ".join(f"{s:.3f}" for s in stds)
        block = max(b for _, b in small)
        print(
            f"| {texture} | {cells} | {off * 100:.0f} % "
            f"| {min(ratio):.2f}-{max(ratio):.2f} | {block:.3f} "
            f"| {statistics.mean(bands) * 100:.0f} % / {max(bands) * 100:.0f} % "
            f"| {statistics.mean(smooth):.1f} / {max(smooth):.1f} |"
        )


def _ratio(value: float | None) -> str:
    return "-" if value is None else f"{value:.1f}"


def photo_rows(photos, params: Params) -> None:
    print(f"\n## The photographs, texture {params.texture!r} (and 'none')\n")
    print(
        "| photo | size | structure corr | (none) | texture grain | drawing grain | (none) "
        "| block err mean / max | smooth std ratio | (none) | s |"
    )
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    correlations = []
    for name in photos:
        image = photograph(name)
        start = time.perf_counter()
        out = stages(image, params, ("lightness", "texture"))
        seconds = time.perf_counter() - start
        bare = stages(image, params.replace(texture="none"))["drawing"]
        corr = structure_correlation(image, out["drawing"])
        correlations.append(corr)
        drawn = lightness(np.ascontiguousarray(out["drawing"]))
        plain = lightness(np.ascontiguousarray(bare))
        smooth = smooth_contrast(image, out["drawing"], out["lightness"])
        smooth0 = smooth_contrast(image, bare, out["lightness"])
        blocks = np.abs(block_means(np.asarray(out["texture"])) - block_means(out["lightness"]))
        h, w = image.shape[:2]
        print(
            f"| {name} | {w}x{h} | {corr:.3f} | {structure_correlation(image, bare):.3f} "
            f"| {grain(drawn - plain):.4f} | {grain(drawn):.4f} | {grain(plain):.4f} "
            f"| {blocks.mean():.4f} / {blocks.max():.3f} "
            f"| {_ratio(smooth)} | {_ratio(smooth0)} | {seconds:.2f} |"
        )
    print(
        f"\nstructure correlation: mean {statistics.mean(correlations):.3f}, "
        f"worst {min(correlations):.3f} (targets: mean >= 0.80, none below 0.65)"
    )


def calibrate(kinds) -> None:
    """Print the darkness (the generator's AMOUNT) that gives each generated kind the
    graphite's local std at T_L* = 0.60 (bisection; the others follow)."""
    import importlib.util

    path = ROOT / "resources" / "textures" / "generate.py"
    spec = importlib.util.spec_from_file_location("generate_textures", path)
    generator = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(generator)
    amount = generator.AMOUNT
    found = {}
    for kind in kinds:
        lo, hi = 0.02, 0.95
        for _ in range(16):
            amount[kind] = 0.5 * (lo + hi)
            tile = generator.generate_texture(kind)
            std, _ = flat_std(Params(), SMALL, TONES[1], tile=tile)
            lo, hi = (amount[kind], hi) if std < GRAPHITE[1] else (lo, amount[kind])
        found[kind] = round(0.5 * (lo + hi), 4)
        print(f"{kind}: {found[kind]}", flush=True)
    print("AMOUNT = {" + ", ".join(f'"{k}": {v}' for k, v in found.items()) + "}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--textures", nargs="+", default=list(bundled_textures()))
    parser.add_argument("--photos", nargs="+", default=list(PHOTOS))
    parser.add_argument("--calibrate", action="store_true", help="print the generator's AMOUNT")
    args = parser.parse_args()
    if args.calibrate:
        from pencilstudio.core.texture import TEXTURE_KINDS

        calibrate(TEXTURE_KINDS)
        return
    params = Params()
    print(f"## Bundled textures (defaults otherwise: {params})\n")
    texture_rows(args.textures, args.photos, params)
    photo_rows(args.photos, params)


if __name__ == "__main__":
    main()
