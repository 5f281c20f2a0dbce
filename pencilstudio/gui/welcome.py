"""What the window shows with no photo open: Open, recent files, the sample."""

from __future__ import annotations

from pathlib import Path

from PySide6.QtCore import QSize, Qt, Signal
from PySide6.QtGui import QPainter
from PySide6.QtWidgets import (
    QApplication,
    QHBoxLayout,
    QLabel,
    QListWidget,
    QListWidgetItem,
    QPushButton,
    QStyle,
    QStyledItemDelegate,
    QVBoxLayout,
    QWidget,
)

#: the widest the column of buttons and recent files gets, px
MAX_WIDTH = 640
#: a recent file's folder, shown under its name
FOLDER_ROLE = Qt.ItemDataRole.UserRole + 1


class _RecentDelegate(QStyledItemDelegate):
    """A recent file as its name, and under it its folder in grey, shortened in
    the middle when it does not fit (the whole path is the tooltip)."""

    def sizeHint(self, option, index) -> QSize:
        line = option.fontMetrics.height()
        return QSize(option.rect.width(), 2 * line + 8)

    def paint(self, painter: QPainter, option, index) -> None:
        self.initStyleOption(option, index)
        name, folder, option.text = option.text, index.data(FOLDER_ROLE) or "", ""
        style = option.widget.style() if option.widget else QApplication.style()
        style.drawControl(QStyle.ControlElement.CE_ItemViewItem, option, painter, option.widget)
        rect, metrics = option.rect.adjusted(8, 4, -8, -4), option.fontMetrics
        palette, line = option.palette, metrics.height()
        if option.state & QStyle.StateFlag.State_Selected:
            colours = (palette.highlightedText().color(),) * 2
        else:
            colours = palette.text().color(), palette.placeholderText().color()
        painter.save()
        for k, (text, colour) in enumerate(zip((name, folder), colours, strict=True)):
            painter.setPen(colour)
            text = metrics.elidedText(text, Qt.TextElideMode.ElideMiddle, rect.width())
            painter.drawText(rect.adjusted(0, k * line, 0, 0), Qt.AlignmentFlag.AlignLeft, text)
        painter.restore()


def _home(folder: Path) -> str:
    """``folder`` with the home folder as ~ (shorter, and what people call it)."""
    try:
        return str(Path("~") / folder.relative_to(Path.home()))
    except ValueError:
        return str(folder)


class WelcomePage(QWidget):
    """Signals: openRequested(), sampleRequested(), recentChosen(str)."""

    openRequested = Signal()
    sampleRequested = Signal()
    recentChosen = Signal(str)

    def __init__(self, parent=None) -> None:
        super().__init__(parent)
        self.setObjectName("welcome")
        title = QLabel("PencilStudio")
        title.setObjectName("welcomeTitle")
        title.setAlignment(Qt.AlignmentFlag.AlignCenter)
        font = title.font()
        font.setPointSizeF(font.pointSizeF() * 2.2)
        font.setBold(True)
        title.setFont(font)
        subtitle = QLabel(
            "Turn a photograph into a colour pencil drawing.\n"
            "Open a photo, or drop one on this window."
        )
        subtitle.setAlignment(Qt.AlignmentFlag.AlignCenter)
        open_button = QPushButton("Open a photo…")
        open_button.setObjectName("openButton")
        open_button.clicked.connect(self.openRequested)
        sample = QPushButton("Try the sample photo")
        sample.setObjectName("sampleButton")
        sample.clicked.connect(self.sampleRequested)
        for button in (open_button, sample):
            button.setMinimumHeight(34)
        open_button.setDefault(True)
        self.recent_label = QLabel("Recent files")
        self.recent = QListWidget()
        self.recent.setObjectName("recent")
        self.recent.setMaximumHeight(190)
        # a long folder is shortened in its middle (the whole path is the tooltip),
        # never scrolled sideways
        self.recent.setTextElideMode(Qt.TextElideMode.ElideMiddle)
        self.recent.setHorizontalScrollBarPolicy(Qt.ScrollBarPolicy.ScrollBarAlwaysOff)
        self.recent.setUniformItemSizes(True)
        self.recent.setItemDelegate(_RecentDelegate(self.recent))
        self.recent.itemActivated.connect(
            lambda item: self.recentChosen.emit(item.data(Qt.ItemDataRole.UserRole))
        )
        self.recent.itemClicked.connect(
            lambda item: self.recentChosen.emit(item.data(Qt.ItemDataRole.UserRole))
        )
        column = QVBoxLayout()
        column.setSpacing(10)
        column.addStretch(2)
        column.addWidget(title)
        column.addWidget(subtitle)
        column.addSpacing(12)
        column.addWidget(open_button)
        column.addWidget(sample)
        column.addSpacing(12)
        column.addWidget(self.recent_label)
        column.addWidget(self.recent)
        column.addStretch(3)
        holder = QWidget()
        holder.setLayout(column)
        holder.setMinimumWidth(360)
        holder.setMaximumWidth(MAX_WIDTH)
        outer = QHBoxLayout(self)  # the column takes 3/5 of the page, up to MAX_WIDTH
        outer.addStretch(1)
        outer.addWidget(holder, 3)
        outer.addStretch(1)

    def set_recent(self, paths: list[str]) -> None:
        self.recent.clear()
        for path in paths:
            item = QListWidgetItem(Path(path).name)
            item.setData(Qt.ItemDataRole.UserRole, path)
            item.setData(FOLDER_ROLE, _home(Path(path).parent))
            item.setToolTip(path)
            self.recent.addItem(item)
        self.recent.setVisible(bool(paths))
        self.recent_label.setVisible(bool(paths))
