"""The generator of the bundled pencil textures; ``python resources/textures/generate.py``
regenerates them.

Writes ``<kind>.png`` (8-bit grey, 512 x 512, seed 0, uncompressed: OpenCV reads
one with half the instructions of a deflated one, 2 ms not 3.4 ms of a fresh
process, for 263 KB not 133 KB) beside this script for every kind in
``pencilstudio.core.texture.TEXTURE_KINDS``. The generator is
deterministic, so running this again reproduces the files byte for byte; the
tests check that the shipped PNGs equal :func:`generate_texture` rounded to 8 bits.

The textures are drawn on a torus (seamless), in four characters, each
calibrated to the local contrast of scanned graphite (:data:`AMOUNT`,
``bench/texture_look.py --calibrate``). The program itself only reads the PNGs.
"""

from __future__ import annotations

import os
import sys
import tempfile
from pathlib import Path

import numpy as np
from PIL import Image

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parents[1]))  # run from a source checkout

from pencilstudio.core.texture import (  # noqa: E402
    PAPER,
    TEXTURE_FLOOR,
    TEXTURE_KINDS,
    periodic_blur,
    periodic_noise,
)

SIZE = 512
SEED = 0


def _splat(size: int, x: np.ndarray, y: np.ndarray, weight: np.ndarray) -> np.ndarray:
    """Bilinear splat of weighted points on the torus (indices modulo ``size``)."""
    x0, y0 = np.floor(x), np.floor(y)
    fx, fy = x - x0, y - y0
    x0 = x0.astype(np.int64) % size
    y0 = y0.astype(np.int64) % size
    x1, y1 = (x0 + 1) % size, (y0 + 1) % size
    density = np.zeros(size * size)
    for yy, xx, w in (
        (y0, x0, (1 - fx) * (1 - fy)),
        (y0, x1, fx * (1 - fy)),
        (y1, x0, (1 - fx) * fy),
        (y1, x1, fx * fy),
    ):
        density += np.bincount(yy * size + xx, weights=weight * w, minlength=size * size)
    return density.reshape(size, size)


def _hatch(
    rng: np.random.Generator,
    size: int,
    *,
    spacing: float,
    band: float,
    bundle: int,
    width: float,
    pressure: tuple[float, float] = (0.55, 1.0),
    jitter: float = 0.02,
    lateral: float = 0.25,
    cloud: float = 0.15,
) -> np.ndarray:
    """Pencil density of parallel strokes rising to the right ("/"), on the torus.

    The strokes lie on tracks ``spacing`` px apart (45-degree lines close on a
    square torus, so the tracks tile exactly), drawn ``bundle`` tracks at a time
    as a hand hatches: a bundle's strokes start and stop together, in bands of
    about ``band`` px along the track, with one pressure and tilt per band. Each
    stroke has its own length, pressure and sideways offset (``lateral`` of the
    spacing), and a profile that presses in quickly and lifts off slowly. The
    strokes are splatted every 0.35 px and blurred to lines of deviation
    ``width``; a slow cloud (``cloud``) varies the pressure over the tile. The
    density is about the pressure along a line's centre.
    """
    root2 = np.sqrt(2.0)
    groups = max(1, round(size / (root2 * spacing) / bundle))
    gap = size / root2 / (groups * bundle)  # exact: the tracks wrap onto themselves
    period = size * root2  # length of a 45-degree line around the torus
    n = max(1, round(period / band))  # bands per bundle
    edges = np.sort(rng.uniform(0.0, period, (groups, n)), axis=1)
    lengths = np.diff(np.concatenate([edges, edges[:, :1] + period], axis=1), axis=1)
    shape = (groups, bundle, n)
    press = rng.uniform(*pressure, (groups, 1, n)) * rng.uniform(0.8, 1.0, shape)
    tilt = np.broadcast_to(rng.normal(0.0, jitter, (groups, 1, n)), shape)
    start = edges[:, None, :] + rng.normal(0.0, 0.1 * band, shape)
    length = lengths[:, None, :] * rng.uniform(0.85, 1.1, shape)
    track = np.arange(groups)[:, None, None] * bundle + np.arange(bundle)[None, :, None] + 0.5
    # each band of a bundle is laid down afresh: its strokes do not continue the
    # previous band's lines, as the hand lands a little to the side each time
    shift = rng.uniform(-0.5, 0.5, (groups, 1, n)) * gap
    across = track * gap + shift + rng.normal(0.0, lateral * gap, shape)
    start, length, press, tilt, across = (a.ravel() for a in (start, length, press, tilt, across))

    step = 0.35
    samples = np.maximum(2, (length / step).astype(np.int64))
    owner = np.repeat(np.arange(length.size), samples)
    first = np.cumsum(samples) - samples
    t = (np.arange(owner.size) - first[owner]) / samples[owner]  # in [0, 1)
    along = start[owner] + t * length[owner]
    side = across[owner] + tilt[owner] * (t - 0.5) * length[owner]
    profile = np.clip(t / 0.1, 0.0, 1.0) * np.clip((1.0 - t) / 0.25, 0.0, 1.0) ** 0.7
    # along (1, -1) / sqrt 2 in image axes (y down) is "/"; across is (1, 1) / sqrt 2
    x = (along + side) / root2
    y = (side - along) / root2
    density = _splat(size, x, y, press[owner] * profile * step)
    density = periodic_blur(density, width) * (np.sqrt(2.0 * np.pi) * width)
    if cloud:
        density *= 1.0 + cloud * periodic_noise(rng, size, size / 16.0)
    return density


def _paper(
    rng: np.random.Generator, size: int, fine: float, coarse: float, mix: float, contrast: float
) -> np.ndarray:
    """The relief of the paper's tooth in (0, 1): fine grains over a coarser cloud."""
    z = periodic_noise(rng, size, fine) + mix * periodic_noise(rng, size, coarse)
    return 1.0 / (1.0 + np.exp(-contrast * z / np.sqrt(1.0 + mix * mix)))


def _caught(pressure: np.ndarray, height: np.ndarray, hardness: float) -> np.ndarray:
    """Coverage of a waxy or soft lead: it catches where its pressure exceeds the
    depth of the paper (1 - height), the peaks first."""
    return 1.0 / (1.0 + np.exp(-hardness * (pressure - (1.0 - height))))


#: Darkness of each bundled texture's graphite or wax, calibrated so that a flat
#: tone gets the local contrast of scanned graphite (bench/texture_look.py).
AMOUNT = {"hatching": 0.2146, "crosshatch": 0.236, "grain": 0.2669, "tooth": 0.169}


def generate_texture(kind: str, size: int = 512, seed: int = 0) -> np.ndarray:
    """A seamless pencil texture: graphite or coloured pencil on paper, on a torus.

    Parameters
    ----------
    kind : {"hatching", "crosshatch", "grain", "tooth"}
        ``"hatching"``: fine parallel strokes drawn in bundles, rising to the right;
        ``"crosshatch"``: a second, lighter layer across the first; ``"grain"``:
        soft shading with the side of the lead, where the paper's tooth shows;
        ``"tooth"``: broader coloured-pencil strokes on rough paper, the wax
        catching on the peaks of the tooth.
    size : int
        Side of the square texture in pixels (at least 16). The textures are drawn
        for a grid of REFERENCE px: their strokes are fractions of that.
    seed : int
        Seed of the random strokes; the same arguments give the same texture.

    Returns
    -------
    (size, size) ndarray of float32
        Values in [TEXTURE_FLOOR, PAPER]; periodic in both directions, so tiling
        shows no seam. Each kind's darkness (:data:`AMOUNT`) is calibrated so that
        a flat tone T_L* of 0.45 / 0.60 / 0.75 has the local deviation of scanned
        graphite, 0.046 / 0.038 / 0.026 (9 x 9 px windows, at 0.25 MP).

    Examples
    --------
    >>> h = generate_texture("hatching", 64)
    >>> h.shape, h.dtype, bool(h.min() > 0)
    ((64, 64), dtype('float32'), True)
    """
    if kind not in TEXTURE_KINDS:
        raise ValueError(f"unknown texture kind {kind!r}; expected one of {TEXTURE_KINDS}")
    if int(size) != size or size < 16:
        raise ValueError(f"texture size must be a whole number >= 16, not {size!r}")
    size = int(size)
    rng = np.random.default_rng([int(seed), TEXTURE_KINDS.index(kind)])
    if kind == "hatching":
        height = _paper(rng, size, 0.8, 4.0, 0.45, 1.6)
        density = _hatch(rng, size, spacing=5.0, band=70.0, bundle=5, width=0.95, jitter=0.06)
        dark = 1.0 - np.exp(-1.2 * density * (0.3 + 0.7 * height))  # graphite
    elif kind == "crosshatch":
        height = _paper(rng, size, 0.8, 4.0, 0.45, 1.6)
        density = _hatch(rng, size, spacing=5.6, band=60.0, bundle=4, width=0.95, jitter=0.05)
        across = _hatch(
            rng, size, spacing=6.2, band=55.0, bundle=4, width=0.9, pressure=(0.4, 0.8), jitter=0.05
        )
        density += np.fliplr(across)  # a lighter layer across the first
        dark = 1.0 - np.exp(-density * (0.3 + 0.7 * height))
    elif kind == "grain":
        height = _paper(rng, size, 1.0, 3.0, 0.5, 2.4)
        density = _hatch(
            rng,
            size,
            spacing=7.0,
            band=110.0,
            bundle=3,
            width=3.0,
            jitter=0.04,
            lateral=0.4,
            cloud=0.25,
        )
        dark = _caught(0.55 + 0.5 * (density - density.mean()), height, 4.0)
    else:  # tooth
        height = _paper(rng, size, 1.1, 5.0, 0.5, 2.2)
        density = _hatch(
            rng, size, spacing=5.6, band=45.0, bundle=4, width=1.5, jitter=0.06, lateral=0.4
        )
        dark = _caught(0.9 * density, height, 5.0)
    paper = PAPER * (1.0 - 0.04 * (1.0 - height))
    texture = paper * (1.0 - AMOUNT[kind] * dark)
    return np.clip(texture, TEXTURE_FLOOR, PAPER).astype(np.float32)


def write(kind: str, folder: Path = HERE) -> Path:
    """Generate one texture and write it atomically as ``folder/<kind>.png``."""
    pixels = np.round(generate_texture(kind, SIZE, SEED) * 255.0).astype(np.uint8)
    target = folder / f"{kind}.png"
    fd, temporary = tempfile.mkstemp(prefix=f".{kind}.", suffix=".png", dir=folder)
    try:
        with os.fdopen(fd, "wb") as handle:
            Image.fromarray(pixels).save(handle, format="PNG", compress_level=0)
        os.chmod(temporary, 0o644)
        os.replace(temporary, target)
    except BaseException:
        os.unlink(temporary)
        raise
    return target


def main() -> None:
    for kind in TEXTURE_KINDS:
        print(write(kind))


if __name__ == "__main__":
    main()
