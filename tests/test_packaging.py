"""Packaging: the desktop entry, the AppStream metainfo, the icon, the wheel's resources,
the PyInstaller spec and the About text.

The files are parsed here; the freedesktop validators (desktop-file-validate,
appstreamcli) run in packaging/build.sh, and the wheel itself is built and installed by
packaging/ci-wheel.sh (an isolated build needs the network for hatchling).
"""

from __future__ import annotations

import ast
import configparser
import importlib.util
import os
import subprocess
import sys
import tomllib
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

import pencilstudio
from pencilstudio import about

os.environ.setdefault("QT_QPA_PLATFORM", "offscreen")

ROOT = Path(__file__).resolve().parent.parent
PACKAGING = ROOT / "packaging"
ICONS = ROOT / "resources" / "icons"
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
DESKTOP = PACKAGING / f"{about.APP_ID}.desktop"
METAINFO = PACKAGING / f"{about.APP_ID}.metainfo.xml"

# Desktop Entry Specification 1.5, the keys an application entry may use
DESKTOP_KEYS = set(
    "Type Version Name GenericName NoDisplay Comment Icon Hidden OnlyShowIn NotShowIn"
    " DBusActivatable TryExec Exec Path Terminal Actions MimeType Categories Implements"
    " Keywords StartupNotify StartupWMClass PrefersNonDefaultGPU SingleMainWindow".split()
)


def desktop_entry() -> configparser.SectionProxy:
    parser = configparser.ConfigParser(interpolation=None, strict=True)
    parser.optionxform = str  # keys are case-sensitive
    parser.read_string(DESKTOP.read_text(encoding="utf-8"), source=str(DESKTOP))
    assert parser.sections() == ["Desktop Entry"]
    return parser["Desktop Entry"]


def test_desktop_entry_has_the_required_keys():
    entry = desktop_entry()
    assert set(entry) <= DESKTOP_KEYS, f"unknown keys: {set(entry) - DESKTOP_KEYS}"
    assert entry["Type"] == "Application"
    assert entry["Name"] == about.APP_NAME
    assert entry["Icon"] == about.APP_ID
    assert entry["Terminal"] == "false"
    assert entry["Exec"].split() == [*PYPROJECT["project"]["scripts"], "%f"]
    assert entry["TryExec"] == entry["Exec"].split()[0]


@pytest.mark.parametrize("key", ["Categories", "Keywords", "MimeType"])
def test_desktop_entry_lists_end_with_a_semicolon(key):
    value = desktop_entry()[key]
    assert value.endswith(";") and ";;" not in value


def test_desktop_entry_is_a_graphics_application_that_opens_photos():
    entry = desktop_entry()
    categories = entry["Categories"].split(";")[:-1]
    assert categories[0] == "Graphics" and "RasterGraphics" in categories
    assert {"image/jpeg", "image/png", "image/tiff"} <= set(entry["MimeType"].split(";"))


def metainfo() -> ET.Element:
    return ET.parse(METAINFO).getroot()


def test_metainfo_names_the_application_and_its_licences():
    root = metainfo()
    assert root.tag == "component" and root.get("type") == "desktop-application"
    assert root.findtext("id") == about.APP_ID
    assert root.findtext("name") == about.APP_NAME
    assert root.findtext("metadata_license") == "CC0-1.0"
    assert root.findtext("project_license") == PYPROJECT["project"]["license"]
    summary = root.findtext("summary")
    assert summary == desktop_entry()["Comment"]
    assert not summary.endswith(".")
    assert len(root.findall("description/p")) >= 1


def test_metainfo_points_at_the_desktop_entry_icon_and_binary():
    root = metainfo()
    launchable = root.find("launchable")
    assert launchable.get("type") == "desktop-id" and launchable.text == DESKTOP.name
    assert root.find("icon").get("type") == "stock"
    assert root.findtext("icon") == about.APP_ID
    assert [b.text for b in root.findall("provides/binary")] == [*PYPROJECT["project"]["scripts"]]
    assert root.find("content_rating").get("type") == "oars-1.1"


def test_metainfo_newest_release_is_this_version():
    releases = metainfo().findall("releases/release")
    assert releases, "no <release> in the metainfo"
    assert releases[0].get("version") == PYPROJECT["project"]["version"]
    assert pencilstudio.__version__ == PYPROJECT["project"]["version"]


def load_script(path: Path):
    """A script that is not in a package, imported as a module."""
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def qimage_rgba(image) -> np.ndarray:
    from PySide6.QtGui import QImage

    image = image.convertToFormat(QImage.Format.Format_RGBA8888)
    h, w = image.height(), image.width()
    rows = np.frombuffer(image.constBits(), np.uint8).reshape(h, image.bytesPerLine())
    return rows[:, : w * 4].reshape(h, w, 4).astype(np.int16)


def test_icon_svg_is_square():
    root = ET.parse(ICONS / "pencilstudio.svg").getroot()
    x, y, w, h = map(float, root.get("viewBox").split())
    assert (x, y) == (0, 0) and w == h


@pytest.mark.parametrize("size", about.ICON_SIZES)
def test_icon_png_matches_the_svg(qapp, size):
    from PySide6.QtGui import QImage

    render = load_script(ICONS / "render.py")
    path = about.icon_paths()[size]
    assert path == render.png_path(size) and path.is_file(), f"{path} is missing"
    png = QImage(str(path))
    assert (png.width(), png.height()) == (size, size)
    assert png.hasAlphaChannel()
    stored, fresh = qimage_rgba(png), qimage_rgba(render.render(size))
    diff = np.abs(stored - fresh)
    # regenerate with `python resources/icons/render.py` after editing the SVG
    assert diff.max() <= 16 and diff.mean() <= 0.5, f"{path.name} is out of date"
    # the paper sheet is opaque in the middle, the corners are transparent
    assert stored[size // 2, size // 2, 3] == 255 and stored[0, 0, 3] == 0


def test_wheel_and_sdist_take_the_resources():
    hatch = PYPROJECT["tool"]["hatch"]["build"]["targets"]
    assert hatch["wheel"]["force-include"]["resources"] == "pencilstudio/resources"
    assert {"resources", "packaging", "pencilstudio"} <= set(hatch["sdist"]["include"])
    assert PYPROJECT["project"]["scripts"]["pencilstudio"] == "pencilstudio.cli:main"


def test_pyinstaller_spec_bundles_the_resources_beside_the_package():
    text = (PACKAGING / "pencilstudio.spec").read_text(encoding="utf-8")
    tree = ast.parse(text)  # a spec is Python
    strings = {n.value for n in ast.walk(tree) if isinstance(n, ast.Constant)}
    # paths.resources_dir() looks for the folder next to the package's modules
    assert {"resources", "pencilstudio/resources", "pencilstudio"} <= strings
    assert (PACKAGING / "launcher.py").is_file()


def spec_excludes() -> set[str]:
    tree = ast.parse((PACKAGING / "pencilstudio.spec").read_text(encoding="utf-8"))
    for node in tree.body:
        if isinstance(node, ast.Assign) and [t.id for t in node.targets] == ["EXCLUDES"]:
            return set(eval(compile(ast.Expression(node.value), "spec", "eval"), {}))
    raise AssertionError("the spec has no EXCLUDES list")


def test_bundle_excludes_nothing_the_program_imports():
    excluded = spec_excludes()
    assert {"pytest", "skimage", "PyQt5"} <= excluded
    imported = {}
    for path in (ROOT / "pencilstudio").rglob("*.py"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names = [node.module, *(f"{node.module}.{a.name}" for a in node.names)]
            else:
                continue
            for name in names:
                parts = name.split(".")
                for i in range(1, len(parts) + 1):
                    imported.setdefault(".".join(parts[:i]), path.relative_to(ROOT))
    clash = {name: str(imported[name]) for name in excluded & imported.keys()}
    assert not clash, f"the bundle leaves out modules the program imports: {clash}"


@pytest.mark.parametrize(
    "script", ["build.sh", "ci-wheel.sh", "install.sh"], ids=lambda s: s.replace(".", "_")
)
def test_shell_scripts_parse(script):
    path = PACKAGING / script
    done = subprocess.run(["bash", "-n", str(path)], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    assert path.read_text(encoding="utf-8").startswith("#!/usr/bin/env bash\n")


def test_about_text_names_the_paper_version_and_licences():
    text = about.about_text()
    assert text.startswith(f"PencilStudio {pencilstudio.__version__}\n")
    for part in (
        "Feature-preserving color pencil drawings from photographs",
        "Dong Wang, Guiqing Li, Chengying Gao, Shengwu Fu, Yun Liang",
        "Computational Visual Media",
        "2023",
        "https://doi.org/10.1007/s41095-022-0320-6",
    ):
        assert part in text
    for name, licence in [
        ("PySide6 / Qt 6", "LGPL-3.0"),
        ("OpenCV", "Apache-2.0"),
        ("NumPy", "BSD-3-Clause"),
        ("Pillow", "MIT-CMU (HPND)"),
        ("tifffile", "BSD-3-Clause"),
        ("psd-tools", "MIT"),
        ("psdtags", "BSD-3-Clause"),
        ("superqt", "BSD-3-Clause"),
        ("scikit-image", "BSD-3-Clause"),
        ("Sample photograph (resources/sample.jpg)", "CC0-1.0"),
        ("Pencil textures and icon", "MIT"),
    ]:
        assert f"  {name}: {licence} (" in text, name


def test_about_html_escapes_and_links_the_doi():
    page = about.about_html()
    assert '<a href="https://doi.org/10.1007/s41095-022-0320-6">' in page
    assert "&quot;Coffee cup&quot;" in page and '"Coffee cup"' not in page
    assert page.count("<tr>") == len(about.COMPONENTS)


def test_dash_dash_version_prints_the_projects_version():
    done = subprocess.run(
        [sys.executable, "-m", "pencilstudio", "--version"],
        capture_output=True,
        text=True,
        cwd=ROOT,
        check=False,
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout == f"pencilstudio {PYPROJECT['project']['version']}\n"


def test_about_does_not_import_qt():
    code = (
        "import sys\n"
        "sys.modules['PySide6'] = None\n"  # any Qt import now raises ImportError
        "import pencilstudio.about as a\n"
        "print(a.about_text().splitlines()[0])\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, check=False
    )
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == f"PencilStudio {pencilstudio.__version__}"


def test_readme_example_pictures_are_photo_beside_drawing():
    from PIL import Image

    examples = load_script(PACKAGING / "examples.py")
    for name in examples.PHOTOS:
        path = ROOT / "docs" / "examples" / f"{name}.png"
        assert path.is_file(), f"{path} is missing: run python packaging/examples.py"
        photo = (examples.photograph(name) * 255).round()
        h, w, _ = photo.shape
        with Image.open(path) as im:
            sheet = np.asarray(im.convert("RGB"), np.float32)
        assert sheet.shape == (h, 2 * w + examples.GAP, 3), name
        assert np.abs(sheet[:, :w] - photo).max() <= 1, f"{name}: the left half is not the photo"
        drawing = sheet[:, w + examples.GAP :]
        assert drawing.mean() > photo.mean() + 10, f"{name}: the drawing is not lighter"


def test_install_then_uninstall_leaves_the_prefix_as_it_was(tmp_path):
    """install.sh --uninstall removes its files, the caches it made and its empty folders."""
    bundle, prefix, tools = tmp_path / "bundle", tmp_path / "prefix", tmp_path / "tools"
    share = bundle / "share"
    (share / "applications").mkdir(parents=True)
    (share / "metainfo").mkdir()
    (share / "icons" / "hicolor" / "48x48" / "apps").mkdir(parents=True)
    (share / "applications" / DESKTOP.name).write_text(DESKTOP.read_text())
    (share / "metainfo" / METAINFO.name).write_text(METAINFO.read_text())
    (share / "icons" / "hicolor" / "48x48" / "apps" / f"{about.APP_ID}.png").write_bytes(
        (ICONS / "pencilstudio-48.png").read_bytes()
    )
    (bundle / "install.sh").write_text((PACKAGING / "install.sh").read_text())
    (bundle / "pencilstudio").write_text("#!/bin/sh\n")
    (bundle / "pencilstudio").chmod(0o755)
    # stand-ins for the desktop's cache tools, writing the caches the real ones write
    tools.mkdir()
    for name, cache in (
        ("update-desktop-database", '"$2/mimeinfo.cache"'),
        ("gtk-update-icon-cache", '"$3/icon-theme.cache"'),
    ):
        (tools / name).write_text(f"#!/bin/sh\ntouch {cache}\n")
        (tools / name).chmod(0o755)
    (prefix / "share" / "applications").mkdir(parents=True)  # the user's own, kept
    (prefix / "share" / "applications" / "other.desktop").write_text("[Desktop Entry]\n")
    env = {**os.environ, "PREFIX": str(prefix), "PATH": f"{tools}:{os.environ['PATH']}"}
    before = sorted(p.relative_to(prefix) for p in prefix.rglob("*"))

    def install(*args):
        done = subprocess.run(
            ["bash", str(bundle / "install.sh"), *args], capture_output=True, text=True, env=env
        )
        assert done.returncode == 0, done.stderr

    install()
    assert (prefix / "share" / "icons" / "hicolor" / "icon-theme.cache").exists()
    install("--uninstall")
    after = sorted(p.relative_to(prefix) for p in prefix.rglob("*") if p.name != "mimeinfo.cache")
    assert after == sorted([*before, Path("bin")])
    (prefix / "share" / "applications" / "other.desktop").unlink()
    install()
    install("--uninstall")
    assert sorted(p.relative_to(prefix) for p in prefix.rglob("*")) == [
        Path("bin"),
        Path("share"),
    ]
