"""The editable model: the photo, the parameters, the hand-painted rho layer
and the depth-ordered objects.

Widgets never hold this state; they bind to it. Every change bumps a revision
number taken from one process-wide counter, so a revision names one state of a
source for good and serves as its cache key (``Sources.keys``): nothing hashes
a big array per edit, and a new photo never collides with an old one.
"""

from __future__ import annotations

import dataclasses
import functools
import itertools
import sys
import weakref
from pathlib import Path

import numpy as np
from PySide6.QtCore import QObject, QTimer, Signal

from pencilstudio.core.brush import TILE, Box, tile_box, tiles_of
from pencilstudio.core.objects import SceneObject
from pencilstudio.core.params import Params
from pencilstudio.core.pipeline import Sources
from pencilstudio.engine import project_from, sources_from
from pencilstudio.io.project import Project

_revisions = itertools.count(1)

#: a layer put back whole is copied for snapshots once the layers stay put this long (ms)
COPY_AFTER_MS = 300
#: a snapshot copies the tiles edited since the last one on the GUI thread up to this
#: many bytes (3-15 ms at 12 MP, idle to busy); more, and a job copies the layer first
GUI_COPY_BYTES = 16 << 20


@dataclasses.dataclass(frozen=True)
class Snapshot:
    """The document as it was at one moment, for work on another thread while
    editing goes on. Its paint layer and masks are read-only copies that nothing
    writes. A layer whose last copy a job still holds comes as that copy and the
    tiles edited since (:class:`_Patched`), put together where :attr:`sources` or
    :attr:`objects` is first read: in the job, not on the GUI thread."""

    unpainted: Sources  # the sources without their paint layer
    params: Params
    paint: np.ndarray | _Patched | None
    masks: tuple  # of each object: an array or a _Patched
    scene: tuple[SceneObject, ...]  # the objects, their masks live
    photo: bytes | None
    photo_name: str

    @functools.cached_property
    def sources(self) -> Sources:
        if self.paint is None:
            return self.unpainted
        return dataclasses.replace(self.unpainted, rho_paint=_array(self.paint))

    @functools.cached_property
    def objects(self) -> tuple[SceneObject, ...]:
        return tuple(
            dataclasses.replace(o, mask=_array(m))
            for o, m in zip(self.scene, self.masks, strict=True)
        )

    def project(self) -> Project:
        """The project this state saves as."""
        paint = self.sources.rho_paint
        return project_from(self.photo, self.photo_name, self.params, paint, self.objects)


@dataclasses.dataclass(frozen=True)
class _Patched:
    """A layer as an older read-only copy of it and the tiles edited since."""

    base: np.ndarray
    tiles: tuple[tuple[Box, np.ndarray], ...]

    def array(self) -> np.ndarray:
        out = self.base.copy()
        for (y0, y1, x0, x1), tile in self.tiles:
            out[y0:y1, x0:x1] = tile
        out.flags.writeable = False
        return out


def _array(layer: np.ndarray | _Patched) -> np.ndarray:
    return layer.array() if isinstance(layer, _Patched) else layer


class _Mirror:
    """A read-only copy of one layer for snapshots, kept between them: the next
    snapshot copies only the tiles edited since into it, or, while a snapshot still
    holds it (a job reading it), hands it out with copies of those tiles."""

    def __init__(self) -> None:
        self._layer = None  # a weak reference to the layer copied
        self.copy: np.ndarray | None = None
        self._dirty: set | None = set()  # tiles edited since (None: all)
        self.building = False  # a job is making the copy (:meth:`Document._copy_later`)

    @classmethod
    def of(cls, layer: np.ndarray, copy: np.ndarray) -> _Mirror:
        """The mirror of ``layer`` whose copy (read-only, equal to it) is ``copy``."""
        if copy.shape != layer.shape or copy.flags.writeable:
            raise ValueError("the copy must be read-only and of the layer's shape")
        mirror = cls()
        mirror.copy, mirror._layer = copy, weakref.ref(layer)
        return mirror

    def ready(self, layer: np.ndarray) -> bool:
        """Whether :meth:`take` costs only the tiles edited since the last copy, and
        those are at most :data:`GUI_COPY_BYTES` (a big stroke's are not)."""
        if self.copy is None or self._layer() is not layer or self._dirty is None:
            return False
        pixel = layer.nbytes // max(layer.shape[0] * layer.shape[1], 1)
        return len(self._dirty) * TILE * TILE * pixel <= GUI_COPY_BYTES

    def edited(self, box: Box | None) -> None:
        if (self.copy is None and not self.building) or self._dirty is None:
            return
        if box is None:
            self._dirty = None
        elif box[0] < box[1] and box[2] < box[3]:
            self._dirty.update(tiles_of(box))

    def take(self, layer: np.ndarray) -> np.ndarray | _Patched:
        """The layer as it is now, read-only and never written."""
        copy = self.copy
        # (held elsewhere when more than the attribute, ``copy`` and getrefcount's argument
        # refer to it: a snapshot, or a view of it, is alive)
        held = copy is not None and sys.getrefcount(copy) > 3
        if copy is None or self._layer() is not layer or (held and self._dirty is None):
            self.copy = copy = layer.copy()
            self._layer = weakref.ref(layer)
            self.building = False  # (the job's copy comes too late)
        elif held:  # (its tiles edited since stay to copy into it once it is free)
            tiles = []
            for key in sorted(self._dirty):
                box = tile_box(layer.shape, key)
                tiles.append((box, layer[box[0] : box[1], box[2] : box[3]].copy()))
            return _Patched(copy, tuple(tiles))
        else:
            copy.flags.writeable = True
            if self._dirty is None:
                np.copyto(copy, layer)
            else:
                for key in self._dirty:
                    y0, y1, x0, x1 = tile_box(layer.shape, key)
                    copy[y0:y1, x0:x1] = layer[y0:y1, x0:x1]
        self._dirty = set()
        copy.flags.writeable = False
        return copy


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

    def __init__(self, params: Params | None = None, parent=None, *, jobs=None) -> None:
        super().__init__(parent)
        self.jobs = jobs  # (Jobs) makes the copies :meth:`snapshot` would otherwise make
        self.path: Path | None = None  # the photo or project it came from
        self.project_path: Path | None = None  # where Save Project writes
        self.photo_name = ""
        self.photo_bytes: bytes | None = None  # the photo file, kept for projects
        self.image: np.ndarray | None = None
        self.params = params if params is not None else Params()
        self.paint: np.ndarray | None = None
        self.objects: tuple[SceneObject, ...] = ()  # farthest first
        self.labels: np.ndarray | None = None  # depth labels of the visible objects
        self.revision = {"image": 0, "paint": 0, "labels": 0}
        self._mirrors: dict[int, _Mirror] = {}  # the snapshots' copies, by id of the layer
        self._copy_timer = QTimer(self, singleShot=True, interval=COPY_AFTER_MS)
        self._copy_timer.timeout.connect(self._start_copy)
        self._copying = False  # a job is making copies
        self._then: list = []  # called once they have landed (:meth:`copy_now`)

    # -- queries ----------------------------------------------------------------
    @property
    def shape(self) -> tuple[int, int] | None:
        return None if self.image is None else self.image.shape[:2]

    def sources(self) -> Sources:
        """The full-resolution sources, keyed by revision."""
        return sources_from(
            self.image,
            self.params.texture,
            labels=self.labels,
            paint=self.paint,
            keys={
                "image": ("image", self.revision["image"]),
                "texture": ("texture", self.params.texture),
                "labels": ("labels", self.revision["labels"]) if self.labels is not None else None,
                "rho_paint": ("paint", self.revision["paint"]) if self.paint is not None else None,
            },
        )

    def _layers(self) -> list[np.ndarray]:
        """The layers edited in place: the object masks and the paint layer."""
        return [o.mask for o in self.objects] + ([] if self.paint is None else [self.paint])

    def snapshot(self) -> Snapshot:
        """The document as it is now (strokes keep changing the live layers in place).

        Its paint layer and masks are read-only copies that nothing writes. They are
        kept for the next snapshot, which copies only the tiles edited since
        (announced by :meth:`paint_edited` and :meth:`masks_edited`): into the last
        copy if nothing holds it any more, else beside it, put together by the job
        that reads the snapshot. An autosave or an invert costs the GUI thread what
        changed, not a copy of the layers.
        """
        layers = self._layers()
        mirrors = {id(a): self._mirrors.get(id(a)) or _Mirror() for a in layers}
        self._mirrors = mirrors  # (those of layers gone go)
        sources = dataclasses.replace(self.sources(), rho_paint=None)
        paint = None if self.paint is None else mirrors[id(self.paint)].take(self.paint)
        masks = tuple(mirrors[id(o.mask)].take(o.mask) for o in self.objects)
        return Snapshot(
            sources, self.params, paint, masks, self.objects, self.photo_bytes, self.photo_name
        )

    def settle(self) -> None:
        """Have the strokes still painted in slices (a released stroke's queue,
        :class:`~pencilstudio.gui.painting.Painter`) painted and pushed now: before
        the document is saved, exported, or left for another."""
        self.settleRequested.emit()

    def _edited(self, layers, box: Box | None) -> None:
        for layer in layers:
            mirror = self._mirrors.get(id(layer))
            if mirror is not None:
                mirror.edited(box)

    # -- edits --------------------------------------------------------------------
    def set_photo(
        self,
        image: np.ndarray,
        path: Path | None = None,
        *,
        photo_bytes: bytes | None = None,
        params: Params | None = None,
        paint: np.ndarray | None = None,
        objects: tuple = (),
        project_path: Path | None = None,
    ) -> None:
        """Start over on a photograph (float32 (H, W, 3) in [0, 1]), or on a
        project's photo with its parameters, paint and objects."""
        from pencilstudio.core.objects import labels_from_masks

        old = self.params
        if params is not None:
            self.load_texture(params.texture)  # a bad texture fails before any change
            self.params = params
        self.image = image
        self.path = Path(path) if path is not None else None
        self.project_path = project_path
        self.photo_name = self.path.name if self.path is not None else ""
        self.photo_bytes = photo_bytes
        self.paint = paint
        self._mirrors, self._then, self._copying = {}, [], False  # (a copy job's result is dropped)
        self.objects = tuple(_writable(o) for o in objects)
        self.labels = labels_from_masks(
            [o.mask for o in self.objects], [o.visible for o in self.objects]
        )
        for name in self.revision:
            self.revision[name] = next(_revisions)
        self._copy_later([o.mask for o in self.objects] + ([] if paint is None else [paint]))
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
        """The tile named by ``params.texture``."""
        return self.load_texture(self.params.texture)

    def set_params(self, params: Params) -> None:
        """Change the parameters (a bad texture file raises PencilError first)."""
        old = self.params
        if params == old:
            return
        if params.texture != old.texture:
            self.load_texture(params.texture)
        self.params = params
        self.paramsChanged.emit(old, params)

    def ensure_paint(self) -> np.ndarray:
        """The paint layer, created empty (alpha 0) on first use.

        An empty layer leaves rho as it was, so creating it is no change to
        announce; the edit that follows announces its box.
        """
        if self.paint is None:
            if self.image is None:
                raise RuntimeError("there is no photo to paint on")
            self.paint = np.zeros((*self.image.shape[:2], 2), np.float32)
            # (and an empty copy for snapshots: zero pages, no cost until painted)
            empty = np.zeros(self.paint.shape, np.float32)  # (zeros_like writes every page)
            empty.flags.writeable = False
            self._mirrors[id(self.paint)] = _Mirror.of(self.paint, empty)
        return self.paint

    def replace_paint(self, layer: np.ndarray, copy: np.ndarray | None = None) -> np.ndarray | None:
        """Make ``layer`` (float32 (H, W, 2)) the paint layer: an edit of all of it,
        by reference (no pixel copied). Returns the layer it replaces.

        Edits of the layer in place name it by identity (brush patches): they go
        on meeting the layer they were made on as long as replacing layers is
        undone in order (:class:`~pencilstudio.gui.commands.ReplacePaint`).
        ``copy``, a read-only array equal to ``layer`` that nothing else holds, is
        where the next snapshot starts from, instead of a copy made then.
        """
        old, self.paint = self.paint, layer
        h, w = layer.shape[:2]
        self.paint_edited((0, h, 0, w))
        if old is not None:
            self._mirrors.pop(id(old), None)  # (its copy is of no use now)
        if copy is not None:
            self._mirrors[id(layer)] = _Mirror.of(layer, copy)
        else:
            self._copy_later([layer])
        return old

    def _copy_later(self, layers) -> None:
        """Have a job copy the ``layers`` that have no snapshot copy (a layer put
        back whole by an undo or redo of invert or Clear, an opened project's, new
        object masks) for the next snapshot, which would otherwise copy them on the
        GUI thread (100-150 ms for a paint layer at 12 MP), once the layers stop
        changing (an undo burst copies the last ones only). Edits may write a layer
        while the job reads it: the tiles they announce meanwhile are copied again
        by that snapshot."""
        if self.jobs is None:
            return
        for layer in layers:
            mirror = self._mirrors.get(id(layer))
            if mirror is None or mirror._layer is None or mirror._layer() is not layer:
                self._to_copy(layer)
                self._copy_timer.start()

    def _to_copy(self, layer: np.ndarray) -> None:
        """A new mirror of ``layer``, its copy left to a job (a snapshot may hold the old)."""
        mirror = self._mirrors[id(layer)] = _Mirror()
        mirror._layer, mirror.building = weakref.ref(layer), True

    def copies_ready(self) -> bool:
        """Whether a :meth:`snapshot` now copies no more than the tiles edited since
        the last one (without jobs it copies on this thread, and is always ready)."""
        if self.jobs is None:
            return True
        mirrors = self._mirrors
        return all(id(a) in mirrors and mirrors[id(a)].ready(a) for a in self._layers())

    def copy_now(self, then, failed=None) -> None:
        """Have a job make the snapshot copies :meth:`copies_ready` waits for, now,
        and call ``then()`` once they have landed (not if another photo comes
        first): an invert or autosave asked meanwhile takes its snapshot then,
        instead of copying whole layers on the GUI thread (60-120 ms at 12 MP).
        If the job fails, ``failed(reason)`` instead (the jobs' ``failed`` signal
        when not given)."""
        self._then.append((then, failed))
        for layer in self._layers():
            mirror = self._mirrors.get(id(layer))
            if mirror is None or not (mirror.building or mirror.ready(layer)):
                self._to_copy(layer)
        self._copy_timer.stop()
        self._start_copy()

    def copy_first(self, then, failed=None) -> bool:
        """Whether a :meth:`snapshot` waits for a job's copies (a layer put back
        whole, or a big stroke since the last one): if so, :meth:`copy_now` makes
        them and calls ``then()``, which asks again (an invert, an autosave, a save
        or an export), or ``failed(reason)``."""
        if self.copies_ready():
            return False
        self.copy_now(then, failed)
        return True

    def _start_copy(self) -> None:
        if self._copying:  # (once it lands, what is due then)
            return
        layers = self._layers()
        due = [(a, self._mirrors[id(a)]) for a in layers if id(a) in self._mirrors]
        due = [(a, m) for a, m in due if m.building and m._layer() is a]
        if not due:
            then, self._then = self._then, []
            for call, _ in then:
                call()
            return

        def copied(copies) -> None:
            self._copying = False
            for (layer, mirror), copy in zip(due, copies, strict=True):
                if mirror.building and self._mirrors.get(id(layer)) is mirror:  # (not taken)
                    copy.flags.writeable = False
                    mirror.copy, mirror.building = copy, False
            self._start_copy()  # (those that came due meanwhile, or the calls waiting)

        def failed(message: str) -> None:
            self._copying = False  # (a snapshot copies what it finds missing itself)
            then, self._then = self._then, []  # (what waited for it does not happen)
            for report in dict.fromkeys(failed for _, failed in then if failed is not None):
                report(message)
            if any(failed is None for _, failed in then):
                self.jobs.failed.emit(message)

        self._copying = True
        self.jobs.run(lambda: [a.copy() for a, _ in due], copied, failed)

    def paint_edited(self, box: Box | None) -> None:
        """Call after changing :attr:`paint` in place inside ``box``."""
        if self.paint is not None:
            self._edited([self.paint], box)
        self.revision["paint"] = next(_revisions)
        self.paintChanged.emit(box)

    # -- objects ----------------------------------------------------------------------
    def set_objects(self, objects, box: Box | None = None, labels=None) -> None:
        """Replace the object list (SceneObject records, farthest first).

        ``box``: the lists differ in objects at the end whose pixels all lie inside
        it, and masks changed inside it only (a cut-out into a new object, and its
        undo): the labels are then rebuilt inside it only. ``labels``: those
        already made for the new list (:func:`~pencilstudio.core.objects.labels_in_box`
        in a job).
        """
        from pencilstudio.core.objects import labels_from_masks, labels_in_box

        old = [o.mask for o in self.objects if o.visible]
        self.objects = tuple(objects)
        masks = [o.mask for o in self.objects]
        visible = [o.visible for o in self.objects]
        self._edited(masks, box)  # (an undo may have swapped pixels)
        self._copy_later(masks)  # (new ones)
        shown = [o.mask for o in self.objects if o.visible]
        # (the first ones keep their ranks)
        same_ranks = all(a is b for a, b in zip(old, shown, strict=False))
        if labels is None and box is None and shown:
            labels = self._labels_kept(old, shown)
        if labels is not None:
            self.labels = labels
        elif box is None or self.labels is None or not shown or not same_ranks:
            self.labels = labels_from_masks(masks, visible)
        else:
            self.labels = labels_in_box(masks, visible, self.labels, box)
        self.revision["labels"] = next(_revisions)
        self.objectsChanged.emit(None)

    def _labels_kept(self, old: list, shown: list) -> np.ndarray | None:
        """The labels after a list edit that keeps ``old`` (the visible masks before)
        in order (a rename, a colour, a move past hidden ones: the labels as they
        are) but for one object removed or hidden (ranks shifted, and the pixels it
        held made again: 13 -> 9 ms at 12 MP with 8 objects), one moved in depth
        (ranks mapped, and its box made again), or empty ones added in front (the
        labels as they are, or zeros for the first); None after any other edit."""
        from pencilstudio.core.objects import labels_moved, labels_without

        n = len(old)
        kind = np.dtype(np.uint8 if len(shown) < 256 else np.uint16)  # (labels_from_masks)
        if self.labels is None:  # (none shown before: empty ones added, all zeros)
            if n or any(m.any() for m in shown):
                return None
            return np.zeros(shown[0].shape, kind)
        if len(shown) == n:
            ids = [id(m) for m in shown]
            if ids == [id(m) for m in old]:
                return self.labels
            i = _moved([id(m) for m in old], ids)
            if i is None:
                return None
            ranks = [0] + [ids.index(id(m)) + 1 for m in old]
            return labels_moved(self.labels, shown, ranks, old[i])
        if len(shown) > n and all(a is b for a, b in zip(old, shown, strict=False)):
            if self.labels.dtype == kind and not any(m.any() for m in shown[n:]):
                return self.labels
            return None
        if len(shown) != n - 1:
            return None
        pairs = enumerate(zip(old, shown, strict=False))
        k = next((i for i, (a, b) in pairs if a is not b), len(shown))
        if not all(a is b for a, b in zip(old[k + 1 :], shown[k:], strict=True)):
            return None
        return labels_without(self.labels, shown, k + 1, old[k])

    def masks_edited(self, box: Box | None, labels=None) -> None:
        """Call after changing object masks in place inside ``box``.

        The labels are rebuilt in the box only, into a new array: a render on a
        worker may still be reading the old one. ``labels``: those already made
        (:func:`~pencilstudio.core.objects.labels_in_box` in a job).
        """
        from pencilstudio.core.objects import labels_from_masks, labels_in_box

        masks, visible = [o.mask for o in self.objects], [o.visible for o in self.objects]
        self._edited(masks, box)
        if box is None or self.labels is None:  # (made again whole)
            labels, box = labels_from_masks(masks, visible), None
        elif labels is None:
            labels = labels_in_box(masks, visible, self.labels, box)
        self.labels = labels
        self.revision["labels"] = next(_revisions)
        self.objectsChanged.emit(box)


def _moved(old: list, new: list) -> int | None:
    """i when ``new`` is ``old`` with its item at i moved elsewhere, else None."""
    k = next((i for i, (a, b) in enumerate(zip(old, new, strict=True)) if a != b), None)
    if k is None:
        return None
    for item in (old[k], new[k]):  # (moved nearer, or farther)
        if [a for a in old if a != item] == [b for b in new if b != item]:
            return old.index(item)
    return None


def _writable(obj):
    """The object with a bool mask the editor may paint in place."""
    mask = obj.mask
    if mask.dtype == np.bool_ and mask.flags.writeable and mask.flags.c_contiguous:
        return obj
    return dataclasses.replace(obj, mask=np.ascontiguousarray(mask, dtype=bool).copy())
