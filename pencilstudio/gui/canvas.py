"""The central canvas: shows frames, zooms, pans, compares, and reports strokes.

The canvas owns no document data: it shows images it is given (the preview, the
photo at the preview's size, the rho overlay, the objects' tint) and the tiles of
a :class:`~pencilstudio.gui.board.Board` (the drawing at full resolution), and
turns mouse input into view changes or stroke signals in full-resolution image
coordinates.

It draws the preview under everything; zoomed in past the preview's scale, the
board's tiles of the view's level over it, each only while it is as new as the
preview, and as soon as they land when there is no preview yet (a photo just
opened: what they do not cover stays blank until the preview comes).
"""

from __future__ import annotations

import math

import numpy as np
from PySide6.QtCore import QPointF, QRect, QRectF, QSize, Qt, Signal
from PySide6.QtGui import QColor, QImage, QPainter, QPen, QRegion
from PySide6.QtWidgets import QSizePolicy, QWidget

from pencilstudio.gui.board import Board

ZOOM_MIN, ZOOM_MAX = 0.01, 32.0
ZOOM_STEP = math.sqrt(2.0)
SPLIT_GRAB = 6  # pixels either side of the split line that grab it
BACKGROUND = QColor(42, 42, 44)


def qimage(array: np.ndarray, fmt: QImage.Format) -> QImage:
    """Wrap a C-contiguous (h, w, 4) uint8 array without copying (keep the array)."""
    h, w = array.shape[:2]
    return QImage(array.data, w, h, array.strides[0], fmt)


class _Level:
    """One displayable image of the whole picture at some scale."""

    def __init__(self, array: np.ndarray, fmt: QImage.Format, generation: int = 0) -> None:
        self.array = np.ascontiguousarray(array)
        self.image = qimage(self.array, fmt)
        self.generation = generation
        self.width = self.array.shape[1]


class Canvas(QWidget):
    """Signals: zoomChanged(float), viewResized(int, int) in device pixels,
    viewChanged(scale, box): device pixels per photo pixel and the photo pixels
    (y0, y1, x0, x1) in view, strokeStarted(QPointF), strokeMoved(QPointF),
    strokeFinished(), in image pixels of the full-resolution photo; with the
    "select" tool selectionMade(kind, points): a drag's rectangle ("rect", its
    two corners), or a Shift-drag ("fg") or Ctrl-drag ("bg") scribble, in image
    pixels.

    ``board``: the tiles to draw past the preview's scale (none by default)."""

    zoomChanged = Signal(float)
    viewResized = Signal(int, int)
    viewChanged = Signal(float, object)
    strokeStarted = Signal(QPointF)
    strokeMoved = Signal(QPointF)
    strokeFinished = Signal()
    selectionMade = Signal(str, object)

    def __init__(self, board: Board | None = None, parent=None) -> None:
        super().__init__(parent)
        self.board = board if board is not None else Board(parent=self)
        self.board.changed.connect(self._on_board)
        self.setObjectName("canvas")
        self.setMouseTracking(True)
        self.setFocusPolicy(Qt.FocusPolicy.StrongFocus)
        self.setAttribute(Qt.WidgetAttribute.WA_OpaquePaintEvent)
        self.setSizePolicy(QSizePolicy.Policy.Expanding, QSizePolicy.Policy.Expanding)
        self.setMinimumSize(200, 150)
        self.image_size: tuple[int, int] | None = None  # (W, H) of the photo
        self.preview: _Level | None = None  # the drawing (or the view) at the preview's size
        self._overlay: _Level | None = None  # its rho overlay
        self._tint: _Level | None = None  # the objects' colours (preview size)
        self.marks: list = []  # scribbles of the selection under way, image coords
        self._before: _Level | None = None  # the photo at the preview's size
        self.zoom = 1.0
        self._center = QPointF()
        self._fit = True
        self.tool = "navigate"  # or "brush" or "select"
        self.brush_radius = 20.0  # image pixels
        self.compare = False
        self.split = 0.5  # of the width
        self.overlay_visible = False
        self.overlay_opacity = 0.5
        self._drag: tuple | None = None
        self._space = False
        self._mouse: QPointF | None = None
        self.notice = ""  # what is wrong with the picture shown ("" when nothing)
        # the picture (preview and tiles, at the view's scale) as last drawn, what of it
        # is out of date, and what it was drawn for (:meth:`_picture_key`)
        self._picture: QImage | None = None
        self._stale = QRegion()
        self._drawn_for: tuple | None = None

    def sizeHint(self) -> QSize:
        return QSize(900, 650)

    # -- content -------------------------------------------------------------------
    def set_image_size(self, width: int, height: int) -> None:
        """A new photo: forget all images, fit it to the window."""
        self.image_size = (width, height)
        self.preview = self._overlay = self._before = self._tint = None
        self.marks = []
        self.fit()

    @property
    def before_image(self) -> QImage | None:
        """The photo the before/after view compares against, at the preview's size."""
        return None if self._before is None else self._before.image

    def set_before(self, bgrx: np.ndarray) -> None:
        """The photograph at the preview's size, BGRX uint8."""
        self._before = _Level(bgrx, QImage.Format.Format_RGB32)
        self._redraw()

    def set_preview(self, generation: int, bgrx: np.ndarray, overlay: np.ndarray, box=None):
        """The preview's view (BGRX) and its rho overlay (premultiplied BGRA).

        ``box`` (y0, y1, x0, x1) in the preview's pixels: the only part that differs
        from the previous preview (None: any). What is repainted is that part and
        the tiles its generation hides or shows (drawn over one preview and not the
        other), never the tiles drawn over both: a stroke's previews zoomed in do
        not redraw every tile in view, nor does an edit's preview landing under its
        tiles.
        """
        old = self.preview
        self.preview = _Level(bgrx, QImage.Format.Format_RGB32, generation)
        self._overlay = _Level(overlay, QImage.Format.Format_ARGB32_Premultiplied, generation)
        if old is None:
            self._redraw()
            return
        if box is None:
            region = QRegion(self.rect())
        else:
            scale = self.image_size[0] / bgrx.shape[1]
            y0, y1, x0, x1 = box
            box = (y0 * scale, y1 * scale, x0 * scale, x1 * scale)
            region = QRegion(self._widget_rect(box, 2))
        lo, hi = sorted((old.generation, generation))
        both = QRegion()  # (the tiles drawn over both: as they were)
        for key, tile in self.board.tiles.items():
            if key[0] != self.board.level or tile.generation < lo:
                continue
            if tile.generation < hi:
                region += self._widget_rect(tile.box, 1)
            else:
                both += self._widget_rect(tile.box)
        self._redraw(region - both)

    def set_tint(self, bgra: np.ndarray | None) -> None:
        """The object masks in their colours (premultiplied BGRA), any size."""
        self._tint = (
            None if bgra is None else _Level(bgra, QImage.Format.Format_ARGB32_Premultiplied)
        )
        if self.overlay_visible:
            self._redraw()

    def set_notice(self, text: str) -> None:
        """Say what is wrong with the picture shown, in its corner ("" when nothing:
        e.g. "Preview only" while the full-size drawing cannot be made)."""
        if text != self.notice:
            self.notice = text
            self.update()

    def set_marks(self, marks: list) -> None:
        """Scribbles to show: (kind, [QPointF, ...]) in image pixels."""
        self.marks = list(marks)
        self.update()

    def shown_tiles(self, rect: QRectF | None = None) -> list:
        """The board's tiles drawn now (over the preview), in the photo pixels in view
        (or under ``rect``, widget pixels, and a pixel around it): those as new as the
        preview, or all of them before there is a preview."""
        box = self.view_box() if rect is None else self._photo_box(rect)
        if box is None:
            return []
        return self.board.shown(0 if self.preview is None else self.preview.generation, box)

    @property
    def pending(self) -> bool:
        """Whether part of the picture waits for the next paint to be drawn again
        (an image or a tile changed since); a preview landing under tiles that hide
        it waits for none."""
        return self._drawn_for != self._picture_key() or not self._stale.isEmpty()

    def view_box(self) -> tuple[int, int, int, int] | None:
        """The photo pixels (y0, y1, x0, x1) in view, within the photo."""
        if self.image_size is None:
            return None
        w, h = self.image_size
        a, b = self.to_image(QPointF(0, 0)), self.to_image(QPointF(self.width(), self.height()))
        x0, y0 = max(0, math.floor(a.x())), max(0, math.floor(a.y()))
        x1, y1 = min(w, math.ceil(b.x())), min(h, math.ceil(b.y()))
        return y0, max(y0, y1), x0, max(x0, x1)

    def _photo_box(self, rect: QRectF) -> tuple[int, int, int, int]:
        """The photo pixels (y0, y1, x0, x1) under the widget ``rect``, grown by a
        widget pixel (what the rounding of :meth:`_widget_rect` may move)."""
        a = self.to_image(rect.topLeft() - QPointF(1, 1))
        b = self.to_image(rect.bottomRight() + QPointF(1, 1))
        return math.floor(a.y()), math.ceil(b.y()), math.floor(a.x()), math.ceil(b.x())

    def _on_board(self, box) -> None:
        if box is None:
            self._redraw()
        elif self.image_size is not None:  # (a tile draws within its rect, clipped to it)
            self._redraw(self._widget_rect(box))

    def _emit_view(self) -> None:
        box = self.view_box()
        if box is not None:
            self.viewChanged.emit(self.zoom * self.devicePixelRatioF(), box)

    # -- view ------------------------------------------------------------------------
    def fit(self) -> None:
        """Fit the photo to the window (and keep fitting while resized)."""
        self._fit = True
        self._apply_fit()

    def _apply_fit(self) -> None:
        if self.image_size is None:
            return
        w, h = self.image_size
        zoom = min(self.width() / w, self.height() / h) * 0.98
        self._set_view(zoom, QPointF(w / 2, h / 2))

    def actual_size(self) -> None:
        """100%: one image pixel per screen pixel, about the view centre."""
        self.set_zoom(1.0 / self.devicePixelRatioF())

    def zoom_in(self) -> None:
        self.set_zoom(self.zoom * ZOOM_STEP)

    def zoom_out(self) -> None:
        self.set_zoom(self.zoom / ZOOM_STEP)

    def set_zoom(self, zoom: float, anchor: QPointF | None = None) -> None:
        """Zoom keeping the image point under ``anchor`` (widget coords) in place."""
        if self.image_size is None:
            return
        self._fit = False
        zoom = min(max(zoom, ZOOM_MIN), ZOOM_MAX)
        if anchor is None:
            anchor = QPointF(self.width() / 2, self.height() / 2)
        fixed = self.to_image(anchor)
        offset = anchor - QPointF(self.width() / 2, self.height() / 2)
        self._set_view(zoom, fixed - offset / zoom)

    def _set_view(self, zoom: float, center: QPointF) -> None:
        changed = zoom != self.zoom
        self.zoom, self._center = zoom, center
        self._redraw()
        if changed:
            self.zoomChanged.emit(zoom)
        self._emit_view()

    def pan(self, dx: float, dy: float) -> None:
        """Move the picture by (dx, dy) widget pixels."""
        self._fit = False
        self._set_view(self.zoom, self._center - QPointF(dx, dy) / self.zoom)

    def to_image(self, pos: QPointF) -> QPointF:
        """Widget coordinates to full-resolution image coordinates."""
        mid = QPointF(self.width() / 2, self.height() / 2)
        return self._center + (pos - mid) / self.zoom

    def to_widget(self, point: QPointF) -> QPointF:
        mid = QPointF(self.width() / 2, self.height() / 2)
        return mid + (point - self._center) * self.zoom

    def image_rect(self) -> QRectF:
        """Where the whole photo lies, in widget coordinates."""
        w, h = self.image_size
        return QRectF(self.to_widget(QPointF(0, 0)), self.to_widget(QPointF(w, h)))

    def _widget_rect(self, box, grow: int = 0) -> QRect:
        """The widget pixels of the photo box (y0, y1, x0, x1), its edges rounded:
        boxes that touch give rectangles that touch, neither overlapping nor apart."""
        y0, y1, x0, x1 = box
        a, b = self.to_widget(QPointF(x0, y0)), self.to_widget(QPointF(x1, y1))
        left, top = math.floor(a.x() + 0.5), math.floor(a.y() + 0.5)
        right, bottom = math.floor(b.x() + 0.5), math.floor(b.y() + 0.5)
        return QRect(left - grow, top - grow, right - left + 2 * grow, bottom - top + 2 * grow)

    # -- painting --------------------------------------------------------------------------
    def paintEvent(self, event) -> None:
        p = QPainter(self)
        try:
            self._paint(p, event.rect())
        finally:
            p.end()

    def _paint(self, p: QPainter, rect) -> None:
        """The picture as last drawn, brought up to date in ``rect``, then what is
        drawn over it (the selection, the split, the brush, the notice): a move of
        those repaints from the picture, 1:1, not from the tiles scaled."""
        picture = self._picture_now()
        stale = self._stale.intersected(QRegion(rect))
        if not stale.isEmpty():
            q = QPainter(picture)
            try:
                q.setClipRegion(stale)
                self._paint_picture(q, stale)
            finally:
                q.end()
            self._stale -= stale
        ratio = picture.devicePixelRatio()
        source = QRectF(
            rect.x() * ratio, rect.y() * ratio, rect.width() * ratio, rect.height() * ratio
        )
        p.drawImage(QRectF(rect), picture, source)
        if self.tool == "select":
            self._draw_selection(p)
        if self.compare:
            self._draw_split(p)
        if self.tool == "brush" and self._mouse is not None:
            self._draw_brush(p)
        if self.notice:
            _draw_label(p, self.notice, QPointF(10, self.height() - 10), Qt.AlignmentFlag.AlignLeft)

    def _picture_key(self) -> tuple:
        """What the whole picture depends on besides its images (the preview, the
        tiles, the photo and the tint say where they change: :meth:`_redraw`)."""
        ratio = self.devicePixelRatioF()
        split = self.split if self.compare else None
        view = (self.zoom, self._center.x(), self._center.y(), self.board.level)
        shown = (self.compare, split, self.overlay_visible, self.overlay_opacity)
        return (self.width(), self.height(), ratio, self.image_size, view, shown)

    def _picture_now(self) -> QImage:
        """The picture, all of it out of date when what it was drawn for changed."""
        key = self._picture_key()
        if key != self._drawn_for:
            ratio = key[2]
            size = QSize(round(self.width() * ratio), round(self.height() * ratio))
            if self._picture is None or self._picture.size() != size:
                self._picture = QImage(size, QImage.Format.Format_ARGB32_Premultiplied)
                self._picture.setDevicePixelRatio(ratio)
            self._stale = QRegion(self.rect())
            self._drawn_for = key
        return self._picture

    def _redraw(self, rect=None) -> None:
        """The picture changed in ``rect`` (widget pixels, a QRect or QRegion; None:
        anywhere): it is drawn again there at the next paint."""
        if rect is None:
            self._drawn_for = None
            self.update()
        else:
            self._stale += QRegion(rect).intersected(self.rect())  # (none left off it)
            self.update(rect)

    def _paint_picture(self, p: QPainter, stale: QRegion) -> None:
        """The preview and the tiles over ``stale`` (the painter clipped to it)."""
        rect = stale.boundingRect()
        p.fillRect(rect, BACKGROUND)
        if self.image_size is None:
            return
        region = self.image_rect().intersected(QRectF(rect))
        if region.isEmpty():
            return
        # (only the tiles that meet the region, not all in its bounding rectangle: the
        # tiles landing together are scattered round the view's centre)
        intersect = Qt.ClipOperation.IntersectClip
        tiles = [
            (place, t)
            for t in self.shown_tiles(region)
            if stale.intersects(place := self._widget_rect(t.box))
        ]
        under = QRegion(region.toAlignedRect())
        for place, _ in tiles:
            under -= QRegion(place)
        p.save()
        p.setClipRegion(under, intersect)  # the preview where no tile covers it
        self._draw_picture(p, region, self._before, self.preview, self._tint, self._overlay)
        p.restore()
        for place, tile in tiles:
            p.save()
            p.setClipRect(place, intersect)
            images = tile.images
            target = QRectF(place)
            self._draw_picture(
                p, target, images["before"], images["image"], images["tint"], images["overlay"]
            )
            p.restore()

    def _draw_picture(self, p: QPainter, target: QRectF, before, after, tint, overlay) -> None:
        """The photo left of the split (comparing) and the view right of it, then
        the overlays, over ``target``: of the whole picture (_Level) or of a tile
        (QImages filling ``target``)."""
        if self.compare:
            x = self.split * self.width()
            left = target.intersected(QRectF(0, 0, x, self.height()))
            right = target.intersected(QRectF(x, 0, self.width() - x, self.height()))
            self._draw(p, before, left, target)
            self._draw(p, after, right, target)
        else:
            self._draw(p, after, target, target)
        if self.overlay_visible:
            p.setOpacity(self.overlay_opacity)
            self._draw(p, tint, target, target)
            self._draw(p, overlay, target, target)
            p.setOpacity(1.0)

    def _draw(self, p: QPainter, item, part: QRectF, whole: QRectF) -> None:
        """Draw ``part`` of ``item``: a _Level of the whole picture, or a tile's
        QImage filling ``whole``."""
        if item is None or part.isEmpty():
            return
        if isinstance(item, _Level):
            image, scale = item.image, item.width / self.image_size[0]
            top_left = self.to_image(part.topLeft()) * scale
            bottom_right = self.to_image(part.bottomRight()) * scale
            source, magnified = QRectF(top_left, bottom_right), self.zoom / scale
        else:
            image, sx, sy = item, item.width() / whole.width(), item.height() / whole.height()
            source = QRectF(
                (part.left() - whole.left()) * sx,
                (part.top() - whole.top()) * sy,
                part.width() * sx,
                part.height() * sy,
            )
            magnified = 1 / sx
        # smooth unless magnified enough to show single pixels
        p.setRenderHint(QPainter.RenderHint.SmoothPixmapTransform, magnified < 2.0)
        p.drawImage(part, image, source)

    def _draw_split(self, p: QPainter) -> None:
        x = round(self.split * self.width())
        p.setPen(QPen(QColor(255, 255, 255, 220), 2))
        p.drawLine(x, 0, x, self.height())
        p.setBrush(QColor(255, 255, 255, 220))
        p.setPen(Qt.PenStyle.NoPen)
        p.drawEllipse(QPointF(x, self.height() / 2), 7, 7)
        # on plates: white text alone is lost on the light drawing
        _draw_label(p, "Before", QPointF(x - 8, 8), Qt.AlignmentFlag.AlignRight, top=True)
        _draw_label(p, "After", QPointF(x + 8, 8), Qt.AlignmentFlag.AlignLeft, top=True)

    def _draw_brush(self, p: QPainter) -> None:
        r = max(self.brush_radius * self.zoom, 1.0)
        p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        p.setBrush(Qt.BrushStyle.NoBrush)
        p.setPen(QPen(QColor(0, 0, 0, 160), 3))
        p.drawEllipse(self._mouse, r, r)
        p.setPen(QPen(QColor(255, 255, 255, 230), 1))
        p.drawEllipse(self._mouse, r, r)

    def _draw_selection(self, p: QPainter) -> None:
        p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
        p.setBrush(Qt.BrushStyle.NoBrush)
        marks = list(self.marks)
        drag = self._drag
        if drag is not None and drag[0] == "select":
            marks.append((drag[1], drag[2]))
        for kind, points in marks:
            widget = [self.to_widget(q) for q in points]
            if kind == "rect":
                rect = QRectF(widget[0], widget[-1]).normalized()
                p.setPen(QPen(QColor(0, 0, 0, 170), 3))
                p.drawRect(rect)
                p.setPen(QPen(QColor(255, 255, 255, 235), 1, Qt.PenStyle.DashLine))
                p.drawRect(rect)
                continue
            colour = QColor(60, 220, 90) if kind == "fg" else QColor(235, 60, 60)
            p.setPen(QPen(colour, 3, Qt.PenStyle.SolidLine, Qt.PenCapStyle.RoundCap))
            if len(widget) == 1:
                p.drawPoint(widget[0])
            else:
                p.drawPolyline(widget)

    def _selection_rect(self, points) -> QRect:
        """The widget pixels a selection's pens (3 px, antialiased) may cover from
        ``points[0]`` to ``points[-1]`` (image pixels): a rectangle's outline, or a
        scribble's last point, within."""
        rect = QRectF(self.to_widget(points[0]), self.to_widget(points[-1])).normalized()
        return rect.adjusted(-4, -4, 4, 4).toAlignedRect()

    def _brush_rect(self, pos: QPointF | None) -> QRectF:
        if pos is None:
            return QRectF()
        r = max(self.brush_radius * self.zoom, 1.0) + 4
        return QRectF(pos.x() - r, pos.y() - r, 2 * r, 2 * r)

    # -- input ----------------------------------------------------------------------------
    def resizeEvent(self, event) -> None:
        super().resizeEvent(event)
        if self._fit:
            self._apply_fit()
        ratio = self.devicePixelRatioF()
        self.viewResized.emit(round(self.width() * ratio), round(self.height() * ratio))
        self._emit_view()

    def _near_split(self, pos: QPointF) -> bool:
        return self.compare and abs(pos.x() - self.split * self.width()) <= SPLIT_GRAB

    def mousePressEvent(self, event) -> None:
        pos = event.position()
        button = event.button()
        if button == Qt.MouseButton.MiddleButton or (
            button == Qt.MouseButton.LeftButton
            and (self._space or self.tool == "navigate")
            and not self._near_split(pos)
        ):
            self._drag = ("pan", pos)
            self.setCursor(Qt.CursorShape.ClosedHandCursor)
        elif button == Qt.MouseButton.LeftButton and self._near_split(pos):
            self._drag = ("split",)
        elif button == Qt.MouseButton.LeftButton and self.tool == "brush" and self.image_size:
            self._drag = ("stroke",)
            self.strokeStarted.emit(self.to_image(pos))
        elif button == Qt.MouseButton.LeftButton and self.tool == "select" and self.image_size:
            mods = event.modifiers()
            kind = (
                "fg"
                if mods & Qt.KeyboardModifier.ShiftModifier
                else "bg"
                if mods & Qt.KeyboardModifier.ControlModifier
                else "rect"
            )
            start = self.to_image(pos)
            self._drag = ("select", kind, [start, start] if kind == "rect" else [start])
        else:
            return super().mousePressEvent(event)
        event.accept()

    def mouseMoveEvent(self, event) -> None:
        pos = event.position()
        old = self._mouse
        self._mouse = pos
        drag = self._drag
        if drag is not None and drag[0] == "pan":
            delta = pos - drag[1]
            self._drag = ("pan", pos)
            self.pan(delta.x(), delta.y())
        elif drag is not None and drag[0] == "split":
            self.split = min(max(pos.x() / max(self.width(), 1), 0.0), 1.0)
            self.update()
        elif drag is not None and drag[0] == "stroke":
            self.strokeMoved.emit(self.to_image(pos))
        elif drag is not None and drag[0] == "select":  # (what its pens cover, not all)
            points = drag[2]
            before = self._selection_rect(points if drag[1] == "rect" else points[-1:])
            if drag[1] == "rect":
                points[-1] = self.to_image(pos)
            else:
                points.append(self.to_image(pos))
            after = self._selection_rect(points if drag[1] == "rect" else points[-1:])
            self.update(before.united(after))
        if self.tool == "brush":
            self.update(self._brush_rect(old).united(self._brush_rect(pos)).toAlignedRect())
        self._update_cursor(pos)

    def mouseReleaseEvent(self, event) -> None:
        drag, self._drag = self._drag, None
        if drag is not None and drag[0] == "stroke":
            self.strokeFinished.emit()
        elif drag is not None and drag[0] == "select":
            self.update()
            self.selectionMade.emit(drag[1], drag[2])
        self._update_cursor(event.position())
        event.accept()

    def leaveEvent(self, event) -> None:
        if self._mouse is not None:
            self.update(self._brush_rect(self._mouse).toAlignedRect())
        self._mouse = None
        super().leaveEvent(event)

    def _update_cursor(self, pos: QPointF) -> None:
        if self._drag is not None and self._drag[0] == "pan":
            shape = Qt.CursorShape.ClosedHandCursor
        elif self._near_split(pos) or (self._drag is not None and self._drag[0] == "split"):
            shape = Qt.CursorShape.SplitHCursor
        elif self._space or self.tool == "navigate":
            shape = Qt.CursorShape.OpenHandCursor
        else:
            shape = Qt.CursorShape.CrossCursor
        self.setCursor(shape)

    def wheelEvent(self, event) -> None:
        delta = event.angleDelta()
        if event.modifiers() & Qt.KeyboardModifier.ControlModifier:
            steps = delta.y() / 120.0
            if steps:
                self.set_zoom(self.zoom * ZOOM_STEP ** (steps / 2), event.position())
        else:
            dx, dy = delta.x(), delta.y()
            if event.modifiers() & Qt.KeyboardModifier.ShiftModifier:
                dx, dy = dy, dx
            self.pan(dx / 2, dy / 2)
        event.accept()

    def keyPressEvent(self, event) -> None:
        if event.key() == Qt.Key.Key_Space and not event.isAutoRepeat():
            self._space = True
            self.setCursor(Qt.CursorShape.OpenHandCursor)
            event.accept()
            return
        super().keyPressEvent(event)

    def keyReleaseEvent(self, event) -> None:
        if event.key() == Qt.Key.Key_Space and not event.isAutoRepeat():
            self._space = False
            if self._mouse is not None:
                self._update_cursor(self._mouse)
            event.accept()
            return
        super().keyReleaseEvent(event)

    def set_tool(self, tool: str) -> None:
        """ "navigate" (left-drag pans), "brush" (left-drag paints) or
        "select" (left-drag draws a selection)."""
        self.tool = tool
        if self._mouse is not None:
            self._update_cursor(self._mouse)
        self.update()


def _draw_label(p: QPainter, text: str, anchor: QPointF, align: Qt.AlignmentFlag, top=False):
    """``text`` in white on a dark rounded plate, readable on any picture; the
    plate's bottom (``top``: its top) corner on the ``align`` side at ``anchor``."""
    metrics = p.fontMetrics()
    pad_x, pad_y = 7, 3
    width = metrics.horizontalAdvance(text) + 2 * pad_x
    height = metrics.height() + 2 * pad_y
    x = anchor.x() - width if align == Qt.AlignmentFlag.AlignRight else anchor.x()
    y = anchor.y() if top else anchor.y() - height
    plate = QRectF(x, y, width, height)
    p.setRenderHint(QPainter.RenderHint.Antialiasing, True)
    p.setPen(Qt.PenStyle.NoPen)
    p.setBrush(QColor(20, 20, 22, 190))
    p.drawRoundedRect(plate, 4, 4)
    p.setPen(QColor(255, 255, 255))
    p.drawText(plate, Qt.AlignmentFlag.AlignCenter, text)
