"""The command line: exit codes, outputs, layers, masks, failures, several processes."""

from __future__ import annotations

import io
import os
import subprocess
import sys
import types
from pathlib import Path

import cv2
import numpy as np
import pytest
from PIL import Image

from pencilstudio import cli
from pencilstudio.cli import main
from pencilstudio.core.params import Params
from pencilstudio.io.images import load_image, save_image

ROOT = Path(__file__).resolve().parents[1]
H, W = 48, 64


def picture(seed: int) -> np.ndarray:
    """A small photo-like float image: a bright disc on a gradient, some grain."""
    y, x = np.mgrid[0:H, 0:W] / np.array([H, W])[:, None, None]
    rng = np.random.default_rng(seed)
    base = np.stack([x, y, 1 - x * y], axis=-1) * 0.6 + 0.2
    disc = ((x - 0.5) ** 2 + (y - 0.5) ** 2) < 0.06
    base[disc] = (0.9, 0.5 + 0.1 * seed, 0.2)
    return np.clip(base + rng.normal(0, 0.02, base.shape), 0, 1).astype(np.float32)


@pytest.fixture
def photos(tmp_path):
    """Write small photos into tmp_path; returns their paths."""

    def make(*names: str) -> list[Path]:
        paths = []
        for seed, name in enumerate(names):
            save_image(tmp_path / name, picture(seed))
            paths.append(tmp_path / name)
        return paths

    return make


def run(*args) -> int:
    return main([str(a) for a in args])


def stderr_lines(capsys) -> list[str]:
    return capsys.readouterr().err.splitlines()


# ---------------------------------------------------------------------------
# one photo


def test_render_one_photo(photos, tmp_path):
    (photo,) = photos("in.png")
    assert run("render", photo, "-o", tmp_path / "out.jpg", "--texture", "none") == 0
    drawing = load_image(tmp_path / "out.jpg")
    assert drawing.shape == (H, W, 3)
    assert np.abs(drawing - load_image(photo)).mean() > 0.02  # it is a drawing, not a copy


def test_render_reports_each_file(photos, tmp_path, capsys):
    (photo,) = photos("in.png")
    assert run("render", photo, "-o", tmp_path / "out.png") == 0
    (line,) = stderr_lines(capsys)
    assert line.startswith(f"[1/1] {photo} -> {tmp_path / 'out.png'} (") and line.endswith(" s)")


def test_quiet_prints_nothing(photos, tmp_path, capsys):
    (photo,) = photos("in.png")
    assert run("render", photo, "-o", tmp_path / "out.png", "-q") == 0
    assert capsys.readouterr().err == ""


def test_parameters_change_the_drawing(photos, tmp_path):
    (photo,) = photos("in.png")
    run("render", photo, "-o", tmp_path / "a.png", "--texture", "none", "-q")
    run("render", photo, "-o", tmp_path / "b.png", "--texture", "none", "--kappa", "0.4", "-q")
    run("render", photo, "-o", tmp_path / "c.png", "--texture", "none", "--gamma", "0", "-q")
    a, b, c = (load_image(tmp_path / f"{n}.png") for n in "abc")
    assert b.mean() < a.mean()  # a steeper curve at white: darker (Eq. 2-3)
    assert c.mean() > a.mean()  # no outlines: C^0 = 1
    assert run("render", photo, "-o", tmp_path / "d.png", "--neighborhood", "3", "-q") == 0
    assert run("render", photo, "-o", tmp_path / "e.png", "--smoothness", "0.5", "-q") == 0


def test_outline_window_and_denoising(photos, tmp_path):
    (photo,) = photos("in.png")  # grain of sigma 0.02: "auto" denoises it
    for name, flags in {
        "auto": [],
        "off": ["--denoise", "off"],
        "level": ["--denoise", "0.05"],
        "percent": ["--denoise", "5%"],
        "round": ["--neighborhood-shape", "round", "--denoise", "off"],
    }.items():
        out = tmp_path / f"{name}.png"
        assert run("render", photo, "-o", out, "--texture", "none", *flags, "-q") == 0
    auto, off, level, percent, round_ = (
        load_image(tmp_path / f"{n}.png") for n in ("auto", "off", "level", "percent", "round")
    )
    assert auto.mean() > off.mean()  # the grain draws no outline
    np.testing.assert_array_equal(level, percent)
    assert not np.array_equal(level, auto) and not np.array_equal(round_, off)


def test_texture_flags_change_the_drawing(photos, tmp_path):
    (photo,) = photos("in.png")
    drawn = {}
    for name, flags in {
        "default": [],
        "bare": ["--texture-strength", "0"],
        "none": ["--texture", "none"],
        "strong": ["--texture-strength", "2"],
        "fixed": ["--texture-direction", "fixed", "--texture-angle", "135"],
    }.items():
        assert run("render", photo, "-o", tmp_path / f"{name}.png", *flags, "-q") == 0
        drawn[name] = load_image(tmp_path / f"{name}.png")
    np.testing.assert_array_equal(drawn["bare"], drawn["none"])  # strength 0: no texture
    grain = {k: np.abs(v - drawn["none"]).mean() for k, v in drawn.items()}
    assert grain["strong"] > 1.5 * grain["default"] > 0
    assert not np.array_equal(drawn["fixed"], drawn["default"])


def test_sixteen_bits(photos, tmp_path):
    (photo,) = photos("in.png")
    assert run("render", photo, "-o", tmp_path / "d.tif", "--bit-depth", "16", "-q") == 0
    assert cv2.imread(str(tmp_path / "d.tif"), cv2.IMREAD_UNCHANGED).dtype == np.uint16


def test_jpeg_quality(photos, tmp_path):
    (photo,) = photos("in.png")
    run("render", photo, "-o", tmp_path / "low.jpg", "--quality", "5", "-q")
    run("render", photo, "-o", tmp_path / "high.jpg", "--quality", "100", "-q")
    assert (tmp_path / "low.jpg").stat().st_size < (tmp_path / "high.jpg").stat().st_size


# ---------------------------------------------------------------------------
# usage errors: exit 2, one line, nothing written


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--kappa", "0.9"], "kappa must lie strictly between 0 and 0.582"),
        (["--kappa", "0"], "kappa must lie strictly between"),
        (["--neighborhood", "4"], "neighborhood must be an odd whole number from 1 to 99, not 4"),
        (["--gamma", "-1"], "gamma must lie between 0 and 10"),
        (["--texture", "velvet"], "texture 'velvet' is neither a bundled texture"),
        (["--texture-strength", "3"], "texture_strength must lie between 0 and 2, not 3"),
        (["--texture-angle", "180"], "texture_angle must lie in [0, 180) degrees, not 180"),
        (["--quality", "0"], "--quality must be from 1 to 100, not 0"),
        (["--jobs", "0"], "--jobs must be from 1 to 256, not 0"),
        (["--max-pixels", "0"], "--max-pixels must be at least 1, not 0"),
        (["--format", "jpg"], "--format goes with --out-dir"),
        (["--denoise", "150%"], "denoise must be auto, off or a noise level in (0, 1], not 1.5"),
    ],
)
def test_bad_values(photos, tmp_path, capsys, flags, message):
    (photo,) = photos("in.png")
    assert run("render", photo, "-o", tmp_path / "out.png", *flags) == 2
    (line,) = stderr_lines(capsys)
    assert line.startswith("pencilstudio render: error: ") and message in line
    assert not (tmp_path / "out.png").exists()


@pytest.mark.parametrize(
    "args",
    [
        ["render"],  # no input
        ["render", "in.png"],  # neither -o nor --out-dir
        ["render", "in.png", "-o", "a.png", "--out-dir", "d"],  # both
        ["render", "in.png", "-o", "a.png", "--kappa", "steep"],  # not a number
        ["render", "in.png", "-o", "a.png", "--bit-depth", "12"],
        ["render", "in.png", "-o", "a.png", "--denoise", "loud"],
        ["render", "in.png", "-o", "a.png", "--neighborhood-shape", "hexagon"],
        ["render", "in.png", "-o", "a.png", "--rho", "m.png", "--auto-mask"],  # two masks
        ["--frobnicate"],
    ],
)
def test_argparse_usage_errors(capsys, args):
    assert main(args) == 2
    assert "error:" in capsys.readouterr().err


def test_usage_errors_found_before_rendering(photos, tmp_path, capsys):
    a, b = photos("a.png", "b.png")
    out = tmp_path / "out"
    cases = [
        (["render", a, b, "-o", tmp_path / "x.png"], "-o takes one input, not 2"),
        (["render", a, "-o", tmp_path / "x.bmp"], "must end in one of .png, .jpg"),
        (["render", a, "-o", tmp_path / "x.jpg", "--bit-depth", "16"], "JPEG holds 8"),
        (["render", a, "-o", tmp_path], "is a folder; give a file name or use --out-dir"),
        (["render", a, "-o", a / "x.png"], f"cannot create the folder {a}: a file has that name"),
        (["render", a, "--out-dir", tmp_path], f"{a} would be overwritten by its own drawing"),
        (["render", a, tmp_path / "sub" / "a.jpg", "--out-dir", out], "would both be drawn into"),
        (["render", a, "--out-dir", a], "is a file, not a folder"),
    ]
    for args, message in cases:
        assert run(*args) == 2, args
        (line,) = stderr_lines(capsys)
        assert message in line, (args, line)
    assert not out.exists()


# ---------------------------------------------------------------------------
# several inputs


def test_out_dir_and_format(photos, tmp_path, capsys):
    a, b = photos("a.png", "b.jpg")
    out = tmp_path / "drawings" / "today"  # created, parents too
    assert run("render", a, b, "--out-dir", out) == 0
    assert sorted(p.name for p in out.iterdir()) == ["a.png", "b.png"]
    assert stderr_lines(capsys)[-1] == "2 of 2 rendered"
    assert run("render", a, b, "--out-dir", out, "--format", "jpg", "-q") == 0
    assert sorted(p.name for p in out.iterdir()) == ["a.jpg", "a.png", "b.jpg", "b.png"]


def test_missing_input_among_several(photos, tmp_path, capsys):
    a, c = photos("a.png", "c.png")
    missing = tmp_path / "b.png"
    out = tmp_path / "out"
    assert run("render", a, missing, c, "--out-dir", out) == 1
    assert sorted(p.name for p in out.iterdir()) == ["a.png", "c.png"]
    lines = stderr_lines(capsys)
    assert f"pencilstudio render: {missing}: no such file" in lines
    assert lines[-1] == f"2 of 3 rendered; failed: {missing} (no such file)"


def test_two_processes(photos, tmp_path, capsys):
    a, b = photos("a.png", "b.png")
    assert run("render", a, b, "--out-dir", tmp_path / "out", "--jobs", "2", "-q") == 0
    for name in ("a.png", "b.png"):
        assert load_image(tmp_path / "out" / name).shape == (H, W, 3)
    assert capsys.readouterr().err == ""


def test_two_processes_with_a_failure(photos, tmp_path, capsys):
    (a,) = photos("a.png")
    (tmp_path / "bad.png").write_bytes(b"not a picture")
    assert run("render", a, tmp_path / "bad.png", "--out-dir", tmp_path / "o", "--jobs", "2") == 1
    assert [p.name for p in (tmp_path / "o").iterdir()] == ["a.png"]
    assert stderr_lines(capsys)[-1].startswith("1 of 2 rendered; failed: ")


# ---------------------------------------------------------------------------
# layers and masks


def test_layers(photos, tmp_path):
    (photo,) = photos("in.png")
    layers = tmp_path / "layers"
    assert run("render", photo, "-o", tmp_path / "d.png", "--layers", layers, "-q") == 0
    names = {"tone", "outline", "outline_multiply", "outline_strength", "rho", "photo", "drawing"}
    assert {p.stem for p in layers.iterdir()} == names
    assert np.array_equal(load_image(layers / "drawing.png"), load_image(tmp_path / "d.png"))
    assert load_image(layers / "rho.png").min() == 1.0  # no mask: the maximal operator
    grey = cv2.imread(str(layers / "outline_strength.png"), cv2.IMREAD_UNCHANGED)
    assert grey.ndim == 2


def test_layers_of_several_inputs_go_to_subfolders(photos, tmp_path):
    a, b = photos("a.png", "b.png")
    layers = tmp_path / "layers"
    assert run("render", a, b, "--out-dir", tmp_path / "o", "--layers", layers, "-q") == 0
    assert sorted(p.name for p in layers.iterdir()) == ["a", "b"]
    assert len(list((layers / "b").iterdir())) == 7


@pytest.mark.parametrize("suffix", [".ora", ".psd", ".tif"])
def test_layered_files(photos, tmp_path, suffix):
    (photo,) = photos("in.png")
    target = tmp_path / f"layers{suffix}"
    assert run("render", photo, "-o", tmp_path / "d.png", "--layers", target, "-q") == 0
    assert target.stat().st_size > 0
    assert sorted(p.name for p in tmp_path.iterdir()) == ["d.png", "in.png", target.name]


def test_layered_files_of_several_inputs_need_a_stem(photos, tmp_path, capsys):
    a, b = photos("a.png", "b.png")
    out = tmp_path / "o"
    args = ["render", a, b, "--out-dir", out, "-q", "--layers"]
    assert run(*args, tmp_path / "all.ora") == 2
    assert "{stem}" in stderr_lines(capsys)[-1]
    assert run(*args, f"{tmp_path}/{{stem}}.ora") == 0
    assert (tmp_path / "a.ora").is_file() and (tmp_path / "b.ora").is_file()


def _layer(tmp_path, name="rho"):
    return load_image(tmp_path / "layers" / f"{name}.png")[..., 0]


def test_rho_mask(photos, tmp_path):
    (photo,) = photos("in.png")
    mask = np.zeros((H, W), np.float32)
    mask[:, W // 2 :] = 1.0
    save_image(tmp_path / "rho.png", mask)
    args = ["render", photo, "-o", tmp_path / "d.png", "--layers", tmp_path / "layers", "-q"]
    assert run(*args, "--rho", tmp_path / "rho.png") == 0
    assert np.array_equal(_layer(tmp_path), mask)  # the painted rho, taken as is


def test_foreground_and_objects(photos, tmp_path):
    (photo,) = photos("in.png")
    fg = np.zeros((H, W), np.uint8)
    fg[12:36, 16:48] = 255
    Image.fromarray(fg).save(tmp_path / "fg.png")
    Image.fromarray((fg > 0).astype(np.uint8)).save(tmp_path / "labels.png")
    args = ["render", photo, "-o", tmp_path / "d.png", "--layers", tmp_path / "layers", "-q"]
    assert run(*args, "--foreground", tmp_path / "fg.png") == 0
    assert not list((tmp_path / "layers").glob("mask-*.png"))  # a foreground is no object
    from_mask = _layer(tmp_path)
    assert from_mask.min() < 1.0  # rho now varies with the foreground (Sec. 3.3)
    assert run(*args, "--objects", tmp_path / "labels.png") == 0
    assert np.array_equal(_layer(tmp_path), from_mask)  # the same region, as labels
    assert run(*args, "--auto-mask") == 0


def test_mask_per_input_stem(photos, tmp_path):
    a, b = photos("a.png", "b.png")
    (tmp_path / "masks").mkdir()
    for stem, value in (("a", 0.0), ("b", 1.0)):
        save_image(tmp_path / "masks" / f"{stem}.png", np.full((H, W), value, np.float32))
    rho = str(tmp_path / "masks" / "{stem}.png")
    layers = tmp_path / "layers"
    args = ["render", a, b, "--out-dir", tmp_path / "o", "--rho", rho, "--layers", layers]
    assert run(*args, "-q") == 0
    assert load_image(layers / "a" / "rho.png").max() == 0.0
    assert load_image(layers / "b" / "rho.png").min() == 1.0


@pytest.mark.parametrize(
    ("flag", "content", "message"),
    [
        (
            "--rho",
            np.zeros((10, 10), np.uint8),
            "the mask is 10 x 10 pixels but the photo is 64 x 48",
        ),
        ("--objects", np.zeros((H, W, 3), np.uint8) + [0, 0, 9], "not a colour image"),
        ("--foreground", None, "no such file"),
    ],
)
def test_bad_masks_fail_that_file(photos, tmp_path, capsys, flag, content, message):
    (photo,) = photos("in.png")
    mask = tmp_path / "mask.png"
    if content is not None:
        Image.fromarray(content.astype(np.uint8)).save(mask)
    assert run("render", photo, "-o", tmp_path / "d.png", flag, mask) == 1
    lines = stderr_lines(capsys)
    assert message in lines[0] and lines[-1].startswith("0 of 1 rendered; failed: ")
    assert not (tmp_path / "d.png").exists()


# ---------------------------------------------------------------------------
# failures leave nothing behind


def test_failed_save_leaves_no_file(photos, tmp_path, capsys, monkeypatch):
    (photo,) = photos("in.png")
    out = tmp_path / "out"
    out.mkdir()

    def read_only(*args, **kwargs):  # a read-only folder (root would write anyway)
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(os, "replace", read_only)
    assert run("render", photo, "-o", out / "d.png") == 1
    assert list(out.iterdir()) == []
    reason = f"cannot write {out / 'd.png'}: permission denied"
    assert stderr_lines(capsys)[-1] == f"0 of 1 rendered; failed: {photo} ({reason})"


def test_output_is_a_folder(photos, tmp_path, capsys):
    (photo,) = photos("in.png")
    (tmp_path / "d.png").mkdir()
    assert run("render", photo, "-o", tmp_path / "d.png") == 2
    assert "is a folder" in stderr_lines(capsys)[-1]
    assert list((tmp_path / "d.png").iterdir()) == []


def test_output_folders_are_created(photos, tmp_path):
    """-o, --out-dir and --layers follow one rule: a missing folder is made."""
    a, b = photos("a.png", "b.png")
    assert run("render", a, "-o", tmp_path / "new" / "deep" / "a.png", "-q") == 0
    assert (tmp_path / "new" / "deep" / "a.png").is_file()
    layers = str(tmp_path / "layers" / "{stem}.ora")
    assert run("render", a, b, "--out-dir", tmp_path / "out", "--layers", layers, "-q") == 0
    assert sorted(p.name for p in (tmp_path / "layers").iterdir()) == ["a.ora", "b.ora"]
    assert run("render", a, "-o", tmp_path / "c.png", "--layers", tmp_path / "f" / "g", "-q") == 0
    assert (tmp_path / "f" / "g" / "drawing.png").is_file()


def test_quality_with_png_says_it_applies_to_jpeg(photos, tmp_path, capsys):
    (photo,) = photos("in.png")
    assert run("render", photo, "-o", tmp_path / "out.png", "--quality", "80", "-q") == 0
    assert stderr_lines(capsys) == [
        "pencilstudio render: note: --quality applies to JPEG outputs only"
    ]
    assert run("render", photo, "-o", tmp_path / "out.jpg", "--quality", "80", "-q") == 0
    assert stderr_lines(capsys) == []


def test_internal_error_is_one_line(photos, tmp_path, capsys, monkeypatch):
    from pencilstudio.core import pipeline

    def boom(*args, **kwargs):
        raise RuntimeError("boom")

    monkeypatch.setattr(pipeline.Pipeline, "run", boom)
    a, b = photos("a.png", "b.png")
    assert run("render", a, b, "--out-dir", tmp_path / "o") == 1
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert "pencilstudio render: internal error: RuntimeError: boom" in err.splitlines()
    assert err.splitlines()[-1].startswith("0 of 2 rendered; failed: ")


# ---------------------------------------------------------------------------
# saturation and presets


def test_saturation_modes(photos, tmp_path):
    (photo,) = photos("in.png")
    for mode in ("paper", "perceptual", "grey"):
        args = ("render", photo, "-o", tmp_path / f"{mode}.png", "--saturation", mode, "-q")
        assert run(*args) == 0
    paper, perceptual, grey = (
        load_image(tmp_path / f"{m}.png") for m in ("paper", "perceptual", "grey")
    )
    assert np.abs(paper - perceptual).max() > 0.05
    assert np.array_equal(grey[..., 0], grey[..., 1]) and np.array_equal(grey[..., 0], grey[..., 2])


def rendered(photo, out, *flags) -> np.ndarray:
    assert run("render", photo, "-o", out, "-q", *flags) == 0
    return load_image(out)


def test_preset_then_flags(photos, tmp_path):
    """Override order: the defaults, then the preset, then each flag given."""
    from pencilstudio.io.presets import find_preset

    (photo,) = photos("in.png")
    graphite = find_preset("Graphite").params
    flags = ["--kappa", graphite.kappa, "--gamma", graphite.gamma, "--texture", graphite.texture]
    flags += ["--texture-strength", graphite.texture_strength]
    by_hand = rendered(photo, tmp_path / "a.png", *flags, "--saturation", "grey")
    by_preset = rendered(photo, tmp_path / "b.png", "--preset", "graphite")
    assert np.array_equal(by_hand, by_preset)
    # a flag overrides the preset's value, the rest of the preset stays
    mixed = rendered(photo, tmp_path / "c.png", "--preset", "Graphite", "--saturation", "paper")
    expect = rendered(photo, tmp_path / "d.png", *flags, "--saturation", "paper")
    assert np.array_equal(mixed, expect) and not np.array_equal(mixed, by_preset)


def test_preset_file_and_project(photos, tmp_path):
    from pencilstudio.io.presets import Preset, save_preset
    from pencilstudio.io.project import Project, save_project

    (photo,) = photos("in.png")
    style = Params(kappa=0.4, gamma=0.5, texture="none", saturation="perceptual")
    save_preset(tmp_path / "mine.json", Preset("Mine", style))
    from_file = rendered(photo, tmp_path / "a.png", "--preset", tmp_path / "mine.json")
    flags = ["--kappa", "0.4", "--gamma", "0.5", "--texture", "none", "--saturation", "perceptual"]
    assert np.array_equal(from_file, rendered(photo, tmp_path / "b.png", *flags))
    # a project's parameters, then the preset, then the flags
    save_project(tmp_path / "p.pencil", Project(photo.read_bytes(), "in.png", Params(kappa=0.05)))
    project = rendered(
        tmp_path / "p.pencil", tmp_path / "c.png", "--preset", tmp_path / "mine.json"
    )
    assert np.array_equal(project, from_file)
    project = rendered(
        tmp_path / "p.pencil",
        tmp_path / "d.png",
        "--preset",
        tmp_path / "mine.json",
        "--gamma",
        "2",
    )
    assert np.array_equal(project, rendered(photo, tmp_path / "e.png", *flags, "--gamma", "2"))


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "no preset is named 'velvet' ('pencilstudio presets' lists them)"),
        ("{", "it is not JSON"),
        ('{"kappa": 0.1}', "it is not a PencilStudio preset"),
    ],
)
def test_bad_preset_is_one_line_and_writes_nothing(photos, tmp_path, capsys, content, message):
    (photo,) = photos("in.png")
    spec = "velvet"
    if content is not None:
        spec = tmp_path / "bad.json"
        spec.write_text(content)
    assert run("render", photo, "-o", tmp_path / "out.png", "--preset", spec) == 2
    (line,) = stderr_lines(capsys)
    assert line.startswith("pencilstudio render: error: ") and message in line
    assert not (tmp_path / "out.png").exists()


def test_presets_lists_bundled_and_own(data_dir, capsys):
    from pencilstudio.io.presets import Preset, save_user_preset

    assert run("presets") == 0
    out = capsys.readouterr().out
    assert out.startswith("Paper (Wang et al. 2023)  Every default")
    assert "Graphite" in out and f"no presets of yours in {data_dir / 'presets'}" in out
    save_user_preset(Preset("Mine", Params(kappa=0.3), "my portraits"))
    (data_dir / "presets" / "broken.json").write_text("[")
    assert run("presets") == 0
    captured = capsys.readouterr()
    assert f"your presets ({data_dir / 'presets'}):" in captured.out
    assert "\nMine" in captured.out and "my portraits" in captured.out
    (line,) = captured.err.splitlines()
    assert line.startswith("pencilstudio presets: cannot read preset ") and "not JSON" in line


# ---------------------------------------------------------------------------
# projects


def layer_names(path: Path) -> list[str]:
    """The layer names of a layered file or PNG folder, top first."""
    if path.is_dir():
        return sorted((p.stem for p in path.iterdir()), reverse=True)
    if path.suffix == ".ora":
        import xml.etree.ElementTree as ET
        import zipfile

        with zipfile.ZipFile(path) as z:
            return [el.get("name") for el in ET.fromstring(z.read("stack.xml")).iter("layer")]
    if path.suffix == ".psd":
        from psd_tools import PSDImage

        return [layer.name for layer in reversed(list(PSDImage.open(path)))]
    from psdtags import TiffImageSourceData

    layers = TiffImageSourceData.fromtiff(path).layers.layers
    return [layer.info[0].value for layer in reversed(layers)]  # the Unicode names


@pytest.mark.parametrize("target", ["layers.ora", "layers.psd", "layers.tif", "layers/"])
def test_project_layers_carry_the_object_names(photos, tmp_path, target):
    from pencilstudio.core.objects import SceneObject
    from pencilstudio.core.params import Params
    from pencilstudio.io.project import Project, save_project

    (photo,) = photos("in.png")
    near, far, spoon = (np.zeros((H, W), bool) for _ in range(3))
    far[H // 2 :] = near[10:30, 20:40] = spoon[:4, :4] = True
    objects = (
        SceneObject("Saucer", (200, 40, 40), True, far),
        SceneObject("Spoon", (0, 0, 255), False, spoon),
        SceneObject("Tasse ☕", (40, 200, 40), True, near),
    )
    project = Project(photo.read_bytes(), "in.png", Params(texture="none"), objects=objects)
    save_project(tmp_path / "scene.pencil", project)
    out = f"{tmp_path}/{target}"
    assert run("render", tmp_path / "scene.pencil", "-o", tmp_path / "d.png", "--layers", out) == 0
    names = layer_names(Path(out))
    if target.endswith("/"):  # file names: depth rank and the name made file-safe
        assert [n for n in names if n.startswith("mask")] == ["mask-02-Tasse", "mask-01-Saucer"]
    else:  # the hidden spoon shaped nothing and is left out, as the editor does
        assert names[:3] == ["Tasse ☕", "Saucer", "rho (1 = max operator)"]


def test_label_image_objects_are_named_by_their_label(photos, tmp_path):
    (photo,) = photos("in.png")
    labels = np.zeros((H, W), np.uint8)
    labels[:10], labels[20:30] = 1, 3
    Image.fromarray(labels).save(tmp_path / "labels.png")
    out = tmp_path / "layers.ora"
    args = ["render", photo, "-o", tmp_path / "d.png", "--objects", tmp_path / "labels.png"]
    assert run(*args, "--layers", out, "-q") == 0
    assert layer_names(out)[:2] == ["Object 3", "Object 1"]


def test_project_input(photos, tmp_path, capsys):
    from pencilstudio.core.params import Params
    from pencilstudio.io.project import Project, save_project

    (photo,) = photos("in.png")
    project = Project(photo.read_bytes(), "in.png", Params(kappa=0.3, texture="none"))
    save_project(tmp_path / "scene.pencil", project)
    assert run("render", tmp_path / "scene.pencil", "--out-dir", tmp_path / "o", "-q") == 0
    drawing = load_image(tmp_path / "o" / "scene.png")
    direct = tmp_path / "direct.png"
    assert run("render", photo, "-o", direct, "--kappa", "0.3", "--texture", "none", "-q") == 0
    assert np.array_equal(drawing, load_image(direct))  # the project's own parameters
    assert run("render", tmp_path / "scene.pencil", "-o", tmp_path / "x.png", "--auto-mask") == 2
    assert "brings its own masks" in capsys.readouterr().err


# ---------------------------------------------------------------------------
# progress on a terminal


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


def test_terminal_progress_redraws_one_line(photos, tmp_path, monkeypatch):
    a, b = photos("a.png", "b.png")
    terminal = _Terminal()
    monkeypatch.setattr(sys, "stderr", terminal)
    assert run("render", a, b, "--out-dir", tmp_path / "o") == 0
    text = terminal.getvalue()
    assert "\r\x1b[K[1/2] a.png: photo_lightness (1/" in text  # stage progress, redrawn in place
    assert text.endswith("2 of 2 rendered\n")
    assert text.count("\n") == 2  # the last progress line and the summary


# ---------------------------------------------------------------------------
# the editor branch


def test_no_arguments_open_the_editor(monkeypatch, photos):
    monkeypatch.setenv("QT_QPA_PLATFORM", "offscreen")
    (photo,) = photos("photo.png")
    opened = []
    fake = types.ModuleType("pencilstudio.gui.app")
    fake.run = lambda path=None: opened.append(path) or 0
    monkeypatch.setitem(sys.modules, "pencilstudio.gui.app", fake)
    assert main([]) == 0
    assert main([str(photo)]) == 0
    assert opened == [None, str(photo)]


def test_editor_missing(monkeypatch, capsys):
    monkeypatch.setenv("QT_QPA_PLATFORM", "offscreen")
    monkeypatch.setitem(sys.modules, "pencilstudio.gui.app", None)  # import fails
    assert main([]) == 2
    assert "the editor cannot start" in capsys.readouterr().err


@pytest.mark.parametrize(
    ("word", "message"),
    [
        ("rendr", "pencilstudio: rendr: no such file (did you mean 'pencilstudio render'?)"),
        ("holiday.jpg", "pencilstudio: holiday.jpg: no such file"),
    ],
)
def test_unknown_first_word(monkeypatch, capsys, word, message):
    monkeypatch.setitem(sys.modules, "pencilstudio.gui.app", None)  # never reached
    assert main([word]) == 2
    assert stderr_lines(capsys) == [message]


def test_no_display_is_one_line(monkeypatch, capsys):
    monkeypatch.setattr(sys, "platform", "linux")
    for name in ("DISPLAY", "WAYLAND_DISPLAY", "QT_QPA_PLATFORM"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setitem(sys.modules, "pencilstudio.gui.app", None)  # never reached
    assert main([]) == 2
    (line,) = stderr_lines(capsys)
    assert line.startswith("pencilstudio: no display found") and "pencilstudio render" in line


def test_help_and_version(capsys):
    assert main(["--help"]) == 0
    assert "render --help" in capsys.readouterr().out
    assert main(["render", "--help"]) == 0
    text = capsys.readouterr().out
    assert "--foreground" in text
    for flag in ("--texture-strength", "--texture-direction {follow,fixed}", "--texture-angle"):
        assert flag in text
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.startswith("pencilstudio ")


# ---------------------------------------------------------------------------
# the real thing


def test_python_m_pencilstudio(photos, tmp_path):
    a, b = photos("a.png", "b.png")
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "pencilstudio", "render", str(a), str(tmp_path / "nope.png")]
    done = subprocess.run(
        [*cmd, "--out-dir", str(tmp_path / "o")], capture_output=True, text=True, env=env
    )
    assert done.returncode == 1
    assert done.stdout == ""
    assert (
        done.stderr.splitlines()[-1]
        == f"1 of 2 rendered; failed: {tmp_path / 'nope.png'} (no such file)"
    )
    assert "Traceback" not in done.stderr
    assert load_image(tmp_path / "o" / "a.png").shape == (H, W, 3)


def test_cli_module_imports_little():
    """`pencilstudio --help` must not pay for numpy, OpenCV or Qt."""
    heavy = "{'numpy', 'cv2', 'PySide6'}"
    code = f"import sys, pencilstudio.cli; print(sorted({heavy} & set(sys.modules)))"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env)
    assert out.stdout.strip() == "[]", out.stderr
    assert cli.PROG == "pencilstudio"


@pytest.mark.parametrize("mask", [[], ["--auto-mask"]], ids=["paper-rho", "auto-mask"])
def test_same_photo_same_drawing_in_one_process_and_across_processes(tmp_path, mask):
    """Every stage is a pure function of its inputs (GrabCut and k-means included)."""
    sample = ROOT / "resources" / "sample.jpg"
    copies = [tmp_path / "a.jpg", tmp_path / "b.jpg"]
    for copy in copies:
        copy.write_bytes(sample.read_bytes())
    drawings = []
    for k in range(2):  # twice in this process: OpenCV's random state has moved on
        assert run("render", sample, "-o", tmp_path / f"here{k}.png", "-q", *mask) == 0
        drawings.append((tmp_path / f"here{k}.png").read_bytes())
    assert run("render", *copies, "--out-dir", tmp_path / "o", "--jobs", "2", "-q", *mask) == 0
    drawings += [(tmp_path / "o" / f"{c.stem}.png").read_bytes() for c in copies]
    assert all(d == drawings[0] for d in drawings)
