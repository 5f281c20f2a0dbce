"""What Help > About says: the version, the paper, and the licences of the bundled parts.

Qt-free, so the command line, the tests and the packaging scripts can use it too; the
editor shows :func:`about_html` in its About dialog.
"""

from __future__ import annotations

import html
from dataclasses import dataclass
from pathlib import Path

import pencilstudio
from pencilstudio.paths import resources_dir

APP_NAME = "PencilStudio"
APP_ID = "io.github.pencilstudio.PencilStudio"  # the .desktop / AppStream id
HOMEPAGE = "https://github.com/pencilstudio/pencilstudio"
ISSUES_URL = f"{HOMEPAGE}/issues"  # where a bug is reported (the AppStream bugtracker)
ICON_SIZES = (16, 32, 48, 64, 128, 256, 512)

PAPER_AUTHORS = "Dong Wang, Guiqing Li, Chengying Gao, Shengwu Fu, Yun Liang"
PAPER_TITLE = "Feature-preserving color pencil drawings from photographs"
PAPER_DOI = "10.1007/s41095-022-0320-6"
CITATION = (
    f"{PAPER_AUTHORS}. {PAPER_TITLE}. "
    f"Computational Visual Media, vol. 9, no. 4, pp. 807-825, 2023. "
    f"https://doi.org/{PAPER_DOI}"
)


@dataclass(frozen=True)
class Component:
    """A part that PencilStudio ships or uses, and its licence."""

    name: str
    licence: str
    role: str


COMPONENTS = (
    Component("PencilStudio", "MIT", "this program"),
    Component("Python", "PSF-2.0", "the interpreter, shipped in the Linux bundle"),
    Component(
        "PySide6 / Qt 6",
        "LGPL-3.0",
        "the editor's interface; linked dynamically, so you may replace it",
    ),
    Component("OpenCV", "Apache-2.0", "image processing"),
    Component("NumPy", "BSD-3-Clause", "arrays"),
    Component("Pillow", "MIT-CMU (HPND)", "image files"),
    Component("simplejpeg", "MIT", "JPEG headers; ships libjpeg-turbo (IJG, BSD-3-Clause)"),
    Component("tifffile", "BSD-3-Clause", "TIFF files"),
    Component("imagecodecs", "BSD-3-Clause", "TIFF compressions"),
    Component("psd-tools", "MIT", "layered PSD export"),
    Component("attrs", "MIT", "used by psd-tools"),
    Component("psdtags", "BSD-3-Clause", "Photoshop layers in TIFF export"),
    Component("superqt", "BSD-3-Clause", "editor widgets"),
    Component("QtPy", "MIT", "used by superqt"),
    Component("Pygments", "BSD-2-Clause", "used by superqt"),
    Component("typing_extensions", "PSF-2.0", "used by superqt"),
    Component("scikit-image", "BSD-3-Clause", "tests and example pictures only, not shipped"),
    Component(
        "Sample photograph (resources/sample.jpg)",
        "CC0-1.0",
        '"Coffee cup" by Rachel Michetti, courtesy of Pikolo Espresso Bar',
    ),
    Component("Pencil textures and icon", "MIT", "this project's own"),
)


def icon_paths() -> dict[int, Path]:
    """The application icon's PNGs by size in pixels (for ``QIcon.addFile``)."""
    icons = resources_dir() / "icons"
    return {size: icons / f"pencilstudio-{size}.png" for size in ICON_SIZES}


def about_text() -> str:
    """The About text as plain text: name and version, the paper, the licences."""
    lines = [
        f"{APP_NAME} {pencilstudio.__version__}",
        "Turns photographs into colour pencil drawings.",
        "",
        "It implements:",
        f"  {CITATION}",
        "",
        "Licences:",
    ]
    lines += [f"  {c.name}: {c.licence} ({c.role})" for c in COMPONENTS]
    return "\n".join(lines) + "\n"


def about_html() -> str:
    """The About text as Qt rich text, for ``QMessageBox.about`` or a ``QLabel``."""
    e = html.escape
    rows = "".join(
        f"<tr><td>{e(c.name)}</td><td>{e(c.licence)}</td><td>{e(c.role)}</td></tr>"
        for c in COMPONENTS
    )
    url = f"https://doi.org/{PAPER_DOI}"
    return (
        f"<h3>{APP_NAME} {e(pencilstudio.__version__)}</h3>"
        "<p>Turns photographs into colour pencil drawings.</p>"
        f"<p>It implements: {e(PAPER_AUTHORS)}. <i>{e(PAPER_TITLE)}</i>. "
        "Computational Visual Media, vol. 9, no. 4, pp. 807-825, 2023. "
        f'<a href="{url}">{url}</a></p>'
        f'<p><b>Licences</b></p><table cellspacing="0" cellpadding="2">{rows}</table>'
    )
