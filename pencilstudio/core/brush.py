"""Brush strokes on the hand-painted rho layer (pure numpy).

The layer is ``(H, W, 2)`` float32 holding ``[value, alpha]``; the pipeline
composes it over the automatic operator mask as
``rho = auto (1 - alpha) + value alpha`` (:func:`pencilstudio.core.mask.compose_rho`).

Painting toward a target ``t`` (1 selects the maximal operator D_M of Eq. 8,
0 the minimal operator D_m of Eq. 9) with dab coverage ``a`` is Porter-Duff
"over" on the layer::

    alpha' = a + alpha (1 - a)
    value' = (t a + value alpha (1 - a)) / alpha'

so the composed mask becomes ``rho' = t a + rho (1 - a)``, whatever the
automatic rho is. The eraser is "destination out": ``alpha' = alpha (1 - a)``,
which brings rho back toward the automatic value.

A stroke joins consecutive mouse points with capsules (the union of all dabs
along the segment), so a fast stroke has no gaps, and it keeps the per-pixel
maximum of its coverage, so overlapping dabs of one stroke do not build up.
It remembers the old values of the tiles it touched, and nothing else.

Points are ``(x, y)`` in layer pixels, with pixel ``(i, j)`` covering
``[j, j+1) x [i, i+1)``; boxes are ``(y0, y1, x0, x1)``, end-exclusive.
"""

from __future__ import annotations

import math
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass

import numpy as np

from pencilstudio.core.tiles import TILE, Box, Key, Layer, Tiles, tile_box, tiles_of, unique_bytes

__all__ = ["TILE", "Box", "tile_box", "tiles_of"]  # (the tiles' geometry, used with strokes)


@dataclass(frozen=True)
class Brush:
    """A soft round brush.

    Parameters
    ----------
    radius : float
        Radius in layer pixels (> 0).
    hardness : float
        Fraction of the radius painted at full strength, in [0, 1]; the rest
        falls off smoothly to zero at the radius.
    opacity : float
        Largest coverage one stroke gives, in [0, 1].
    target : float or None
        Value painted, in [0, 1] (1: maximal operator, 0: minimal operator);
        None makes the brush an eraser.
    """

    radius: float
    hardness: float = 0.5
    opacity: float = 1.0
    target: float | None = 1.0

    def __post_init__(self) -> None:
        if not self.radius > 0:
            raise ValueError(f"brush radius must be positive, not {self.radius}")
        if not 0.0 <= self.hardness <= 1.0:
            raise ValueError(f"brush hardness must lie in [0, 1], not {self.hardness}")
        if not 0.0 <= self.opacity <= 1.0:
            raise ValueError(f"brush opacity must lie in [0, 1], not {self.opacity}")
        if self.target is not None and not 0.0 <= self.target <= 1.0:
            raise ValueError(f"brush target must lie in [0, 1], not {self.target}")


def union(a: Box | None, b: Box | None) -> Box | None:
    """The smallest box holding both (None is the empty box)."""
    if a is None:
        return b
    if b is None:
        return a
    return (min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3]))


def bounding_box(region: np.ndarray) -> Box | None:
    """The smallest box holding every true pixel of ``region`` (None if there is none)."""
    ys = np.flatnonzero(region.any(axis=1))
    if ys.size == 0:
        return None
    xs = np.flatnonzero(region.any(axis=0))
    return int(ys[0]), int(ys[-1]) + 1, int(xs[0]), int(xs[-1]) + 1


def segment_box(shape: tuple[int, ...], p0, p1, radius: float) -> Box | None:
    """The pixels a capsule from ``p0`` to ``p1`` may touch, clipped to ``shape``."""
    h, w = shape[:2]
    x0 = max(math.floor(min(p0[0], p1[0]) - radius), 0)
    x1 = min(math.ceil(max(p0[0], p1[0]) + radius) + 1, w)
    y0 = max(math.floor(min(p0[1], p1[1]) - radius), 0)
    y1 = min(math.ceil(max(p0[1], p1[1]) + radius) + 1, h)
    if x0 >= x1 or y0 >= y1:
        return None
    return (y0, y1, x0, x1)


def front_box(shape: tuple[int, ...], p0, p1, radius: float) -> Box | None:
    """The pixels a capsule from ``p0`` to ``p1`` without its start cap may touch
    (those projecting beyond ``p0``, see :func:`capsule_weights`), clipped to ``shape``."""
    dx, dy = p1[0] - p0[0], p1[1] - p0[1]
    length = math.hypot(dx, dy)
    if length < 1e-6:
        return None
    nx, ny = -dy / length * radius, dx / length * radius  # the normal, radius long
    xs = (p0[0] + nx, p0[0] - nx, p1[0] - radius, p1[0] + radius)
    ys = (p0[1] + ny, p0[1] - ny, p1[1] - radius, p1[1] + radius)
    h, w = shape[:2]
    x0, x1 = max(math.floor(min(xs)), 0), min(math.ceil(max(xs)) + 1, w)
    y0, y1 = max(math.floor(min(ys)), 0), min(math.ceil(max(ys)) + 1, h)
    if x0 >= x1 or y0 >= y1:
        return None
    return (y0, y1, x0, x1)


def capsule_weights(
    box: Box, p0, p1, radius: float, hardness: float, *, start_cap: bool = True
) -> np.ndarray:
    """Coverage in [0, 1] of a soft capsule over the pixels of ``box``.

    The distance ``d`` of each pixel centre to the segment ``p0 p1`` gives 1 for
    ``d <= hardness * radius``, 0 for ``d >= radius`` and a smoothstep between.
    A dab is the capsule with ``p0 == p1``. Pixels beyond an end take their
    distance to that end point itself, so the end cap of one segment of a stroke
    and the start cap of the next are the same numbers.

    Without ``start_cap``, the pixels that do not project beyond ``p0`` onto the
    segment get 0: within a stroke the previous segment's end cap covered them
    already, so a stroke's segments after the first need only their front.
    """
    y0, y1, x0, x1 = box
    ys = np.arange(y0, y1, dtype=np.float32)[:, None] + np.float32(0.5)
    xs = np.arange(x0, x1, dtype=np.float32)[None, :] + np.float32(0.5)
    ax, ay = np.float32(p0[0]), np.float32(p0[1])
    dx, dy = np.float32(p1[0] - p0[0]), np.float32(p1[1] - p0[1])
    length2 = float(dx * dx + dy * dy)
    px = xs - ax  # (1, w)
    py = ys - ay  # (h, 1)
    behind = None
    if length2 > 1e-12:
        # (each full-size array below is written in place: the same operations, in
        # the same order, as the plain expressions in the comments)
        t = px * dx + py * dy
        t *= np.float32(1.0 / length2)  # t = (px dx + py dy) / length2
        behind = t <= 0.0
        beyond = t >= 1.0
        np.clip(t, 0.0, 1.0, out=t)
        ey = np.multiply(t, dy)
        np.subtract(py, ey, out=ey)  # ey = py - t dy
        t *= dx
        np.subtract(px, t, out=t)  # ex = px - t dx
        d2 = t
        d2 *= d2
        ey *= ey
        d2 += ey  # d2 = ex ex + ey ey
        if beyond.any():
            bx, by = xs - np.float32(p1[0]), ys - np.float32(p1[1])
            b2 = np.multiply(bx, bx, out=ey)
            b2 += by * by
            np.copyto(d2, b2, where=beyond)
        if start_cap:
            behind = None
    elif not start_cap:
        return np.zeros((y1 - y0, x1 - x0), np.float32)
    else:
        d2 = px * px + py * py
    inner = hardness * radius
    if radius - inner < 1e-6:  # hard edge
        out = (d2 <= np.float32(radius * radius)).astype(np.float32)
    else:
        u = np.sqrt(d2, out=d2)
        u -= np.float32(inner)
        u *= np.float32(1.0 / (radius - inner))
        np.clip(u, 0.0, 1.0, out=u)
        # 1 - smoothstep(u) = 1 - u u (3 - 2 u), with one temporary
        out = u
        s = np.multiply(u, np.float32(2.0))
        np.subtract(np.float32(3.0), s, out=s)
        out *= u
        out *= s
        np.subtract(np.float32(1.0), out, out=out)
    if behind is not None:
        np.copyto(out, np.float32(0.0), where=behind)
    return out


def composite(
    old: np.ndarray, coverage: np.ndarray, target: float | None, out: np.ndarray | None = None
) -> np.ndarray:
    """Paint ``target`` with ``coverage`` over ``old`` [value, alpha] (or erase).

    Parameters
    ----------
    old : (h, w, 2) float32 ndarray
    coverage : (h, w) float32 ndarray in [0, 1]
    target : float or None
        None erases ("destination out").
    out : (h, w, 2) float32 ndarray, optional
        Where to write the result (not ``old``): a stroke writes its layer's
        pixels directly, without a temporary of their size.

    Returns
    -------
    (h, w, 2) float32 ndarray
        ``out``, or a new array.
    """
    value, alpha = old[..., 0], old[..., 1]
    if out is None:
        out = np.empty_like(old)
    keep = 1.0 - coverage
    if target is None:
        out[..., 0] = value
        np.multiply(alpha, keep, out=out[..., 1])
        return out
    new_alpha = alpha * keep
    new_alpha += coverage
    num = value * alpha
    num *= keep
    np.multiply(coverage, np.float32(target), out=keep)  # (keep's memory, now coverage t)
    num += keep
    out[..., 0] = value
    np.divide(num, new_alpha, out=out[..., 0], where=new_alpha > 1e-7)
    out[..., 1] = new_alpha
    return out


@dataclass
class Patch:
    """What one edit changed: the tiles it replaced in some layers, and the box
    they lie in.

    :meth:`swap` puts the tiles back and keeps the ones they replace, so the same
    patch undoes and then redoes the edit; no pixel is copied. Layers are named by
    identity (the rho paint layer, object masks), so a patch still finds its masks
    after a reorder.
    """

    box: Box
    tiles: list[tuple[Layer, dict[Key, np.ndarray | None]]]  # (layer, position -> tile)

    def swap(self) -> Box:
        self.tiles = [(layer, layer.swap(tiles)) for layer, tiles in self.tiles]
        return self.box

    @property
    def nbytes(self) -> int:
        """Bytes of the tiles it keeps (empty ones cost nothing, a shared one once)."""
        return unique_bytes(t for _, tiles in self.tiles for t in tiles.values())


def inverted(bands: Iterable[tuple[int, int, np.ndarray | None]], shape: tuple[int, ...]) -> Tiles:
    """The paint layer that makes the composed mask ``1 - rho`` everywhere: value
    ``1 - rho`` (0 where ``rho`` is None, i.e. 1 everywhere) at full coverage.

    Parameters
    ----------
    bands : iterable of (y0, y1, rho)
        The composed mask in bands of rows (``engine.Drawing.bands``): rows ``y0``
        to ``y1`` of it, (y1 - y0, W) float32, or None where it is 1 throughout.
        Bands start at multiples of :data:`TILE`; each is made into its tiles as
        it comes, so the mask is never whole.
    shape : tuple
        (H, W, ...) of the layer.

    Returns
    -------
    Tiles of an (H, W, 2) float32 layer
    """
    h, w = shape[:2]
    scratch = np.empty((TILE, w, 2), np.float32)  # (one row of tiles, reused: no page
    scratch[..., 1] = 1.0  # faults each row; Tiles.from_rows copies each tile out of it)

    def rows():
        for y0, y1, rho in bands:
            if y0 % TILE or (y1 % TILE and y1 != h):
                raise ValueError(f"the band of rows {y0}-{y1} does not lie on tile rows")
            for r0 in range(y0, y1, TILE):  # a row of tiles at a time, in whole-row calls
                r1 = min(r0 + TILE, y1)
                row = scratch[: r1 - r0]
                if rho is None:
                    row[..., 0] = 0.0
                else:
                    np.subtract(1.0, rho[r0 - y0 : r1 - y0], out=row[..., 0])
                yield r0, row

    return Tiles.from_rows((h, w, 2), np.float32, rows())


#: Queued tile work of a stroke: the part of the tile a segment may touch, the
#: segment's ends, and whether it is the stroke's first (a whole dab).
Work = tuple[Box, tuple[float, float], tuple[float, float], bool]


def pieces(p0, p1, step: float) -> list[tuple[tuple[float, float], tuple[float, float]]]:
    """The segment ``p0 p1`` cut into equal pieces at most ``step`` long (one if it
    is shorter), so that each piece's box stays near its capsule."""
    n = max(1, math.ceil(math.hypot(p1[0] - p0[0], p1[1] - p0[1]) / step))
    ends = [
        (p0[0] + (p1[0] - p0[0]) * k / n, p0[1] + (p1[1] - p0[1]) * k / n) for k in range(n + 1)
    ]
    return list(zip(ends[:-1], ends[1:], strict=True))


def reach(
    shape: tuple[int, ...], p0, p1, radius: float, first: bool, tile: int = TILE
) -> Iterator[tuple[tuple[int, int], Box]]:
    """The tiles a stroke's segment ``p0 p1`` may change, each with the part of it
    inside the segment's box: for the ``first`` segment the whole capsule (a dab),
    for the others the front only (:func:`front_box`; their start cap is the end
    cap before). Tiles out of the capsule's reach, or behind its start, are left out.
    """
    box = segment_box(shape, p0, p1, radius) if first else front_box(shape, p0, p1, radius)
    if box is None:
        return
    y0, y1, x0, x1 = box
    for key in tiles_of(box, tile):
        ty0, ty1, tx0, tx1 = tile_box(shape, key, tile)
        sub = (max(ty0, y0), min(ty1, y1), max(tx0, x0), min(tx1, x1))
        if _out_of_reach(sub, p0, p1, radius) or (not first and _behind(sub, p0, p1)):
            continue
        yield key, sub


class TiledStroke:
    """What a brush stroke does with the mouse's points: each segment between
    consecutive points becomes work on the tiles it may change (:func:`reach`),
    queued by tile, and done tile by tile when asked, until a deadline if one is given.

    Painting a tile is order-independent (a stroke keeps its coverage's per-pixel
    maximum, and paints from the values from before it): the work on a tile may
    wait, and the work of several segments on one tile is done together, with the
    same result as segment by segment. Subclasses paint a tile (:meth:`_paint_tile`).

    Parameters
    ----------
    shape : tuple
        The layer's shape (H, W, ...).
    radius : float
        The brush's radius in pixels.
    tile : int
        Side of the tiles.
    """

    def __init__(self, shape: tuple[int, ...], radius: float, tile: int = TILE) -> None:
        self.shape = shape
        self.radius = radius
        self.tile = tile
        self.box: Box | None = None  # what the stroke changed so far
        self._last = None
        self._queue: dict[tuple[int, int], list[Work]] = {}

    @property
    def pending(self) -> int:
        """How many tiles have work queued."""
        return len(self._queue)

    def queue(self, point) -> None:
        """Extend the stroke to ``point`` = (x, y) without painting yet: its segment's
        work is queued (the first point's is a whole dab). :meth:`run` paints it."""
        p1 = (float(point[0]), float(point[1]))
        first = self._last is None
        p0 = p1 if first else self._last
        self._last = p1
        for a, b in pieces(p0, p1, max(self.tile, 2.0 * self.radius)):
            for key, sub in reach(self.shape, a, b, self.radius, first, self.tile):
                self._queue.setdefault(key, []).append((sub, a, b, first))

    def run(self, deadline: float | None = None) -> Box | None:
        """Do the queued work, tile by tile, until none is left or, with ``deadline``
        (a :func:`time.perf_counter` time), until that time has passed (at least
        one tile is done).

        Returns
        -------
        box or None
            The pixels changed, None if none changed.
        """
        changed = None
        while self._queue:
            key = next(iter(self._queue))
            changed = union(changed, self._paint_tile(key, self._queue.pop(key)))
            if deadline is not None and time.perf_counter() >= deadline:
                break
        self.box = union(self.box, changed)
        return changed

    def to(self, point) -> Box | None:
        """Extend the stroke to ``point`` and paint it at once (:meth:`queue`, then
        :meth:`run` without a deadline). Returns the box changed, or None."""
        self.queue(point)
        return self.run()

    def drop(self) -> None:
        """Forget the queued work (the layer is abandoned)."""
        self._queue.clear()

    def _paint_tile(self, key: tuple[int, int], work: list[Work]) -> Box | None:
        raise NotImplementedError


class Stroke(TiledStroke):
    """One brush stroke on a layer, painted as the mouse moves.

    :meth:`~TiledStroke.to` paints at once; :meth:`~TiledStroke.queue` and
    :meth:`~TiledStroke.run` (with a deadline) paint in slices, to the same bits.
    The first time it paints a tile it keeps the tile that was there (shared from
    then on, never written: the layer copies it) and paints from its values.

    Parameters
    ----------
    layer : Layer, (H, W, 2) float32
        Edited in place.
    brush : Brush

    Examples
    --------
    >>> layer = Layer((64, 64, 2), np.float32, tile=32)
    >>> stroke = Stroke(layer, Brush(radius=4, target=0.0))
    >>> stroke.to((10, 10))
    (6, 15, 6, 15)
    >>> stroke.queue((50, 10))  # painted later ...
    >>> bool(layer.tile((0, 0))[10, 30, 1] == 0.0)
    True
    >>> box = stroke.run()  # ... here
    >>> patch = stroke.finish()
    >>> bool(layer.tile((0, 0))[10, 30, 1] == 1.0)
    True
    >>> _ = patch.swap()  # undo
    >>> len(layer)  # (empty again)
    0
    """

    def __init__(self, layer: Layer, brush: Brush) -> None:
        if len(layer.shape) != 3 or layer.shape[2] != 2 or layer.dtype != np.float32:
            raise ValueError(f"the paint layer must be float32 (H, W, 2), not {layer.shape}")
        super().__init__(layer.shape, brush.radius, layer.tile_size)
        self.layer = layer
        self.brush = brush
        self._old: dict[Key, np.ndarray | None] = {}  # the tiles it replaced
        self._cover: dict[Key, np.ndarray] = {}
        self._full: set[Key] = set()  # tiles covered at 1 throughout

    def _paint_tile(self, key: Key, work: list[Work]) -> Box | None:
        """Paint the queued segments on one tile: their coverage raises the tile's,
        then the parts it raised are composited from the old values. A tile covered
        fully already, or parts no coverage raises, are skipped, so that a large
        brush's move costs what it changes."""
        if key in self._full:
            return None
        b = self.brush
        ty0, ty1, tx0, tx1 = tile_box(self.shape, key, self.tile)
        tile_cover = self._cover.get(key)
        raised: list[Box] = []
        for sub, p0, p1, first in work:
            w = capsule_weights(sub, p0, p1, b.radius, b.hardness, start_cap=first)
            if tile_cover is None:
                if not w.any():
                    continue
                self._old[key] = self.layer.get(key)
                tile_cover = self._cover[key] = np.zeros((ty1 - ty0, tx1 - tx0), np.float32)
            sy0, sy1, sx0, sx1 = sub
            cover = tile_cover[sy0 - ty0 : sy1 - ty0, sx0 - tx0 : sx1 - tx0]
            if not (w > cover).any():
                continue
            np.maximum(cover, w, out=cover)
            if sub not in raised:
                raised.append(sub)
        if not raised:
            return None
        if (ty0, ty1, tx0, tx1) in raised:  # (it holds every other part)
            raised = [(ty0, ty1, tx0, tx1)]
        old = self._old[key]
        if old is None:
            old = np.zeros((ty1 - ty0, tx1 - tx0, 2), np.float32)
        out = self.layer.writable(key)
        for sy0, sy1, sx0, sx1 in raised:
            local = (slice(sy0 - ty0, sy1 - ty0), slice(sx0 - tx0, sx1 - tx0))
            composite(
                old[local], tile_cover[local] * np.float32(b.opacity), b.target, out=out[local]
            )
        if tile_cover.min() == 1.0:  # (no coverage exceeds 1)
            self._full.add(key)
        changed = None
        for sub in raised:
            changed = union(changed, sub)
        return changed

    def finish(self) -> Patch | None:
        """End the stroke: the patch that undoes it, None if it painted nothing.
        Work still queued is done first."""
        self.run()
        if self.box is None:
            return None
        old, self._old, self._cover, self._full = self._old, {}, {}, set()
        return Patch(self.box, [(self.layer, old)])


def _centres(box: Box) -> tuple[float, float, float, float]:
    """The extent (x0, x1, y0, y1) of the pixel centres of ``box``."""
    y0, y1, x0, x1 = box
    return x0 + 0.5, x1 - 0.5, y0 + 0.5, y1 - 0.5


def _out_of_reach(box: Box, p0, p1, radius: float) -> bool:
    """Whether every pixel centre of ``box`` lies a pixel or more beyond ``radius``
    from the segment (each point of which is within half its length of an end)."""
    cx0, cx1, cy0, cy1 = _centres(box)

    def distance(p):
        return math.hypot(max(cx0 - p[0], 0.0, p[0] - cx1), max(cy0 - p[1], 0.0, p[1] - cy1))

    half = 0.5 * math.hypot(p1[0] - p0[0], p1[1] - p0[1])
    return min(distance(p0), distance(p1)) - half >= radius + 1.0


def _behind(box: Box, p0, p1) -> bool:
    """Whether every pixel centre of ``box`` projects before ``p0`` onto the
    segment, with a margin (the projection is linear: its corners tell)."""
    cx0, cx1, cy0, cy1 = _centres(box)
    dx, dy = p1[0] - p0[0], p1[1] - p0[1]
    length2 = dx * dx + dy * dy
    if length2 < 1e-12:
        return False
    return all(
        ((x - p0[0]) * dx + (y - p0[1]) * dy) / length2 < -1e-3
        for x in (cx0, cx1)
        for y in (cy0, cy1)
    )
