"""The method's parameters: one frozen, validated, hashable record.

Each pipeline stage names the fields it reads, so a stage's cache key changes
only when one of *its* parameters changes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace

from pencilstudio.errors import PencilError

#: kappa = f'(1) is reachable by Eq. 2 with a, b in (0, 1] only below 1 / (e - 1).
KAPPA_MAX = 1.0 / (math.e - 1.0)
#: the texture solve's cost grows steeply with lambda (0.2 in Lu et al.; 20 takes 10x longer)
SMOOTHNESS_MAX = 2.0
TEXTURE_STRENGTH_MAX = 2.0
NEIGHBORHOOD_SHAPES = ("square", "round")
TEXTURE_DIRECTIONS = ("follow", "fixed")
SATURATIONS = ("paper", "perceptual", "grey")
DENOISE_MODES = ("auto", "off")
#: fields that belong to one photo, not to a drawing style (presets leave them out)
PER_PHOTO = ("auto_mask",)


def _number(value) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value)


def _choice(name: str, value, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise PencilError(f"{name} must be one of {', '.join(choices)}, not {value!r}")


@dataclass(frozen=True)
class Params:
    """Parameters of the colour pencil method.

    Parameters
    ----------
    kappa : float
        Slope f'(1) of the lightness curve at white (Eq. 3); smaller is lighter.
        Must lie in (0, 1/(e-1)) ~ (0, 0.582).
    gamma : float
        Outline exponent of the fusion P = C^gamma * T (Eq. 12); 0 turns outlines off.
    neighborhood : int
        Odd side n of the n x n window of the gray-difference operators (Eq. 8, 9).
    neighborhood_shape : {"square", "round"}
        The window N(p) of Eq. 8, 9: the n x n square (the paper's) or a disc of
        diameter n.
    texture : str
        A bundled texture name, a path to a grey image, or ``"none"``.
    texture_strength : float
        How strongly the texture shows, from 0 (none) through 1 (calibrated to
        real graphite) to 2 (strong).
    texture_direction : {"follow", "fixed"}
        Strokes follow the photo's local structure, or all run at ``texture_angle``.
    texture_angle : float
        Direction of the strokes in degrees (counter-clockwise from the x axis)
        when ``texture_direction`` is "fixed"; in [0, 180).
    smoothness : float
        lambda of the Lu et al. texture solve (0.2 in their paper), at most 2.
    saturation : {"paper", "perceptual", "grey"}
        Eq. 6 on HSL saturation (the paper's), the same factor on perceptual
        (OKLab) chroma, or none: the photo's saturation taken as 0 (a grey pencil).
    denoise : "auto", "off" or float
        Denoising of the gray map the outline operators see: from the photo's
        estimated noise, none, or as for noise of this standard deviation (0, 1].
    auto_mask : bool
        Estimate a foreground from saliency to build rho when no mask is given.
    """

    kappa: float = 0.15
    gamma: float = 2.0
    neighborhood: int = 5
    neighborhood_shape: str = "square"
    texture: str = "hatching"
    texture_strength: float = 1.0
    texture_direction: str = "follow"
    texture_angle: float = 45.0
    smoothness: float = 0.2
    saturation: str = "paper"
    denoise: str | float = "auto"
    auto_mask: bool = False

    def __post_init__(self) -> None:
        for name in ("kappa", "gamma", "texture_strength", "texture_angle", "smoothness"):
            if not _number(getattr(self, name)):
                raise PencilError(f"{name} must be a finite number, not {getattr(self, name)!r}")
        if not (0.0 < self.kappa < KAPPA_MAX):
            raise PencilError(
                f"kappa must lie strictly between 0 and {KAPPA_MAX:.3f} "
                f"(no lightness curve of Eq. 2 reaches {self.kappa:g})"
            )
        if not (0.0 <= self.gamma <= 10.0):
            raise PencilError(f"gamma must lie between 0 and 10, not {self.gamma:g}")
        n = self.neighborhood
        if isinstance(n, bool) or not isinstance(n, int) or n < 1 or n % 2 == 0 or n > 99:
            raise PencilError(f"neighborhood must be an odd whole number from 1 to 99, not {n!r}")
        _choice("neighborhood_shape", self.neighborhood_shape, NEIGHBORHOOD_SHAPES)
        if not (0.0 < self.smoothness <= SMOOTHNESS_MAX):
            raise PencilError(
                f"smoothness must lie in (0, {SMOOTHNESS_MAX:g}], not {self.smoothness:g}"
            )
        if not isinstance(self.texture, str) or not self.texture:
            raise PencilError("texture must be a bundled name, a file path or 'none'")
        if not (0.0 <= self.texture_strength <= TEXTURE_STRENGTH_MAX):
            raise PencilError(
                f"texture_strength must lie between 0 and {TEXTURE_STRENGTH_MAX:g}, "
                f"not {self.texture_strength:g}"
            )
        _choice("texture_direction", self.texture_direction, TEXTURE_DIRECTIONS)
        if not (0.0 <= self.texture_angle < 180.0):
            raise PencilError(
                f"texture_angle must lie in [0, 180) degrees, not {self.texture_angle:g}"
            )
        _choice("saturation", self.saturation, SATURATIONS)
        d = self.denoise
        if isinstance(d, str):
            _choice("denoise", d, DENOISE_MODES)
        elif not _number(d) or not (0.0 < d <= 1.0):
            raise PencilError(f"denoise must be auto, off or a noise level in (0, 1], not {d!r}")
        if not isinstance(self.auto_mask, bool):
            raise PencilError(f"auto_mask must be true or false, not {self.auto_mask!r}")

    def replace(self, **changes) -> Params:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)

    def pick(self, names: tuple[str, ...]) -> tuple:
        """The values of the named fields, for a stage's cache key."""
        return tuple((name, getattr(self, name)) for name in names)

    def to_json(self) -> dict:
        """The fields as a JSON table."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_json(cls, data, *, base: Params | None = None, names=None) -> Params:
        """Params from a JSON table (a project's or a preset's), validated.

        Parameters
        ----------
        data : dict
            Field name -> value; missing fields keep ``base``'s values.
        base : Params, optional
            Defaults for the missing fields (``Params()``).
        names : collection of str, optional
            The fields the table may hold (all by default).

        Raises
        ------
        PencilError
            Naming the first unknown field or bad value.
        """
        if not isinstance(data, dict):
            raise PencilError("the parameters are not a table")
        allowed = {f.name for f in fields(cls)} if names is None else set(names)
        unknown = sorted(set(data) - allowed)
        if unknown:
            raise PencilError(f"unknown parameter {unknown[0]!r} (made by a newer PencilStudio?)")
        floats = {f.name for f in fields(cls) if "float" in str(f.type)}
        values = {}
        for name, value in data.items():  # whole numbers where a float goes: 2 -> 2.0
            whole = isinstance(value, int) and not isinstance(value, bool)
            values[name] = float(value) if whole and name in floats else value
        return (base if base is not None else cls()).replace(**values)
