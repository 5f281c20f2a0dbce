# PyInstaller spec: PencilStudio as a one-folder Linux application in dist/pencilstudio/.
# Build with packaging/build.sh (it also validates and smoke-tests the result).
# ruff: noqa: F821  (Analysis, PYZ, EXE, COLLECT and SPECPATH are given by PyInstaller)

import sys
from pathlib import Path

from PyInstaller.utils.hooks import collect_submodules, copy_metadata

ROOT = Path(SPECPATH).resolve().parent
sys.path.insert(0, str(ROOT))  # the checkout's package, for collect_submodules

# resources/ goes where a wheel puts it, pencilstudio/resources, so that
# paths.resources_dir() finds it beside the package (_internal/pencilstudio/resources).
datas = [(str(ROOT / "resources"), "pencilstudio/resources")]
try:
    datas += copy_metadata("pencilstudio")  # importlib.metadata.version in __init__
except Exception:  # not installed: __version__ falls back to the checkout's
    pass

EXCLUDES = [
    # test and development tools that may be installed in the build environment
    *"pytest pytestqt _pytest skimage scipy matplotlib IPython tkinter _tkinter".split(),
    "yaml",  # numpy.__config__ tries it for show_config() only
    "PyInstaller",
    # other Qt bindings (superqt goes through qtpy, which would take any of them)
    *"PyQt5 PyQt6 PySide2".split(),
    # Qt's Python modules that the editor does not use
    *(
        f"PySide6.Qt{m}"
        for m in "Qml Quick QuickWidgets Network Sql Designer Help UiTools Concurrent DBus"
        " PrintSupport".split()
    ),
]

a = Analysis(
    [str(ROOT / "packaging" / "launcher.py")],
    pathex=[str(ROOT)],
    datas=datas,
    # pencilstudio imports its parts lazily (by name), which static analysis cannot see;
    # so does imagecodecs its codecs (for tifffile)
    hiddenimports=collect_submodules("pencilstudio") + collect_submodules("imagecodecs"),
    excludes=EXCLUDES,
    noarchive=False,
)
pyz = PYZ(a.pure)
exe = EXE(
    pyz,
    a.scripts,
    [],
    exclude_binaries=True,
    name="pencilstudio",
    console=True,  # the same program is the batch command line
    strip=False,
    upx=False,
)
coll = COLLECT(exe, a.binaries, a.datas, strip=False, upx=False, name="pencilstudio")
