import json

import pytest

from pencilstudio.core.params import Params
from pencilstudio.errors import PencilError
from pencilstudio.io.presets import (
    BUNDLED,
    DEFAULT,
    FIELDS,
    Preset,
    all_presets,
    delete_preset,
    find_preset,
    free_name,
    import_preset,
    load_preset,
    others_named,
    presets_dir,
    save_preset,
    save_user_preset,
    user_presets,
)

STYLE = Params(kappa=0.3, gamma=3.0, texture="grain", saturation="perceptual", denoise=0.05)


def test_bundled_presets():
    names = [p.name for p in BUNDLED]
    assert DEFAULT == names[0] == "Paper (Wang et al. 2023)"
    assert BUNDLED[0].params == Params()  # every default
    assert {"Soft colour", "Bold outline", "Graphite"} <= set(names)
    assert len({p.values().__repr__() for p in BUNDLED}) == len(BUNDLED)  # all different
    assert next(p for p in BUNDLED if p.name == "Graphite").params.saturation == "grey"
    assert all(p.bundled and p.description for p in BUNDLED)


def test_a_preset_sets_every_drawing_field_and_keeps_the_photos():
    assert "auto_mask" not in FIELDS and {"kappa", "saturation", "denoise"} <= set(FIELDS)
    mine = Params(kappa=0.4, auto_mask=True)
    applied = Preset("x", STYLE).apply(mine)
    assert applied.auto_mask is True  # per photo: kept
    assert applied.replace(auto_mask=False) == STYLE


def test_round_trip(tmp_path):
    preset = Preset("My style", STYLE, "for portraits")
    save_preset(tmp_path / "mine.json", preset)
    back = load_preset(tmp_path / "mine.json")
    assert (back.name, back.params, back.description) == ("My style", STYLE, "for portraits")
    assert back.path == tmp_path / "mine.json" and not back.bundled
    data = json.loads((tmp_path / "mine.json").read_text())
    assert data["format"] == "pencilstudio-preset" and data["version"] == 1
    assert set(data["params"]) == set(FIELDS)  # no photo, no masks, no auto_mask


def write(path, data) -> str:
    path.write_text(data if isinstance(data, str) else json.dumps(data))
    return str(path)


GOOD = {"format": "pencilstudio-preset", "version": 1, "name": "x", "params": {}}


@pytest.mark.parametrize(
    ("content", "reason"),
    [
        ("{not json", "it is not JSON"),
        ("\xff\xfe", "it is not JSON"),
        ({"kappa": 0.1}, "it is not a PencilStudio preset"),
        ([1, 2, 3], "it is not a PencilStudio preset"),
        ({**GOOD, "format": "photoshop-action"}, "it is not a PencilStudio preset"),
        ({**GOOD, "version": 7}, "it is version 7, newer than this PencilStudio reads"),
        ({**GOOD, "version": "1"}, "its version '1' is not a version number"),
        ({**GOOD, "name": ""}, "a preset needs a name"),
        ({**GOOD, "name": 3}, "a preset needs a name"),
        ({**GOOD, "params": {"kappa": 0.9}}, "kappa must lie strictly between"),
        ({**GOOD, "params": {"kappa": "0.1"}}, "kappa must be a finite number"),
        ({**GOOD, "params": {"glow": 1}}, "unknown parameter 'glow'"),
        (
            {**GOOD, "params": {"auto_mask": True}},
            "it sets 'auto_mask', which belongs to one photo, not to a drawing style: "
            "a preset may not hold it",
        ),
        ({**GOOD, "params": [0.1]}, "the parameters are not a table"),
        ("x" * 70_000, "larger than a preset"),
    ],
)
def test_broken_or_foreign_files_are_refused(tmp_path, content, reason):
    path = write(tmp_path / "bad.json", content)
    with pytest.raises(PencilError) as error:
        load_preset(path)
    message = str(error.value)
    assert message.startswith(f"cannot read preset {path}: ") and reason in message
    assert "\n" not in message


def test_missing_file(tmp_path):
    with pytest.raises(PencilError, match="cannot read preset .*nope.json: No such file"):
        load_preset(tmp_path / "nope.json")


def test_missing_fields_take_the_defaults(tmp_path):
    path = write(tmp_path / "old.json", {**GOOD, "params": {"gamma": 3}})
    assert load_preset(path).params == Params(gamma=3.0)


def test_user_presets_save_list_overwrite_delete(tmp_path):
    folder = tmp_path / "presets"
    assert user_presets(folder) == ([], [])  # no folder yet
    saved = save_user_preset(Preset("  My   style ", STYLE), folder)
    assert saved.name == "My style" and saved.path == folder / "My style.json"
    with pytest.raises(PencilError, match="a preset named 'My style' exists"):
        save_user_preset(Preset("my style", Params()), folder)
    save_user_preset(Preset("my style", Params(gamma=1.0)), folder, overwrite=True)
    (only,), refused = user_presets(folder)
    assert only.name == "my style" and only.params.gamma == 1.0 and refused == []
    save_user_preset(Preset("a/b: c?", Params()), folder)  # unsafe characters in the name
    assert (folder / "a_b_ c_.json").exists()
    assert [p.name for p in user_presets(folder)[0]] == ["a/b: c?", "my style"]
    delete_preset(only)
    assert [p.name for p in user_presets(folder)[0]] == ["a/b: c?"]


def test_bundled_names_are_taken(tmp_path):
    with pytest.raises(PencilError, match="'graphite' is a bundled preset"):
        save_user_preset(Preset("graphite", Params()), tmp_path)
    with pytest.raises(PencilError, match="cannot be deleted"):
        delete_preset(BUNDLED[0])


def test_a_broken_file_in_the_folder_is_reported_not_fatal(tmp_path):
    save_user_preset(Preset("Fine", STYLE), tmp_path)
    write(tmp_path / "broken.json", "{")
    found, refused = user_presets(tmp_path)
    assert [p.name for p in found] == ["Fine"]
    (reason,) = refused
    assert "broken.json: it is not JSON" in reason


def test_find_by_name_or_file(tmp_path):
    folder = tmp_path / "presets"
    save_user_preset(Preset("Fine", STYLE), folder)
    assert [p.name for p in all_presets(folder)] == [*(b.name for b in BUNDLED), "Fine"]
    assert find_preset("graphite", folder).name == "Graphite"
    assert find_preset("FINE", folder).params == STYLE
    save_preset(tmp_path / "elsewhere.json", Preset("Other", STYLE))
    assert find_preset(str(tmp_path / "elsewhere.json"), folder).name == "Other"
    with pytest.raises(PencilError, match="no preset is named 'Velvet'"):
        find_preset("Velvet", folder)


def test_import_and_export(tmp_path):
    save_preset(tmp_path / "shared.json", Preset("From a friend", STYLE))
    got = import_preset(tmp_path / "shared.json", tmp_path / "mine")
    assert got.path.parent == tmp_path / "mine" and got.params == STYLE
    write(tmp_path / "bad.json", {**GOOD, "params": {"gamma": -1}})
    with pytest.raises(PencilError, match="gamma must lie between"):
        import_preset(tmp_path / "bad.json", tmp_path / "mine")
    assert [p.name for p in user_presets(tmp_path / "mine")[0]] == ["From a friend"]


def test_presets_live_in_the_data_folder(data_dir):
    assert presets_dir() == data_dir / "presets"


def test_a_name_picks_one_preset_and_the_others_are_said(tmp_path):
    """A bundled name picks the bundled preset; two files of one name, the first."""
    save_preset(tmp_path / "Graphite.json", Preset("Graphite", STYLE))  # written by hand
    save_preset(tmp_path / "a.json", Preset("Mine", Params(kappa=0.1)))
    save_preset(tmp_path / "b.json", Preset("MINE", Params(kappa=0.2)))
    found, reasons = user_presets(tmp_path)
    assert [p.path.name for p in found] == ["a.json"]
    assert reasons == [
        f"preset {tmp_path / 'Graphite.json'} is left out: its name 'Graphite' is that of a "
        "bundled preset, which the name picks; rename one of them",
        f"preset {tmp_path / 'b.json'} is left out: its name 'MINE' is that of the preset in "
        f"{tmp_path / 'a.json'}, which the name picks; rename one of them",
    ]
    assert find_preset("graphite", tmp_path).bundled
    assert find_preset("mine", tmp_path).params.kappa == 0.1
    assert others_named("Graphite", tmp_path) == [tmp_path / "Graphite.json"]
    assert others_named("mine", tmp_path) == [tmp_path / "b.json"]
    assert others_named(str(tmp_path / "b.json"), tmp_path) == []  # a file is what it is
    assert find_preset(str(tmp_path / "b.json"), tmp_path).params.kappa == 0.2


def test_saving_never_takes_another_presets_file(tmp_path):
    first = save_user_preset(Preset("a/b", Params(kappa=0.1)), tmp_path)
    second = save_user_preset(Preset("a_b", Params(kappa=0.2)), tmp_path)  # the same file name
    assert first.path != second.path and second.path.name == "a_b (2).json"
    assert {p.name: p.params.kappa for p in user_presets(tmp_path)[0]} == {"a/b": 0.1, "a_b": 0.2}
    # overwriting the name replaces its file and the hand-made one of the same name
    save_preset(tmp_path / "z.json", Preset("A_B", Params(kappa=0.3)))
    save_user_preset(Preset("a_b", Params(kappa=0.4)), tmp_path, overwrite=True)
    assert not (tmp_path / "z.json").exists()
    assert {p.name: p.params.kappa for p in user_presets(tmp_path)[0]} == {"a/b": 0.1, "a_b": 0.4}


def test_import_renames_a_clash(tmp_path):
    folder = tmp_path / "mine"
    save_preset(tmp_path / "g.json", Preset("Graphite", STYLE))
    got = import_preset(tmp_path / "g.json", folder)  # a bundled name: never shadowed
    assert got.name == "Graphite (2)" and find_preset("Graphite (2)", folder).params == STYLE
    save_preset(tmp_path / "m.json", Preset("Mine", Params(kappa=0.1)))
    import_preset(tmp_path / "m.json", folder)
    with pytest.raises(PencilError, match="a preset named 'Mine' exists"):
        import_preset(tmp_path / "m.json", folder)
    assert import_preset(tmp_path / "m.json", folder, rename=True).name == "Mine (2)"
    assert import_preset(tmp_path / "m.json", folder, overwrite=True).name == "Mine"
    names = sorted(p.name for p in user_presets(folder)[0])
    assert names == ["Graphite (2)", "Mine", "Mine (2)"]


def test_free_name():
    assert free_name("Mine", ["other"]) == "Mine"
    assert free_name("Mine", ["mine", "Mine (2)"]) == "Mine (3)"
    long = "x" * 60
    assert free_name(long, [long]) == "x" * 56 + " (2)"
