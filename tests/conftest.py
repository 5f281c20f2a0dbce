import importlib.util

import pytest

from pencilstudio.paths import resources_dir


def texture_generator():
    """``resources/textures/generate.py``, the bundled textures' generator, as a module."""
    path = resources_dir() / "textures" / "generate.py"
    spec = importlib.util.spec_from_file_location("generate_textures", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


@pytest.fixture(scope="session")
def generator():
    return texture_generator()


@pytest.fixture(scope="session")
def generate_texture(generator):
    """A seamless pencil texture of a kind, a size and a seed, as the bundled ones are made."""
    return generator.generate_texture


@pytest.fixture(autouse=True)
def data_dir(tmp_path, monkeypatch):
    """The user's data folder (presets): a temporary one, never the user's."""
    folder = tmp_path / "data"
    monkeypatch.setenv("PENCILSTUDIO_DATA_DIR", str(folder))
    return folder


@pytest.fixture(autouse=True)
def cache_dir(tmp_path, monkeypatch):
    """The user's cache folder (prepared texture tiles): a temporary one, never the user's."""
    folder = tmp_path / "cache"
    monkeypatch.setenv("PENCILSTUDIO_CACHE_DIR", str(folder))
    return folder
