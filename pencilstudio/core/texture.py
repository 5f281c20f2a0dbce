"""Pencil textures and the textured lightness of Lu et al. (Section 3.2.4).

Wang et al. texture the mapped lightness ``T_L*`` "using the method by Lu et al."
(Lu, Xu and Jia, "Combining sketch and tone for pencil drawing production",
NPAR 2012, pencil texture rendering): for a pencil texture ``H`` laid over the
image and the target tone ``J = T_L*``, find the exponent map

    beta* = argmin_beta ||beta ln H - ln J||^2 + lambda ||grad beta||^2

and render ``T_L = H ^ beta*``. A pixel of H drawn ``beta`` times over darkens as
``H^beta``; the smoothness term keeps beta from simply undoing the texture, so the
strokes of H show through at the tone of J.

What this module adds to the method is how H is laid over the picture:

- the tiles are seamless and calibrated to scanned graphite (the bundled ones are
  made by ``resources/textures/generate.py``);
- they are laid over a *texture grid* whose long side is REFERENCE px, or over a
  smaller picture itself with the tile shrunk to match
  (:func:`~pencilstudio.core.grid.texture_grid`), so strokes are a fixed fraction
  of the picture, in a preview as in a 12 MP render; lambda is defined at the
  REFERENCE grid's scale;
- the tile is turned along the photo's stroke field, in sixteen directions blended
  without losing contrast (:func:`pencil_canvas`);
- the solve runs on the grid (:func:`texture_exponent`), and its exponent is carried
  to the picture's own pixels, any box of them (:func:`textured_box`), grained
  there by the paper's tooth (:func:`paper_tooth`).
"""

from __future__ import annotations

import functools
import itertools
import struct
import threading
from collections import OrderedDict
from concurrent.futures import ThreadPoolExecutor
from typing import TYPE_CHECKING, NamedTuple, Protocol

import cv2
import numpy as np

from pencilstudio.core.digest import blake2b
from pencilstudio.core.grid import Region, _integral, cubic_box, resample, shrink_box
from pencilstudio.core.stats import quantile, wrap
from pencilstudio.core.threads import budget as thread_budget

if TYPE_CHECKING:
    from collections.abc import Callable

    from pencilstudio.core.orientation import StrokeField

TEXTURE_KINDS = ("hatching", "crosshatch", "grain", "tooth")
#: Generation of the bundled textures and of how they are laid over a picture;
#: projects record it, so one made with older textures can say it looks new.
#: 1: fixed-pixel tiles at one angle; 2: calibrated, picture-relative, following;
#: 3: strokes in patches, following only nearby structure; the tooth at 100 %.
TEXTURES = 3

#: Tone of the bare paper in the generated textures. Below white on purpose: a
#: texture value of 1 has ln H = 0, which no exponent can darken, so white paper
#: would lighten dark tones and slow the solve down (see texture_exponent).
PAPER = 0.9

#: Lower clamp of the target lightness J, so that ln J stays finite.
TARGET_FLOOR = 1.0 / 1024.0
#: Lower clamp of a texture value, so that ln H stays finite (as the loader does).
TEXTURE_FLOOR = 1.0 / 255.0
#: Default relative residual of the conjugate gradients (see solve_exponent).
RTOL = 3e-3
MAX_ITER = 200
#: How much of the texture contrast large smooth mid and dark areas lose, and the
#: tones over which that cut fades out: whole below the first, none above the
#: second (see texture_exponent).
CALM_CUT = 0.75
CALM_TONES = (0.5, 0.85)
#: Weight that keeps the exponent steady where ln J -> 0 (see texture_exponent).
STEADY = 0.001
#: Largest exponent of J: no tone is drawn over more than this many times.
MAX_EXPONENT = 4.0
#: The paper's tooth at the picture's own pixels, where a texel spans several of them
#: (see textured_box): its strength, the deviation of its grains in px, and the
#: picture pixels per texel from which it starts and at which it is full.
TOOTH = 0.8
TOOTH_GRAIN = 0.8
TOOTH_FROM, TOOTH_FULL = 1.5, 3.0
#: Side of the tooth's periodic tile, px.
TOOTH_TILE = 256
#: Rows of the strips T_L = J^m is computed in, and the boxes computed in one pass
#: instead (a preview: fewer calls, fewer waits for the GIL).
STRIP = 256
ONE_PASS = 1 << 21

#: Directions the texture is drawn in when strokes follow the photo (Lu et al. use
#: eight; at sixteen, 11.25 degrees apart, strokes that curve along a form show no
#: kinks at 100 %), and the fraction of the angle between two of them over which
#: their copies blend (regular lines blended over the whole step beat into moire).
DIRECTIONS = 16
BLEND = 0.5
#: Side of the blocks solved independently (and in parallel); see solve_exponent.
BLOCK = 1024
#: Grids over a quarter megapixel are solved in at least this many blocks, on as
#: many cores. A fixed number, not the machine's cores: the seams' last bits
#: differ with the split, and a drawing must not depend on the machine it is
#: drawn on (1 and 8 blocks gave 145,000 and 158,000 of a 12 MP drawing's
#: values one or two levels off those of 2).
SOLVE_BLOCKS = 2
#: lambda of a tile shrunk for a small picture, as ``lambda scale^SHRUNK_LAMBDA``:
#: 2 would smooth the same strokes the same, but the tile's averaging and its
#: laying at the smaller scale soften them; at 1.75 the bundled textures keep
#: their calibrated contrast at 0.25 MP (within 6 %, bench/texture_look.py).
SHRUNK_LAMBDA = 1.75

#: Generation of a tile's preparation (:func:`_shrunk`, :func:`_corrector`,
#: :func:`tile_angle`): a prepared tile kept between runs is taken only from the
#: same generation (and the same OpenCV and numpy). Raise it when they change.
PREPARATION = 1


class TileStore(Protocol):
    """Where prepared tiles are kept between runs (:func:`keep_tiles`): bytes by key.
    ``get`` returns the bytes ``put`` stored under the key, intact, or None."""

    def get(self, key: str) -> bytes | None: ...

    def put(self, key: str, data: bytes) -> None: ...


_LOCK = threading.Lock()  # guards the caches and _POOL: renders may run on several threads
_POOL: ThreadPoolExecutor | None = None
#: the most threads _POOL has (fewer on a machine with fewer cores)
_POOL_CAP = 8
_TILES: OrderedDict[tuple, _Tile] = OrderedDict()
_STORE: TileStore | None = None
#: the tile :func:`start_tile` last began: (texture, smoothness, scale, its future)
_STARTED: tuple | None = None


def _pool() -> ThreadPoolExecutor:
    global _POOL
    with _LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(
                thread_budget(_POOL_CAP), thread_name_prefix="pencilstudio-texture"
            )
    return _POOL


# --------------------------------------------------------------------------- periodic noise


def _frequencies(size: int) -> tuple[np.ndarray, np.ndarray]:
    f = np.fft.fftfreq(size)
    return np.meshgrid(f, f, indexing="ij")


def periodic_noise(rng: np.random.Generator, size: int, sigma: float) -> np.ndarray:
    """Gaussian-filtered white noise on the torus, zero mean, unit deviation.

    ``sigma`` is the filter's deviation in pixels.
    """
    fy, fx = _frequencies(size)
    transfer = np.exp(-2.0 * (np.pi * sigma) ** 2 * (fx**2 + fy**2))
    noise = np.fft.ifft2(np.fft.fft2(rng.standard_normal((size, size))) * transfer).real
    noise -= noise.mean()
    return noise / noise.std()


def periodic_blur(image: np.ndarray, sigma: float) -> np.ndarray:
    """A square image blurred on the torus by a Gaussian of deviation ``sigma`` px."""
    fy, fx = _frequencies(image.shape[0])
    transfer = np.exp(-2.0 * (np.pi * sigma) ** 2 * (fx**2 + fy**2))
    return np.fft.ifft2(np.fft.fft2(image) * transfer).real


@functools.lru_cache(maxsize=1)
def _tooth_tile(size: int = TOOTH_TILE) -> np.ndarray:
    """Grains of paper of TOOTH_GRAIN px, periodic, seeded: unit deviation, with no
    variation beyond a few px left (so they change no 16 px block's tone)."""
    grains = periodic_noise(np.random.default_rng(20230601), size, TOOTH_GRAIN)
    # less what varies beyond four grains: the tooth adds grain, not tone
    grains -= periodic_blur(grains, 4.0 * TOOTH_GRAIN)
    tile = (grains / grains.std()).astype(np.float32)
    tile.flags.writeable = False
    return tile


def paper_tooth(rows: range, columns: range) -> np.ndarray:
    """The paper's tooth at picture rows ``rows`` and columns ``columns``: seeded
    zero-mean grains of unit deviation, periodic (a pixel's grain depends on its
    position in the picture only).

    Examples
    --------
    >>> whole = paper_tooth(range(0, 300), range(0, 400))
    >>> bool((paper_tooth(range(100, 120), range(390, 400)) == whole[100:120, 390:]).all())
    True
    """
    tile = _tooth_tile()
    th, tw = tile.shape
    y0, x0 = rows.start % th, columns.start % tw
    if y0 + len(rows) <= th and x0 + len(columns) <= tw:
        # within one period (the editor's tiles: the whole tile): a read-only view of it
        return tile[y0 : y0 + len(rows), x0 : x0 + len(columns)]
    band = tile[np.arange(rows.start, rows.stop) % th]
    band = np.roll(band, -(columns.start % tw), axis=1)  # (its first column, the box's)
    return np.tile(band, (1, -(-len(columns) // tw)))[:, : len(columns)]


# --------------------------------------------------------------------------- conjugate gradients


def _dot(x: np.ndarray, y: np.ndarray) -> float:
    return float(np.vdot(x, y))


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


# --------------------------------------------------------------------------- the canvas


class GridTexture(NamedTuple):
    """A pencil texture laid over the texture grid along the strokes, ready for the
    solve (what :func:`pencil_canvas` makes).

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
    smoothness: float  # lambda at the tile's size


class _Corrector(NamedTuple):
    gamma: np.ndarray  # (h, w) float32
    radius: float  # Gaussian deviation approximating the homogenised smoothing, px
    coupling: float  # mean of gamma ln h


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


def _shrunk(texture: np.ndarray, scale: float) -> np.ndarray:
    """A periodic tile area-averaged to ``scale`` of its size, still periodic, its
    sides whole pixels: the middle copy of the tile tiled 3 x 3 and averaged with
    ``cv2.resize``. Unless a side's scale is a whole number (where OpenCV
    averages whole cells), that copy's bits come from one period and the two
    pixels around it (:func:`~pencilstudio.core.grid.shrink_box`), not from nine
    copies (9 MB of floats for a 512 px tile)."""
    h, w = texture.shape
    size = (max(2, round(h * scale)), max(2, round(w * scale)))
    if size == (h, w):
        return texture
    sh, sw = size
    if _integral(h / sh) or _integral(w / sw):
        copies = cv2.resize(
            np.tile(texture, (3, 3)), (3 * sw, 3 * sh), interpolation=cv2.INTER_AREA
        )
        return np.ascontiguousarray(copies[sh : 2 * sh, sw : 2 * sw])
    crop = cv2.copyMakeBorder(texture, 2, 2, 2, 2, cv2.BORDER_WRAP)  # (wrapped: periodic)
    return shrink_box(
        crop, (h - 2, w - 2), (3 * h, 3 * w), (3 * sh, 3 * sw), (sh, 2 * sh, sw, 2 * sw)
    )


def keep_tiles(store: TileStore | None) -> None:
    """Keep prepared tiles in ``store`` between runs (None: only in this process).

    A tile's preparation (its shrinking for a small picture, its corrector, its
    direction) depends on the texture and lambda alone, but costs more than the
    rest of a small photo's texture; a fresh process takes it from the store.
    """
    global _STORE
    _STORE = store


def start_tile(texture: np.ndarray, smoothness: float, scale: float = 1.0) -> None:
    """Begin the tile :func:`pencil_canvas` will lay (``texture``, ``smoothness``
    and ``scale`` as it will be given them) on the pool's threads: its next call
    with this array waits for it instead. A render starts it before its first
    stages, whose work then hides the tile's reading from the store, or its
    preparation (12 ms of a 0.3 MP photo's render on an empty cache folder).
    Nothing is started where the pool has one thread (the caller's core is the
    process's only one)."""
    global _STARTED
    if thread_budget(_POOL_CAP) == 1:
        return
    future = _pool().submit(_tile, texture, float(smoothness), float(scale))
    with _LOCK:  # (one at a time: a tile not taken is not kept)
        _STARTED = (texture, float(smoothness), float(scale), future)


def _started(texture: np.ndarray, smoothness: float, scale: float) -> _Tile | None:
    """The tile :func:`start_tile` began for this array, lambda and scale, or None."""
    global _STARTED
    with _LOCK:
        started = _STARTED
        if started is None or started[0] is not texture or started[1:3] != (smoothness, scale):
            return None
        _STARTED = None
    return started[3].result()


def _tile(texture: np.ndarray, smoothness: float, scale: float = 1.0) -> _Tile:
    """ln h, its corrector and its direction, at ``scale`` of the tile's size (its
    lambda scaled with it, ``lambda scale^SHRUNK_LAMBDA``), cached per texture
    content, lambda and scale: in this process, and in the store of
    :func:`keep_tiles` (a stored tile that does not read back is prepared again)."""
    key = (  # (the digest of its bytes in place: no copy of a C-ordered tile)
        blake2b(np.ascontiguousarray(texture), digest_size=16).digest(),
        texture.shape,
        smoothness,
        scale,
    )
    with _LOCK:
        if key in _TILES:
            _TILES.move_to_end(key)
            return _TILES[key]
    store, name = _STORE, _stored_name(key)
    data = None if store is None else store.get(name)
    tile = None if data is None else _unpacked(data)
    if tile is None:
        tile = _prepared(texture, smoothness, scale)
        if store is not None:
            store.put(name, _packed(tile))
    with _LOCK:
        _TILES[key] = tile
        while len(_TILES) > 8:
            _TILES.popitem(last=False)
    return tile


def _prepared(texture: np.ndarray, smoothness: float, scale: float) -> _Tile:
    """What :func:`_tile` keeps, computed."""
    if scale < 1.0:
        shrunk = _shrunk(texture, scale)
        smoothness *= (shrunk.size / texture.size) ** (SHRUNK_LAMBDA / 2)
        texture = shrunk
    log_tile = np.log(np.clip(texture, TEXTURE_FLOOR, 1.0, dtype=np.float32))
    return _Tile(log_tile, _corrector(log_tile, smoothness), tile_angle(log_tile), smoothness)


def _stored_name(key: tuple) -> str:
    """A tile's name in a store: its cache key, the preparation's generation and the
    versions of the libraries whose arithmetic it holds."""
    digest, shape, smoothness, scale = key
    text = f"{PREPARATION} {shape} {smoothness!r} {scale!r} {cv2.__version__} {np.__version__}"
    return blake2b(digest + text.encode(), digest_size=16).hexdigest()


#: a stored tile: (h, w), whether it has a corrector, angle, smoothness, radius,
#: coupling, padded to 64 bytes; then ln h and gamma, float32, in the machine's
#: byte order
_HEADER = struct.Struct("=8sqq?dddd7x")
_MAGIC = b"PSTILE1\n"


def _packed(tile: _Tile) -> bytes:
    h, w = tile.log_tile.shape
    corrector = tile.corrector or _Corrector(None, 0.0, 0.0)
    header = _HEADER.pack(
        _MAGIC,
        h,
        w,
        tile.corrector is not None,
        tile.angle,
        tile.smoothness,
        corrector.radius,
        corrector.coupling,
    )
    arrays = [tile.log_tile] if tile.corrector is None else [tile.log_tile, corrector.gamma]
    return b"".join([header, *(np.ascontiguousarray(a, np.float32).tobytes() for a in arrays)])


def _unpacked(data: bytes) -> _Tile | None:
    """The tile :func:`_packed` made these bytes of, or None if they are not one."""
    if len(data) < _HEADER.size:
        return None
    magic, h, w, has_corrector, angle, smoothness, radius, coupling = _HEADER.unpack_from(data)
    plane = 4 * h * w
    if magic != _MAGIC or h < 1 or w < 1 or len(data) != _HEADER.size + plane * (1 + has_corrector):
        return None
    # each copied out of the bytes into an array of its own, as numpy allocates
    # one: its sums (np.mean's) take other steps over memory it did not align,
    # and give other bits
    planes = [
        p.copy() for p in np.frombuffer(data, np.float32, offset=_HEADER.size).reshape(-1, h, w)
    ]
    corrector = _Corrector(planes[1], radius, coupling) if has_corrector else None
    return _Tile(planes[0], corrector, angle, smoothness)


def _wrapped(v: np.ndarray, period: int) -> np.ndarray:
    """Float32 texel coordinates brought into [0, period] as they always were, by
    double arithmetic (``v - floor(v / period) period``, exact, then cast): the
    bits of :func:`~pencilstudio.core.stats.wrap` (``np.mod``'s), except that a
    remainder within half a double's step below the period, which the double
    sum rounded to the period and then took it away from, is 0. Vectorised in
    float32: 1 ms against 4 ms over a 0.3 MP grid."""
    out = wrap(v, period)
    top = out == np.float32(period)  # (only v just below 0 rounds up to the period)
    if top.any():
        half_step = (period - np.nextafter(float(period), 0.0)) / 2.0
        out[top] = np.where(v[top] >= -half_step, np.float32(0.0), np.float32(period))
    return out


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
        # shifted by fractions of the golden ratio: no two of the copies line up
        sx, sy = (k * 0.382 * tw) % tw, (k * 0.618 * th) % th
        rows.append((a, b, cx - a * (cx + sx) + b * (cy + sy), cy - b * (cx + sx) - a * (cy + sy)))
    return np.array(rows, np.float32).T


def pencil_canvas(
    field: StrokeField, texture: np.ndarray | None, *, smoothness: float, scale: float = 1.0
) -> GridTexture | None:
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
    scale : float
        Grid pixels per texel (:func:`~pencilstudio.core.grid.tile_scale`): under 1,
        the tile is area-averaged to that size and lambda scaled by
        ``scale^SHRUNK_LAMBDA`` (the canvas' smoothness), so that its strokes keep
        their width and look as fractions of the picture.

    Returns
    -------
    GridTexture or None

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
    tile = _started(texture, float(smoothness), float(scale))
    if tile is None:
        tile = _tile(texture, float(smoothness), float(scale))
    if tile.corrector is None:  # blank paper
        return None
    shape = field.angle.shape
    lut = _rotations(field.base, tile.angle, shape, tile.log_tile.shape)
    offset = wrap(field.angle - np.float32(field.base), 180.0) * np.float32(DIRECTIONS / 180)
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
        return _wrapped(a * x - b * y + ox, tw), _wrapped(b * x + a * y + oy, th)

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
        sides.append((np.where(lower == DIRECTIONS - 1, np.uint8(0), lower + 1), upper_weight))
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
    return GridTexture(log_h, out[1], corrector.radius, corrector.coupling, tile.smoothness)


# --------------------------------------------------------------------------- the solve


def _solve(
    target: np.ndarray,
    log_h: np.ndarray,
    gamma: np.ndarray | None,
    canvas: GridTexture,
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
    """Near-square blocks of at most BLOCK px a side, at least SOLVE_BLOCKS of
    them on grids over a quarter megapixel."""
    ny, nx = -(-rows // BLOCK), -(-cols // BLOCK)
    if ny * nx < SOLVE_BLOCKS and rows * cols >= 1 << 18:
        if rows >= cols:
            ny = max(ny, SOLVE_BLOCKS)
        else:
            nx = max(nx, SOLVE_BLOCKS)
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
    low = quantile(np.square(log_h[::step, ::step]), 0.2)
    reach = np.sqrt(smoothness / low) if low > 0 else np.inf
    return max(32, int(np.ceil(7.0 * reach))) if reach < BLOCK else BLOCK


@functools.lru_cache(maxsize=4)
def _screen(h: int, w: int, gain: float) -> np.ndarray:
    """``1 + gain (eigenvalues of L)`` on an (h, w) grid, cosine-transform order."""
    ky = 2.0 - 2.0 * np.cos(np.pi * np.arange(h) / h)
    kx = 2.0 - 2.0 * np.cos(np.pi * np.arange(w) / w)
    response = (ky[:, None] + kx[None, :]).astype(np.float32) * np.float32(gain)
    response += 1.0
    response.flags.writeable = False
    return response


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


def solve_exponent(
    target: np.ndarray, canvas: GridTexture, *, rtol: float = RTOL, max_iter: int = MAX_ITER
) -> tuple[np.ndarray, list[int]]:
    r"""Lu et al.'s exponent map beta for a target on the canvas' grid.

    Parameters
    ----------
    target : (gh, gw) float32 ndarray
        The lightness J in [0, 1] on the canvas' grid (clamped to [TARGET_FLOOR, 1]).
    canvas : GridTexture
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
    return _start_solve(target, canvas, rtol, max_iter)()


def _start_solve(
    target: np.ndarray, canvas: GridTexture, rtol: float, max_iter: int
) -> Callable[[], tuple[np.ndarray, list[int]]]:
    """:func:`solve_exponent` under way: its blocks are given to the pool's threads
    (the calling thread is free meanwhile); what it returns waits for them."""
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
    if len(blocks) == 1 or thread_budget(_POOL_CAP) == 1:
        return lambda: (beta, [render(block) for block in blocks])
    solving = [_pool().submit(render, block) for block in blocks]
    return lambda: (beta, [block.result() for block in solving])


# --------------------------------------------------------------------------- the textured lightness


def texture_exponent(
    small: np.ndarray,
    canvas: GridTexture | None,
    field: StrokeField,
    *,
    texture_strength: float = 1.0,
    rtol: float = RTOL,
    max_iter: int = MAX_ITER,
) -> np.ndarray | None:
    r"""Lu et al.'s pencil texture on the grid, as an exponent of the target.

    Solves Lu et al.'s pencil-texture problem on the texture grid; the textured
    lightness T_L of Wang et al. (Section 3.2.4 and Eq. 7, ``J = T_L*``) is then
    ``J^m`` at the picture's pixels (:func:`textured_box`).

    Parameters
    ----------
    small : (gh, gw) float32 ndarray
        The lightness J to reproduce, in [0, 1], on the canvas' grid (the picture's
        J area-averaged onto it: :class:`~pencilstudio.core.grid.Shrink`).
    canvas : GridTexture or None
        The texture laid over the grid (:func:`pencil_canvas`); None: no texture.
    field : StrokeField
        The same grid's stroke field; its ``calm`` map softens the texture where
        the photo is smooth and the tone mid or dark.
    texture_strength : float
        0 means no texture, 1 the texture as drawn (the bundled textures are
        calibrated to scanned graphite), 2 twice its contrast.
    rtol, max_iter
        Of the solve (:func:`solve_exponent`).

    Returns
    -------
    (gh, gw) float32 ndarray in [0, MAX_EXPONENT], or None (no texture)

    Notes
    -----
    On the grid, with ``J_g`` the target there and beta from :func:`solve_exponent`,
    Lu et al.'s ``T_L = H^beta`` is ``J_g^m`` with the exponent
    ``m = beta ln H / ln J_g`` (1 where the texture leaves the tone as it is).
    That exponent is normalised by the canvas' coupling (the mean m of a flat
    tone: so flat tones keep their level), its contrast scaled around 1,

    .. math:: m' = 1 + s\,(1 - c\,q\,d(J_g))\,(m / \langle\gamma \ln h\rangle - 1),

    s the strength, q the stroke field's calm map and ``d`` 1 for tones below 0.5,
    0 above 0.85 (CALM_TONES; CALM_CUT = c): large smooth mid and dark areas of
    the photo get less texture contrast than its calibrated look, light ones keep
    it. Where the picture is its own grid and ``s = 1, q = 0`` this is Lu et al.'s
    ``H^beta`` up to the coupling.
    """
    if canvas is None or texture_strength == 0:
        return None
    small = np.clip(small, TARGET_FLOOR, 1.0 - TARGET_FLOOR)
    solved = _start_solve(small, canvas, rtol, max_iter)
    # (what does not need beta, while the pool's threads solve)
    log_j = np.log(small)
    paper = blank_paper(log_j, min(float(np.mean(canvas.log_h)), -1e-3), canvas.smoothness)
    steady = log_j * log_j
    steady += np.float32(STEADY)
    low, high = CALM_TONES
    dark = np.clip((high - small) / (high - low), 0.0, 1.0)
    contrast = np.float32(texture_strength) * (1.0 - CALM_CUT * field.calm * dark)
    beta, _ = solved()
    # The texture's part of Lu et al.'s rendering: ln H^beta (normalised by the
    # coupling, so that a flat tone keeps its level) less ln of the same solve
    # on blank paper, whose smoothing of the tone across edges it shares. As an
    # exponent of J, m = 1 + that / ln J, held at 1 where ln J -> 0.
    exponent = beta * canvas.log_h
    exponent *= np.float32(1.0 / canvas.coupling)
    exponent -= paper
    exponent *= log_j
    exponent /= steady
    exponent *= contrast
    exponent += 1.0
    np.clip(exponent, 0.0, MAX_EXPONENT, out=exponent)
    return exponent


def _exponent_box(exponent: np.ndarray, region: Region) -> np.ndarray:
    """The strokes' exponent at the picture pixels of ``region``: bicubic from the
    grid (any box has the bits of the same crop of the whole), or, for a picture
    smaller than its grid (under a megapixel), area-averaged over the whole."""
    y0, y1, x0, x1 = region.box
    grid, shape = exponent.shape, region.shape
    if grid == shape:
        return exponent[y0:y1, x0:x1]
    if shape[0] * shape[1] < grid[0] * grid[1]:
        return cv2.resize(exponent, shape[::-1], interpolation=cv2.INTER_AREA)[y0:y1, x0:x1]
    return cubic_box(exponent, shape, region.box)


def tooth_strength(width: int, grid_width: int) -> float:
    """t of :func:`textured_box`: 0 up to TOOTH_FROM picture pixels per texel, TOOTH
    from TOOTH_FULL on."""
    texel = width / grid_width  # picture pixels per texel
    return TOOTH * float(np.clip((texel - TOOTH_FROM) / (TOOTH_FULL - TOOTH_FROM), 0.0, 1.0))


def textured_box(target: np.ndarray, exponent: np.ndarray | None, region: Region) -> np.ndarray:
    r"""The textured lightness T_L over a box of the picture: ``T_L = J^m``.

    Parameters
    ----------
    target : (h, w) float32 ndarray
        The lightness J over the box, in [0, 1].
    exponent : (gh, gw) float32 ndarray or None
        :func:`texture_exponent`; None returns ``target`` itself.
    region : Region
        Where the box lies in the picture.

    Returns
    -------
    (h, w) float32 ndarray in [0, 1]
        Each pixel as the whole picture's (its exponent and tooth depend on its
        position only).

    Notes
    -----
    The exponent m' is resampled from the grid to the picture. Where a texel spans
    several picture pixels (a large photo, seen at 100 %), the graphite also
    catches on the paper's tooth at the picture's own scale: the darkening part
    of the exponent is grained, ``m'' = m' + d n - d^2 ln J / 2``,
    ``d = t max(m' - 1, 0)``, n the :func:`paper_tooth` and t
    (:func:`tooth_strength`) rising from 0 at TOOTH_FROM picture pixels per texel
    to TOOTH at TOOTH_FULL (the last term keeps the mean: E[J^m''] = J^m' for
    Gaussian n). The grains average out at the texture's scale, so the drawing at
    Fit and the preview keep their tone.
    """
    if exponent is None:
        return target
    if target.ndim != 2:
        raise ValueError(f"the target must be 2-D, not shape {target.shape}")
    out = np.empty(target.shape, np.float32)
    if target.size == 0:
        return out
    tooth = tooth_strength(region.width, exponent.shape[1])
    whole = exponent.shape[0] * exponent.shape[1] > region.height * region.width
    if whole:  # a picture smaller than its grid: its exponent once
        strokes = _exponent_box(exponent, region)

    def apply(y0: int, y1: int) -> None:
        """T_L = J^m, in place over rows y0..y1 of the box (OpenCV releases the GIL).

        Against a number, numpy: OpenCV takes an array of one to four pixels
        in a column for a scalar itself (a 1 x 1 photo, the last rows of a strip)."""
        part = out[y0:y1]
        np.maximum(target[y0:y1], np.float32(TARGET_FLOOR), out=part)
        cv2.log(part, dst=part)
        rows = region._replace(y0=region.y0 + y0, y1=region.y0 + y1)
        m = np.array(strokes[y0:y1]) if whole else _exponent_box(exponent, rows)
        if tooth:  # m + d n - d^2 ln J / 2, d = t max(m - 1, 0): E[J^m''] = J^m
            grains = paper_tooth(range(rows.y0, rows.y1), range(rows.x0, rows.x1))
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

    h = target.shape[0]
    if target.size <= ONE_PASS:
        apply(0, h)
        return out
    for _ in _pool().map(lambda y: apply(y, min(y + STRIP, h)), range(0, h, STRIP)):
        pass
    return out


def textured_lightness(
    target: np.ndarray,
    canvas: GridTexture | None,
    field: StrokeField,
    *,
    texture_strength: float = 1.0,
    rtol: float = RTOL,
    max_iter: int = MAX_ITER,
) -> np.ndarray:
    r"""Texture a whole picture's lightness with a pencil texture, after Lu et al.:
    :func:`texture_exponent` of its area average on the grid, then :func:`textured_box`.

    Parameters
    ----------
    target : (H, W) float32 ndarray
        The lightness J to reproduce, in [0, 1].
    canvas : GridTexture or None
        The texture laid over the picture's texture grid; None returns ``target``.
    field : StrokeField
        The same grid's stroke field.
    texture_strength, rtol, max_iter
        As :func:`texture_exponent`.

    Returns
    -------
    (H, W) float32 ndarray in [0, 1]

    Examples
    --------
    >>> from pencilstudio.core.grid import resample, texture_grid
    >>> from pencilstudio.core.orientation import stroke_field
    >>> J = np.full((64, 64), 0.5, np.float32)
    >>> field = stroke_field(resample(J, texture_grid(J.shape)), texture_direction="fixed",
    ...                      texture_angle=45.0)
    >>> tile = np.tile(np.linspace(0.5, 0.9, 16, dtype=np.float32), (16, 1))
    >>> canvas = pencil_canvas(field, tile, smoothness=0.2)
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
    small = resample(target, canvas.log_h.shape)
    exponent = texture_exponent(
        small, canvas, field, texture_strength=texture_strength, rtol=rtol, max_iter=max_iter
    )
    return textured_box(target, exponent, Region.whole(target.shape))
