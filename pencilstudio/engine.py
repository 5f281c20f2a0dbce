"""The engine: the one way from a photograph and its masks to a drawing and its layers.

The command line, the Python API, the editor (its preview and full-size renders,
exports and projects) and the benchmarks all render through these functions, so a
drawing is made the same way whichever face asked for it::

    sources = sources_from(image, params.texture, objects=objects, paint=paint)
    layers = render(sources, params, ("drawing",))         # one pipeline run
    stack = layer_stack(sources, params, objects=objects)  # what a layered file holds

    sources = project_sources(project)                     # a .pencil file renders so
    project = project_from(photo, name, params, paint, objects)  # a document saves so
"""

from __future__ import annotations

import uuid
from collections.abc import Callable, Hashable, Mapping, Sequence

import numpy as np

from pencilstudio.core.objects import SceneObject, labels_from_masks
from pencilstudio.core.params import Params
from pencilstudio.core.pipeline import LAYERS, SOURCES, Pipeline, Sources
from pencilstudio.errors import PencilError
from pencilstudio.io.layers import LayerStack, object_masks
from pencilstudio.io.project import Project, decode_photo
from pencilstudio.io.textures import load_texture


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
    image : (H, W, 3) float32 ndarray
        The photograph in [0, 1] (``api.as_image`` converts other arrays).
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
        labels = labels_from_masks([o.mask for o in objects], [o.visible for o in objects])
    elif labels is not None and labels.shape != hw:
        raise PencilError(
            f"the object labels are {labels.shape[1::-1]} but the image is {hw[::-1]}"
        )
    if isinstance(texture, str):
        texture = load_texture(texture)
    if keys is None:
        keys = {name: uuid.uuid4().hex for name in SOURCES}
    return Sources(image, texture, labels, paint, keys=keys)


def render(
    sources: Sources,
    params: Params,
    outputs: tuple[str, ...] = LAYERS,
    *,
    pipeline: Pipeline | None = None,
    cancelled: Callable[[], bool] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> dict[str, np.ndarray | None]:
    """Render the named layers (``Pipeline.run``; ``rho`` is None when it is 1 everywhere).

    ``pipeline`` is one whose cache to reuse (the editor's full-size pipe); by default
    a one-shot pipeline frees each intermediate as soon as it has been used.
    """
    pipeline = pipeline if pipeline is not None else Pipeline(cache_bytes=0)
    return pipeline.run(sources, params, outputs, cancelled=cancelled, progress=progress)


def stack_masks(
    labels: np.ndarray | None, objects: Sequence[SceneObject] | None = None
) -> list[tuple[str, np.ndarray]]:
    """The object layers of a layered file, farthest first: the visible objects by
    name (``io.layers.object_masks``), or, with no objects, one mask per label of a
    label image ("Object 1" for label 1, ...)."""
    if objects is not None:
        return object_masks(objects)
    if labels is None:
        return []
    return [(f"Object {v}", labels == v) for v in np.unique(labels) if v != 0]


def layer_stack(
    sources: Sources,
    params: Params,
    *,
    objects: Sequence[SceneObject] | None = None,
    pipeline: Pipeline | None = None,
    cancelled: Callable[[], bool] | None = None,
    progress: Callable[[str, int, int], None] | None = None,
) -> LayerStack:
    """Render every layer, ready for :func:`~pencilstudio.io.layers.write_layers`:
    the drawing P (Eq. 12), T, C, D, rho, the photo and the object masks
    (:func:`stack_masks`)."""
    layers = render(sources, params, pipeline=pipeline, cancelled=cancelled, progress=progress)
    return LayerStack.from_arrays(
        layers,
        photo=sources.image,
        gamma=params.gamma,
        masks=stack_masks(sources.labels, objects),
    )


def project_sources(project: Project) -> Sources:
    """What a project renders from: its photo as ``load_image`` reads the original
    file, its texture, its objects and its rho paint (an editor holding the same
    document renders the same drawing, bit for bit)."""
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
    paint: np.ndarray | None,
    objects: Sequence[SceneObject],
) -> Project:
    """The project a document is saved as; a paint layer with nothing painted on it
    is left out (the file then holds no rho layer at all)."""
    if paint is not None and not paint[..., 1].any():
        paint = None
    return Project(photo, photo_name, params, paint, tuple(objects))
