import pytest


@pytest.fixture(autouse=True)
def data_dir(tmp_path, monkeypatch):
    """The user's data folder (presets): a temporary one, never the user's."""
    folder = tmp_path / "data"
    monkeypatch.setenv("PENCILSTUDIO_DATA_DIR", str(folder))
    return folder
