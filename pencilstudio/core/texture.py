"""Pencil textures and the textured lightness of Lu et al. (Section 3.2.4).

Wang et al. texture the mapped lightness ``T_L*`` "using the method by Lu et al."
(Lu, Xu and Jia, "Combining sketch and tone for pencil drawing production",
NPAR 2012, pencil texture rendering): for a pencil texture ``H`` laid over the
image and the target tone ``J = T_L*``, find the exponent map

    beta* = argmin_beta ||beta ln H - ln J||^2 + lambda ||grad beta||^2

and render ``T_L = H ^ beta*``. A pixel of H drawn ``beta`` times over darkens as
``H^beta``; the smoothness term keeps beta from simply undoing the texture, so the
strokes of H show through at the tone of J.

What this module adds to the method is how H is made and laid over the picture:

- the textures are generated here on a torus (seamless), in four characters, each
  calibrated to the local contrast of scanned graphite (:func:`generate_texture`);
- they are laid over a *texture grid* whose long side is REFERENCE px whatever the
  picture's size (:func:`texture_grid`), so strokes are a fixed fraction of the
  picture, in a preview as in a 12 MP render; lambda is defined at that scale;
- the tile is turned along the photo's stroke field, in sixteen directions blended
  without losing contrast (:func:`pencil_canvas`);
- the solve runs on the grid, and its exponent is carried to the picture's own
  resolution and scaled by the texture strength (:func:`textured_lightness`).
"""

from __future__ import annotations

import functools
import hashlib
import itertools
import os
import threading
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, NamedTuple

import cv2
import numpy as np

from pencilstudio.core.threads import budget as thread_budget

if TYPE_CHECKING:
    from pencilstudio.core.orientation import StrokeField

TEXTURE_KINDS = ("hatching", "crosshatch", "grain", "tooth")
#: Generation of the bundled textures and of how they are laid over a picture;
#: projects record it, so one made with older textures can say it looks new.
#: 1: fixed-pixel tiles at one angle; 2: calibrated, picture-relative, following;
#: 3: strokes in patches, following only nearby structure; the tooth at 100 %.
TEXTURES = 3

#: Tone of the bare paper in the generated textures. Below white on purpose: a
#: texture value of 1 has ln H = 0, which no exponent can darken, so white paper
#: would lighten dark tones and slow the solve down (see textured_lightness).
PAPER = 0.9

#: Lower clamp of the target lightness J, so that ln J stays finite.
TARGET_FLOOR = 1.0 / 1024.0
#: Lower clamp of a texture value, so that ln H stays finite (as the loader does).
TEXTURE_FLOOR = 1.0 / 255.0
#: Default relative residual of the conjugate gradients (see solve_exponent).
RTOL = 3e-3
MAX_ITER = 200
#: How much of the texture contrast large smooth mid and dark areas lose (see
#: textured_lightness).
CALM_CUT = 0.75
#: Weight that keeps the exponent steady where ln J -> 0 (see textured_lightness).
STEADY = 0.001
#: The paper's tooth at the picture's own pixels, where a texel spans several of them
#: (see textured_lightness): its strength, the deviation of its grains in px, and the
#: picture pixels per texel from which it starts and at which it is full.
TOOTH = 0.8
TOOTH_GRAIN = 0.8
TOOTH_FROM, TOOTH_FULL = 1.5, 3.0
#: Rows of the strips T_L = J^m is computed in at full size (the tooth tile's side),
#: and the pictures computed in one pass instead (a preview: fewer calls, fewer
#: waits for the GIL).
STRIP = 256
ONE_PASS = 1 << 21


# --------------------------------------------------------------------------- textures


def _frequencies(size: int) -> tuple[np.ndarray, np.ndarray]:
    f = np.fft.fftfreq(size)
    return np.meshgrid(f, f, indexing="ij")


def _periodic_noise(
    rng: np.random.Generator, size: int, sigma: float, *, stretch: float = 1.0, angle: float = 0.0
) -> np.ndarray:
    """Gaussian-filtered white noise on the torus, zero mean, unit deviation.

    ``sigma`` is the filter's deviation in pixels; ``stretch`` > 1 elongates the
    grains along ``angle`` (radians, image x axis towards y).
    """
    fy, fx = _frequencies(size)
    u = np.cos(angle) * fx + np.sin(angle) * fy
    v = -np.sin(angle) * fx + np.cos(angle) * fy
    transfer = np.exp(-2.0 * (np.pi * sigma) ** 2 * ((u * stretch) ** 2 + (v / stretch) ** 2))
    noise = np.fft.ifft2(np.fft.fft2(rng.standard_normal((size, size))) * transfer).real
    noise -= noise.mean()
    return noise / noise.std()


def _periodic_blur(image: np.ndarray, sigma: float) -> np.ndarray:
    fy, fx = _frequencies(image.shape[0])
    transfer = np.exp(-2.0 * (np.pi * sigma) ** 2 * (fx**2 + fy**2))
    return np.fft.ifft2(np.fft.fft2(image) * transfer).real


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
    density = _periodic_blur(density, width) * (np.sqrt(2.0 * np.pi) * width)
    if cloud:
        density *= 1.0 + cloud * _periodic_noise(rng, size, size / 16.0)
    return density


def _paper(
    rng: np.random.Generator, size: int, fine: float, coarse: float, mix: float, contrast: float
) -> np.ndarray:
    """The relief of the paper's tooth in (0, 1): fine grains over a coarser cloud."""
    z = _periodic_noise(rng, size, fine) + mix * _periodic_noise(rng, size, coarse)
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


@functools.lru_cache(maxsize=1)
def _tooth_tile(size: int = STRIP) -> np.ndarray:
    """Grains of paper of TOOTH_GRAIN px, periodic, seeded: unit deviation, with no
    variation beyond a few px left (so they change no 16 px block's tone)."""
    grains = _periodic_noise(np.random.default_rng(20230601), size, TOOTH_GRAIN)
    grains -= _periodic_blur(grains, 4.0 * TOOTH_GRAIN)
    tile = (grains / grains.std()).astype(np.float32)
    tile.flags.writeable = False
    return tile


def _tooth(rows: range, width: int) -> np.ndarray:
    """The tooth tile over picture rows ``rows`` and columns ``0 .. width - 1``."""
    tile = _tooth_tile()
    band = tile[np.arange(rows.start, rows.stop) % tile.shape[0]]
    return np.tile(band, (1, -(-width // tile.shape[1])))[:, :width]


# --------------------------------------------------------------------------- the grid

#: Long side of the texture grid, px. A texture tile is laid over the picture at
#: its own scale on a grid this size, so its strokes are a fixed fraction of the
#: picture: a 512 px tile spans half the long side, at 0.25 MP as at 12 MP.
REFERENCE = 1024
#: Pictures whose long side is under REFERENCE * MIN_SCALE see the texture at
#: MIN_SCALE picture pixels per texel (their grid is larger than the picture):
#: strokes keep at least this fraction of their drawn width in pixels.
MIN_SCALE = 0.58


def texture_grid(shape: tuple[int, ...]) -> tuple[int, int]:
    """(gh, gw) of the texture grid of a picture of ``shape`` (h, w, ...).

    The picture's long side becomes :data:`REFERENCE`; pictures smaller than
    ``REFERENCE * MIN_SCALE`` get a grid ``1 / MIN_SCALE`` times their size.

    Examples
    --------
    >>> texture_grid((2829, 4243)), texture_grid((400, 600)), texture_grid((100, 50))
    ((683, 1024), (683, 1024), (200, 100))
    """
    h, w = int(shape[0]), int(shape[1])
    scale = max(max(h, w) / REFERENCE, MIN_SCALE)  # picture pixels per grid pixel
    return max(1, round(h / scale)), max(1, round(w / scale))


def resample(image: np.ndarray, shape: tuple[int, int], *, sharp: bool = False) -> np.ndarray:
    """``image`` at ``shape`` (h, w): area-averaged when shrinking; when growing,
    bilinear, or bicubic if ``sharp`` (grown and shrunk back, it blurs less)."""
    h, w = image.shape[:2]
    if (h, w) == tuple(shape):
        return image
    if shape[0] * shape[1] < h * w:
        interpolation = cv2.INTER_AREA
    else:
        interpolation = cv2.INTER_CUBIC if sharp else cv2.INTER_LINEAR
    return cv2.resize(image, (shape[1], shape[0]), interpolation=interpolation)


# --------------------------------------------------------------------------- the canvas


class Canvas(NamedTuple):
    """A texture laid over the texture grid, ready for the solve.

    log_h : (gh, gw) float32
        ln H, the tile rotated along the stroke field and blended.
    gamma : (gh, gw) float32 or None
        The tile's corrector laid over the grid the same way (see
        :func:`solve_exponent`); None solves with the Jacobi preconditioner alone.
    radius : float
        Deviation of the Gaussian of the coarse preconditioner, px.
    coupling : float
        Mean of gamma ln H over the tile: the mean exponent a flat tone gets.
    smoothness : float
        lambda of the solve.
    """

    log_h: np.ndarray
    gamma: np.ndarray | None
    radius: float
    coupling: float
    smoothness: float


class _Tile(NamedTuple):
    log_tile: np.ndarray
    corrector: _Corrector | None
    angle: float  # the tile's own stroke direction, degrees (y up)


#: Directions the texture is drawn in when strokes follow the photo (Lu et al. use
#: eight; at sixteen, 11.25 degrees apart, strokes that curve along a form show no
#: kinks at 100 %), and the fraction of the angle between two of them over which
#: their copies blend (regular lines blended over the whole step beat into moire).
DIRECTIONS = 16
BLEND = 0.5
_TILES: OrderedDict[tuple, _Tile] = OrderedDict()


def tile_angle(log_tile: np.ndarray) -> float:
    """The dominant stroke direction of a periodic tile, degrees in [0, 180).

    From the tile's mean structure tensor (wrapped differences); strokes run
    across the dominant gradient. 45 is a "/" stroke.
    """
    t = log_tile.astype(np.float64)
    gx = np.roll(t, -1, 1) - np.roll(t, 1, 1)
    gy = np.roll(t, -1, 0) - np.roll(t, 1, 0)
    jxx, jxy, jyy = np.mean(gx * gx), np.mean(gx * gy), np.mean(gy * gy)
    gradient = 0.5 * np.degrees(np.arctan2(2.0 * jxy, jxx - jyy))  # image axes, y down
    return float(np.mod(-gradient - 90.0, 180.0))


def _tile(texture: np.ndarray, smoothness: float) -> _Tile:
    """ln h, its corrector and its direction, cached per texture content and lambda."""
    key = (hashlib.blake2b(texture.tobytes(), digest_size=16).digest(), texture.shape, smoothness)
    with _LOCK:
        if key in _TILES:
            _TILES.move_to_end(key)
            return _TILES[key]
    log_tile = np.log(np.clip(texture, TEXTURE_FLOOR, 1.0, dtype=np.float32))
    tile = _Tile(log_tile, _corrector(log_tile, smoothness), tile_angle(log_tile))
    with _LOCK:
        _TILES[key] = tile
        while len(_TILES) > 8:
            _TILES.popitem(last=False)
    return tile


def _rotations(base: float, own: float, shape: tuple[int, int], tile: tuple[int, int]):
    """Per direction k (``base + k 180 / DIRECTIONS`` degrees), the map from grid
    to texel coordinates as ``(a, b, ox, oy)``: ``tx = a x - b y + ox``,
    ``ty = b x + a y + oy``. The tile (whose own strokes run at ``own``) turns
    about the grid's centre and shifts by a fraction of its size per direction,
    so that no two directions line up."""
    h, w = shape
    th, tw = tile
    cx, cy = w / 2.0, h / 2.0
    rows = []
    for k in range(DIRECTIONS):
        turn = np.radians(base + k * 180.0 / DIRECTIONS - own)
        a, b = np.cos(turn), np.sin(turn)
        sx, sy = (k * 0.382 * tw) % tw, (k * 0.618 * th) % th
        rows.append((a, b, cx - a * (cx + sx) + b * (cy + sy), cy - b * (cx + sx) - a * (cy + sy)))
    return np.array(rows, np.float32).T


def pencil_canvas(
    field: StrokeField, texture: np.ndarray | None, *, smoothness: float
) -> Canvas | None:
    r"""Lay a texture tile over the texture grid along the stroke field.

    Parameters
    ----------
    field : StrokeField
        From :func:`pencilstudio.core.orientation.stroke_field`; its grid is the
        canvas' grid.
    texture : (h, w) float32 ndarray or None
        The tile H in (0, 1], periodic; None gives None (no texture), and so does
        a white tile (ln H = 0: no exponent draws a tone with it).
    smoothness : float
        lambda of the solve (0.2 in Lu et al.), at the tile's own scale.

    Returns
    -------
    Canvas or None

    Notes
    -----
    The tile is drawn in the directions ``theta_k = base + k 180 / DIRECTIONS``,
    rotated from its own direction (:func:`tile_angle`) about the grid's centre,
    bicubic over the wrapped tile, and each direction shifted so that no two line
    up. A pixel whose stroke angle lies between theta_k and theta_k+1 blends the
    two copies with hat weights ``w_k + w_k+1 = 1``:

    .. math:: \ln H = \mu + (w_k (\ln H_k - \mu) + w_{k+1} (\ln H_{k+1} - \mu))
              / \sqrt{w_k^2 + w_{k+1}^2},

    mu the mean of ln h: averaging two independent copies would lose contrast;
    the normalisation keeps the tile's deviation where directions meet. The
    tile's corrector is laid over the grid the same way.
    """
    if texture is None:
        return None
    if texture.ndim != 2:
        raise ValueError(f"a texture is a 2-D array, not shape {texture.shape}")
    tile = _tile(texture, float(smoothness))
    if tile.corrector is None:  # blank paper
        return None
    shape = field.angle.shape
    lut = _rotations(field.base, tile.angle, shape, tile.log_tile.shape)
    offset = np.mod(field.angle - np.float32(field.base), 180.0) * np.float32(DIRECTIONS / 180)
    lower = np.minimum(offset.astype(np.int32), DIRECTIONS - 1)
    # the two copies meet only around the midpoint: regular lines at two angles
    # blended over the whole step would beat into moire
    upper_weight = offset - lower.astype(np.float32)
    upper_weight -= 0.5
    upper_weight *= np.float32(1.0 / BLEND)
    upper_weight += 0.5
    np.clip(upper_weight, 0.0, 1.0, out=upper_weight)
    x = np.arange(shape[1], dtype=np.float32)[None, :]
    y = np.arange(shape[0], dtype=np.float32)[:, None]
    tables = [np.resize(row, 256).astype(np.float32) for row in lut]  # for cv2.LUT

    th, tw = tile.log_tile.shape

    def maps(k: np.ndarray):
        """Texel coordinates of each grid pixel, within one period of the tile
        (OpenCV's bicubic remap wraps only nearby coordinates correctly)."""
        a, b, ox, oy = (cv2.LUT(k, table) for table in tables)
        return np.mod(a * x - b * y + ox, tw), np.mod(b * x + a * y + oy, th)

    mean = float(np.mean(tile.log_tile))
    corrector = tile.corrector
    # ln H bicubic (its strokes stay sharp); gamma, a preconditioner, bilinear
    layers = [
        (tile.log_tile, mean, cv2.INTER_CUBIC),
        (corrector.gamma, float(np.mean(corrector.gamma)), cv2.INTER_LINEAR),
    ]
    lower = lower.astype(np.uint8)
    sides = [(lower, np.float32(1.0) - upper_weight)]
    if upper_weight.any():
        sides.append(((lower + 1) % DIRECTIONS, upper_weight))
    out = [np.zeros(shape, np.float32) for _ in layers]
    norm = np.zeros(shape, np.float32)
    for k, weight in sides:
        mx, my = maps(k)
        for total, (layer, level, interpolation) in zip(out, layers, strict=True):
            laid = cv2.remap(layer, mx, my, interpolation, borderMode=cv2.BORDER_WRAP)
            laid -= np.float32(level)
            cv2.accumulateProduct(laid, weight, total)
        cv2.accumulateSquare(weight, norm)
    np.sqrt(norm, out=norm)
    for total, (_, level, _) in zip(out, layers, strict=True):
        total /= norm
        total += np.float32(level)
    log_h = np.minimum(out[0], 0.0, out=out[0])
    return Canvas(log_h, out[1], corrector.radius, corrector.coupling, float(smoothness))


# --------------------------------------------------------------------------- the solve

#: Side of the blocks solved independently (and in parallel); see solve_exponent.
BLOCK = 1024
_THREADS = max(1, min(8, os.cpu_count() or 1))
_POOL: ThreadPoolExecutor | None = None


def _pool() -> ThreadPoolExecutor:
    global _POOL
    with _LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(thread_budget(8), thread_name_prefix="pencilstudio-texture")
    return _POOL


def _dot(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.vdot(x, y))


class _Corrector(NamedTuple):
    gamma: np.ndarray  # (h, w) float32
    radius: float  # Gaussian deviation approximating the homogenised smoothing, px
    coupling: float  # mean of gamma ln h


_LOCK = threading.Lock()  # guards the caches and _POOL: renders may run on several threads


def _operator(d: np.ndarray, smoothness: float, *, periodic: bool = False):
    """``apply(v, out)``: out = (diag(d - 4 lambda) + lambda L) v, L the 5-point
    Laplacian, Neumann (replicated border) or periodic."""
    neighbours = np.array([[0, -1, 0], [-1, 0, -1], [0, -1, 0]], d.dtype) * smoothness

    def apply(v: np.ndarray, out: np.ndarray) -> None:
        if periodic:
            wrapped = cv2.copyMakeBorder(v, 1, 1, 1, 1, cv2.BORDER_WRAP)
            out[...] = cv2.filter2D(wrapped, -1, neighbours)[1:-1, 1:-1]
        else:
            cv2.filter2D(v, -1, neighbours, dst=out, borderType=cv2.BORDER_REPLICATE)
        cv2.accumulateProduct(d, v, out)

    return apply


def _conjugate_gradients(apply, precondition, x, r, stop, max_iter, z, p, q) -> int:
    """Preconditioned conjugate gradients for A x = b, in place.

    On entry ``r = b - A x``; stops when ``||r||^2 <= stop``. ``z``, ``p`` and ``q``
    are work arrays of x's shape; ``precondition(r, z)`` may use ``q`` as scratch.
    Returns the number of iterations.
    """
    precondition(r, z)
    rz = _dot(r, z)
    np.copyto(p, z)
    iterations = 0
    while iterations < max_iter and cv2.norm(r, cv2.NORM_L2SQR) > stop:
        apply(p, q)
        curvature = _dot(p, q)
        if not (curvature > 0.0 and rz > 0.0):
            break  # breakdown: converged to rounding
        alpha = rz / curvature
        cv2.addWeighted(x, 1.0, p, alpha, 0.0, dst=x)
        cv2.addWeighted(r, 1.0, q, -alpha, 0.0, dst=r)
        precondition(r, z)
        rz, rz_old = _dot(r, z), rz
        cv2.addWeighted(p, rz / rz_old, z, 1.0, 0.0, dst=p)
        iterations += 1
    return iterations


def _corrector(log_tile: np.ndarray, smoothness: float) -> _Corrector | None:
    """The tile's periodic corrector gamma and its homogenised smoothing.

    gamma solves ``(diag(a^2) + lambda L_periodic) gamma = a`` on the tile, with
    a = ln h: where the target is constant, beta = gamma ln J solves the system of
    the tiled texture exactly. Over scales longer than the tile's detail, beta /
    gamma follows ln J smoothed by the homogenised operator ``(I + ell^2 L)^-1``,
    with ``ell^2 = lambda <gamma_i gamma_j> / <gamma a>`` (means over neighbour
    pairs and pixels); ``radius`` is the deviation of the Gaussian that
    approximates that smoothing best (1.2 ell, measured). Solved to a relative
    residual of 1e-3 (it only steers the iterations, never the result: tighter
    saves no iteration of the main solve). None for a blank (white) tile.
    """
    a = log_tile
    d = a * a + np.float32(4.0 * smoothness)
    gamma = a / d
    r = np.empty_like(gamma)
    apply = _operator(d, smoothness, periodic=True)
    apply(gamma, r)
    cv2.subtract(a, r, dst=r)
    stop = 1e-6 * cv2.norm(a, cv2.NORM_L2SQR)
    work = [np.empty_like(gamma) for _ in range(3)]
    _conjugate_gradients(
        apply, lambda v, out: cv2.divide(v, d, dst=out), gamma, r, stop, 1000, *work
    )
    del apply, r, work  # (a large tile's work arrays, before its float64 copies)
    gamma64, a = gamma.astype(np.float64), a.astype(np.float64)
    coupling = float(np.mean(gamma64 * a))
    if coupling <= 1e-6:
        return None
    pairs = np.mean(gamma64 * (np.roll(gamma64, 1, 0) + np.roll(gamma64, 1, 1))) / 2.0
    radius = 1.2 * float(np.sqrt(smoothness * pairs / coupling))
    return _Corrector(gamma, radius, coupling)


def _solve(
    target: np.ndarray,
    log_h: np.ndarray,
    gamma: np.ndarray | None,
    canvas: Canvas,
    rtol: float,
    max_iter: int,
) -> tuple[np.ndarray, int]:
    """beta of Lu et al.'s system on one block (``log_h``, ``gamma``: the canvas
    there), and the iterations taken. Seven float32 arrays of the block's size;
    every update is in place."""
    lam = canvas.smoothness
    shape = target.shape
    b = np.clip(target, TARGET_FLOOR, 1.0, dtype=np.float32)
    cv2.log(b, dst=b)
    d = cv2.multiply(log_h, log_h)
    d += np.float32(4.0 * lam)
    inv_d = cv2.divide(1.0, d)
    x, z, p, q = (np.empty(shape, np.float32) for _ in range(4))
    jacobi = functools.partial(cv2.multiply, src2=inv_d)
    passes = []
    if gamma is not None:
        # G = B B, B a Gaussian of deviation radius / sqrt 2, as one pass of the
        # self-convolved kernel where the block allows. With a mirrored border a
        # symmetric kernel shorter than the block is diagonalised by the cosine
        # transform, with eigenvalues its spectrum, here |B^|^2 >= 0: G is
        # positive semi-definite, as conjugate gradients need.
        sigma = canvas.radius / np.sqrt(2.0)
        half = cv2.getGaussianKernel(2 * int(np.ceil(2.0 * sigma)) + 1, sigma, cv2.CV_64F)
        whole = np.convolve(half[:, 0], half[:, 0])[:, None]
        if whole.size < min(shape):
            passes = [whole.astype(np.float32)]
        elif half.size < min(shape):
            passes = [half.astype(np.float32)] * 2
    if passes:

        def smooth(v: np.ndarray, out: np.ndarray) -> None:
            for kernel in passes:
                cv2.sepFilter2D(v, -1, kernel, kernel, dst=out, borderType=cv2.BORDER_REFLECT)
                v = out

        def precondition(v: np.ndarray, out: np.ndarray) -> None:
            """out = D^-1 v + gamma G (gamma v) / <gamma ln h>; q is free here."""
            cv2.multiply(v, gamma, dst=q, scale=1.0 / canvas.coupling)
            smooth(q, q)
            cv2.multiply(v, inv_d, dst=out)
            cv2.accumulateProduct(gamma, q, out)

        smooth(b, x)
        cv2.multiply(x, gamma, dst=x)
    else:
        precondition = None
        cv2.multiply(b, 1.0 / min(float(np.mean(log_h)), -1e-3), dst=x)
    rhs = cv2.multiply(b, log_h, dst=b)
    apply = _operator(d, lam)
    apply(x, q)
    stop = rtol * rtol * cv2.norm(rhs, cv2.NORM_L2SQR)
    r = cv2.subtract(rhs, q, dst=rhs)
    iterations = 0
    if precondition is not None:
        iterations = _conjugate_gradients(apply, precondition, x, r, stop, max_iter, z, p, q)
    if iterations < max_iter and cv2.norm(r, cv2.NORM_L2SQR) > stop:
        # Jacobi alone, or Jacobi to finish should the coarse part ever lose
        # definiteness in rounding (CG then breaks down before converging).
        iterations += _conjugate_gradients(
            apply, lambda v, out: jacobi(v, dst=out), x, r, stop, max_iter - iterations, z, p, q
        )
    return x, iterations


def _blocks(rows: int, cols: int) -> list[tuple[int, int, int, int]]:
    """Near-square blocks of at most BLOCK px a side, enough to keep every core
    busy on grids over a quarter megapixel."""
    ny, nx = -(-rows // BLOCK), -(-cols // BLOCK)
    if ny * nx < _THREADS and rows * cols >= 1 << 18:
        if rows >= cols:
            ny = max(ny, _THREADS)
        else:
            nx = max(nx, _THREADS)
    ys = np.linspace(0, rows, ny + 1).astype(int)
    xs = np.linspace(0, cols, nx + 1).astype(int)
    return [
        (y0, y1, x0, x1) for y0, y1 in itertools.pairwise(ys) for x0, x1 in itertools.pairwise(xs)
    ]


def _halo(log_h: np.ndarray, smoothness: float) -> int:
    """Overlap of the blocks: far data fades as exp(-distance / ell), ell about
    sqrt(lambda / a^2) at the bright (small ln h) pixels, which reach furthest:
    measured, a halo of 7 ell leaves < 0.01 of an 8-bit level at the seams. Beyond
    BLOCK / 4, one block (a global solve) is cheaper than the overlap."""
    step = max(1, int(np.sqrt(log_h.size / 65536)))  # a sample is enough
    low = float(np.quantile(np.square(log_h[::step, ::step]), 0.2))
    reach = np.sqrt(smoothness / low) if low > 0 else np.inf
    return max(32, int(np.ceil(7.0 * reach))) if reach < BLOCK else BLOCK


def blank_paper(log_j: np.ndarray, log_h: float, smoothness: float) -> np.ndarray:
    r"""ln of Lu et al.'s rendering on blank paper, ``ln H^beta`` for a constant ``ln H``.

    With a constant texture a = ``log_h`` the system is the screened Poisson
    equation :math:`(a^2 + \lambda L)\,\beta = a \ln J`, which the cosine transform
    diagonalises exactly under Neumann boundaries (the eigenvalues of L are
    ``4 - 2 cos(pi i / h) - 2 cos(pi j / w)``): ``a beta`` is ln J filtered by
    ``1 / (1 + lambda / a^2 (...))``, the tone smoothed across edges as the
    textured solve smooths it.

    Parameters
    ----------
    log_j : (h, w) float32 ndarray
        ln J on the grid.
    log_h : float
        The constant ln H (negative).
    smoothness : float
        lambda.

    Returns
    -------
    (h, w) float32 ndarray
    """
    response = _screen(*log_j.shape, float(smoothness / (log_h * log_h)))
    spectrum = cv2.dct(np.ascontiguousarray(log_j, np.float32))
    spectrum /= response
    return cv2.idct(spectrum)


@functools.lru_cache(maxsize=4)
def _screen(h: int, w: int, gain: float) -> np.ndarray:
    """``1 + gain (eigenvalues of L)`` on an (h, w) grid, cosine-transform order."""
    ky = 2.0 - 2.0 * np.cos(np.pi * np.arange(h) / h)
    kx = 2.0 - 2.0 * np.cos(np.pi * np.arange(w) / w)
    response = (ky[:, None] + kx[None, :]).astype(np.float32) * np.float32(gain)
    response += 1.0
    response.flags.writeable = False
    return response


def solve_exponent(
    target: np.ndarray, canvas: Canvas, *, rtol: float = RTOL, max_iter: int = MAX_ITER
) -> tuple[np.ndarray, list[int]]:
    r"""Lu et al.'s exponent map beta for a target on the canvas' grid.

    Parameters
    ----------
    target : (gh, gw) float32 ndarray
        The lightness J in [0, 1] on the canvas' grid (clamped to [TARGET_FLOOR, 1]).
    canvas : Canvas
    rtol : float
        The conjugate gradients stop when ``||r||_2 <= rtol ||ln H ln J||_2``
        (per block).
    max_iter : int
        Cap on the iterations per block.

    Returns
    -------
    beta : (gh, gw) float32 ndarray
    iterations : list of int
        Per block.

    Notes
    -----
    Lu et al. find

    .. math:: \beta^* = \arg\min_\beta \|\beta \ln H - \ln J\|_2^2
              + \lambda \|\nabla \beta\|_2^2,

    whose normal equations are the sparse symmetric positive definite system

    .. math:: (\mathrm{diag}((\ln H)^2) + \lambda L)\,\beta = \ln H \cdot \ln J,

    with L the 5-point Laplacian under Neumann boundaries (a replicated border).
    It is solved matrix-free in float32 by preconditioned conjugate gradients
    (OpenCV kernels, in-place updates):

    - Corrector. On a periodic tile h, gamma solves ``(diag((ln h)^2) + lambda
      L) gamma = ln h``, so ``beta = gamma ln J`` is exact wherever J is flat. On
      scales beyond the strokes, beta / gamma is ln J smoothed by the homogenised
      operator ``(I + ell^2 L)^-1``, which G = B B approximates, B a Gaussian
      with a mirrored border (so G is symmetric positive semi-definite). The
      canvas carries the tile's gamma laid over the grid as ln H is.
    - Initial guess ``gamma G(ln J)``; preconditioner
      ``D^-1 + gamma G gamma / <gamma ln h>`` (D the diagonal): Jacobi for the
      stroke-scale detail plus the homogenised coarse correction. Five to eight
      iterations reach the default rtol on photographs at lambda = 0.2,
      against about thirty for Jacobi alone. At the default rtol the textured
      lightness stays within one 8-bit level of a solve to 1e-6 (99.9 % of the
      pixels within 0.4 of a level).
    - Blocks. The solution at a pixel depends on data d px away as
      ``exp(-d / ell)``, ell about ``sqrt(lambda / (ln h)^2)`` at the bright
      texels (3-4 px for the bundled textures at lambda = 0.2), so the grid is
      solved in blocks of BLOCK px overlapping by 7 ell (at least 32 px), in
      parallel and cache-resident; the seams differ from one global solve by
      less than 0.01 of an 8-bit level. Where the overlap would pass BLOCK / 4
      (large lambda, near-white textures) the grid is one block.
    """
    rows, cols = target.shape
    if canvas.log_h.shape != target.shape:
        raise ValueError(f"the target {target.shape} is not on the canvas {canvas.log_h.shape}")
    beta = np.empty((rows, cols), np.float32)
    halo = _halo(canvas.log_h, canvas.smoothness)

    def render(block: tuple[int, int, int, int]) -> int:
        y0, y1, x0, x1 = block
        wy0, wy1 = max(y0 - halo, 0), min(y1 + halo, rows)
        wx0, wx1 = max(x0 - halo, 0), min(x1 + halo, cols)
        window = np.s_[wy0:wy1, wx0:wx1]
        gamma = None if canvas.gamma is None else canvas.gamma[window]
        x, iterations = _solve(target[window], canvas.log_h[window], gamma, canvas, rtol, max_iter)
        beta[y0:y1, x0:x1] = x[y0 - wy0 : y1 - wy0, x0 - wx0 : x1 - wx0]
        return iterations

    blocks = [(0, rows, 0, cols)] if halo > BLOCK // 4 else _blocks(rows, cols)
    if len(blocks) == 1 or _THREADS == 1:
        return beta, [render(block) for block in blocks]
    return beta, list(_pool().map(render, blocks))


def textured_lightness(
    target: np.ndarray,
    canvas: Canvas | None,
    field: StrokeField,
    *,
    texture_strength: float = 1.0,
    rtol: float = RTOL,
    max_iter: int = MAX_ITER,
) -> np.ndarray:
    r"""Texture the lightness with a pencil texture, after Lu et al. (2012).

    Solves Lu et al.'s pencil-texture problem on the texture grid and returns the
    textured lightness T_L (Wang et al., Section 3.2.4 and Eq. 7, ``J = T_L*``).

    Parameters
    ----------
    target : (H, W) ndarray of float32
        The lightness J to reproduce, in [0, 1].
    canvas : Canvas or None
        The texture laid over the picture's texture grid (:func:`pencil_canvas`);
        None returns ``target`` itself.
    field : StrokeField
        The same grid's stroke field; its ``calm`` map softens the texture where
        the photo is smooth and the tone mid or dark.
    texture_strength : float
        0 returns ``target``, 1 the texture as drawn (the bundled textures are
        calibrated to scanned graphite), 2 twice its contrast.
    rtol, max_iter
        Of the solve (:func:`solve_exponent`).

    Returns
    -------
    (H, W) ndarray of float32
        The textured lightness, in [0, 1].

    Notes
    -----
    On the grid, with ``J_g`` the target resampled to it and beta from
    :func:`solve_exponent`, Lu et al.'s ``T_L = H^beta`` is ``J_g^m`` with the
    exponent ``m = beta ln H / ln J_g`` (1 where the texture leaves the tone as
    it is). That exponent is normalised by the canvas' coupling (the mean m of a
    flat tone: so flat tones keep their level), its contrast scaled around 1,

    .. math:: m' = 1 + s\,(1 - c\,q\,d(J_g))\,(m / \langle\gamma \ln h\rangle - 1),

    s the strength, q the stroke field's calm map and ``d`` 1 for tones below 0.5,
    0 above 0.85 (CALM_CUT = c): large smooth mid and dark areas of the photo get
    less texture contrast than its calibrated look, light ones keep it), and
    resampled to the picture: ``T_L = J^m'``. Where the picture is its own grid
    and ``s = 1, q = 0`` this is Lu et al.'s ``H^beta`` up to the coupling.

    Where a texel spans several picture pixels (a large photo, seen at 100 %), the
    graphite also catches on the paper's tooth at the picture's own scale: the
    darkening part of the exponent is grained, ``m'' = m' + d n - d^2 ln J / 2``,
    ``d = t max(m' - 1, 0)``, n seeded zero-mean unit grains of TOOTH_GRAIN px and
    t rising from 0 at TOOTH_FROM picture pixels per texel to TOOTH at TOOTH_FULL
    (the last term keeps the mean: E[J^m''] = J^m' for Gaussian n). The grains
    average out at the texture's scale, so the drawing at Fit and the preview keep
    their tone.

    Examples
    --------
    >>> from pencilstudio.core.orientation import stroke_field
    >>> J = np.full((64, 64), 0.5, np.float32)
    >>> field = stroke_field(J, texture_direction="fixed", texture_angle=45.0)
    >>> canvas = pencil_canvas(field, generate_texture("grain", 32), smoothness=0.2)
    >>> T = textured_lightness(J, canvas, field)
    >>> T.shape, T.dtype
    ((64, 64), dtype('float32'))
    """
    if canvas is None or texture_strength == 0:
        return target
    if target.ndim != 2:
        raise ValueError(f"the target must be 2-D, not shape {target.shape}")
    if target.size == 0:
        return np.empty(target.shape, np.float32)
    grid = canvas.log_h.shape
    small = np.clip(resample(target, grid), TARGET_FLOOR, 1.0 - TARGET_FLOOR)
    beta, _ = solve_exponent(small, canvas, rtol=rtol, max_iter=max_iter)
    log_j = np.log(small)
    paper = blank_paper(log_j, min(float(np.mean(canvas.log_h)), -1e-3), canvas.smoothness)
    # The texture's part of Lu et al.'s rendering: ln H^beta (normalised by the
    # coupling, so that a flat tone keeps its level) less ln of the same solve
    # on blank paper, whose smoothing of the tone across edges it shares. As an
    # exponent of J, m = 1 + that / ln J, held at 1 where ln J -> 0.
    exponent = beta * canvas.log_h
    exponent *= np.float32(1.0 / canvas.coupling)
    exponent -= paper
    exponent *= log_j
    log_j *= log_j
    log_j += np.float32(STEADY)
    exponent /= log_j
    dark = np.clip((0.85 - small) / 0.35, 0.0, 1.0)
    exponent *= np.float32(texture_strength) * (1.0 - CALM_CUT * field.calm * dark)
    exponent += 1.0
    np.clip(exponent, 0.0, 4.0, out=exponent)
    exponent = resample(exponent, target.shape, sharp=True)  # the strokes' exponent
    out = np.empty(target.shape, np.float32)
    texel = target.shape[1] / grid[1]  # picture pixels per texel
    tooth = TOOTH * float(np.clip((texel - TOOTH_FROM) / (TOOTH_FULL - TOOTH_FROM), 0.0, 1.0))

    # the strips below start at multiples of the tile's side: they share one band
    band = _tooth(range(STRIP), target.shape[1]) if tooth else None

    def apply(rows: slice) -> None:
        """T_L = J^m, in place over a strip of rows (OpenCV releases the GIL).

        Against a number, numpy: OpenCV takes an array of one to four pixels
        in a column for a scalar itself (a 1 x 1 photo, the last rows of a strip)."""
        part = out[rows]
        np.maximum(target[rows], np.float32(TARGET_FLOOR), out=part)
        cv2.log(part, dst=part)
        m = exponent[rows]
        if tooth:  # m + d n - d^2 ln J / 2, d = t max(m - 1, 0): E[J^m''] = J^m
            start, stop, _ = rows.indices(target.shape[0])
            if start % STRIP == 0 and stop - start <= STRIP:
                grains = band[: stop - start]
            else:
                grains = _tooth(range(start, stop), m.shape[1])
            d = np.subtract(m, np.float32(1.0))
            np.maximum(d, np.float32(0.0), out=d)
            d *= np.float32(tooth)
            m += cv2.multiply(grains, d)
            cv2.multiply(d, d, dst=d, scale=0.5)
            cv2.multiply(d, part, dst=d)
            m -= d
        cv2.multiply(part, m, dst=part)
        cv2.exp(part, dst=part)
        np.minimum(part, np.float32(1.0), out=part)

    if target.size <= ONE_PASS:
        apply(np.s_[:])
        return out
    strips = [slice(y, y + STRIP) for y in range(0, target.shape[0], STRIP)]
    for _ in _pool().map(apply, strips):
        pass
    return out
