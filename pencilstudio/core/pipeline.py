r"""The method as a small explicit stage graph with a cache.

Each stage's cache key folds the keys of its inputs with the values of the
parameters it reads (as darktable's pixel pipe does): a change to one parameter
changes the keys of that stage and everything downstream, and nothing upstream.

    image -> photo_lightness -> lightness ---------> texture -> tone -----------------.
             photo_lightness -> strokes -> canvas -'                                   |
    image -> gray -> noise -> noise_level                                              |
             gray + noise_level -> denoised -> dmax, dmin -> strength -> outline -> drawing
             gray + noise_level -> gate ------------------'  |
             gray + labels (or saliency) -> auto_rho -> rho -'

"""

from __future__ import annotations

import hashlib
import sys
import threading
from collections import OrderedDict
from collections.abc import Callable, Hashable, Mapping
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from functools import cached_property
from types import MappingProxyType

import cv2
import numpy as np

from pencilstudio.core import color, fusion, mask, noise, orientation, outline, texture, tone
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


class Cancelled(Exception):
    """A run was cancelled at a stage boundary."""


@dataclass(frozen=True)
class Stage:
    name: str
    func: Callable
    inputs: tuple[str, ...]
    params: tuple[str, ...] = ()
    pointwise: bool = False  # output[box] depends only on inputs[box]


def _saliency(image, labels, *, auto_mask):
    if labels is not None or not auto_mask:
        return None
    return mask.foreground_from_saliency(image)


def _outline(strength, image, l, *, saturation):
    if saturation == "grey":  # the photo with its saturation at 0, as in the tone map
        image = cv2.merge([l, l, l])
    return outline.color_outline(strength, image)


def _auto_rho(g, labels, salient, *, neighborhood):
    regions = labels if labels is not None else salient
    if regions is None:
        return None
    return mask.rho_from_labels(g, regions, neighborhood)


_WINDOW = ("neighborhood", "neighborhood_shape")
STAGES: tuple[Stage, ...] = (
    Stage("photo_lightness", color.lightness, ("image",), pointwise=True),
    Stage("lightness", tone.map_lightness, ("photo_lightness",), ("kappa",), pointwise=True),
    Stage(
        "strokes",
        orientation.stroke_field,
        ("photo_lightness",),
        ("texture_direction", "texture_angle"),
    ),
    Stage("canvas", texture.pencil_canvas, ("strokes", "source:texture"), ("smoothness",)),
    Stage(
        "texture",
        texture.textured_lightness,
        ("lightness", "canvas", "strokes"),
        ("texture_strength",),
    ),
    Stage(
        "tone",
        tone.tone_map,
        ("image", "photo_lightness", "lightness", "texture"),
        ("saturation",),
        pointwise=True,
    ),
    Stage("gray", outline.gray, ("image",)),
    Stage("noise", noise.estimate_noise, ("gray",)),
    Stage("noise_level", noise.noise_level, ("noise",), ("denoise",)),
    Stage("denoised", noise.denoise_gray, ("gray", "noise_level")),
    Stage("dmax", outline.max_difference, ("denoised",), _WINDOW),
    Stage("dmin", outline.min_difference, ("denoised",), _WINDOW),
    Stage("gate", noise.contour_gate, ("gray", "noise_level"), _WINDOW),
    Stage("saliency", _saliency, ("image", "source:labels"), ("auto_mask",)),
    Stage("auto_rho", _auto_rho, ("gray", "source:labels", "saliency"), ("neighborhood",)),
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
    h = hashlib.blake2b(digest_size=16)
    h.update(repr((a.shape, a.dtype.str)).encode())
    h.update(np.ascontiguousarray(a).data)
    return h.hexdigest()


@dataclass(frozen=True)
class Sources:
    """The arrays a run starts from.

    Parameters
    ----------
    image : (H, W, 3) float32 ndarray
        The photograph in [0, 1].
    texture : (h, w) float32 ndarray or None
        A pencil texture tile; None renders without texture.
    labels : (H, W) uint8/uint16 ndarray or None
        Foreground (0/1) or depth-ordered object labels.
    rho_paint : (H, W, 2) float32 ndarray or None
        Hand-painted rho value and coverage.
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
        if img.dtype != np.float32 or img.ndim != 3 or img.shape[2] != 3:
            raise ValueError(f"image must be float32 (H, W, 3), got {img.dtype} {img.shape}")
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
    if not isinstance(value, np.ndarray):
        return value
    y0, y1, x0, x1 = box
    return value[y0:y1, x0:x1]


#: pixels per strip of a pointwise stage: its temporaries (of up to three channels)
#: stay in the cores' caches (64 rows of a 12 MP photo were 4x this, and 2x slower)
STRIP_PIXELS = 1 << 16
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


class Pipeline:
    """Runs the stage graph with an LRU cache bounded in bytes: a run marks every
    cached stage of its state used, so that other states' stages go first.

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
        self.last_computed: list[str] = []

    # keys -------------------------------------------------------------------
    @staticmethod
    def stage_keys(sources: Sources, params: Params) -> dict[str, str]:
        keys: dict[str, Hashable] = {f"source:{n}": k for n, k in sources.source_keys.items()}
        keys["image"] = keys["source:image"]
        for stage in STAGES:
            material = (stage.name, tuple(keys[i] for i in stage.inputs), params.pick(stage.params))
            keys[stage.name] = hashlib.blake2b(repr(material).encode(), digest_size=16).hexdigest()
        return keys

    def clear(self) -> None:
        self._cache.clear()
        self._cached_bytes = 0

    def _remember(self, key: str, value) -> None:
        size = _nbytes(value)
        if self.cache_bytes <= 0 or size > self.cache_bytes:
            return
        self._cache[key] = value
        self._cached_bytes += size
        while self._cached_bytes > self.cache_bytes:
            _, old = self._cache.popitem(last=False)
            self._cached_bytes -= _nbytes(old)

    def _base_for_patch(self, key: str, old: np.ndarray) -> np.ndarray:
        """What a box update of a pointwise stage writes its box into: the stage's
        previous result itself when only this cache holds it (its key names a state
        of the sources that is gone, and leaves the cache), else a copy. Patching in
        place spares a full-size array (a 12 MP colour layer is 144 MB, whose fresh
        pages cost more than computing a stroke's box)."""
        # the references: the cache's, the caller's, this frame's and getrefcount's
        if sys.getrefcount(old) <= 4 and old.base is None:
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
    ) -> dict[str, np.ndarray | None]:
        """Compute the requested layers, reusing cached stages.

        Parameters
        ----------
        sources, params
            What to render.
        outputs : tuple of str
            Names from :data:`LAYERS` and :data:`MEASURES`.
        cancelled : callable, optional
            Checked before each stage; when it returns True, :class:`Cancelled` is raised.
        progress : callable, optional
            Called as ``progress(stage_name, done, total)`` after each computed stage.
        update_from, box : optional
            A promise that ``sources`` differ from ``update_from`` only inside
            ``box = (y0, y1, x0, x1)``; pointwise stages whose previous result is
            cached are then recomputed inside the box only.

        Returns
        -------
        dict
            Layer name -> read-only array (``rho`` is None when it is 1 everywhere);
            ``noise`` -> float.
        """
        unknown = set(outputs) - set(_LAYER_STAGE)
        if unknown:
            known = (*LAYERS, *MEASURES)
            raise ValueError(f"unknown outputs {sorted(unknown)}; choose from {known}")
        keys = self.stage_keys(sources, params)
        old_keys = self.stage_keys(update_from, params) if update_from is not None else None
        wanted = [_LAYER_STAGE[o] for o in outputs]
        # every cached stage of this state is in use, whether this run reads it or not
        # (a kappa edit stops at the cached outline, but the next stroke's update needs
        # what the outline came from): the least recently used are other states'
        for stage in STAGES:
            if keys[stage.name] in self._cache:
                self._cache.move_to_end(keys[stage.name])

        # which stages must be computed: walk back from the outputs, stop at cache hits
        values: dict[str, object] = {"image": sources.image}
        for name in SOURCES:
            values[f"source:{name}"] = getattr(sources, name)
        todo: set[str] = set()
        need_old: set[str] = set()  # pointwise stages patched in the box only

        # (a loop, not a recursive closure: that would be a reference cycle holding
        # this run's arrays until the garbage collector's next full pass)
        stack = list(wanted)
        while stack:
            name = stack.pop()
            if name in values or name in todo:
                continue
            key = keys[name]
            if key in self._cache:
                self._cache.move_to_end(key)
                values[name] = self._cache[key]
                continue
            todo.add(name)
            stage = _BY_NAME[name]
            if (
                stage.pointwise
                and old_keys is not None
                and box is not None
                and old_keys[name] in self._cache
            ):
                need_old.add(name)
            stack.extend(stage.inputs)
        order = [s for s in STAGES if s.name in todo]
        last_use = {}
        for i, stage in enumerate(order):
            for inp in stage.inputs:
                last_use[inp] = i
        keep = set(wanted)

        self.last_computed = []
        total = len(order)
        for i, stage in enumerate(order):
            if cancelled is not None and cancelled():
                raise Cancelled(stage.name)
            kwargs = dict(params.pick(stage.params))
            args = [values[inp] for inp in stage.inputs]
            # (the previous result may have been evicted by the stages computed before)
            old_key = old_keys[stage.name] if stage.name in need_old else None
            if old_key is not None and old_key in self._cache:
                old = self._cache[old_key]
                if old is None:
                    result = stage.func(*args, **kwargs)
                else:
                    y0, y1, x0, x1 = box
                    result = self._base_for_patch(old_key, old)
                    del old
                    result[y0:y1, x0:x1] = stage.func(*[_crop(a, box) for a in args], **kwargs)
            elif stage.pointwise:
                result = _in_strips(stage.func, args, kwargs)
            else:
                result = stage.func(*args, **kwargs)
            values[stage.name] = _freeze(result)
            self._remember(keys[stage.name], result)
            self.last_computed.append(stage.name)
            if self.cache_bytes == 0:
                for inp in stage.inputs:
                    if last_use.get(inp) == i and inp not in keep and inp in _BY_NAME:
                        del values[inp]
            if progress is not None:
                progress(stage.name, i + 1, total)
        return {o: values[_LAYER_STAGE[o]] for o in outputs}
