"""The command line: exit codes, outputs, layers, masks, failures, several processes."""

from __future__ import annotations

import collections
import gc
import io
import os
import signal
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
from pencilstudio.core.threads import cores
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


def fresh_python(code: str, *args) -> subprocess.CompletedProcess:
    """``python -c code args`` in a new process that imports this checkout."""
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    command = [sys.executable, "-c", code, *map(str, args)]
    return subprocess.run(command, capture_output=True, text=True, env=env)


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
        (["--texture-angle", "nan"], "texture_angle must be a finite number, not nan"),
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
        (["render", a, "--out-dir", tmp_path], f"would overwrite the photo {a}"),
        (["render", a, tmp_path / "sub" / "a.jpg", "--out-dir", out], "a.jpg would both be"),
        (["render", a, "--out-dir", a], "is a file, not a folder"),
    ]
    for args, message in cases:
        assert run(*args) == 2, args
        (line,) = stderr_lines(capsys)
        assert message in line, (args, line)
    assert not out.exists()


# ---------------------------------------------------------------------------
# nothing is destroyed: clashes, existing files, placeholders


def refused(capsys, *args) -> str:
    """Run a command that must be refused before rendering; its one line."""
    assert run(*args) == 2, args
    (line,) = stderr_lines(capsys)
    assert line.startswith("pencilstudio render: error: "), line
    return line


def test_an_output_through_a_link_never_overwrites_the_input(photos, tmp_path, capsys):
    (photo,) = photos("in.png")
    original = photo.read_bytes()
    (tmp_path / "here").symlink_to(".")  # ln -s . here
    line = refused(capsys, "render", photo, "--out-dir", tmp_path / "here")
    assert line.endswith(f"would overwrite the photo {photo}")
    assert f"the drawing of {photo} ({tmp_path / 'here' / 'in.png'})" in line
    (tmp_path / "o").mkdir()
    os.link(photo, tmp_path / "o" / "in.png")  # a hard link: another path, the same file
    assert "would overwrite the photo" in refused(
        capsys, "render", photo, "--out-dir", tmp_path / "o"
    )
    (tmp_path / "link.png").symlink_to(photo)
    assert "would overwrite the photo" in refused(
        capsys, "render", photo, "-o", tmp_path / "link.png"
    )
    assert photo.read_bytes() == original


def test_outputs_never_overwrite_one_another_or_an_input(photos, tmp_path, capsys):
    photo, named = photos("in.png", "photo.png")  # photo.png: a layer's name too
    out = tmp_path / "out"
    out.mkdir()
    mask = out / "in.png"
    save_image(mask, np.ones((H, W), np.float32))
    texture = tmp_path / "paper.png"
    save_image(texture, np.full((32, 32), 0.8, np.float32))
    before = {p: p.read_bytes() for p in (photo, named, mask, texture)}
    d = tmp_path / "d"
    cases = [
        (
            ["-o", f"{d}.tif", "--layers", f"{d}.tif"],
            f"the layers of {photo} and the drawing of {photo} would both be {d}.tif",
        ),
        (
            ["-o", f"{d}.png", "--layers", f"{d}.png/"],
            f"the layers folder of {photo} and the drawing of {photo} would both be {d}.png",
        ),
        (
            ["--out-dir", out, "--foreground", f"{out}/{{stem}}.png"],
            f"would overwrite the foreground mask of {photo} {mask}",
        ),
        (["-o", texture, "--texture", texture], f"would overwrite the texture {texture}"),
        (
            ["-o", tmp_path / "mask-01-x.png", "--layers", f"{tmp_path}/"],
            "could be overwritten by an object mask layer",
        ),
    ]
    for flags, message in cases:
        line = refused(capsys, "render", photo, *flags)
        assert message in line, (flags, line)
    line = refused(capsys, "render", named, "-o", f"{d}.png", "--layers", f"{tmp_path}/")
    assert line.endswith(f"the photo layer of {named} ({named}) would overwrite the photo {named}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["in.png", "out", "paper.png", "photo.png"]
    assert [p.name for p in out.iterdir()] == ["in.png"]
    assert all(p.read_bytes() == data for p, data in before.items())


def test_existing_files(photos, tmp_path, capsys):
    """Images of the output's format are replaced; other files only with --overwrite."""
    (photo,) = photos("in.png")
    out = tmp_path / "out.png"
    save_image(out, np.zeros((4, 4), np.float32))  # an old drawing: replaced
    assert run("render", photo, "-o", out, "-q") == 0
    assert load_image(out).shape == (H, W, 3)
    notes = tmp_path / "notes.png"
    notes.write_text("my notes, named by mistake")
    jpeg = tmp_path / "photo.png"
    jpeg.write_bytes(cv2.imencode(".jpg", np.zeros((8, 8, 3), np.uint8))[1].tobytes())
    layered = tmp_path / "layers.ora"
    layered.write_text("not a layered file")
    for target, kind, flags in (
        (notes, "PNG", ["-o", notes]),
        (jpeg, "PNG", ["-o", jpeg]),
        (layered, "OpenRaster", ["-o", tmp_path / "x.png", "--layers", layered]),
    ):
        before = target.read_bytes()
        line = refused(capsys, "render", photo, *flags)
        role = "the layers" if kind == "OpenRaster" else "the drawing"
        assert line.endswith(
            f"{target} exists and is not a {kind} image: it would be lost as {role} of "
            f"{photo}; --overwrite replaces it anyway"
        )
        assert target.read_bytes() == before
        assert run("render", photo, *flags, "--overwrite", "-q") == 0
        assert target.read_bytes() != before
    assert not (tmp_path / "x.png").exists() or load_image(tmp_path / "x.png").shape == (H, W, 3)


def test_no_overwrite_skips_inputs_whose_files_exist(photos, tmp_path, capsys):
    a, b = photos("a.png", "b.png")
    (tmp_path / "o").mkdir()
    kept = tmp_path / "o" / "a.png"
    kept.write_text("anything")
    assert run("render", a, b, "--out-dir", tmp_path / "o", "--no-overwrite") == 0
    lines = stderr_lines(capsys)
    assert lines[0] == f"pencilstudio render: skipped {a}: {kept} exists (--no-overwrite)"
    assert lines[-1] == "1 of 2 rendered, 1 skipped (--no-overwrite)"
    assert kept.read_text() == "anything"
    assert load_image(tmp_path / "o" / "b.png").shape == (H, W, 3)
    assert run("render", a, "-o", "x.png", "--overwrite", "--no-overwrite") == 2  # one or other


def test_help_says_what_is_overwritten(capsys):
    assert main(["render", "--help"]) == 0
    text = " ".join(capsys.readouterr().out.split())
    assert (
        "An existing drawing or layers file is replaced (as image tools do) if it is an image "
        "of the output's format; any other file only with --overwrite" in text
    )
    assert "--no-overwrite" in text and "{stem}" in text
    assert "any number (a stroke has no head: 180 is 0, -30 is 150, 400 is 40)" in text


def test_stem_in_every_output_path(photos, tmp_path):
    a, b = photos("a.png", "b.png")
    assert run("render", a, b, "--out-dir", f"{tmp_path}/od/{{stem}}", "-q") == 0
    assert (tmp_path / "od" / "a" / "a.png").is_file() and (
        tmp_path / "od" / "b" / "b.png"
    ).is_file()
    assert run("render", a, b, "-o", f"{tmp_path}/d/{{stem}}-pencil.jpg", "-q") == 0
    assert sorted(p.name for p in (tmp_path / "d").iterdir()) == ["a-pencil.jpg", "b-pencil.jpg"]


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (
            ["--out-dir", "od/{name}"],
            "--out-dir od/{name}: unknown placeholder {name}; the only one is {stem}",
        ),
        (
            ["-o", "x.png", "--texture", "{stem}.png"],
            "--texture {stem}.png: {stem} has no meaning here: one texture is used for every input",
        ),
        (
            ["-o", "x.png", "--preset", "{stem}.json"],
            "--preset {stem}.json: {stem} has no meaning here",
        ),
        (
            ["-o", "x.png", "--layers", "out.pds"],
            "--layers out.pds: a layered file ends in .ora, .psd, .tif or .tiff, and a folder "
            "of PNGs in / (out.pds/), not in .pds",
        ),
        (["-o", "x.png", "--layers", "out.png"], "not in .png"),
        (["-o", "x.png", "--layers", "layers"], "(layers/), not in no suffix"),
    ],
)
def test_paths_that_mean_nothing_are_refused(photos, tmp_path, capsys, monkeypatch, flags, message):
    (photo,) = photos("in.png")
    monkeypatch.chdir(tmp_path)
    assert message in refused(capsys, "render", photo, *flags)
    assert {p.name for p in tmp_path.iterdir()} <= {"data", "in.png"}  # nothing made


def test_any_texture_angle_is_wrapped(photos, tmp_path):
    (photo,) = photos("in.png")
    fixed = ["--texture-direction", "fixed"]
    drawn = {
        a: rendered(photo, tmp_path / f"{a}.png", *fixed, "--texture-angle", a)
        for a in ("0", "180", "150", "-30", "40", "400")
    }
    assert np.array_equal(drawn["180"], drawn["0"])
    assert np.array_equal(drawn["-30"], drawn["150"])
    assert np.array_equal(drawn["400"], drawn["40"])
    assert not np.array_equal(drawn["0"], drawn["40"])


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
# several processes: stopping, dying, sharing the cores


def photo_files(folder: Path, count: int, size=(480, 640)) -> list[Path]:
    """``count`` photos big enough to take a while (a few tenths of a second each)."""
    y, x = np.mgrid[0 : size[0], 0 : size[1]] / np.array(size)[:, None, None]
    paths = []
    for i in range(count):
        rng = np.random.default_rng(i)
        image = np.stack([x, y, 1 - x * y], axis=-1) * 0.6 + 0.2 + rng.normal(0, 0.03, (*size, 3))
        paths.append(folder / f"p{i:02d}.png")
        save_image(paths[-1], np.clip(image, 0, 1).astype(np.float32))
    return paths


def cli_process(args, tmp_path, *, faults: str | None = None, **popen) -> subprocess.Popen:
    """``python -m pencilstudio ARGS`` in a process of its own; ``faults``: code run at
    the start of it and of each worker it starts (a sitecustomize), to break things."""
    path = [str(ROOT)]
    if faults is not None:
        hooks = tmp_path / "hooks"
        hooks.mkdir(exist_ok=True)
        (hooks / "sitecustomize.py").write_text(faults)
        path.insert(0, str(hooks))
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(path), "PENCILSTUDIO_TEST": str(tmp_path)}
    cmd = [sys.executable, "-m", "pencilstudio", "render", *map(str, args)]
    return subprocess.Popen(cmd, env=env, stderr=subprocess.PIPE, text=True, **popen)


def ours(tmp_path) -> list[int]:
    """Processes still running with this test's mark in their environment (Linux)."""
    mark = f"PENCILSTUDIO_TEST={tmp_path}".encode()  # (unique: other test runs may be alive)
    found = []
    for entry in os.scandir("/proc"):
        try:
            if entry.name.isdigit():
                if mark in Path(entry.path, "environ").read_bytes().split(b"\0"):
                    found.append(int(entry.name))
        except OSError:
            pass
    return found


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
@pytest.mark.parametrize("to", ["the command", "its process group"])
def test_ctrl_c_stops_a_batch_of_processes(tmp_path, to):
    photos_ = photo_files(tmp_path, 12)
    out = tmp_path / "out"
    # from the fourth photo on each takes a minute to read (as a huge one would), so
    # the batch is still under way however fast the machine renders the first three
    slow = (
        "import time\n"
        "from pencilstudio.io import images\n"
        "load = images.load_photo\n"
        "def slow(path, **kw):\n"
        "    if int(str(path)[-6:-4]) >= 3:\n"
        "        time.sleep(60)\n"
        "    return load(path, **kw)\n"
        "images.load_photo = slow\n"
    )
    process = cli_process(
        [*photos_, "--out-dir", out, "--jobs", "2", "--layers", f"{tmp_path}/L/"],
        tmp_path,
        faults=slow,
        start_new_session=True,
        # as a terminal starts it: a test run in the background (``&``) ignores
        # Ctrl-C, and a program started so rightly ignores it too
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    try:
        first = process.stderr.readline()  # the first photo is done: the others are under way
        assert first.startswith("[1/12] "), first
        if to == "the command":
            process.send_signal(signal.SIGINT)
        else:  # what a terminal's Ctrl-C does
            os.killpg(process.pid, signal.SIGINT)
        rest = process.communicate(timeout=60)[1]
    finally:
        if process.poll() is None:  # (failed: leave no batch running for later tests)
            os.killpg(process.pid, signal.SIGKILL)
            process.communicate()
    assert process.returncode == 130
    assert rest.splitlines()[-1] == "pencilstudio render: interrupted"
    assert ours(tmp_path) == []  # no worker left running
    drawings = sorted(out.iterdir())
    # those reported, and at most one per worker that was putting its files in place
    reported = 1 + sum(line.startswith("[") for line in rest.splitlines())
    assert reported <= len(drawings) <= reported + 2 < 12
    for drawing in drawings:  # each whole, nothing half-written or staged left
        assert drawing.suffix == ".png" and load_image(drawing).shape == (480, 640, 3)
        assert len(list((tmp_path / "L" / drawing.stem).iterdir())) == 7
    assert list(tmp_path.rglob(".*")) == []  # no staging folder, no temporary


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc")
def test_a_worker_that_dies_fails_its_own_input_only(tmp_path):
    photos_ = photo_files(tmp_path, 4, size=(48, 64))
    faults = (
        "import os, signal\n"
        "from pencilstudio.io import images\n"
        "load = images.load_photo\n"
        "def dying(path, **kw):\n"
        "    if str(path).endswith('p01.png'):\n"
        "        os.kill(os.getpid(), signal.SIGKILL)\n"
        "    if str(path).endswith('p02.png'):\n"
        "        raise RuntimeError('a bug\\nover two lines\\n')\n"
        "    return load(path, **kw)\n"
        "images.load_photo = dying\n"
    )
    process = cli_process(
        [*photos_, "--out-dir", tmp_path / "o", "--jobs", "2", "-q"], tmp_path, faults=faults
    )
    err = process.communicate(timeout=120)[1]
    assert process.returncode == 1
    lines = err.splitlines()
    p01, p02 = photos_[1], photos_[2]
    assert (
        f"pencilstudio render: {p01}: its process was killed (SIGKILL, perhaps for want of memory)"
        in lines
    )
    (bug,) = [line for line in lines if line.startswith(f"pencilstudio render: {p02} (")]
    assert (
        "internal error at pencilstudio/cli.py:" in bug
        and "RuntimeError: a bug over two lines -- a bug" in bug
    )
    assert lines[-1] == (
        f"2 of 4 rendered; failed: {p01} (its process was killed (SIGKILL, perhaps for want of "
        f"memory)), {p02} (internal error, a bug)"
    )
    assert len(lines) == 3
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["p00.png", "p03.png"]


def test_worker_processes_share_the_cores(tmp_path):
    """Each of the --jobs workers' pools (the strips, the texture solve) takes the
    worker's share of the cores, as OpenCV does, not every core each."""
    photos_ = photo_files(tmp_path, 2)
    log = tmp_path / "threads.log"
    faults = (  # every process notes the threads it starts
        "import os, threading\n"
        "start = threading.Thread.start\n"
        "def noted(thread):\n"
        f"    with open({str(log)!r}, 'a') as f:\n"
        "        f.write(f'{os.getpid()} {thread.name}\\n')\n"
        "    start(thread)\n"
        "threading.Thread.start = noted\n"
    )
    process = cli_process(
        [*photos_, "--out-dir", tmp_path / "o", "--jobs", "2", "-q"], tmp_path, faults=faults
    )
    err = process.communicate(timeout=120)[1]
    assert process.returncode == 0, err
    assert sorted(p.name for p in (tmp_path / "o").iterdir()) == ["p00.png", "p01.png"]
    started = collections.defaultdict(set)  # (process, pool) -> its threads' names
    for line in log.read_text().splitlines():
        pid, name = line.split(" ", 1)
        if name.startswith("pencilstudio-"):
            started[pid, name.rsplit("_", 1)[0]].add(name)
    share = max(1, cores() // 2)
    assert started and max(map(len, started.values())) <= share, started


# ---------------------------------------------------------------------------
# layers and masks


def test_layers(photos, tmp_path):
    (photo,) = photos("in.png")
    layers = tmp_path / "layers"
    assert run("render", photo, "-o", tmp_path / "d.png", "--layers", f"{layers}/", "-q") == 0
    names = {"tone", "outline", "outline_multiply", "outline_strength", "rho", "photo", "drawing"}
    assert {p.stem for p in layers.iterdir()} == names
    assert np.array_equal(load_image(layers / "drawing.png"), load_image(tmp_path / "d.png"))
    assert load_image(layers / "rho.png").min() == 1.0  # no mask: the maximal operator
    grey = cv2.imread(str(layers / "outline_strength.png"), cv2.IMREAD_UNCHANGED)
    assert grey.ndim == 2


@pytest.mark.parametrize(
    ("name", "depth"), [("d.png", "8"), ("d.png", "16"), ("d.jpg", "8"), ("d.tif", "16")]
)
def test_the_drawing_is_the_same_file_with_its_layers(photos, tmp_path, name, depth):
    """With --layers the drawing is written from the layers' merged image: the
    file of the drawing rendered alone, byte for byte."""
    (photo,) = photos("in.png")
    alone, layered = tmp_path / "alone", tmp_path / "layered"
    args = ["render", photo, "--bit-depth", depth, "-q"]
    assert run(*args, "-o", alone / name) == 0
    assert run(*args, "-o", layered / name, "--layers", layered / "d.psd") == 0
    assert (layered / name).read_bytes() == (alone / name).read_bytes()


def test_layers_of_several_inputs_go_to_subfolders(photos, tmp_path):
    a, b = photos("a.png", "b.png")
    layers = tmp_path / "layers"
    assert run("render", a, b, "--out-dir", tmp_path / "o", "--layers", f"{layers}/", "-q") == 0
    assert sorted(p.name for p in layers.iterdir()) == ["a", "b"]
    assert len(list((layers / "b").iterdir())) == 7


@pytest.mark.parametrize("suffix", [".ora", ".psd", ".tif"])
def test_layered_files(photos, tmp_path, suffix):
    (photo,) = photos("in.png")
    target = tmp_path / f"layers{suffix}"
    for _ in range(2):  # the second time, the first run's file is replaced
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
    args = ["render", photo, "-o", tmp_path / "d.png", "--layers", f"{tmp_path}/layers/", "-q"]
    assert run(*args, "--rho", tmp_path / "rho.png") == 0
    assert np.array_equal(_layer(tmp_path), mask)  # the painted rho, taken as is


def test_foreground_and_objects(photos, tmp_path):
    (photo,) = photos("in.png")
    fg = np.zeros((H, W), np.uint8)
    fg[12:36, 16:48] = 255
    Image.fromarray(fg).save(tmp_path / "fg.png")
    Image.fromarray((fg > 0).astype(np.uint8)).save(tmp_path / "labels.png")
    args = ["render", photo, "-o", tmp_path / "d.png", "--layers", f"{tmp_path}/layers/", "-q"]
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
    args = ["render", a, b, "--out-dir", tmp_path / "o", "--rho", rho, "--layers", f"{layers}/"]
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
    (line,) = stderr_lines(capsys)  # one input: its reason once, no summary
    assert line.startswith(f"pencilstudio render: {photo}: {mask}: ") and message in line
    assert not (tmp_path / "d.png").exists()


# ---------------------------------------------------------------------------
# failures leave nothing behind


@pytest.fixture
def read_only(tmp_path):
    """``make(folder)``: a folder nothing can be written into, root included (chmod, and
    chattr +i for root); skips where the system cannot make one."""
    made = []

    def make(folder: Path) -> Path:
        folder.mkdir(parents=True, exist_ok=True)
        folder.chmod(0o555)
        made.append(folder)
        if os.geteuid() == 0:
            subprocess.run(["chattr", "+i", str(folder)], capture_output=True)
        try:
            (folder / "probe").touch()
        except OSError:
            return folder
        (folder / "probe").unlink()
        pytest.skip("this system cannot make a folder read-only to root")

    yield make
    for folder in made:
        subprocess.run(["chattr", "-i", str(folder)], capture_output=True)
        folder.chmod(0o755)


def test_unwritable_folder_is_found_before_rendering(
    photos, tmp_path, capsys, read_only, monkeypatch
):
    from pencilstudio.core import pipeline

    def never(*args, **kwargs):
        raise AssertionError("rendered")

    monkeypatch.setattr(pipeline.Pipeline, "run", never)  # a render would exit 1, not 2
    a, b = photos("a.png", "b.png")
    locked = read_only(tmp_path / "locked")
    line = refused(capsys, "render", a, b, "--out-dir", locked)
    assert line.startswith(f"pencilstudio render: error: cannot write to the folder {locked}: ")
    # only the drawing's folder is locked: the layers are not written either
    layers = tmp_path / "layers.ora"
    refused(capsys, "render", a, "-o", locked / "a.png", "--layers", layers)
    assert not layers.exists()


def test_a_photo_gets_all_its_files_or_none(photos, tmp_path, capsys, monkeypatch):
    """The drawing fails to write after the layers did: the layers are not left behind."""
    from pencilstudio.errors import PencilError
    from pencilstudio.io import images

    def full(pixels, path):
        raise PencilError(f"cannot write {path}: No space left on device")

    (photo,) = photos("in.png")
    monkeypatch.setattr(images.Pixels, "save", full)
    out = tmp_path / "out"
    for layers in (out / "d.ora", f"{out}/layers/"):
        assert run("render", photo, "-o", out / "d.png", "--layers", layers) == 1
        (line,) = stderr_lines(capsys)
        reason = f"cannot write {out / 'd.png'}: No space left on device"
        assert line == f"pencilstudio render: {photo}: {reason}"
        folder = isinstance(layers, str)  # the PNGs' folder is made before rendering
        assert sorted(p.name for p in out.rglob("*")) == (["layers"] if folder else [])


def test_failed_save_leaves_no_file(photos, tmp_path, capsys, monkeypatch):
    (photo,) = photos("in.png")
    out = tmp_path / "out"
    out.mkdir()

    def read_only(*args, **kwargs):  # a read-only folder (root would write anyway)
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr(os, "replace", read_only)
    assert run("render", photo, "-o", out / "d.png") == 1
    assert list(out.iterdir()) == []
    reason = f"cannot write {out / 'd.png'}: permission denied"  # not its staged copy
    assert stderr_lines(capsys) == [f"pencilstudio render: {photo}: {reason}"]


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
    assert run("render", a, "-o", tmp_path / "c.png", "--layers", f"{tmp_path}/f/g/", "-q") == 0
    assert (tmp_path / "f" / "g" / "drawing.png").is_file()


def test_quality_with_png_says_it_applies_to_jpeg(photos, tmp_path, capsys):
    (photo,) = photos("in.png")
    assert run("render", photo, "-o", tmp_path / "out.png", "--quality", "80", "-q") == 0
    assert stderr_lines(capsys) == [
        "pencilstudio render: note: --quality applies to JPEG outputs only"
    ]
    assert run("render", photo, "-o", tmp_path / "out.jpg", "--quality", "80", "-q") == 0
    assert stderr_lines(capsys) == []


def test_internal_error_is_a_bug_report(photos, tmp_path, capsys, monkeypatch):
    """A bug: one line per file, naming it, its size, the versions and where to report."""
    from pencilstudio import __version__
    from pencilstudio.about import ISSUES_URL
    from pencilstudio.core import pipeline

    def boom(*args, **kwargs):  # as OpenCV words its errors: over lines, a newline at the end
        raise cv2.error("OpenCV(5.1.0) x.cpp:1214: error: (-215:Assertion failed)\n in 'f'\n")

    monkeypatch.setattr(pipeline.Pipeline, "run", boom)
    a, b = photos("a.png", "b.png")
    assert run("render", a, b, "--out-dir", tmp_path / "o") == 1
    lines = stderr_lines(capsys)
    assert len(lines) == 3 and "" not in lines
    for photo, line in zip((a, b), lines, strict=False):
        assert line.startswith(f"pencilstudio render: {photo} ({W} x {H} px): internal error at ")
        assert " at pencilstudio/engine.py:" in line  # the innermost frame of ours
        assert "error: (-215:Assertion failed) in 'f' -- a bug in PencilStudio " in line
        assert (
            f"PencilStudio {__version__} (OpenCV {cv2.__version__}, numpy {np.__version__}" in line
        )
        assert line.endswith(f"please report it with this line at {ISSUES_URL}")
    assert (
        lines[-1]
        == f"0 of 2 rendered; failed: {a} (internal error, a bug), {b} (internal error, a bug)"
    )
    assert run("render", a, "-o", tmp_path / "one.png") == 1  # one input: the line once
    (line,) = stderr_lines(capsys)
    assert line.startswith(f"pencilstudio render: {a} ({W} x {H} px): internal error")


def test_bug_report_points_at_the_issue_tracker():
    import xml.etree.ElementTree as ET

    from pencilstudio.about import APP_ID, ISSUES_URL

    metainfo = ET.parse(ROOT / "packaging" / f"{APP_ID}.metainfo.xml").getroot()
    assert metainfo.find("url[@type='bugtracker']").text == ISSUES_URL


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


def graphite_flags(preset) -> list:
    """The flags that draw as the bundled Graphite does (its saturation last)."""
    p = preset.params
    flags = ["--kappa", p.kappa, "--gamma", p.gamma, "--texture", p.texture]
    return [*flags, "--texture-strength", p.texture_strength, "--saturation", p.saturation]


def test_preset_then_flags(photos, tmp_path):
    """Override order: the defaults, then the preset, then each flag given."""
    from pencilstudio.io.presets import find_preset

    (photo,) = photos("in.png")
    flags = graphite_flags(find_preset("Graphite"))[:-2]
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


def test_a_preset_name_says_which_file_it_picks(photos, tmp_path, data_dir, capsys):
    from pencilstudio.io.presets import Preset, find_preset, save_preset

    (photo,) = photos("in.png")
    folder = data_dir / "presets"
    folder.mkdir(parents=True)
    save_preset(folder / "Graphite.json", Preset("Graphite", Params(kappa=0.05)))  # by hand
    save_preset(folder / "a.json", Preset("Mine", Params(kappa=0.1, texture="none")))
    save_preset(folder / "b.json", Preset("mine", Params(kappa=0.3, texture="none")))
    assert run("presets") == 0
    listed = capsys.readouterr()
    assert "Graphite  " not in listed.out.split("your presets")[1]  # not listed as yours
    assert listed.err.splitlines() == [
        f"pencilstudio presets: preset {folder / 'Graphite.json'} is left out: its name "
        "'Graphite' is that of a bundled preset, which the name picks; rename one of them",
        f"pencilstudio presets: preset {folder / 'b.json'} is left out: its name 'mine' is "
        f"that of the preset in {folder / 'a.json'}, which the name picks; rename one of them",
    ]
    assert run("render", photo, "-o", tmp_path / "g.png", "--preset", "Graphite") == 0
    assert stderr_lines(capsys)[0] == (
        f"pencilstudio render: note: --preset Graphite is the bundled one; "
        f"{folder / 'Graphite.json'} has the same name (give its file to use it)"
    )
    bundled = rendered(photo, tmp_path / "b.png", *graphite_flags(find_preset("Graphite")))
    assert np.array_equal(load_image(tmp_path / "g.png"), bundled)
    assert run("render", photo, "-o", tmp_path / "m.png", "--preset", "MINE", "-q") == 0
    assert stderr_lines(capsys) == [
        f"pencilstudio render: note: --preset MINE is {folder / 'a.json'}; "
        f"{folder / 'b.json'} has the same name (give its file to use it)"
    ]
    assert np.array_equal(
        load_image(tmp_path / "m.png"),
        rendered(photo, tmp_path / "k.png", "--kappa", "0.1", "--texture", "none"),
    )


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


@pytest.mark.parametrize("columns", [None, "40", "132", "0", "wide"])
def test_help_is_laid_out_at_the_terminals_width_as_argparse_lays_it_out(monkeypatch, columns):
    """The help of each command is argparse's own layout at the width argparse
    would find ($COLUMNS; without it, or unusable, 80 here: no terminal)."""
    import argparse

    if columns is None:
        monkeypatch.delenv("COLUMNS", raising=False)
    else:
        monkeypatch.setenv("COLUMNS", columns)
    for parser in (cli._editor_parser(), cli.render_parser()):
        ours = parser.format_help()
        parser.formatter_class = argparse.HelpFormatter
        assert ours == parser.format_help()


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


def test_every_parameter_of_a_drawing_style_has_a_flag():
    from dataclasses import fields

    from pencilstudio.core.params import PER_PHOTO, Params

    parsed = vars(cli.render_parser().parse_args(["photo.jpg", "-o", "d.png"]))
    style = [f.name for f in fields(Params) if f.name not in PER_PHOTO]
    assert sorted(cli.param_flags()) == sorted(style)
    assert all(name in parsed and parsed[name] is None for name in style)


def test_cli_module_imports_little():
    """`pencilstudio --help` must not pay for numpy, OpenCV or Qt."""
    heavy = "{'numpy', 'cv2', 'PySide6'}"
    code = f"import sys, pencilstudio.cli; print(sorted({heavy} & set(sys.modules)))"
    out = fresh_python(code)
    assert out.stdout.strip() == "[]", out.stderr
    assert cli.PROG == "pencilstudio"


def test_a_plain_render_imports_only_what_it_uses(tmp_path):
    """A photo drawn to a PNG pays for no project, layered file, object or brush
    code (a render starts in a fresh process: its imports are most of a small
    photo's time)."""
    photo = tmp_path / "in.jpg"
    photo.write_bytes((ROOT / "resources" / "sample.jpg").read_bytes())
    unused = [
        "pencilstudio.io.project",
        "pencilstudio.io.layers",
        "pencilstudio.core.objects",
        "pencilstudio.core.brush",
        "pencilstudio.core.selection",  # (GrabCut: the saliency's foreground)
        "pencilstudio.core.tiles",  # (the editor's layers)
        "zipfile",
        "secrets",
        "uuid",
        "tempfile",  # (the folder's write probe is os.open)
        # (argparse's help width and the staging folder's removal need no shutil,
        # which imports bz2 and lzma: 6 ms)
        "shutil",
        "bz2",
        "lzma",
        "ctypes.util",  # (the allocator: only layered files trim the heap)
        "numpy.ma",  # (np.quantile's np.unique imports it)
        "numpy.random",  # (the noise gate's unit is a constant)
        # a JPEG without metadata needs no Pillow (nor its JPEG reader's
        # subprocess); the bundled texture's PNG is OpenCV's to decode
        "PIL",
        "subprocess",
        "fractions",
        # (the caches' keys are blake2b's, from _blake2: hashlib loads OpenSSL, 5 ms)
        "hashlib",
        "_hashlib",
    ]
    code = (
        "import sys\n"
        "from pencilstudio import cli\n"
        "assert cli.main(['render', sys.argv[1], '-o', sys.argv[2], '-q']) == 0\n"
        f"print(sorted(set({unused!r}) & set(sys.modules)))\n"
    )
    out = fresh_python(code, photo, tmp_path / "d.png")
    assert out.stdout.strip() == "[]", out.stderr
    assert (tmp_path / "d.png").stat().st_size > 0


def test_a_render_as_the_program_leaves_its_imports_out_of_the_collector(tmp_path):
    """`pencilstudio render` run as the program imports with the garbage collector
    off and freezes what it imported, and leaves the collector on; a caller's
    main([...]) leaves the caller's collector as it was."""
    photo = tmp_path / "in.jpg"
    photo.write_bytes((ROOT / "resources" / "sample.jpg").read_bytes())
    frozen = gc.get_freeze_count()
    assert cli.main(["render", str(photo), "-o", str(tmp_path / "a.png"), "-q"]) == 0
    assert gc.isenabled() and gc.get_freeze_count() == frozen
    code = (
        "import gc, sys\n"
        "from pencilstudio import cli\n"
        "sys.argv = ['pencilstudio', 'render', sys.argv[1], '-o', sys.argv[2], '-q']\n"
        "assert cli.main() == 0\n"
        "print(gc.isenabled(), gc.get_freeze_count() > 10000)\n"
    )
    out = fresh_python(code, photo, tmp_path / "b.png")
    assert out.stdout.split() == ["True", "True"], out.stderr
    assert (tmp_path / "a.png").read_bytes() == (tmp_path / "b.png").read_bytes()


def program_and_caller(tmp_path, before: str, after: str) -> dict:
    """A plain render in a fresh process, ``"program"``: as `pencilstudio render`
    (main() reading sys.argv), ``"caller"``: as a caller's main([...]); the code
    ``before`` runs first (os and sys imported), ``after`` once it has rendered
    (cli imported too). Each draws into tmp_path / f"{how}.png"."""
    photo = tmp_path / "in.jpg"
    photo.write_bytes((ROOT / "resources" / "sample.jpg").read_bytes())
    code = (
        "import os, sys\n"
        f"{before}"
        "from pencilstudio import cli\n"
        "program = sys.argv.pop(3) == 'program'\n"
        "args = ['render', sys.argv[1], '-o', sys.argv[2], '-q']\n"
        "if program:\n"
        "    sys.argv = ['pencilstudio', *args]\n"
        "assert (cli.main() if program else cli.main(args)) == 0\n"
        f"{after}"
    )
    return {
        how: fresh_python(code, photo, tmp_path / f"{how}.png", how)
        for how in ("program", "caller")
    }


def test_a_render_as_the_program_takes_its_arrays_from_the_heap(tmp_path):
    """`pencilstudio render` run as the program reuses freed blocks of the heap for
    arrays under cli.HEAP_ARRAYS (glibc would map each afresh, and fault its pages
    in again): after the render, an array of 16 MB is no new mapping; larger
    ones are. A caller's main([...]) leaves its allocator alone."""
    after = (
        "import numpy as np\n"
        "from pencilstudio import allocator\n"
        "if allocator._INFO is None:\n"
        "    print('unknown')\n"
        "    sys.exit()\n"
        "mapped = []\n"
        "for size in (16 << 20, cli.HEAP_ARRAYS):\n"
        "    before = allocator._INFO().hblks\n"
        "    a = np.ones(size, np.uint8)\n"
        "    mapped.append(allocator._INFO().hblks - before)\n"
        "    del a\n"
        "print(*mapped)\n"
    )
    runs = program_and_caller(tmp_path, "", after)
    for out in runs.values():
        assert out.returncode == 0, out.stderr
    if runs["program"].stdout.strip() == "unknown":  # not glibc: nothing to ask it
        return
    assert runs["program"].stdout.split() == ["0", "1"]
    assert runs["caller"].stdout.split() == ["1", "1"]  # (glibc's own rule)
    assert (tmp_path / "program.png").read_bytes() == (tmp_path / "caller.png").read_bytes()


def test_a_render_as_the_program_runs_blas_on_one_thread(tmp_path):
    """`pencilstudio render` run as the program has numpy's BLAS run on the calling
    thread (its threads only spun beside the engine's), unless the user's
    environment sets a count; a caller's main([...]) leaves the environment alone.
    The drawing's bytes are the same."""
    before = (
        "for name in ('OPENBLAS_NUM_THREADS', 'MKL_NUM_THREADS'):\n"
        "    os.environ.pop(name, None)\n"
        "os.environ['MKL_NUM_THREADS'] = '3'  # the user's own\n"
    )
    after = "print(os.environ.get('OPENBLAS_NUM_THREADS'), os.environ['MKL_NUM_THREADS'])\n"
    runs = program_and_caller(tmp_path, before, after)
    assert runs["program"].stdout.split() == ["1", "3"], runs["program"].stderr
    assert runs["caller"].stdout.split() == ["None", "3"], runs["caller"].stderr
    assert (tmp_path / "program.png").read_bytes() == (tmp_path / "caller.png").read_bytes()


def test_a_fresh_process_takes_the_tiles_preparation_from_the_cache(tmp_path, cache_dir):
    """The first render of a photo size keeps the texture tile's preparation in the
    user's cache folder; the next process reads it and draws the same bytes, and
    one that finds the file damaged prepares the tile again and rewrites it."""
    photo = tmp_path / "in.jpg"
    photo.write_bytes((ROOT / "resources" / "sample.jpg").read_bytes())
    code = (
        "import sys\n"
        "from pencilstudio import cli\n"
        "from pencilstudio.core import texture\n"
        "prepared = []\n"
        "def counted(*args, _prepared=texture._prepared):\n"
        "    prepared.append(args[1:])\n"
        "    return _prepared(*args)\n"
        "texture._prepared = counted\n"
        "assert cli.main(['render', sys.argv[1], '-o', sys.argv[2], '-q']) == 0\n"
        "print(len(prepared))\n"
    )
    drawings, counts = [], []
    for k in range(3):
        if k == 2:  # damaged: a bit flipped in the middle
            (tile,) = (cache_dir / "tiles").glob("*.tile")
            data = bytearray(tile.read_bytes())
            data[len(data) // 2] ^= 1
            tile.write_bytes(bytes(data))
        out = fresh_python(code, photo, tmp_path / f"d{k}.png")
        assert out.returncode == 0, out.stderr
        counts.append(int(out.stdout))
        drawings.append((tmp_path / f"d{k}.png").read_bytes())
    assert counts == [1, 0, 1]
    assert drawings[0] == drawings[1] == drawings[2]
    assert len(list((cache_dir / "tiles").glob("*.tile"))) == 1
    assert fresh_python(code, photo, tmp_path / "d3.png").stdout.strip() == "0"  # rewritten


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
