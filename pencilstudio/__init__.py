"""PencilStudio: colour pencil drawings from photographs (Wang et al., CVM 2023).

>>> import pencilstudio
>>> photo = pencilstudio.load_image("photo.jpg")                      # doctest: +SKIP
>>> result = pencilstudio.render(photo, pencilstudio.Params(kappa=0.1))  # doctest: +SKIP
>>> pencilstudio.save_image("drawing.png", result.drawing)            # doctest: +SKIP
"""

from importlib import import_module

# imported on first use, so `pencilstudio --help` and the editor start quickly
_EXPORTS = {
    "Params": "pencilstudio.core.params",
    "PencilError": "pencilstudio.errors",
    "Result": "pencilstudio.api",
    "render": "pencilstudio.api",
    "load_image": "pencilstudio.io.images",
    "save_image": "pencilstudio.io.images",
}


def __getattr__(name):
    if name in _EXPORTS:
        return getattr(import_module(_EXPORTS[name]), name)
    if name == "__version__":  # (importlib.metadata takes longer to import than a render)
        return _version()
    raise AttributeError(f"module 'pencilstudio' has no attribute {name!r}")


def _version() -> str:
    from importlib.metadata import PackageNotFoundError, version

    try:
        return version("pencilstudio")
    except PackageNotFoundError:  # a source checkout that was never installed
        return "0.1.0"


__all__ = [*_EXPORTS, "__version__"]
