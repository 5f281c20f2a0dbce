"""The README and docs/ say what the program does: every command in the README runs
(or, for the install line, is the one CI runs), every flag it names is the command
line's, its limits and folders are the constants', and every path, module, function,
benchmark and picture the pages name is there. The shortcut table is checked against
the window's actions in tests/gui/test_shortcuts.py."""

from __future__ import annotations

import ast
import glob
import importlib
import re
import shlex
import struct
import sys
from pathlib import Path

import numpy as np
import pytest

from pencilstudio import cli
from pencilstudio.io.images import MAX_PIXELS, save_image
from pencilstudio.io.layers import LAYER_FORMATS

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
METHOD = ROOT / "docs" / "method.md"
DEVELOPMENT = ROOT / "docs" / "development.md"
PAGES = (README, METHOD, DEVELOPMENT)


# ---------------------------------------------------------------------------
# reading Markdown


def section(path: Path, title: str) -> str:
    """The text under the heading ``title`` up to the next heading of its level or above."""
    lines = path.read_text(encoding="utf-8").splitlines()
    for i, line in enumerate(lines):
        m = re.match(r"(#+) (.*)", line)
        if m and m.group(2) == title:
            level = len(m.group(1))
            body = []
            for rest in lines[i + 1 :]:
                n = re.match(r"(#+) ", rest)
                if n and len(n.group(1)) <= level:
                    break
                body.append(rest)
            return "\n".join(body)
    raise AssertionError(f"{path.name} has no section {title!r}")


def code_blocks(text: str, language: str) -> list[list[str]]:
    """The lines of each fenced code block of ``language``."""
    return [
        block.splitlines()
        for block in re.findall(rf"^```{language}\n(.*?)^```", text, re.MULTILINE | re.DOTALL)
    ]


def table(text: str) -> list[list[str]]:
    """The body rows of the first Markdown table in ``text``, as lists of cells."""
    rows = [line for line in text.splitlines() if line.startswith("|")]
    assert len(rows) > 2 and set(rows[1]) <= set("|-: "), "no table"
    return [[cell.strip() for cell in row.strip("|").split("|")] for row in rows[2:]]


def spans(text: str) -> list[str]:
    """The contents of the `code spans` of ``text``, in order."""
    return re.findall(r"`([^`\n]+)`", text)


def readme_commands(title: str) -> list[str]:
    return [
        line
        for block in code_blocks(section(README, title), "bash")
        for line in block
        if line.startswith("pencilstudio")
    ]


# ---------------------------------------------------------------------------
# the install and test commands


def test_the_readme_test_command_is_the_one_ci_runs():
    """.ci/run runs the README's second command (in its own venv: python, not python3)."""
    install, tests = code_blocks(section(README, "Quick start"), "bash")[0]
    ci = {line.strip() for line in (ROOT / ".ci" / "run").read_text().splitlines()}
    for part in tests.split("&&"):
        command = re.sub(r"^python3 ", "python ", part.strip())
        assert command in ci, f"{command!r} is not a line of .ci/run"
    # the first command's render is the one ci-wheel.sh runs with the installed wheel
    render = install.split("&&")[1].split()
    assert render[:3] == ["pencilstudio", "render", "resources/sample.jpg"]
    wheel = (ROOT / "packaging" / "ci-wheel.sh").read_text()
    assert '/venv/bin/pencilstudio" render "$ROOT/resources/sample.jpg" -o' in wheel


def test_the_readme_draws_the_sample(tmp_path, monkeypatch):
    from PIL import Image

    install = code_blocks(section(README, "Quick start"), "bash")[0][0]
    args = shlex.split(install.split("&&")[1])[1:]
    args = [str(ROOT / a) if a.startswith("resources/") else a for a in args]
    monkeypatch.chdir(tmp_path)
    assert cli.main(args) == 0
    with Image.open(args[args.index("-o") + 1]) as drawing, Image.open(args[1]) as photo:
        assert drawing.size == photo.size


# ---------------------------------------------------------------------------
# the command line


@pytest.fixture
def workspace(tmp_path, monkeypatch):
    """A folder with every file the README's commands read: photo.jpg, photos/*.jpg,
    fg.png, labels.png, masks/{stem}.png, mine.json (a preset), project.pencil."""
    from pencilstudio.core.params import Params
    from pencilstudio.io.presets import Preset, save_preset
    from pencilstudio.io.project import Project, save_project

    h, w = 48, 64
    y, x = np.mgrid[0:h, 0:w] / np.array([h, w])[:, None, None]
    disc = (x - 0.5) ** 2 + (y - 0.5) ** 2 < 0.06
    rng = np.random.default_rng(0)
    photo = np.stack([x, y, 1 - x * y], axis=-1) * 0.6 + 0.2
    photo[disc] = (0.9, 0.5, 0.2)
    photo = np.clip(photo + rng.normal(0, 0.02, photo.shape), 0, 1).astype(np.float32)
    save_image(tmp_path / "photo.jpg", photo)
    (tmp_path / "photos").mkdir()
    (tmp_path / "masks").mkdir()
    for i, stem in enumerate(("beach", "city")):
        save_image(tmp_path / "photos" / f"{stem}.jpg", np.roll(photo, 9 * i, axis=1))
        save_image(tmp_path / "masks" / f"{stem}.png", np.roll(disc, 9 * i, axis=1).astype(float))
    save_image(tmp_path / "fg.png", disc.astype(np.float32))
    labels = np.zeros((h, w), np.float32)
    labels[disc] = 1
    labels[:, : w // 4] = 2
    save_image(tmp_path / "labels.png", labels / 255)  # 8-bit values 0, 1, 2
    save_preset(tmp_path / "mine.json", Preset("Mine", Params(kappa=0.1, texture="grain")))
    photo_bytes = (tmp_path / "photo.jpg").read_bytes()
    save_project(tmp_path / "project.pencil", Project(photo_bytes, "photo.jpg", Params(gamma=3)))
    monkeypatch.chdir(tmp_path)
    return tmp_path


def expanded(line: str) -> list[str]:
    """The arguments of a README command line after ``pencilstudio``, globs expanded
    as a shell would (quoted words stay as they are)."""
    out = []
    for word in shlex.split(line, comments=True)[1:]:
        matches = sorted(glob.glob(word)) if "*" in word and "{" not in word else []
        out.extend(matches or [word])
    return out


def written(args: list[str]) -> list[Path]:
    """The files a render command line says it writes."""
    opts = cli.render_parser().parse_args(args)
    inputs = [Path(p) for p in opts.inputs]
    if opts.output is not None:
        outputs = [Path(opts.output)]
    else:
        outputs = [Path(opts.out_dir) / f"{p.stem}.{opts.format or 'png'}" for p in inputs]
    if opts.layers is not None:
        for src in inputs:
            layers = Path(opts.layers.replace("{stem}", src.stem))
            if layers.suffix.lower() not in LAYER_FORMATS:
                layers = (layers / src.stem if len(inputs) > 1 else layers) / "drawing.png"
            outputs.append(layers)
    return outputs


@pytest.mark.parametrize("line", readme_commands("The command line"))
def test_each_command_in_the_readme_runs(workspace, line, capsys):
    args = expanded(line)
    assert cli.main(args) == 0, capsys.readouterr().err
    if args[0] == "render":
        for path in written(args[1:]):
            assert path.is_file() and path.stat().st_size > 0, f"{line}: no {path}"


def render_options() -> list[tuple[str, ...]]:
    """The option strings of each option of ``pencilstudio render`` but --help."""
    return [
        tuple(action.option_strings)
        for action in cli.render_parser()._actions
        if action.option_strings and "--help" not in action.option_strings
    ]


def test_every_flag_the_readme_names_is_the_command_lines_and_the_other_way_round():
    named = set(re.findall(r"(?<![\w-])(--[a-z][a-z-]*|-[a-z])\b", README.read_text()))
    named -= {"-m", "-e"}  # python3 -m pip install -e
    known = {option for options in render_options() for option in options} | {"--help"}
    assert named <= known, f"the README names flags the command line lacks: {named - known}"
    missing = [options for options in render_options() if not named & set(options)]
    assert not missing, f"the README does not mention {missing}"


def test_the_readme_exit_statuses_are_the_command_lines():
    statuses = {int(row[0]) for row in table(section(README, "The command line"))}
    epilog = cli.render_parser().epilog
    assert statuses == {int(n) for n in re.findall(r"(\d+) [a-z]", epilog.split("Exit status:")[1])}
    assert statuses == {0, 1, 2, 130}


# ---------------------------------------------------------------------------
# the Python API


def test_the_readme_python_example_runs(workspace):
    (block,) = code_blocks(section(README, "Python"), "python")
    scope: dict = {}
    exec(compile("\n".join(block), "README.md", "exec"), scope)
    assert (workspace / "drawing.png").is_file()
    result = scope["result"]
    for layer in ("tone", "outline", "outline_strength", "rho"):  # what the README names
        assert hasattr(result, layer), layer


# ---------------------------------------------------------------------------
# limits and folders


def megapixels(pixels: int) -> str:
    return f"{pixels / 1e6:g} MP"


def test_the_limits_in_the_readme_are_the_constants():
    from pencilstudio.gui.main_window import EDITOR_MAX_PIXELS

    text = " ".join(section(README, "Limits and memory").split())
    assert f"The editor opens photos of up to {megapixels(EDITOR_MAX_PIXELS)}" in text
    assert f"the command line draws up to {megapixels(MAX_PIXELS)}" in text


def test_the_data_folder_table_is_where_the_program_writes(tmp_path, monkeypatch):
    from pencilstudio import errorlog
    from pencilstudio.gui.autosave import default_folder
    from pencilstudio.gui.settings import default_settings
    from pencilstudio.io.presets import presets_dir
    from pencilstudio.paths import data_dir

    text = section(README, "Where your files are")
    monkeypatch.setenv("PENCILSTUDIO_DATA_DIR", str(tmp_path))
    named = [spans(row[0])[0] for row in table(text)]
    where = {
        "presets/": presets_dir(),
        "autosave/": default_folder(),
        "logs/pencilstudio.log": errorlog.log_path(),
        "settings.ini": Path(default_settings().fileName()),
    }
    assert named == list(where)
    for name, path in where.items():
        assert path == tmp_path / name.rstrip("/"), name
    assert errorlog.MAX_BYTES == 1 << 20 and "past 1 MB" in text
    if sys.platform != "linux":
        return
    monkeypatch.delenv("PENCILSTUDIO_DATA_DIR")
    monkeypatch.delenv("XDG_DATA_HOME", raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    home = data_dir().relative_to(tmp_path).as_posix()
    assert f"`~/{home}` on Linux" in text


# ---------------------------------------------------------------------------
# what the pages name is there


PATH_START = (
    "pencilstudio/",
    "core/",
    "io/",
    "gui/",
    "bench/",
    "packaging/",
    "resources/",
    "docs/",
    "tests/",
    ".ci/",
)


def named_paths(page: Path) -> set[str]:
    """Repository paths in the code spans of ``page`` (a span's first word)."""
    paths = set()
    for span in spans(page.read_text(encoding="utf-8")):
        for word in span.replace(",", " ").split():
            word = word.rstrip(":)")
            if word.startswith(PATH_START) and "{" not in word and "NAME" not in word:
                paths.add(word)
    return paths


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_every_path_a_page_names_exists(page):
    assert named_paths(page), page
    for name in named_paths(page):
        base = ROOT / "pencilstudio" if name.startswith(("core/", "io/", "gui/")) else ROOT
        assert glob.glob(str(base / name)), f"{page.name} names {name}, which is not there"


def module_of(name: str):
    """``core/tone.py``, ``pencilstudio/core/tone.py`` or ``pencilstudio.io.presets``."""
    if name.endswith(".py"):
        name = name[: -len(".py")].replace("/", ".")
        if not name.startswith("pencilstudio."):
            name = "pencilstudio." + name
    return importlib.import_module(name)


def named_functions(page: Path) -> list[tuple[str, str]]:
    """(module, name) for each identifier in a code span that follows a module's code
    span in the same table row or paragraph."""
    pairs = []
    for part in re.split(r"\n\s*\n|\n\|", page.read_text(encoding="utf-8")):
        module = None
        for span in spans(part):
            if re.fullmatch(r"(pencilstudio/)?(core|io|gui)/\w+\.py|pencilstudio(\.\w+)+", span):
                module = span
            elif module and re.fullmatch(r"[A-Za-z_]\w*", span):
                pairs.append((module, span))
    return pairs


def test_every_function_method_md_names_exists():
    pairs = named_functions(METHOD)
    assert len(pairs) > 20
    for module, name in pairs:
        assert hasattr(module_of(module), name), f"method.md: {module} has no {name}"


def test_method_md_maps_every_equation_to_code():
    rows = table(section(METHOD, "The equations, as implemented"))
    numbers = set()
    for first, *_ in rows:
        m = re.fullmatch(r"Eq\. (\d+)(?:-(\d+))?", first)
        if m:
            numbers.update(range(int(m.group(1)), int(m.group(2) or m.group(1)) + 1))
    assert numbers == set(range(1, 13))


def argparse_flags(script: Path) -> set[str]:
    """The option strings a script's add_argument calls define."""
    flags = set()
    for node in ast.walk(ast.parse(script.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Call) and getattr(node.func, "attr", "") == "add_argument":
            flags |= {a.value for a in node.args if isinstance(a, ast.Constant)}
    return flags


def test_every_benchmark_is_documented_with_flags_it_has():
    rows = table(section(DEVELOPMENT, "Benchmarks"))
    commands = [shlex.split(spans(row[0])[0]) for row in rows]
    documented = {Path(command[1]).name for command in commands}
    benches = {p.name for p in (ROOT / "bench").iterdir() if p.suffix in (".py", ".sh")}
    benches -= {"__init__.py"}
    assert documented == benches
    for command in commands:
        script = ROOT / command[1]
        if script.suffix == ".py":
            flags = {w for w in command[2:] if w.startswith("--")}
            assert flags <= argparse_flags(script), f"{command[1]}: {flags}"


def png_size(path: Path) -> tuple[int, int]:
    with open(path, "rb") as f:
        head = f.read(24)
    assert head[:8] == b"\x89PNG\r\n\x1a\n", path
    return struct.unpack(">II", head[16:24])


def test_every_picture_is_there_listed_with_its_script_and_small():
    shown = set()
    for page in PAGES:
        for target in re.findall(r"!\[[^]]*\]\(([^)]+)\)", page.read_text(encoding="utf-8")):
            path = (page.parent / target).resolve()
            assert path.is_file(), f"{page.name} shows {target}, which is not there"
            shown.add(path.relative_to(ROOT).as_posix())
    pictures = {p.relative_to(ROOT).as_posix() for p in (ROOT / "docs").rglob("*.png")}
    assert pictures == shown, "a picture under docs/ is shown nowhere, or one shown is elsewhere"
    listed = " ".join(row[0] for row in table(section(DEVELOPMENT, "Pictures")))
    for picture in pictures:
        name = Path(picture).name
        assert picture in listed or f"`{name}`" in listed, f"{picture}: no script listed"
        assert (ROOT / picture).stat().st_size < 4 << 20, f"{picture} is over 4 MB"
    assert png_size(ROOT / "docs" / "editor.png") == (1280, 820)


@pytest.mark.parametrize("package", ["core", "io"])
def test_development_md_lists_every_module_of_the_core_and_io(package):
    listed = named_paths(DEVELOPMENT)
    modules = {
        p.relative_to(ROOT).as_posix()
        for p in (ROOT / "pencilstudio" / package).glob("*.py")
        if p.name != "__init__.py"
    }
    assert modules <= listed, f"not in docs/development.md: {sorted(modules - listed)}"
