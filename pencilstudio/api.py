"""The Python API: load a photo, render it, save the drawing (via :mod:`pencilstudio.engine`)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pencilstudio import engine
from pencilstudio.core.params import Params
from pencilstudio.errors import PencilError
from pencilstudio.io.images import composite


@dataclass(frozen=True)
class Result:
    """The layers of one render, float32 in [0, 1].

    drawing : (H, W, 3) P of Eq. 12.   tone : (H, W, 3) T.   outline : (H, W, 3) C of Eq. 11.
    outline_strength : (H, W) D of Eq. 10.   rho : (H, W) the operator mask.
    """

    drawing: np.ndarray
    tone: np.ndarray
    outline: np.ndarray
    outline_strength: np.ndarray
    rho: np.ndarray


def as_image(image: np.ndarray) -> np.ndarray:
    """A photograph as float32 (H, W, 3) in [0, 1].

    Accepted: grey (H, W) or (H, W, 1), grey and alpha (H, W, 2), RGB (H, W, 3)
    or RGBA (H, W, 4); uint8, uint16 or floats in [0, 1]. Transparent pixels are
    drawn on white paper (alpha composited over white, as :func:`load_image` and
    the command line do).
    """
    a = np.asarray(image)
    if a.ndim == 2:
        a = a[..., None]
    if a.ndim != 3 or a.shape[2] not in (1, 2, 3, 4):
        raise PencilError(f"an image must be (H, W, 3), or grey, or with alpha, not {a.shape}")
    if a.dtype == np.uint8:
        a = a.astype(np.float32) / 255
    elif a.dtype == np.uint16:
        a = a.astype(np.float32) / 65535
    else:
        a = np.ascontiguousarray(a, dtype=np.float32)
        ok, _ = cv2.checkRange(a.reshape(a.shape[0], -1), True, 0.0, 1.0 + 1e-6)  # one pass
        if not ok:
            raise PencilError("a float image must hold finite values in [0, 1]")
    colour, alpha = (a[..., :-1], a[..., -1]) if a.shape[2] in (2, 4) else (a, None)
    if colour.shape[2] == 1:
        colour = np.repeat(colour, 3, axis=2)
    if alpha is not None:
        colour = composite(colour, alpha)
    return np.ascontiguousarray(colour)


def render(
    image: np.ndarray,
    params: Params | None = None,
    rho: np.ndarray | None = None,
    foreground: np.ndarray | None = None,
    *,
    labels: np.ndarray | None = None,
) -> Result:
    """Turn a photograph into a colour pencil drawing.

    Parameters
    ----------
    image : (H, W, 3) ndarray
        float32 in [0, 1] (uint8 and uint16 are converted); grey, or with an alpha
        channel, as :func:`as_image` takes it: transparent parts are drawn on white
        paper, as the command line draws a transparent PNG.
    params : Params, optional
    rho : (H, W) ndarray, optional
        Operator mask: 1 = maximal operator, 0 = minimal.
    foreground : (H, W) ndarray, optional
        Foreground mask (> 0.5 = foreground) from which rho is built.
    labels : (H, W) integer ndarray, optional
        Depth-ordered object labels (0 = background, larger = nearer).

    Returns
    -------
    Result

    Examples
    --------
    >>> import numpy as np, pencilstudio
    >>> photo = np.random.default_rng(0).random((32, 32, 3), dtype=np.float32)
    >>> pencilstudio.render(photo, pencilstudio.Params(texture="none")).drawing.shape
    (32, 32, 3)
    """
    params = params or Params()
    sources = engine.sources_from(
        as_image(image), params.texture, rho=rho, foreground=foreground, labels=labels
    )
    layers = engine.render(sources, params)
    if layers["rho"] is None:
        layers["rho"] = np.ones(sources.image.shape[:2], np.float32)
    return Result(**layers)
