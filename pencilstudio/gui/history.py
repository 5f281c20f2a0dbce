"""The undo history's memory: steps far from the undo index are kept packed.

Undo steps keep the values their edit replaced (:class:`~pencilstudio.core.brush.Patch`
tiles, a whole paint layer), and over a long session they hold more than the
render caches: a 2000 px erase or a Clear ρ on a 12 MP photo keeps 100 MB.
Those values are mostly one value or a few with soft edges, so
:class:`Packed` keeps them byte-shuffled and LZ4-compressed (Blosc), a few
percent of their size.

:class:`History` watches the stack. Once the steps more than :data:`NEAR` away
from the index hold over :data:`PACK_ABOVE` bytes unpacked, a job packs them,
and it unpacks the steps that come near as the index moves, so a single undo or
redo never waits for unpacking; a burst that reaches further unpacks as it
swaps. The job only reads; the GUI thread keeps its result unless the step was
undone or redone meanwhile (``Patch.converted`` / ``Patch.keep``).
"""

from __future__ import annotations

import functools

import numpy as np
import shiboken6
from PySide6.QtCore import QObject, QTimer
from PySide6.QtGui import QUndoStack

from pencilstudio.gui.commands import ReplacePaint
from pencilstudio.gui.jobs import Jobs

#: steps either side of the undo index kept as arrays
NEAR = 2
#: unpacked bytes of the far steps that make packing worth a job
PACK_ABOVE = 32 << 20
#: the stack settles this long (ms) before a job looks at it
SETTLE_MS = 250
#: far steps kept as arrays up to this many bytes before a job packs them without
#: waiting for the stack to settle: an undo burst unpacks step after step (it held
#: 1 GB of arrays, two thirds of the way through 20 undos of 12 MP edits)
BURST_BYTES = 256 << 20


@functools.cache
def _blosc():
    """Blosc, imported when first needed, in a job (30 ms: unittest, subprocess)."""
    import blosc

    blosc.set_releasegil(True)  # the GUI thread runs while a job packs
    blosc.set_nthreads(1)  # (a job at background priority: no threads at normal priority)
    return blosc


class Packed:
    """An array kept byte-shuffled and LZ4-compressed; :meth:`unpack` gives it back
    bit for bit.

    Examples
    --------
    >>> layer = np.zeros((512, 512, 2), np.float32)
    >>> layer[100:140, 50:90] = 0.5
    >>> kept = Packed(layer)
    >>> kept.nbytes < layer.nbytes // 100
    True
    >>> bool(np.array_equal(kept.unpack(), layer))
    True
    """

    __slots__ = ("shape", "dtype", "data")

    def __init__(self, array: np.ndarray) -> None:
        blosc = _blosc()
        array = np.ascontiguousarray(array)
        self.shape, self.dtype = array.shape, array.dtype
        self.data = blosc.compress(
            array.reshape(-1).view(np.uint8),
            typesize=array.itemsize,
            clevel=5,
            shuffle=blosc.SHUFFLE,
            cname="lz4",
        )

    @property
    def nbytes(self) -> int:
        return len(self.data)

    def unpack(self) -> np.ndarray:
        out = np.empty(self.shape, self.dtype)
        _blosc().decompress_ptr(self.data, out.ctypes.data)
        return out


def packed(value):
    """``value`` packed, or as it is when it is packed already, too large for one
    Blosc buffer (2 GB), or would not shrink to half."""
    if not isinstance(value, np.ndarray) or value.nbytes > _blosc().MAX_BUFFERSIZE:
        return value
    kept = Packed(value)
    return kept if kept.nbytes < value.nbytes // 2 else value


def unpacked(value):
    """``value`` as an array."""
    return value if isinstance(value, np.ndarray) else value.unpack()


def _held(command) -> list:
    """The patches an undo step keeps (none for a step without ``held()``)."""
    held = getattr(command, "held", None)
    return held() if held is not None else []


def _convert(patches, layers) -> tuple[list, list]:
    """The patches' values and the layers through their conversions (packed or
    unpacked), for :meth:`History._keep`; it only reads, so a job may run it."""
    return (
        [(patch, convert, patch.converted(convert)) for patch, convert in patches],
        [(command, layer, convert, convert(layer)) for command, layer, convert in layers],
    )


class History(QObject):
    """Keeps the undo steps far from the index packed, the near ones as arrays.

    Two kinds of steps keep values: those with ``held()``, the patches of an edit
    made in place (:class:`~pencilstudio.core.brush.Patch`), and
    :class:`~pencilstudio.gui.commands.ReplacePaint`, a whole layer. The patches
    of the strokes made on that layer name it by identity, so when it is packed
    they are made to name the packed value, and the array it unpacks to when it
    comes back (``Patch.rebind``): no stroke is ever undone on it meanwhile, as
    the layer is not the document's until its step is undone or redone.

    Parameters
    ----------
    stack : QUndoStack
    jobs : Jobs
        Runs the packing.
    """

    def __init__(self, stack: QUndoStack, jobs: Jobs, parent=None) -> None:
        super().__init__(parent)
        self.stack = stack
        self.jobs = jobs
        self._busy = False
        self._unpackable = 0  # far bytes the last job left as arrays (they would not shrink)
        self._timer = QTimer(self, singleShot=True, interval=SETTLE_MS)
        self._timer.timeout.connect(self.update)
        stack.indexChanged.connect(self._moved)

    def _moved(self, _index: int) -> None:
        if not shiboken6.isValid(self.stack):  # (cleared as it goes)
            return
        self._timer.start()
        if self._bursting():
            self.update()

    def _bursting(self) -> bool:
        """Whether the far steps keep over :data:`BURST_BYTES` as arrays (an undo burst)."""
        return self._split()[2] > self._unpackable + BURST_BYTES

    def _commands(self):
        return (self.stack.command(i) for i in range(self.stack.count()))

    def steps(self):
        """(index, patch) of each patch the steps keep."""
        for i, command in enumerate(self._commands()):
            for patch in _held(command):
                yield i, patch

    def plan(self) -> tuple[list, list]:
        """What to convert now: ([(patch, packed or unpacked)],
        [(ReplacePaint, its layer, packed or unpacked)])."""
        near, far, far_raw = self._split()
        if far_raw <= self._unpackable + PACK_ABOVE:
            return near
        return near[0] + far[0], near[1] + far[1]

    def _split(self) -> tuple[tuple, tuple, int]:
        """(near, far, far_raw): what to unpack near the undo index, what to pack
        far from it (as :meth:`plan`), and the bytes far steps keep as arrays."""
        index = self.stack.index()
        near, far, far_raw = ([], []), ([], []), 0
        for i, command in enumerate(self._commands()):
            is_near = index - NEAR <= i < index + NEAR
            for patch in _held(command):
                if is_near and patch.packed:
                    near[0].append((patch, unpacked))
                elif not is_near and patch.raw_bytes:
                    far[0].append((patch, packed))
                    far_raw += patch.raw_bytes
            if isinstance(command, ReplacePaint) and command.other is not None:
                layer = command.other
                if is_near and not isinstance(layer, np.ndarray):
                    near[1].append((command, layer, unpacked))
                elif not is_near and isinstance(layer, np.ndarray):
                    far[1].append((command, layer, packed))
                    far_raw += layer.nbytes
        return near, far, far_raw

    def update(self) -> None:
        """Start a job for :meth:`plan`, or look again later while one runs."""
        if self._busy:
            self._timer.start()
            return
        patches, layers = self.plan()
        if not patches and not layers:
            return
        self._busy = True

        def done(results):
            self._busy = False
            self._unpackable = self._keep(results)
            if self._bursting():  # (the steps it went past meanwhile)
                self.update()

        def failed(_message):
            self._busy = False

        # (unbound: a job of a stack since cleared still ends, and keeps nothing that matters)
        self.jobs.run(lambda: _convert(patches, layers), done, failed, bound=False)

    def _keep(self, results) -> int:
        """Put in what :func:`_convert` made (where it is still current); the far
        bytes left as arrays (they would not pack)."""
        left = 0
        for patch, convert, converted in results[0]:
            patch.keep(converted)
            if convert is packed and converted is not None:
                left += sum(v.nbytes for v in converted[1] if isinstance(v, np.ndarray))
        for command, layer, convert, value in results[1]:
            if command.other is layer and value is not layer:  # (not exchanged meanwhile)
                self._rebind(layer, value)
                command.other = value
                command.restore = self.restore
            elif convert is packed and value is layer:
                left += layer.nbytes
        return left

    def prepare(self, command) -> None:
        """Before ``command`` is undone or redone: what it keeps packed is unpacked
        by a job while the window goes on painting (``Jobs.result``: input waits),
        not by its swap on the GUI thread -- a whole layer takes 25 ms, and 50-130
        ms while renders run, at 12 MP. Call it where nothing can land between it
        and the undo (``EditQueue.holding``).

        When the far steps keep over twice :data:`BURST_BYTES` as arrays (the
        packing jobs fell behind a burst: under a load from other programs, 3.3 GB
        at 12 MP), the same job packs them first: the undo waits, memory stays put."""
        patches = [p for p in _held(command) if p.packed]
        layer = command.other if isinstance(command, ReplacePaint) else None
        if isinstance(layer, np.ndarray):  # (not packed)
            layer = None
        _, far, far_raw = self._split()
        if far_raw <= self._unpackable + 2 * BURST_BYTES:
            far = ([], [])
        if not patches and layer is None and not any(far):
            return

        def work():
            packs = _convert(*far)
            forms = [(patch, patch.converted(unpacked)) for patch in patches]
            return forms, None if layer is None else layer.unpack(), packs

        try:
            forms, value, packs = self.jobs.result(work, quick=0.005)
        except Exception:  # (out of memory: the swap tries again, and says so)
            return
        if any(far):
            self._unpackable = self._keep(packs)
        for patch, form in forms:
            patch.keep(form)
        if value is not None and command.other is layer:
            self._rebind(layer, value)
            command.other = value

    def restore(self, value: Packed) -> np.ndarray:
        """A packed layer as an array, now (an undo burst reached it), renamed in
        the patches that name it."""
        layer = value.unpack()
        self._rebind(value, layer)
        return layer

    def _rebind(self, old, new) -> None:
        for _i, patch in self.steps():
            patch.rebind(old, new)

    @property
    def held_bytes(self) -> tuple[int, int]:
        """(as arrays, packed) bytes the steps keep."""
        raw = total = 0
        for _i, patch in self.steps():
            raw += patch.raw_bytes
            total += patch.nbytes
        for command in self._commands():
            if isinstance(command, ReplacePaint) and command.other is not None:
                is_array = isinstance(command.other, np.ndarray)
                raw += command.other.nbytes if is_array else 0
                total += command.other.nbytes
        return raw, total - raw
