r"""The method as a small explicit stage graph with a cache, rendered whole or by regions.

Each stage's cache key folds the keys of its inputs with the values of the
parameters it reads (as darktable's pixel pipe does): a change to one parameter
changes the keys of that stage and everything downstream, and nothing upstream.

    image -> photo_lightness -> lightness ------------------> texture -> tone --------.
             photo_lightness => lightness_grid -> strokes -> canvas -.               |
             lightness => target_grid --------------- exponent <-----'               |
    image -> gray => noise -> noise_level                                            |
             gray + noise_level -> denoised -> dmax, dmin -> strength -> outline -> drawing
             gray + noise_level -> gate ------------------'  |
    image => image_small -> saliency_map -> saliency                                |
             gray + labels (or saliency) -> auto_rho -> rho -'

Most stages are *local*: a box of their result needs a box of their inputs, as
large again as their reach (:attr:`Stage.margin`: the outline window, the
denoising filter, the gate's smoothing). A few are *global*, computed once for a
state at their own small scale and shared by every box: the texture grid's
lightness, the stroke field, the canvas and the texture's exponent solve, the
noise estimate, the saliency. The global stages that read the whole picture
(``=>``, the *reductions*) read it in bands of rows, so they need no full-size
array: area averages onto a grid (:class:`~pencilstudio.core.grid.Shrink`), the
noise estimate's sampled rows. Those of every row over pointwise stages (the
texture grid's lightness and target) read strips of rows on all cores, each
strip's stages and its average across in one go; a stage read alone of its chain
(the target after a kappa edit, at 48 MP most of what a tile waits for) straight
from the photo where it has a way to (:attr:`Stage.from_photo`), or from an 8-bit
photo's channel extremes kept since the first such read (:attr:`Stage.from_codes`).

``run(..., region=box)`` computes the requested layers over any box of the
picture, at full resolution, each of its pixels with the bits of the same pixel
of the whole render: every local stage is computed over its box grown by its
margin (column boxes start at multiples of :data:`ALIGN`, where OpenCV's vector
code lays out the whole picture's rows), every position-dependent computation
takes the box's place in the picture (:class:`~pencilstudio.core.grid.Region`),
and anything random is seeded by position. The whole render is the same code
over the whole box.

The cache keeps a whole render's stages by their keys (its grids averaged from
the photo excepted: they are made again from its cached full-size stages in
milliseconds), and a region's local stages by their keys and their boxes: the
same box of a new state recomputes only what the edit changed. ``shared`` holds
one state's global stages for all its boxes, whatever the cache keeps.
"""

from __future__ import annotations

import itertools
import math
import threading
from collections import OrderedDict, deque
from collections.abc import Callable, Hashable, Iterable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType

import cv2
import numpy as np

from pencilstudio.core import color, fusion, lanes, mask, noise, orientation, outline, texture, tone
from pencilstudio.core.digest import blake2b
from pencilstudio.core.grid import Region, Shrink, image_box, texture_grid, tile_scale
from pencilstudio.core.params import Params
from pencilstudio.core.threads import budget as thread_budget

LAYERS = ("drawing", "tone", "outline", "outline_strength", "rho")
#: outputs that are numbers, not layers: the gray map's estimated noise (sigma in [0, 1])
MEASURES = ("noise",)
#: result name -> stage name
_LAYER_STAGE = {
    "drawing": "drawing",
    "tone": "tone",
    "outline": "outline",
    "outline_strength": "strength",
    "rho": "rho",
    "noise": "noise",
}
SOURCES = ("image", "texture", "labels", "rho_paint")
#: the sources a box reads a crop of (the others are read whole)
_LOCAL_SOURCES = ("image", "source:image", "source:labels", "source:rho_paint")
#: Boxes of local stages start at columns that are multiples of this, and end at
#: one or at the picture's edge: OpenCV's filters and colour conversions compute a
#: row in vectors from its start, so a pixel then sits where it sits in the whole.
ALIGN = lanes.LANES
#: Pixels per band of rows in which a reduction reads the picture.
BAND_PIXELS = 1 << 22

Box = tuple[int, int, int, int]


class Cancelled(Exception):
    """A run was cancelled at a stage boundary."""


@dataclass(frozen=True)
class Stage:
    """One stage of the graph.

    Attributes
    ----------
    name, func, inputs, params
        ``func(*inputs, **params)``; inputs name stages or ``source:*``.
    kind : {"local", "global", "reduce"}
        local: computed over a box of the picture; global: once for a state, at
        its own scale; reduce: a global stage reading its one (local) input over
        the whole picture: ``func(shape, **params)`` is a reducer (``bands()``,
        ``add(y0, rows)``, ``result()``).
    pointwise : bool
        Local, and output[box] depends on inputs[box] alone, wherever the box lies.
    margin : callable, optional
        ``margin(params, shape)``: how far beyond its box a local stage reads its
        inputs, px (0 when None).
    region : bool
        A local stage whose ``func`` takes ``region=``: where its box lies.
    needs : callable, optional
        ``needs(params, sources)``: the inputs a run reads (the others are None).
    presence : tuple of str
        Inputs read only for whether they are None (their content changes nothing).
    from_photo : callable, optional
        ``from_photo(photo_box, **params)``: a pointwise stage's values straight from
        the photo (as decoded), the same numbers, in one pass: what a reduction
        reading this stage alone of its chain computes its strips with.
    from_codes : callable, optional
        ``from_codes(codes_box, **params)``: the same values of an 8-bit photo from
        its :func:`~pencilstudio.core.tone.photo_codes` (which no parameter
        changes): a caching pipeline keeps the photo's codes from the first such
        read (if they take at most :data:`CODES_SHARE` of its budget), and the next
        reads (a kappa edit's) start from them.
    """

    name: str
    func: Callable
    inputs: tuple[str, ...]
    params: tuple[str, ...] = ()
    kind: str = "local"
    pointwise: bool = False
    margin: Callable[[Params, tuple[int, int]], int] | None = None
    region: bool = False
    needs: Callable[[Params, Sources], tuple[str, ...]] | None = None
    presence: tuple[str, ...] = ()
    from_photo: Callable | None = None
    from_codes: Callable | None = None


# --------------------------------------------------------------------------- the stages


class _Shrink:
    """A reduction onto a grid: the area average of full-width bands of rows."""

    def __init__(self, shape: tuple[int, int], grid: tuple[int, int], *, area: bool = False):
        self._shrink = Shrink(shape, grid, area=area)

    def bands(self) -> None:  # every row, in order
        return None

    def add(self, y0: int, rows: np.ndarray) -> None:
        self._shrink.add(rows)

    # rows taken apart (see Shrink.across): strips of them on any thread, kept in order
    @property
    def unit(self) -> int:
        return self._shrink.unit

    def across(self, rows: np.ndarray) -> np.ndarray:
        return self._shrink.across(rows)

    def add_across(self, count: int, part: np.ndarray) -> None:
        self._shrink.add_across(count, part)

    def result(self) -> np.ndarray:
        return self._shrink.result()


class _NoiseRows:
    """The noise estimate's reduction: the rows of blocks it samples."""

    def __init__(self, shape: tuple[int, int]):
        self._starts = noise.noise_rows(shape)
        self._rows: list[np.ndarray] = []

    def bands(self) -> list[tuple[int, int]]:
        return [(y, y + noise.BLOCK) for y in self._starts]

    def add(self, y0: int, rows: np.ndarray) -> None:
        self._rows.append(np.array(rows))

    def result(self) -> float:
        if not self._rows:
            return 0.0
        return noise.estimate_noise_of_rows(np.concatenate(self._rows))


def _on_grid(shape: tuple[int, int]) -> _Shrink:
    return _Shrink(shape, texture_grid(shape))


def _strokes(small, *, texture_direction, texture_angle):
    return orientation.stroke_field(
        small, texture_direction=texture_direction, texture_angle=texture_angle
    )


def _canvas(field, tile, *, smoothness):
    return texture.pencil_canvas(
        field, tile, smoothness=smoothness, scale=tile_scale(field.angle.shape)
    )


def _saliency_active(params: Params, sources: Sources) -> bool:
    return params.auto_mask and sources.labels is None


def _image_small(shape: tuple[int, int]) -> _Shrink:
    return _Shrink(shape, mask.saliency_size(shape), area=True)


def _saliency_map(small, labels, *, auto_mask):
    if labels is not None or not auto_mask:
        return None
    return mask.saliency_map(small)


def _saliency(soft, labels, *, auto_mask, region):
    if labels is not None or not auto_mask:
        return None
    return mask.foreground_box(soft, region)


def _auto_rho(g, labels, salient, *, neighborhood):
    regions = labels if labels is not None else salient
    if regions is None:
        return None
    return mask.rho_from_labels(g, regions, neighborhood)


def _outline(strength, image, l, *, saturation):
    if saturation == "grey":  # the photo with its saturation at 0, as in the tone map
        image = cv2.merge([l, l, l])
    return outline.color_outline(strength, image)


def _texture(lightness, exponent, *, region):
    return texture.textured_box(lightness, exponent, region)


def _gate(g, level, *, neighborhood, neighborhood_shape, region):
    return noise.contour_gate(
        g, level, neighborhood=neighborhood, neighborhood_shape=neighborhood_shape, region=region
    )


def _reach(params: Params, shape) -> int:
    return (params.neighborhood - 1) // 2


_WINDOW = ("neighborhood", "neighborhood_shape")
STAGES: tuple[Stage, ...] = (
    Stage("photo_lightness", color.lightness, ("source:image",), pointwise=True),
    Stage(
        "lightness",
        tone.map_lightness,
        ("photo_lightness",),
        ("kappa",),
        pointwise=True,
        from_photo=tone.map_photo_lightness,
        from_codes=tone.map_codes,
    ),
    Stage("lightness_grid", _on_grid, ("photo_lightness",), kind="reduce"),
    Stage(
        "strokes",
        _strokes,
        ("lightness_grid",),
        ("texture_direction", "texture_angle"),
        kind="global",
    ),
    Stage("canvas", _canvas, ("strokes", "source:texture"), ("smoothness",), kind="global"),
    Stage("target_grid", _on_grid, ("lightness",), kind="reduce"),
    Stage(
        "exponent",
        texture.texture_exponent,
        ("target_grid", "canvas", "strokes"),
        ("texture_strength",),
        kind="global",
        needs=lambda p, s: () if s.texture is None or p.texture_strength == 0 else None,
    ),
    Stage("texture", _texture, ("lightness", "exponent"), region=True),
    Stage(
        "tone",
        tone.tone_map,
        ("image", "photo_lightness", "lightness", "texture"),
        ("saturation",),
        pointwise=True,
    ),
    Stage("gray", outline.gray, ("image",)),
    Stage("noise", _NoiseRows, ("gray",), kind="reduce"),
    Stage(
        "noise_level",
        noise.noise_level,
        ("noise",),
        ("denoise",),
        kind="global",
        needs=lambda p, s: None if p.denoise == "auto" else (),
    ),
    Stage(
        "denoised",
        noise.denoise_gray,
        ("gray", "noise_level"),
        margin=lambda p, s: noise.BILATERAL_DIAMETER // 2,
    ),
    Stage("dmax", outline.max_difference, ("denoised",), _WINDOW, margin=_reach),
    Stage("dmin", outline.min_difference, ("denoised",), _WINDOW, margin=_reach),
    Stage(
        "gate",
        _gate,
        ("gray", "noise_level"),
        _WINDOW,
        margin=lambda p, s: noise.gate_margin(p.neighborhood, s),
        region=True,
    ),
    Stage(
        "image_small",
        _image_small,
        ("image",),
        kind="reduce",
        needs=lambda p, s: None if _saliency_active(p, s) else (),
    ),
    Stage(
        "saliency_map",
        _saliency_map,
        ("image_small", "source:labels"),
        ("auto_mask",),
        kind="global",
        needs=lambda p, s: None if _saliency_active(p, s) else ("source:labels",),
        presence=("source:labels",),
    ),
    Stage(
        "saliency",
        _saliency,
        ("saliency_map", "source:labels"),
        ("auto_mask",),
        region=True,
        presence=("source:labels",),
    ),
    Stage(
        "auto_rho",
        _auto_rho,
        ("gray", "source:labels", "saliency"),
        ("neighborhood",),
        margin=lambda p, s: p.neighborhood,
        needs=lambda p, s: None if s.labels is not None or p.auto_mask else ("source:labels",),
    ),
    Stage("rho", mask.compose_rho, ("auto_rho", "source:rho_paint"), pointwise=True),
    Stage(
        "strength",
        noise.contour_strength,
        ("dmax", "dmin", "rho", "gate", "noise_level"),
        pointwise=True,
    ),
    Stage(
        "outline",
        _outline,
        ("strength", "image", "photo_lightness"),
        ("saturation",),
        pointwise=True,
    ),
    Stage("drawing", fusion.fuse, ("outline", "tone"), ("gamma",), pointwise=True),
)
_BY_NAME = {s.name: s for s in STAGES}


def array_key(a: np.ndarray | None) -> Hashable:
    """A content hash of an array (None for None)."""
    if a is None:
        return None
    h = blake2b(digest_size=16)
    h.update(repr((a.shape, a.dtype.str)).encode())
    h.update(np.ascontiguousarray(a).data)
    return h.hexdigest()


@dataclass(frozen=True)
class Sources:
    """The arrays a run starts from.

    Parameters
    ----------
    image : (H, W, 3) float32 ndarray, or uint8 / uint16
        The photograph in [0, 1]; an integer one (as decoded, a quarter or half of
        the floats' memory) is converted box by box, as ``value / 255`` or
        ``value / 65535``.
    texture : (h, w) float32 ndarray or None
        A pencil texture tile; None renders without texture.
    labels : (H, W) uint8/uint16 ndarray, Tiles or None
        Foreground (0/1) or depth-ordered object labels.
    rho_paint : (H, W, 2) float32 ndarray, Tiles or None
        Hand-painted rho value and coverage. A layer of tiles
        (:class:`~pencilstudio.core.tiles.Tiles`, the editor's) is read box by
        box: a region's render never puts the whole layer together.
    keys : mapping
        Optional cache key per source name; a source without one is hashed once.
    """

    image: np.ndarray
    texture: np.ndarray | None = None
    labels: np.ndarray | None = None
    rho_paint: np.ndarray | None = None
    keys: Mapping[str, Hashable] = field(default_factory=lambda: MappingProxyType({}))

    def __post_init__(self) -> None:
        img = self.image
        kinds = (np.float32, np.uint8, np.uint16)
        if img.dtype not in kinds or img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(
                f"image must be float32, uint8 or uint16 (H, W, 3), got {img.dtype} {img.shape}"
            )
        hw = img.shape[:2]
        if self.labels is not None and self.labels.shape != hw:
            raise ValueError(f"labels {self.labels.shape} do not match the image {hw}")
        if self.rho_paint is not None and self.rho_paint.shape != (*hw, 2):
            raise ValueError(f"rho_paint {self.rho_paint.shape} does not match the image {hw}")

    @cached_property
    def source_keys(self) -> dict[str, Hashable]:
        return {
            name: self.keys[name] if name in self.keys else array_key(getattr(self, name))
            for name in SOURCES
        }


def _nbytes(value) -> int:
    if isinstance(value, tuple):
        return sum(_nbytes(v) for v in value)
    return getattr(value, "nbytes", 0)  # None and numbers: nothing worth counting


def _freeze(value):
    if isinstance(value, np.ndarray):
        value.flags.writeable = False
    elif isinstance(value, tuple):
        for v in value:
            _freeze(v)
    return value


def _crop(value, box):
    if isinstance(value, np.ndarray):
        y0, y1, x0, x1 = box
        return value[y0:y1, x0:x1]
    if value is not None:  # (the editor's layers: a render from arrays imports no tiles)
        from pencilstudio.core.tiles import Tiles

        if isinstance(value, Tiles):  # (a layer of tiles: its box, put together)
            return value.read(box)
    return value


def _within(value, outer: Box, inner: Box):
    """The part ``inner`` of ``value``, an array over ``outer`` (None stays None)."""
    if not isinstance(value, np.ndarray) or inner == outer:
        return value
    return value[
        inner[0] - outer[0] : inner[1] - outer[0], inner[2] - outer[2] : inner[3] - outer[2]
    ]


def _grow(box: Box, margin: int, shape: tuple[int, int]) -> Box:
    """``box`` grown by ``margin`` px, within the picture, its columns aligned."""
    y0, y1, x0, x1 = box
    h, w = shape
    x0 = max(0, x0 - margin) // ALIGN * ALIGN
    x1 = min(w, -(-(x1 + margin) // ALIGN) * ALIGN)
    return max(0, y0 - margin), min(h, y1 + margin), x0, x1


def _union(a: Box | None, b: Box) -> Box:
    if a is None:
        return b
    return min(a[0], b[0]), max(a[1], b[1]), min(a[2], b[2]), max(a[3], b[3])


#: pixels per strip of a pointwise stage: its temporaries (of up to three channels)
#: stay in the cores' caches (64 rows of a 12 MP photo were 4x this, and 2x slower)
STRIP_PIXELS = 1 << 16
#: pixels per strip of a reduction read in strips (its stages and its average
#: across in one go): at 48 MP, 32 rows took 0.55x the time of bands of 512 rows,
#: and 8 rows 0.6x (OpenCV's calls cost more per row)
REDUCE_STRIP_PIXELS = 1 << 18
_STRIPS: ThreadPoolExecutor | None = None
_STRIPS_LOCK = threading.Lock()  # renders run on several threads


def _strip_pool() -> ThreadPoolExecutor:
    """The threads of pointwise stages, started by the first render that needs them."""
    global _STRIPS
    with _STRIPS_LOCK:
        if _STRIPS is None:
            _STRIPS = ThreadPoolExecutor(thread_budget(4), "pencilstudio-strip")
        return _STRIPS


def _in_strips(func, args, kwargs):
    """A pointwise stage computed in strips of rows, on all cores.

    A pointwise stage chains several whole-image operations; over strips each
    temporary is small and reused, so the image is read once from memory instead of
    once per operation, and no large temporary is page-faulted in.
    """
    ref = next((a for a in args if isinstance(a, np.ndarray)), None)
    if ref is None:
        return func(*args, **kwargs)
    h = ref.shape[0]
    step = max(1, STRIP_PIXELS // ref.shape[1])
    if h < 4 * step:
        return func(*args, **kwargs)

    def rows(y0, y1):
        return [a[y0:y1] if isinstance(a, np.ndarray) else a for a in args]

    first = func(*rows(0, step), **kwargs)
    if first is None:  # e.g. rho = 1 everywhere
        return None
    out = np.empty((h, *first.shape[1:]), first.dtype)
    out[:step] = first

    def strip(y0):
        y1 = min(y0 + step, h)
        out[y0:y1] = func(*rows(y0, y1), **kwargs)

    for _ in _strip_pool().map(strip, range(step, h, step)):
        pass
    return out


def _checked(region, shape: tuple[int, int]) -> Box:
    y0, y1, x0, x1 = (int(v) for v in region)
    if not (0 <= y0 < y1 <= shape[0] and 0 <= x0 < x1 <= shape[1]):
        raise ValueError(f"the region {region} is not a box of the picture {shape}")
    return y0, y1, x0, x1


def _reads(stage: Stage, params: Params, sources: Sources) -> tuple[str, ...]:
    needs = None if stage.needs is None else stage.needs(params, sources)
    return stage.inputs if needs is None else tuple(needs)


def _is_local(name: str) -> bool:
    return name in _LOCAL_SOURCES or (name in _BY_NAME and _BY_NAME[name].kind == "local")


def _ancestors(
    names: Iterable[str], reads: Mapping[str, tuple[str, ...]], through: bool = False
) -> list[Stage]:
    """The local stages ``names`` are computed from, themselves included, in order
    (``through``: and those the reductions on the way read)."""
    found: set[str] = set()
    stack = list(names)
    while stack:
        name = stack.pop()
        if name in found or name not in _BY_NAME:
            continue
        found.add(name)
        if _BY_NAME[name].kind != "reduce" or through:
            stack.extend(reads[name])
    return [s for s in STAGES if s.name in found and s.kind == "local"]


def _plan(
    order: Iterable[Stage],
    wanted: Mapping[str, Box],
    reads: Mapping[str, tuple[str, ...]],
    params: Params,
    shape: tuple[int, int],
) -> dict[str, Box]:
    """The box each local stage of ``order`` is computed over (and the photo's):
    what its consumers read of it, their boxes grown by their margins."""
    boxes: dict[str, Box] = {}
    for name, box in wanted.items():
        if _is_local(name):
            boxes[name] = _grow(box, 0, shape)
    for stage in reversed(list(order)):
        if stage.kind != "local" or stage.name not in boxes:
            continue
        margin = stage.margin(params, shape) if stage.margin is not None else 0
        grown = _grow(boxes[stage.name], margin, shape)
        for inp in reads[stage.name]:
            if _is_local(inp):
                boxes[inp] = _union(boxes.get(inp), grown)
    return boxes


def _read_box(stage: Stage, boxes: Mapping[str, Box], params: Params, shape) -> Box:
    """The box a local stage reads its local inputs over: its own grown by its margin."""
    margin = stage.margin(params, shape) if stage.margin is not None else 0
    return _grow(boxes[stage.name], margin, shape) if margin else boxes[stage.name]


def _local(
    stage: Stage, values: dict, boxes: Mapping[str, Box], reads, params, sources, strips=True
) -> object:
    """A local stage over its box, from its inputs over the box grown by its margin
    (a pointwise one in strips on all cores, unless ``strips`` is False)."""
    shape = sources.image.shape[:2]
    box = boxes[stage.name]
    grown = _read_box(stage, boxes, params, shape)
    read = reads[stage.name]
    if "image" in read and "image" not in values:  # the photo, in floats, over its box
        values["image"] = image_box(sources.image, boxes["image"])
    args = []
    for inp in stage.inputs:
        if inp not in read:
            args.append(None)
        elif inp in _LOCAL_SOURCES and inp != "image":
            args.append(_crop(values[inp], grown))
        elif _is_local(inp):
            args.append(_within(values[inp], boxes[inp], grown))
        else:
            args.append(values[inp])
    kwargs = dict(params.pick(stage.params))
    if stage.region:
        result = stage.func(*args, region=Region(*grown, *shape), **kwargs)
    elif stage.pointwise and strips:
        result = _in_strips(stage.func, args, kwargs)
    else:
        result = stage.func(*args, **kwargs)
    return _within(result, grown, box)


def reach(params: Params, shape: tuple[int, int], source: str) -> int | None:
    """How far beyond a box where ``source`` changed the drawing's layers change, px:
    the margins of the local stages on the way (a stroke of rho paint: 0, an
    object's mask: the outline window), or None when a global stage reads it (the
    photo or the texture: the whole drawing).

    Examples
    --------
    >>> reach(Params(), (3000, 4000), "rho_paint"), reach(Params(), (3000, 4000), "labels")
    (0, 5)
    >>> reach(Params(), (3000, 4000), "image") is None
    True
    """
    far: dict[str, int | None] = {f"source:{source}": 0}
    if source == "image":
        far["image"] = 0
    for stage in STAGES:
        reached = [far[i] for i in stage.inputs if i in far and i not in stage.presence]
        if not reached:
            continue
        if stage.kind != "local" or None in reached:
            far[stage.name] = None
            continue
        margin = stage.margin(params, shape) if stage.margin is not None else 0
        far[stage.name] = max(reached) + margin
    out = [far.get(_LAYER_STAGE[name], 0) for name in LAYERS]
    return None if None in out else max(out)


def _bands(shape: tuple[int, int]) -> list[tuple[int, int]]:
    """Full-width bands of rows, about BAND_PIXELS each, whole rows of 8 x 8 blocks."""
    h, w = shape
    rows = max(8, BAND_PIXELS // max(1, w) // 8 * 8)
    return [(y, min(y + rows, h)) for y in range(0, h, rows)]


#: what joins a region's local stage's key and its box in the cache
_BOXED = "@"
#: the stage keys' entry of an 8-bit photo's codes (:attr:`Stage.from_codes`)
_CODES = "photo_codes"
#: the largest share of a cache's budget an 8-bit photo's codes are kept in (2 bytes
#: a pixel: the editor's tile cache for a 1600 x 1000 view is 460 MB, the codes of a
#: 48 MP photo 96 MB, of a 100 MP one 200 MB, which would crowd out the tiles' stages)
CODES_SHARE = 0.25


class Pipeline:
    """Runs the stage graph with an LRU cache bounded in bytes: a run marks every
    cached stage of its state used, so that other states' stages go first.

    Runs of regions may go on several threads at once (the editor's tiles, two at
    a time): the cache is theirs together, :attr:`last_computed` each thread's own.

    Parameters
    ----------
    cache_bytes : int
        Memory budget of the cache; 0 keeps nothing between runs (one-shot renders),
        and frees each intermediate as soon as its last consumer has run.
    """

    def __init__(self, cache_bytes: int = 2 << 30) -> None:
        self.cache_bytes = cache_bytes
        self._cache: OrderedDict[str, object] = OrderedDict()
        self._cached_bytes = 0
        self._lent: set[str] = set()  # keys of cached results a caller may still hold
        self._boxes = True  # whether a region's local stages are cached
        self._lock = threading.RLock()  # (the cache's bookkeeping: runs on several threads)
        self._threads = threading.local()

    @property
    def last_computed(self) -> list[str]:
        """The stages the calling thread's last run computed, in order."""
        return getattr(self._threads, "computed", [])

    @last_computed.setter
    def last_computed(self, names: list[str]) -> None:
        self._threads.computed = names

    @property
    def cached_bytes(self) -> int:
        """Bytes the cache holds now (at most :attr:`cache_bytes`): never a count
        taken halfway through another thread's drop or eviction of several stages."""
        with self._lock:
            return self._cached_bytes

    def __contains__(self, key: str) -> bool:
        """Whether the stage result of cache key ``key`` (:meth:`stage_keys`) is cached."""
        return key in self._cache

    def cached(self, key: str):
        """The cached result of stage key ``key`` (:meth:`stage_keys`): read-only;
        KeyError when it is not cached."""
        return self._cache[key]

    # keys -------------------------------------------------------------------
    @staticmethod
    def stage_keys(sources: Sources, params: Params) -> dict[str, str]:
        keys: dict[str, Hashable] = {f"source:{n}": k for n, k in sources.source_keys.items()}
        keys["image"] = keys["source:image"]
        codes = repr((_CODES, keys["image"])).encode()
        keys[_CODES] = blake2b(codes, digest_size=16).hexdigest()
        for stage in STAGES:
            material = (stage.name, tuple(keys[i] for i in stage.inputs), params.pick(stage.params))
            keys[stage.name] = blake2b(repr(material).encode(), digest_size=16).hexdigest()
        return keys

    def clear(self) -> None:
        with self._lock:
            self._cache.clear()
            self._cached_bytes = 0
            self._lent.clear()

    def cache_boxes(self, keep: bool) -> None:
        """Whether the local stages of regions are cached (by their box) from now on.

        False lets go of those cached, and from then on each run first lets go of
        the stages of other states: the cache keeps what serves the next region of
        the state (its global stages) and the next state (those it leaves alone).
        (The editor's tiles past 100 %: a view of many more photo pixels than the
        cache holds overflows it before the next edit could reuse a box.)"""
        self._boxes = keep
        if not keep:
            self._drop(lambda key: _BOXED in key)

    def _drop(self, gone: Callable[[str], bool]) -> None:
        with self._lock:
            for key in [k for k in self._cache if gone(k)]:
                self._cached_bytes -= _nbytes(self._cache.pop(key))
                self._lent.discard(key)

    def _remember(self, key: str, value) -> None:
        size = _nbytes(value)
        if self.cache_bytes <= 0 or size > self.cache_bytes or (_BOXED in key and not self._boxes):
            return
        with self._lock:
            if key in self._cache:  # (another thread's run of the same box made it too)
                self._cached_bytes -= _nbytes(self._cache.pop(key))
            self._cache[key] = value
            self._cached_bytes += size
            while self._cached_bytes > self.cache_bytes:
                gone, old = self._cache.popitem(last=False)
                self._cached_bytes -= _nbytes(old)
                self._lent.discard(gone)

    def _kept(self, key: str):
        """The cached value of ``key``, or None."""
        with self._lock:
            return self._cache.get(key)

    def _base_for_patch(self, key: str, old: np.ndarray) -> np.ndarray:
        """What a box update of a pointwise stage writes its box into: the stage's
        previous result itself when no caller holds it (it was only ever returned
        by runs whose caller let go of it, ``hold=False``: its key names a state of
        the sources that is gone, and leaves the cache), else a copy. Patching in
        place spares a full-size array (a 12 MP colour layer is 144 MB, whose fresh
        pages cost more than computing a stroke's box)."""
        if key not in self._lent and old.base is None:
            self._cache.pop(key)
            self._cached_bytes -= _nbytes(old)
            old.flags.writeable = True
            return old
        return old.copy()

    # running ----------------------------------------------------------------
    def run(
        self,
        sources: Sources,
        params: Params,
        outputs: tuple[str, ...] = LAYERS,
        *,
        cancelled: Callable[[], bool] | None = None,
        progress: Callable[[str, int, int], None] | None = None,
        update_from: Sources | None = None,
        box: tuple[int, int, int, int] | None = None,
        region: tuple[int, int, int, int] | None = None,
        shared: dict | None = None,
        keys: Mapping[str, str] | None = None,
        hold: bool = True,
    ) -> dict[str, np.ndarray | None]:
        """Compute the requested layers, reusing cached stages.

        Parameters
        ----------
        sources, params
            What to render.
        outputs : tuple of str
            Names from :data:`LAYERS` and :data:`MEASURES`.
        cancelled : callable, optional
            Checked before each stage (and each band a reduction reads); when it
            returns True, :class:`Cancelled` is raised.
        progress : callable, optional
            Called as ``progress(stage_name, done, total)`` after each computed stage.
        update_from, box : optional
            A promise that ``sources`` differ from ``update_from`` only inside
            ``box = (y0, y1, x0, x1)``; pointwise stages whose previous result is
            cached are then recomputed inside the box only (whole renders).
        region : (y0, y1, x0, x1), optional
            Render this box of the picture only, at full resolution, each pixel with
            the bits of the whole render's: the global stages once (or from the
            cache, or ``shared``), the local ones over the box and their margins
            (cached by their keys and boxes: the same box of another state reuses
            the stages that state did not change).
        shared : dict, optional
            Stage key -> value of global stages, read and filled: a caller rendering
            many boxes of one state keeps their global stages here, whatever the
            cache keeps.
        keys : mapping, optional
            :meth:`stage_keys` of ``sources`` and ``params``, when the caller has
            them (one state's many boxes: worked out once, not per box).
        hold : bool
            Whether the caller may hold the results past its next run (they are then
            never written again); False promises to let go of them before it, so a
            later box update may write them in place (the render workers).

        Returns
        -------
        dict
            Layer name -> read-only array over the picture or the region (``rho``
            is None when it is 1 everywhere); ``noise`` -> float.
        """
        unknown = set(outputs) - set(_LAYER_STAGE)
        if unknown:
            known = (*LAYERS, *MEASURES)
            raise ValueError(f"unknown outputs {sorted(unknown)}; choose from {known}")
        shape = sources.image.shape[:2]
        full = (0, shape[0], 0, shape[1])
        target = full if region is None else _checked(region, shape)
        whole = target == full
        shared = {} if shared is None else shared
        keys = self.stage_keys(sources, params) if keys is None else keys
        if not self._boxes:
            state = set(keys.values())
            self._drop(lambda key: key not in state)
        old_keys = None
        if update_from is not None and box is not None and whole:
            old_keys = self.stage_keys(update_from, params)
        wanted = [_LAYER_STAGE[o] for o in outputs]
        # every cached stage of this state is in use, whether this run reads it or not
        # (a kappa edit stops at the cached outline, but the next stroke's update needs
        # what the outline came from): the least recently used are other states'
        with self._lock:
            for name in (_CODES, *(stage.name for stage in STAGES)):
                if keys[name] in self._cache:
                    self._cache.move_to_end(keys[name])

        values: dict[str, object] = {f"source:{n}": getattr(sources, n) for n in SOURCES}
        reads = {s.name: _reads(s, params, sources) for s in STAGES}
        # the box each local stage is computed over, planned from every stage the
        # outputs need (so a region's boxes, and their cache keys, are the same
        # whichever of its stages are cached)
        boxes_wanted = {n: target for n in wanted}
        if whole:  # the reductions read their input over the whole picture
            boxes_wanted.update({s.inputs[0]: full for s in STAGES if s.kind == "reduce"})
        boxes = _plan(_ancestors(wanted, reads, whole), boxes_wanted, reads, params, shape)

        def cache_key(name: str) -> str:
            """A stage's key in the cache: a region's local stages by their box too."""
            if whole or _BY_NAME[name].kind != "local":
                return keys[name]
            return f"{keys[name]}{_BOXED}{boxes[name]}"

        def known(name: str) -> bool:
            """Whether ``name``'s value is cached (or shared) for this state."""
            stage = _BY_NAME[name]
            key = cache_key(name)
            if stage.kind != "local" and key in shared:
                values[name] = shared[key]
                return True
            with self._lock:
                if key not in self._cache:
                    return False
                self._cache.move_to_end(key)
                values[name] = self._cache[key]
            if stage.kind != "local":
                shared[key] = values[name]
            return True

        # which stages must be computed: walk back from the outputs, stop at cache hits
        # (a loop, not a recursive closure: that would be a reference cycle holding
        # this run's arrays until the garbage collector's next full pass)
        todo: set[str] = set()
        need_old: set[str] = set()  # pointwise stages patched in the box only
        stack = list(wanted)
        while stack:
            name = stack.pop()
            if name in values or name in todo or name == "image":
                continue
            if known(name):
                continue
            todo.add(name)
            stage = _BY_NAME[name]
            if stage.pointwise and old_keys is not None and old_keys[name] in self._cache:
                need_old.add(name)
            if stage.kind != "reduce" or whole:  # (a region's reductions read bands)
                stack.extend(reads[name])
        order = [s for s in STAGES if s.name in todo]
        if whole and "canvas" in todo and sources.texture is not None:
            # (as _canvas will lay it; a region's, the editor's tiles', lays it cached)
            scale = tile_scale(texture_grid(shape))
            texture.start_tile(sources.texture, params.smoothness, scale)
        if not whole and "image" in boxes:
            # the photo's floats over what the stages computed read (a kappa edit's tone
            # reads its box; the outline's stages, cached, would read margins more)
            reading = None
            for s in order:
                if s.kind == "local" and "image" in reads[s.name]:
                    reading = _union(reading, _read_box(s, boxes, params, shape))
            boxes["image"] = reading or boxes["image"]
        last_use = {}
        for i, stage in enumerate(order):
            for inp in reads[stage.name]:
                last_use[inp] = i
        keep = set(wanted)

        self.last_computed = []
        total = len(order)
        for i, stage in enumerate(order):
            if cancelled is not None and cancelled():
                raise Cancelled(stage.name)
            kwargs = dict(params.pick(stage.params))
            if stage.kind == "reduce":
                result = self._reduce(
                    stage, order, values, boxes, reads, params, sources, cancelled, keys[_CODES]
                )
            elif stage.kind == "global":
                args = [values[inp] if inp in reads[stage.name] else None for inp in stage.inputs]
                result = stage.func(*args, **kwargs)
            else:
                old_key = old_keys[stage.name] if stage.name in need_old else None
                if old_key is not None and old_key in self._cache:
                    # (the previous result may have been evicted by the stages computed before)
                    result = self._patch(stage, old_key, values, sources, box, kwargs)
                elif (
                    stage.from_codes is not None and (codes := self._kept(keys[_CODES])) is not None
                ):
                    # (an 8-bit photo's kept codes: a look-up a pixel, the same numbers)
                    result = stage.from_codes(_crop(codes, boxes[stage.name]), **kwargs)
                else:
                    result = _local(stage, values, boxes, reads, params, sources)
            values[stage.name] = _freeze(result)
            if stage.kind != "local":
                shared[keys[stage.name]] = result
            if stage.kind != "reduce" or not whole or not isinstance(result, np.ndarray):
                # (a whole render's grids are averaged again from its cached full-size
                # stages in milliseconds; a region's reductions read the whole photo)
                self._remember(cache_key(stage.name), result)
            self.last_computed.append(stage.name)
            if self.cache_bytes == 0 or not whole:
                for inp in reads[stage.name]:
                    local = inp in _BY_NAME and _BY_NAME[inp].kind == "local"
                    if last_use.get(inp) == i and inp not in keep and (local or inp == "image"):
                        values.pop(inp, None)
            if progress is not None:
                progress(stage.name, i + 1, total)
        if hold:
            held = (cache_key(_LAYER_STAGE[o]) for o in outputs)
            with self._lock:
                self._lent.update(k for k in held if k in self._cache)
        out = {}
        for o in outputs:
            name = _LAYER_STAGE[o]
            out[o] = _within(values[name], boxes[name], target) if name in boxes else values[name]
        return out

    def _patch(self, stage: Stage, old_key: str, values: dict, sources, box: Box, kwargs):
        """A pointwise stage's previous result with ``box`` computed again."""
        old = self._cache[old_key]
        shape = sources.image.shape[:2]

        def arg(inp: str, b: Box):
            return image_box(sources.image, b) if inp == "image" else _crop(values[inp], b)

        if old is None:
            return stage.func(*[arg(i, (0, shape[0], 0, shape[1])) for i in stage.inputs], **kwargs)
        y0, y1, x0, x1 = box
        result = self._base_for_patch(old_key, old)
        del old
        result[y0:y1, x0:x1] = stage.func(*[arg(i, box) for i in stage.inputs], **kwargs)
        return result

    def _reduce(self, stage, order, values, boxes, reads, params, sources, cancelled, codes_key):
        """A reduction's result: from its input over the whole picture when this run
        computed it so, else from bands (or strips) of rows read for it (with the
        other reductions of the run that read every row, in one pass). A stage read
        alone of its chain from an 8-bit photo's codes (:attr:`Stage.from_codes`)
        reads those kept under ``codes_key``, or keeps them."""
        shape = sources.image.shape[:2]
        full = (0, shape[0], 0, shape[1])
        if not reads[stage.name]:
            return None
        inp = stage.inputs[0]
        reducer = stage.func(shape)
        if inp == "image" and "image" not in values and boxes.get("image") == full:
            values["image"] = image_box(sources.image, full)  # (the photo, in floats)
        if inp in values and boxes.get(inp) == full:
            whole = values[inp]
            for y0, y1 in reducer.bands() or [(0, shape[0])]:
                reducer.add(y0, whole[y0:y1])
            return reducer.result()
        if stage.name in values:  # read in the pass of an earlier reduction
            return values.pop(stage.name)
        # this reduction, and the later ones reading every row, read in one pass
        group = [stage]
        if reducer.bands() is None:
            group += [
                s
                for s in order
                if s.kind == "reduce"
                and s.name != stage.name
                and s.name not in values
                and reads[s.name]
                and not (s.inputs[0] in values and boxes.get(s.inputs[0]) == full)
            ]
        reducers = {stage.name: reducer}
        for s in group[1:]:
            r = s.func(shape)
            if r.bands() is None:
                reducers[s.name] = r
        group = [s for s in group if s.name in reducers]
        inputs = {s.inputs[0] for s in group}
        sub = _ancestors(inputs, reads)
        # one stage read alone of its chain (a kappa edit's target): straight from the photo
        direct = _BY_NAME.get(next(iter(inputs))) if len(inputs) == 1 else None
        if direct is not None and direct.from_photo is not None:
            sub = [direct]
        else:
            direct = None
        codes = making = None
        if direct is not None and direct.from_codes is not None and sources.image.dtype == np.uint8:
            codes = self._kept(codes_key)
            if codes is None and 0 < shape[0] * shape[1] * 2 <= self.cache_bytes * CODES_SHARE:
                making = np.empty(shape, np.uint16)  # (filled strip by strip, then kept)
        fixed = {  # the sources and global stages (the photo's floats per box)
            k: v
            for k, v in values.items()
            if k != "image" and not (k in _BY_NAME and _BY_NAME[k].kind == "local")
        }

        def rows_of(box: Box, strips: bool = True) -> dict:
            """The reductions' inputs over a box of full rows."""
            box_values = dict(fixed)
            if direct is not None:
                kwargs = dict(params.pick(direct.params))
                if codes is None and making is None:
                    box_values[direct.name] = direct.from_photo(_crop(sources.image, box), **kwargs)
                    return box_values
                if codes is None:
                    _crop(making, box)[...] = tone.photo_codes(_crop(sources.image, box))
                part = _crop(making if codes is None else codes, box)
                box_values[direct.name] = direct.from_codes(part, **kwargs)
                return box_values
            box_boxes = _plan(sub, {n: box for n in inputs}, reads, params, shape)
            if "image" in box_boxes:
                box_values["image"] = image_box(sources.image, box_boxes["image"])
            for s in sub:
                box_values[s.name] = _local(
                    s, box_values, box_boxes, reads, params, sources, strips=strips
                )
            return box_values

        if reducer.bands() is None and all(s.pointwise for s in sub):
            self._reduce_in_strips(group, reducers, rows_of, shape, cancelled)
        else:
            for y0, y1 in reducer.bands() or _bands(shape):
                if cancelled is not None and cancelled():
                    raise Cancelled(stage.name)
                band_values = rows_of((y0, y1, 0, shape[1]))
                for s in group:
                    reducers[s.name].add(y0, band_values[s.inputs[0]])
        if making is not None:  # (every row read: the pass was not cancelled)
            self._remember(codes_key, _freeze(making))
        for s in group[1:]:
            values[s.name] = reducers[s.name].result()
        return reducer.result()

    @staticmethod
    def _reduce_in_strips(group, reducers, rows_of, shape, cancelled) -> None:
        """Reductions of every row whose inputs are pointwise: each strip of rows
        computed and averaged across (``across``) in one go, its temporaries in the
        cores' caches, on all cores; then handed on in order."""
        h, w = shape
        unit = math.lcm(*(reducers[s.name].unit for s in group))
        rows = max(unit, REDUCE_STRIP_PIXELS // max(1, w) // unit * unit)

        def strip(y0: int) -> list[np.ndarray]:
            strip_values = rows_of((y0, min(y0 + rows, h), 0, w), strips=False)
            return [reducers[s.name].across(strip_values[s.inputs[0]]) for s in group]

        # a window of strips under way, one more asked as each is handed on (in
        # batches, the cores waited at each batch's end for its last strip)
        starts = iter(range(0, h, rows))
        pool = _strip_pool()
        window = max(1, BAND_PIXELS // (rows * max(1, w)))
        running = deque((y0, pool.submit(strip, y0)) for y0 in itertools.islice(starts, window))
        try:
            while running:
                if cancelled is not None and cancelled():
                    raise Cancelled(group[0].name)
                y0, future = running.popleft()
                parts = future.result()
                for y in itertools.islice(starts, 1):
                    running.append((y, pool.submit(strip, y)))
                for s, part in zip(group, parts, strict=True):
                    reducers[s.name].add_across(min(rows, h - y0), part)
        finally:
            for _, future in running:  # (cancelled, or failed: the strips not begun go)
                future.cancel()
