"""The engine: the one way from a photograph and its masks to a drawing and its layers.

The command line, the Python API, the editor (its preview and full-size renders,
exports and projects) and the benchmarks all render through these functions, so a
drawing is made the same way whichever face asked for it::

    sources = sources_from(image, params.texture, objects=objects, paint=paint)
    layers = render(sources, params, ("drawing",))         # the whole drawing
    save_drawing("drawing.png", sources, params)           # into a file, in bands
    stack = layer_stack(sources, params, objects=objects)  # what a layered file holds,
                                                           # in bands (io.layers writes it)

    drawing = Drawing(sources, params, pipeline=pipeline)  # one state of a drawing:
    drawing.region((y0, y1, x0, x1), ("drawing",))         # any box at full resolution

    sources = project_sources(project)                     # a .pencil file renders so
    project = project_from(photo, name, params, paint, objects)  # a document saves so
"""

from __future__ import annotations

import functools
import os
from collections.abc import Callable, Hashable, Iterator, Mapping, Sequence
from typing import TYPE_CHECKING

import numpy as np

from pencilstudio.core.params import Params
from pencilstudio.core.pipeline import (
    LAYERS,
    MEASURES,
    SOURCES,
    Pipeline,
    Sources,
    reach,
)
from pencilstudio.core.texture import keep_tiles
from pencilstudio.errors import PencilError
from pencilstudio.io.images import Pixels
from pencilstudio.io.textures import TileCache, load_texture

if TYPE_CHECKING:  # (imported where used: a plain render of a photo needs none of them)
    from pencilstudio.core.objects import SceneObject
    from pencilstudio.core.tiles import Tiles
    from pencilstudio.io.layers import LayerStack
    from pencilstudio.io.project import Project

# a texture tile's preparation is kept between runs, in the user's cache folder
keep_tiles(TileCache())


def _plane(a, shape: tuple[int, int], what: str) -> np.ndarray:
    a = np.asarray(a, dtype=np.float32)
    if a.shape != shape:
        raise PencilError(f"the {what} is {a.shape[1::-1]} but the image is {shape[::-1]}")
    return a


def sources_from(
    image: np.ndarray,
    texture: str | np.ndarray | None,
    *,
    rho: np.ndarray | None = None,
    paint: np.ndarray | None = None,
    foreground: np.ndarray | None = None,
    labels: np.ndarray | None = None,
    objects: Sequence[SceneObject] | None = None,
    keys: Mapping[str, Hashable] | None = None,
) -> Sources:
    """The arrays a render starts from.

    Parameters
    ----------
    image : (H, W, 3) float32 ndarray, or uint8 / uint16
        The photograph in [0, 1] (``api.as_image`` converts other arrays), or as
        decoded (``io.images.load_photo``), converted box by box.
    texture : str, (h, w) float32 ndarray or None
        A ``Params.texture`` spec (loaded with ``io.textures.load_texture``), or the tile.
    rho : (H, W) ndarray, optional
        An operator mask given whole: 1 = maximal operator, 0 = minimal (Eq. 10).
    paint : (H, W, 2) float32 ndarray, optional
        Hand-painted rho [value, coverage] over the automatic rho (instead of ``rho``).
    foreground : (H, W) ndarray, optional
        A foreground mask (> 0.5 = foreground) rho is built from (Section 3.3.4).
    labels : (H, W) integer ndarray, optional
        Depth-ordered object labels, 0 = background, larger = nearer.
    objects : sequence of SceneObject, optional
        Depth-ordered objects (the last nearest); the visible ones give the labels.
    keys : mapping, optional
        Cache key per source name (the editor's revision numbers). By default each
        source gets a key of its own, right for a render that keeps no cache: no
        array is hashed.

    Returns
    -------
    Sources

    Raises
    ------
    PencilError
        When a mask's size is not the image's.
    """
    hw = image.shape[:2]
    if rho is not None:
        value = _plane(rho, hw, "rho mask")
        paint = np.stack([value, np.ones_like(value)], axis=-1)
    if foreground is not None:
        labels = (_plane(foreground, hw, "foreground mask") > 0.5).astype(np.uint8)
    elif objects is not None:
        from pencilstudio.core.objects import labels_from_masks

        labels = labels_from_masks([o.mask for o in objects], [o.visible for o in objects])
    elif labels is not None and labels.shape != hw:
        raise PencilError(
            f"the object labels are {labels.shape[1::-1]} but the image is {hw[::-1]}"
        )
    if isinstance(texture, str):
        texture = load_texture(texture)
    if keys is None:
        keys = {name: os.urandom(16).hex() for name in SOURCES}
    return Sources(image, texture, labels, paint, keys=keys)


#: Pixels per band of rows a drawing is rendered in when it is rendered whole
#: without a cache: the band's layers and intermediates are some twenty float
#: planes of it at most (a 100 MP drawing's 1.2 GB ones never are).
BAND_PIXELS = 1 << 21
#: Pictures up to this many pixels :func:`render` renders in one band (its float
#: layers are whole anyway, and bands read the photo twice: 12 MP, every layer,
#: 0.34 s whole, 0.47 s in bands).
WHOLE_PIXELS = 1 << 24


class Drawing:
    """One state of a drawing, (sources, params): any box of it at full resolution.

    The global stages (the texture grid's solve, the stroke field, the noise
    estimate, the saliency) are computed once, by the first box asked for, and
    shared by every box after; each box's local stages are computed over the box
    and the margins they read (:meth:`Pipeline.run`'s ``region``). Every pixel
    has the bits of the same pixel of the whole drawing, whichever box it came in.

    Parameters
    ----------
    sources, params
        What to draw.
    pipeline : Pipeline, optional
        The cache its stages are also kept in, by their stage keys (a box's local
        stages by their box too): another Drawing with the same sources and some
        parameters changed finds every stage the change leaves alone, its global
        ones and, for the same box, its local ones (a gamma edit recomputes a
        tile's fusion only). A one-shot pipeline, keeping nothing, by default.

    Examples
    --------
    The editor renders what the screen shows: a tile of a drawing, then another
    of the same state (its globals are not computed again), cancellable between
    stages (``pipeline.Cancelled``); an edit is a new Drawing, over the same
    cache::

        drawing = Drawing(sources, params, pipeline=full_size_pipe)
        tile = drawing.region((512, 1024, 1024, 1536), ("drawing",), cancelled=stale)
        for y0, y1, layers in drawing.bands(("drawing",)):  # an export
            ...
        tile = Drawing(sources, params.replace(gamma=1.5), pipeline=full_size_pipe).region(
            (512, 1024, 1024, 1536)
        )  # the outline and tone of that tile come from the cache

    Boxes whose columns start at multiples of ``pipeline.ALIGN`` (64) add no columns
    of their own. The first box of a state computes the global stages: its
    reductions read the whole photo in bands (at 12 MP, about a tenth of a second).
    After a stroke of rho paint (or an object's edit) in a box, the drawing changes
    only within that box grown by :meth:`reach` of the source: the tiles that box
    meets are the ones to render again.
    """

    def __init__(
        self, sources: Sources, params: Params, *, pipeline: Pipeline | None = None
    ) -> None:
        self.sources, self.params = sources, params
        self.pipeline = pipeline if pipeline is not None else Pipeline(cache_bytes=0)
        self.shared: dict = {}  # stage key -> value of the global stages

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) of the drawing."""
        return self.sources.image.shape[:2]

    @functools.cached_property
    def keys(self) -> dict[str, str]:
        """The stage keys of this state (:meth:`Pipeline.stage_keys`): worked out
        once, for all its boxes."""
        return Pipeline.stage_keys(self.sources, self.params)

    def reach(self, source: str) -> int | None:
        """How far beyond a box where ``source`` ("rho_paint", "labels", "image",
        "texture") changed this drawing changes, px; None: all of it. A stroke's
        box grown by it is what to render again; the rest keeps its pixels."""
        return reach(self.params, self.shape, source)

    def region(
        self,
        box: tuple[int, int, int, int],
        outputs: tuple[str, ...] = ("drawing",),
        *,
        cancelled: Callable[[], bool] | None = None,
        progress: Callable[[str, int, int], None] | None = None,
    ) -> dict[str, np.ndarray | None]:
        """The named layers over ``box = (y0, y1, x0, x1)`` (measures whole).

        Raises
        ------
        Cancelled
            When ``cancelled()`` turns true between two stages.
        """
        return self.pipeline.run(
            self.sources,
            self.params,
            outputs,
            region=box,
            shared=self.shared,
            keys=self.keys,
            cancelled=cancelled,
            progress=progress,
        )

    def bands(
        self,
        outputs: tuple[str, ...] = ("drawing",),
        *,
        rows: int | None = None,
        cancelled: Callable[[], bool] | None = None,
        progress: Callable[[str, int, int], None] | None = None,
    ) -> Iterator[tuple[int, int, dict[str, np.ndarray | None]]]:
        """The whole drawing in bands of rows, top to bottom: ``(y0, y1, layers)``.

        ``rows`` per band (by default about BAND_PIXELS a band). ``progress``
        hears the stages of the first band (which computes the global ones), then
        ``("rows", done, total)`` after each band.
        """
        h, w = self.shape
        rows = rows if rows is not None else max(16, BAND_PIXELS // max(1, w))
        starts = range(0, h, rows)
        for i, y0 in enumerate(starts):
            y1 = min(h, y0 + rows)
            band = self.region(
                (y0, y1, 0, w), outputs, cancelled=cancelled, progress=progress if i == 0 else None
            )
            if progress is not None:
                progress("rows", i + 1, len(starts))
            yield y0, y1, band


def render(
    sources: Sources,
    params: Params,
    outputs: tuple[str, ...] = LAYERS,
    *,
    pipeline: Pipeline | None = None,
    cancelled: Callable[[], bool] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> dict[str, np.ndarray | None]:
    """Render the named layers of the whole drawing (``rho`` is None when it is 1
    everywhere).

    ``pipeline`` is one whose cache to reuse (the editor's full-size pipe): one run
    over the whole picture. By default a picture over WHOLE_PIXELS is rendered in
    bands of rows (:meth:`Drawing.bands`) into the layers asked for, each band's
    intermediates freed as it is done: the same bits, a band's memory.
    """
    if pipeline is not None:
        return pipeline.run(sources, params, outputs, cancelled=cancelled, progress=progress)
    h, w = sources.image.shape[:2]
    out: dict[str, np.ndarray | None] = {}
    for y0, y1, band in Drawing(sources, params).bands(
        outputs, rows=_band_rows((h, w)), cancelled=cancelled, progress=progress
    ):
        if (y0, y1) == (0, h):  # one band: the layers themselves
            return band
        for name, value in band.items():
            if name in MEASURES or value is None:
                out[name] = value
                continue
            if name not in out:
                out[name] = np.empty((h, w, *value.shape[2:]), value.dtype)
            out[name][y0:y1] = value
    for value in out.values():
        if isinstance(value, np.ndarray):
            value.flags.writeable = False
    return out


def _band_rows(shape: tuple[int, int]) -> int | None:
    """Rows per band of a whole render: all of them up to WHOLE_PIXELS, else
    :meth:`Drawing.bands`' default."""
    h, w = shape
    return h if h * w <= WHOLE_PIXELS else None


def drawing_pixels(
    path,
    sources: Sources,
    params: Params,
    *,
    bit_depth: int = 8,
    quality: int = 95,
    cancelled: Callable[[], bool] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> Pixels:
    """The drawing P (Eq. 12) rendered in bands into the integer pixels of an image
    file at ``path`` (checked first), not yet written: ``save()`` writes the file of
    ``io.images.save_image(path, render(...)["drawing"])``, byte for byte, and the
    drawing's floats are never whole.

    Raises
    ------
    PencilError
        For a path or settings the file cannot take (before anything is rendered),
        as ``save_image``.
    """
    pixels = Pixels(path, (*sources.image.shape[:2], 3), bit_depth=bit_depth, quality=quality)
    for y0, _, band in Drawing(sources, params).bands(
        ("drawing",), cancelled=cancelled, progress=progress
    ):
        pixels.put(y0, band["drawing"])
    return pixels


def save_drawing(path, sources: Sources, params: Params, **settings) -> None:
    """:func:`drawing_pixels`, written (``bit_depth``, ``quality``, ``cancelled``,
    ``progress`` as there)."""
    drawing_pixels(path, sources, params, **settings).save()


def drawing_thumbnail(
    sources: Sources,
    params: Params,
    size: int | None = None,
    *,
    cancelled: Callable[[], bool] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> np.ndarray:
    """The drawing shrunk to at most ``size`` pixels on its longer side (by default
    a project's thumbnail's): the bits of ``io.layers.thumbnail(render(...)["drawing"],
    size)``, from the drawing rendered in bands (each band area-averaged onto the
    thumbnail as it comes, :class:`~pencilstudio.core.grid.Shrink`), never whole."""
    from pencilstudio.core.grid import Shrink

    if size is None:
        from pencilstudio.io.layers import THUMBNAIL_SIZE as size
    h, w = sources.image.shape[:2]
    scale = size / max(h, w)
    if scale >= 1:
        return render(sources, params, ("drawing",), cancelled=cancelled, progress=progress)[
            "drawing"
        ]
    shrink = Shrink((h, w), (max(1, round(h * scale)), max(1, round(w * scale))), area=True)
    for _, _, band in Drawing(sources, params).bands(
        ("drawing",), cancelled=cancelled, progress=progress
    ):
        shrink.add(band["drawing"])
    return shrink.result()


def stack_masks(
    labels: np.ndarray | None, objects: Sequence[SceneObject] | None = None
) -> list[tuple[str, np.ndarray]]:
    """The object layers of a layered file, farthest first: the visible objects by
    name (``io.layers.object_masks``), or, with no objects, one mask per label of a
    label image ("Object 1" for label 1, ...)."""
    if objects is not None:
        from pencilstudio.io.layers import object_masks

        return object_masks(objects)
    if labels is None:
        return []
    return [(f"Object {v}", labels == v) for v in np.unique(labels) if v != 0]


def layer_stack(
    sources: Sources,
    params: Params,
    *,
    objects: Sequence[SceneObject] | None = None,
    bit_depth: int = 8,
    plain_outline: bool = False,
    cancelled: Callable[[], bool] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> LayerStack:
    """Render every layer into what a layered file holds, ready for
    :func:`~pencilstudio.io.layers.write_layers`: the drawing P (Eq. 12), T, C^gamma
    (and C itself with ``plain_outline``, which a folder of PNGs needs), D, rho, the
    photo and the object masks (:func:`stack_masks`), in integers of ``bit_depth``.

    Rendered as :func:`render` renders, in bands of rows past WHOLE_PIXELS, each
    band's floats rounded into the stack and freed: the same numbers as rounding
    the whole render's layers (a 100 MP drawing's stack is 1.1 GB at 8 bits, its
    float layers 5 GB; the photo's layer is made from the photo when written).
    The memory of the bands goes back to the system at the end (glibc would keep
    about 280 MB of a 100 MP drawing's in its heap: ``allocator.release_freed``).

    Raises
    ------
    PencilError
        For a bit depth other than 8 or 16, before anything is rendered.
    """
    from pencilstudio.allocator import release_freed
    from pencilstudio.io.layers import LayerStack

    stack = LayerStack(
        sources.image,
        gamma=params.gamma,
        bit_depth=bit_depth,
        masks=stack_masks(sources.labels, objects),
        plain_outline=plain_outline,
    )
    for y0, _, band in Drawing(sources, params).bands(
        LAYERS, rows=_band_rows(stack.shape), cancelled=cancelled, progress=progress
    ):
        stack.put(y0, band)
    release_freed()  # the bands' arrays, before the files' encoders take their own
    return stack


def project_sources(project: Project) -> Sources:
    """What a project renders from: its photo as ``load_photo`` reads the original
    file (as decoded where it can be), its texture, its objects and its rho paint
    (an editor holding the same document renders the same drawing, bit for bit)."""
    from pencilstudio.io.project import decode_photo

    return sources_from(
        decode_photo(project),
        project.params.texture,
        objects=project.objects,
        paint=project.rho_paint,
    )


def project_from(
    photo: bytes,
    photo_name: str,
    params: Params,
    paint: np.ndarray | Tiles | None,
    objects: Sequence[SceneObject],
) -> Project:
    """The project a document is saved as (the layers as arrays, or as the editor's
    tiles); a paint layer with nothing painted on it is left out (the file then
    holds no rho layer at all)."""
    from pencilstudio.core.tiles import Tiles
    from pencilstudio.io.project import Project

    tiles = paint.table.values() if isinstance(paint, Tiles) else [paint]
    if paint is not None and not any(t[..., 1].any() for t in tiles):
        paint = None
    return Project(photo, photo_name, params, paint, tuple(objects))
