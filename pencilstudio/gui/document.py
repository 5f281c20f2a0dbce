"""The editable model: the photo, the parameters, the hand-painted rho layer
and the depth-ordered objects.

Widgets never hold this state; they bind to it. The rho paint and every object
mask are layers of tiles (:mod:`pencilstudio.core.tiles`), so that
:meth:`Document.snapshot` (an autosave, a save, an export, the invert, every
render request) copies tile tables, never pixels, and what it holds never
changes while editing goes on. Every change bumps a revision number taken from
one process-wide counter, so a revision names one state of a source for good and
serves as its cache key (``Sources.keys``): nothing hashes a big array per edit,
and a new photo never collides with an old one.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
from collections.abc import Mapping
from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, Signal

from pencilstudio.core.brush import Box
from pencilstudio.core.objects import SceneObject, tiled_labels
from pencilstudio.core.params import Params
from pencilstudio.core.pipeline import Pipeline, Sources
from pencilstudio.core.tiles import Layer, Tiles
from pencilstudio.engine import project_from, sources_from
from pencilstudio.io.project import Project

_revisions = itertools.count(1)


@dataclasses.dataclass(frozen=True, eq=False)
class Snapshot:
    """The document at one moment, for work on another thread while editing goes
    on: its layers as tile tables nothing changes (:class:`~pencilstudio.core.tiles.Tiles`).
    The arrays are put together where :attr:`sources` or :attr:`objects` is first
    read: in the job, not on the GUI thread."""

    image: np.ndarray | None
    texture: np.ndarray | None
    params: Params
    paint: Tiles | None
    scene: tuple[SceneObject, ...]  # the objects, their masks as Tiles
    keys: Mapping  # the sources' cache keys (``Sources.keys``)
    photo: bytes | None = None
    photo_name: str = ""

    @property
    def shown(self) -> list[Tiles]:
        """The masks of the visible objects, farthest first."""
        return [o.mask for o in self.scene if o.visible]

    @functools.cached_property
    def sources(self) -> Sources:
        """The full-resolution sources as arrays."""
        labels = tiled_labels(self.shown)
        return sources_from(
            self.image,
            self.texture,
            labels=None if labels is None else labels.tiles.array(),
            paint=None if self.paint is None else self.paint.array(),
            keys=self.keys,
        )

    @functools.cached_property
    def tile_sources(self) -> Sources:
        """The full-resolution sources with the layers as tiles: a render in bands
        or by regions reads a box of them at a time (nothing whole is made)."""
        labels = tiled_labels(self.shown)
        return sources_from(
            self.image,
            self.texture,
            labels=None if labels is None else labels.tiles,
            paint=self.paint,
            keys=self.keys,
        )

    @functools.cached_property
    def objects(self) -> tuple[SceneObject, ...]:
        """The objects with their masks as arrays."""
        return tuple(dataclasses.replace(o, mask=o.mask.array()) for o in self.scene)

    def stage_key(self, name: str) -> str:
        """The cache key of the stage ``name`` of this state (microseconds, from the
        keys): equal for two states whose ``name`` layer is the same, as a kappa
        edit leaves rho."""
        return Pipeline.stage_keys(Sources(self.image, keys=self.keys), self.params)[name]

    def project(self) -> Project:
        """The project this state saves as (its layers' tiles, written as they are)."""
        return project_from(self.photo, self.photo_name, self.params, self.paint, self.scene)


class Document(QObject):
    """One photo being edited.

    Signals
    -------
    photoChanged()
    paramsChanged(Params old, Params new)
    paintChanged(box or None)   full-resolution box that changed; None: all of it
    objectsChanged(box or None) object masks changed inside box; None: the list
                                itself (names, order, visibility, colours) or all
    settleRequested()           strokes still painted in slices should finish now
                                (:meth:`settle`)
    """

    photoChanged = Signal()
    paramsChanged = Signal(object, object)
    paintChanged = Signal(object)
    objectsChanged = Signal(object)
    settleRequested = Signal()

    def __init__(self, params: Params | None = None, parent=None) -> None:
        super().__init__(parent)
        self.path: Path | None = None  # the photo or project it came from
        self.project_path: Path | None = None  # where Save Project writes
        self.photo_name = ""
        self.photo_bytes: bytes | None = None  # the photo file, kept for projects
        self.image: np.ndarray | None = None
        self.params = params if params is not None else Params()
        self.paint: Layer | None = None
        self.objects: tuple[SceneObject, ...] = ()  # farthest first, masks as Layers
        self.revision = {"image": 0, "paint": 0, "labels": 0}
        self._texture: tuple[str, np.ndarray | None] | None = None  # (spec, its tile)

    # -- queries ----------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int] | None:
        return None if self.image is None else self.image.shape[:2]

    @property
    def has_labels(self) -> bool:
        """Whether visible objects decide rho (the sources have labels)."""
        return any(o.visible for o in self.objects)

    def snapshot(self) -> Snapshot:
        """The document as it is now: its layers' tile tables (microseconds at any
        size), never changed by the edits that follow."""
        shown = self.has_labels
        keys = {
            "image": ("image", self.revision["image"]),
            "texture": ("texture", self.params.texture),
            "labels": ("labels", self.revision["labels"]) if shown else None,
            "rho_paint": ("paint", self.revision["paint"]) if self.paint is not None else None,
        }
        scene = tuple(dataclasses.replace(o, mask=o.mask.snapshot()) for o in self.objects)
        paint = None if self.paint is None else self.paint.snapshot()
        texture = None if self.image is None else self.texture
        return Snapshot(
            self.image, texture, self.params, paint, scene, keys, self.photo_bytes, self.photo_name
        )

    def sources(self) -> Sources:
        """The full-resolution sources as arrays, made now (a job reads a
        :meth:`snapshot`'s instead)."""
        return self.snapshot().sources

    def settle(self) -> None:
        """Have the strokes still painted in slices (a released stroke's queue,
        :class:`~pencilstudio.gui.painting.Painter`) painted and pushed now: before
        the document is saved, exported, inverted, or left for another."""
        self.settleRequested.emit()

    # -- edits --------------------------------------------------------------------
    def set_photo(
        self,
        image: np.ndarray,
        path: Path | None = None,
        *,
        photo_bytes: bytes | None = None,
        params: Params | None = None,
        paint: np.ndarray | Tiles | None = None,
        objects: tuple = (),
        project_path: Path | None = None,
    ) -> None:
        """Start over on a photograph ((H, W, 3) float32 in [0, 1], or uint8 /
        uint16 as ``io.images.load_photo`` decodes it), or on a
        project's photo with its parameters, paint and objects (masks as arrays or
        :class:`~pencilstudio.core.tiles.Tiles`)."""
        old = self.params
        if params is not None:
            self.load_texture(params.texture)  # a bad texture fails before any change
            self.params = params
        self._texture = None  # (read again for a new photo: the file may have changed)
        self.image = image
        self.path = Path(path) if path is not None else None
        self.project_path = project_path
        self.photo_name = self.path.name if self.path is not None else ""
        self.photo_bytes = photo_bytes
        self.paint = None if paint is None else layer_of(paint)
        self.objects = tuple(dataclasses.replace(o, mask=layer_of(o.mask, bool)) for o in objects)
        for name in self.revision:
            self.revision[name] = next(_revisions)
        self.photoChanged.emit()
        if self.params != old:
            self.paramsChanged.emit(old, self.params)

    @staticmethod
    def load_texture(spec: str) -> np.ndarray | None:
        """The texture tile for a ``Params.texture`` value (cached by io.textures).

        Raises PencilError for an unreadable file, before any state changes.
        """
        from pencilstudio.io.textures import load_texture

        return load_texture(spec)

    @property
    def texture(self) -> np.ndarray | None:
        """The tile named by ``params.texture``, read once for each setting (and
        photo): every edit's snapshot takes it, and each read asks the file system
        (the bundled folder listed, the path resolved) in a dozen calls that let go
        of the GIL, which the GUI thread then waits to take back from a render."""
        spec = self.params.texture
        if self._texture is None or self._texture[0] != spec:
            self._texture = (spec, self.load_texture(spec))
        return self._texture[1]

    def set_params(self, params: Params) -> None:
        """Change the parameters (a bad texture file raises PencilError first)."""
        old = self.params
        if params == old:
            return
        if params.texture != old.texture:
            self.load_texture(params.texture)
        self.params = params
        self.paramsChanged.emit(old, params)

    def ensure_paint(self) -> Layer:
        """The paint layer, created empty (alpha 0) on first use.

        An empty layer leaves rho as it was, so creating it is no change to
        announce; the edit that follows announces its box.
        """
        if self.paint is None:
            if self.image is None:
                raise RuntimeError("there is no photo to paint on")
            self.paint = Layer((*self.image.shape[:2], 2), np.float32)
        return self.paint

    def paint_edited(self, box: Box | None) -> None:
        """Call after changing :attr:`paint`'s tiles inside ``box``."""
        self.revision["paint"] = next(_revisions)
        self.paintChanged.emit(box)

    # -- objects ----------------------------------------------------------------------
    def set_objects(self, objects, box: Box | None = None) -> None:
        """Replace the object list (SceneObject records, farthest first, their masks
        Layers; masks are shared between lists, never copied).

        ``box``: masks' tiles changed too, inside it (a cut-out into a new object,
        and its undo).
        """
        shown = [id(o.mask) for o in self.objects if o.visible]
        self.objects = tuple(objects)
        if box is not None or shown != [id(o.mask) for o in self.objects if o.visible]:
            self.revision["labels"] = next(_revisions)
        self.objectsChanged.emit(None)

    def masks_edited(self, box: Box | None) -> None:
        """Call after changing object masks' tiles inside ``box``."""
        self.revision["labels"] = next(_revisions)
        self.objectsChanged.emit(box)


def layer_of(value, dtype=None) -> Layer:
    """A layer holding ``value`` (an array or Tiles; a Layer is taken as it is)."""
    if isinstance(value, Layer):
        return value
    if isinstance(value, Tiles):
        return Layer(value.shape, value.dtype, value)
    array = np.asarray(value, dtype)
    return Layer.from_array(array)
