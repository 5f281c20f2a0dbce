import pytest

from pencilstudio.core.params import Params
from pencilstudio.errors import PencilError


def test_defaults_follow_the_paper():
    p = Params()
    assert (p.kappa, p.gamma, p.neighborhood, p.smoothness) == (0.15, 2.0, 5, 0.2)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"kappa": 0.6}, "kappa"),
        ({"kappa": 0.0}, "kappa"),
        ({"gamma": -1}, "gamma"),
        ({"neighborhood": 4}, "odd"),
        ({"neighborhood": 0}, "odd"),
        ({"neighborhood": 5.0}, "odd"),
        ({"smoothness": 0}, "smoothness"),
        ({"smoothness": 2.5}, "smoothness"),
        ({"texture": ""}, "texture"),
        ({"kappa": "0.1"}, "kappa"),
        ({"neighborhood_shape": "hexagon"}, "neighborhood_shape"),
        ({"texture_strength": 2.5}, "texture_strength"),
        ({"texture_strength": float("nan")}, "texture_strength"),
        ({"texture_direction": "random"}, "texture_direction"),
        ({"texture_angle": 180.0}, "texture_angle"),
        ({"saturation": "hsv"}, "saturation"),
        ({"denoise": "on"}, "denoise"),
        ({"denoise": 0.0}, "denoise"),
        ({"denoise": True}, "denoise"),
        ({"auto_mask": 1}, "auto_mask"),
    ],
)
def test_bad_values_refused(change, match):
    with pytest.raises(PencilError, match=match):
        Params(**change)


def test_frozen_and_hashable():
    p = Params()
    assert hash(p) == hash(Params())
    assert p.replace(gamma=1.0).gamma == 1.0
    with pytest.raises(AttributeError):
        p.gamma = 3  # type: ignore[misc]


def test_denoise_takes_a_mode_or_a_level():
    assert Params(denoise="off").denoise == "off"
    assert Params(denoise=0.05).denoise == 0.05


def test_json_round_trip_and_whole_numbers():
    p = Params(kappa=0.2, texture="none", saturation="perceptual", denoise=0.05)
    assert Params.from_json(p.to_json()) == p
    q = Params.from_json({"gamma": 3, "denoise": 1, "neighborhood": 7})
    assert (q.gamma, q.denoise, q.neighborhood) == (3.0, 1.0, 7)
    assert isinstance(q.gamma, float) and isinstance(q.neighborhood, int)
    assert Params.from_json({}, base=p) == p  # missing fields keep the base's


@pytest.mark.parametrize(
    "data, match",
    [
        ([1, 2], "not a table"),
        ({"colour_boost": 2}, "unknown parameter 'colour_boost'"),
        ({"auto_mask": True}, "unknown parameter 'auto_mask'"),  # not among the names
        ({"kappa": "0.1"}, "kappa must be a finite number"),
        ({"gamma": True}, "gamma must be a finite number"),
        ({"texture": ["hatching"]}, "texture must be"),
    ],
)
def test_json_refused(data, match):
    names = [n for n in Params().to_json() if n != "auto_mask"]
    with pytest.raises(PencilError, match=match):
        Params.from_json(data, names=names)
