"""The engine never imports Qt: every module of pencilstudio.core and pencilstudio.io,
the engine, the API and the command line import and render with Qt blocked."""

import subprocess
import sys

CODE = """
import importlib, pkgutil, sys
class Block:
    def find_spec(self, name, path=None, target=None):
        if name.split('.')[0] in ('PySide6', 'shiboken6', 'superqt', 'PyQt5', 'PyQt6'):
            raise ImportError('Qt is blocked: ' + name)
sys.meta_path.insert(0, Block())
import numpy as np
import pencilstudio.core, pencilstudio.io
names = [
    m.name
    for package in (pencilstudio.core, pencilstudio.io)
    for m in pkgutil.iter_modules(package.__path__, package.__name__ + '.')
]
names += ['pencilstudio.engine', 'pencilstudio.api', 'pencilstudio.cli', 'pencilstudio.about']
for name in names:
    importlib.import_module(name)
from pencilstudio.core.params import Params
from pencilstudio.io.images import save_image
img = np.random.default_rng(0).random((16, 16, 3), dtype=np.float32)
pencilstudio.api.render(img, Params(texture='none'))
folder = sys.argv[1]
save_image(folder + '/in.png', img)
code = pencilstudio.cli.main(['render', folder + '/in.png', '-o', folder + '/out.png',
                              '--layers', folder + '/layers.ora', '-q'])
print(code, ' '.join(sorted(names)))
"""


def test_core_io_engine_and_cli_run_without_qt(tmp_path):
    out = subprocess.run(
        [sys.executable, "-c", CODE, str(tmp_path)], capture_output=True, text=True
    )
    assert out.returncode == 0, out.stderr
    code, imported = out.stdout.split(maxsplit=1)
    assert code == "0" and (tmp_path / "layers.ora").is_file()
    modules = set(imported.split())
    for name in ("brush", "objects", "pipeline", "selection", "texture", "tone"):
        assert f"pencilstudio.core.{name}" in modules
    for name in ("atomic", "images", "layers", "project", "textures"):
        assert f"pencilstudio.io.{name}" in modules
