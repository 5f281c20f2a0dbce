"""What the editor remembers of the drawing's parameters between runs."""

from dataclasses import fields

from PySide6.QtCore import QSettings

from pencilstudio.core.params import PER_PHOTO, Params
from pencilstudio.gui.settings import Store

#: a value other than the default for every field of a drawing style
CHANGED = {
    "kappa": 0.2,
    "gamma": 1.5,
    "neighborhood": 7,
    "neighborhood_shape": "round",
    "texture": "grain",
    "texture_strength": 1.5,
    "texture_direction": "fixed",
    "texture_angle": 30.0,
    "smoothness": 0.4,
    "saturation": "perceptual",
    "denoise": 0.05,
}


def test_every_parameter_of_a_drawing_style_is_remembered(tmp_path):
    style = [f.name for f in fields(Params) if f.name not in PER_PHOTO]
    assert sorted(CHANGED) == sorted(style)  # (a new field: give it a changed value here)
    params = Params().replace(**CHANGED)
    path = str(tmp_path / "settings.ini")
    Store(QSettings(path, QSettings.Format.IniFormat)).set_params(params)
    again = Store(QSettings(path, QSettings.Format.IniFormat))
    assert again.params() == params
    assert again.notes == []


def test_a_photos_own_setting_is_not_remembered(tmp_path):
    path = str(tmp_path / "settings.ini")
    Store(QSettings(path, QSettings.Format.IniFormat)).set_params(Params(auto_mask=True))
    assert Store(QSettings(path, QSettings.Format.IniFormat)).params().auto_mask is False
