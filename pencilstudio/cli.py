"""The command line: ``pencilstudio`` opens the editor, ``pencilstudio render`` draws in batch.

    pencilstudio [PHOTO]
    pencilstudio render INPUT... (-o OUTPUT | --out-dir DIR) [options]
    pencilstudio presets

Exit status of ``render``: 0 when every input rendered (or was skipped), 1 when any
failed (the others are still rendered, and a summary names the failures), 2 for a
usage error, 130 when interrupted. A user's mistake is one line on stderr, never a
traceback; an internal error is a one-line bug report (the file, its size, where in
the code, the versions, where to report it).

Before anything renders, every file a run writes is checked against every other and
against every file it reads (by device and inode where it exists, so links count),
existing outputs against the overwrite rule, and every output folder (created as
needed) for a write. Each photo's files are written into a staging folder beside
their places and moved there together, so a failure or Ctrl-C leaves a photo with
all its files or none; ``--jobs N`` runs N worker processes that share the cores
(:mod:`pencilstudio.core.threads`) and that Ctrl-C stops at once.

This module imports only the standard library at start, so ``--help`` is quick
and a one-shot render pays for numpy and OpenCV alone (no Qt, scipy or
scikit-image).
"""

from __future__ import annotations

import argparse
import contextlib
import os
import re
import signal
import sys
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

PROG = "pencilstudio"
OUT_FORMATS = ("png", "jpg", "tif")


def param_flags() -> tuple[str, ...]:
    """The Params fields settable from the command line (each has a ``--flag``; a
    field left unset keeps the default, the preset's or the project's): every
    field of a drawing style, none of one photo's (``core.params.PER_PHOTO``)."""
    from dataclasses import fields

    from pencilstudio.core.params import PER_PHOTO, Params  # (no numpy: --help stays quick)

    return tuple(f.name for f in fields(Params) if f.name not in PER_PHOTO)


#: the words that start a subcommand rather than name a photo
SUBCOMMANDS = ("render", "presets")


class UsageError(Exception):
    """A bad command line found after parsing; exit status 2."""


# ---------------------------------------------------------------------------
# entry point


def main(argv: list[str] | None = None) -> int:
    """Run the command line; returns the exit status (never raises SystemExit).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name; ``sys.argv[1:]`` by default.
    """
    program = argv is None  # this process's own command line, not a caller's list
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        if argv and argv[0] == "render":
            return _render_command(argv[1:], program=program)
        if argv and argv[0] == "presets":
            return _presets_command(argv[1:])
        args = _editor_parser().parse_args(argv)
    except SystemExit as e:  # argparse: --help (0) or a usage error (2)
        return e.code if isinstance(e.code, int) else 2
    if args.photo is not None and not Path(args.photo).exists():
        return _no_such_photo(args.photo)
    return _open_editor(args.photo)


def _no_such_photo(word: str) -> int:
    """A first word that is neither a subcommand nor a file: say so, suggest one."""
    import difflib

    close = difflib.get_close_matches(word, SUBCOMMANDS, n=1, cutoff=0.6)
    hint = f" (did you mean '{PROG} {close[0]}'?)" if close else ""
    print(f"{PROG}: {word}: no such file{hint}", file=sys.stderr)
    return 2


class _Help(argparse.HelpFormatter):
    """argparse's help at the terminal's width, found as argparse finds it but
    without shutil: argparse imports shutil (and with it bz2 and lzma) for every
    parser it adds an argument to, 6 ms of each render's start."""

    def __init__(self, prog: str) -> None:
        super().__init__(prog, width=_columns() - 2)


def _columns() -> int:
    """The terminal's width as shutil.get_terminal_size gives it: $COLUMNS, else
    the terminal's, else 80."""
    with contextlib.suppress(KeyError, ValueError):
        if (columns := int(os.environ["COLUMNS"])) > 0:
            return columns
    with contextlib.suppress(AttributeError, ValueError, OSError):
        if (columns := os.get_terminal_size(sys.__stdout__.fileno()).columns) > 0:
            return columns
    return 80


def _editor_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        formatter_class=_Help,
        description="Turn photographs into colour pencil drawings (Wang et al., CVM 2023).",
        epilog=(
            "Batch rendering without the editor: pencilstudio render --help; "
            "the drawing styles: pencilstudio presets"
        ),
    )
    parser.add_argument("photo", nargs="?", help="a photo to open in the editor")
    parser.add_argument("--version", action="version", version=f"%(prog)s {_version()}")
    return parser


def _version() -> str:
    from pencilstudio import __version__

    return __version__


def _no_display() -> bool:
    """Whether Qt would find no screen to open a window on (it would abort)."""
    if not sys.platform.startswith("linux") or os.environ.get("QT_QPA_PLATFORM"):
        return False
    return not (os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


def _open_editor(photo: str | None) -> int:
    if _no_display():
        print(
            f"{PROG}: no display found (DISPLAY and WAYLAND_DISPLAY are unset), so the "
            f"editor cannot open; '{PROG} render PHOTO -o DRAWING' draws without one",
            file=sys.stderr,
        )
        return 2
    try:
        from pencilstudio.gui.app import run
    except ImportError as e:
        print(
            f"{PROG}: the editor cannot start ({e}); "
            f"'{PROG} render' draws without it (see '{PROG} render --help')",
            file=sys.stderr,
        )
        return 2
    return run(photo)


# ---------------------------------------------------------------------------
# render: the command line


def render_parser() -> argparse.ArgumentParser:
    from pencilstudio.core.params import SATURATIONS  # (no numpy: --help stays quick)

    p = argparse.ArgumentParser(
        prog=f"{PROG} render",
        formatter_class=_Help,
        description="Render photographs (or .pencil projects) as colour pencil drawings.",
        epilog=(
            "Paths of outputs and masks may contain {stem}, replaced by each input's name "
            "without its extension (-o 'drawings/{stem}-pencil.jpg', --rho 'masks/{stem}.png'). "
            "Output folders are created as needed. Nothing is written over an input, and "
            "nothing renders until every output has been checked: a clash between two "
            "outputs, or an output and an input, is refused. An existing drawing or layers "
            "file is replaced (as image tools do) if it is an image of the output's format; "
            "any other file only with --overwrite; --no-overwrite skips such inputs. A "
            "photo's files are written together or not at all. "
            "Exit status: 0 all rendered (or skipped), 1 some failed, 2 usage error, "
            "130 interrupted."
        ),
    )
    p.add_argument(
        "inputs",
        nargs="+",
        metavar="INPUT",
        help="photos (transparent parts drawn on white paper) or .pencil projects",
    )
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument(
        "-o",
        "--output",
        metavar="OUTPUT",
        help="the drawing (one input, or several with {stem} in the name)",
    )
    where.add_argument("--out-dir", metavar="DIR", help="write DIR/<input stem>.<format>")
    p.add_argument("--format", choices=OUT_FORMATS, help="file type for --out-dir (png)")

    method = p.add_argument_group(
        "method (defaults: the paper's, or the project's; a preset, then each flag, on top)"
    )
    method.add_argument(
        "--preset", metavar="NAME|FILE.json", help="a drawing style (pencilstudio presets)"
    )
    method.add_argument("--kappa", type=float, help="slope of the tone curve at white (0.15)")
    method.add_argument("--gamma", type=float, help="outline strength, 0 = none (2.0)")
    method.add_argument("--neighborhood", type=int, help="odd window of the outline (5)")
    method.add_argument(
        "--neighborhood-shape",
        choices=("square", "round"),
        help="the outline window: the paper's square, or a disc (square)",
    )
    method.add_argument(
        "--denoise",
        type=_denoise,
        metavar="auto|off|LEVEL",
        help="denoise what the outline sees: as the photo's measured noise needs, not at "
        "all, or for noise of LEVEL, e.g. 0.03 or 3%% (auto)",
    )
    method.add_argument(
        "--texture",
        metavar="NAME|PATH|none",
        help="pencil texture: hatching, crosshatch, grain, tooth, an image, or none (hatching)",
    )
    method.add_argument(
        "--texture-strength",
        type=float,
        metavar="S",
        help="how strongly it shows: 0 none, 1 the contrast of real graphite, 2 strong (1)",
    )
    method.add_argument(
        "--texture-direction",
        choices=("follow", "fixed"),
        help="strokes follow the photo's forms, or all run at --texture-angle (follow)",
    )
    method.add_argument(
        "--texture-angle",
        type=float,
        metavar="DEG",
        help="stroke angle, degrees counter-clockwise from horizontal, any number (a "
        "stroke has no head: 180 is 0, -30 is 150, 400 is 40); when following, that of "
        "the photo's smooth areas (45)",
    )
    method.add_argument("--smoothness", type=float, help="texture solve lambda (0.2)")
    method.add_argument(
        "--saturation",
        choices=SATURATIONS,
        help="Eq. 6 on HSL saturation (paper), its factor on OKLab chroma (perceptual), "
        "or no colour (grey)",
    )

    rho = p.add_argument_group("mask rho (one of)").add_mutually_exclusive_group()
    rho.add_argument(
        "--rho", metavar="MASK", help="grey: white = maximal operator, black = minimal"
    )
    rho.add_argument("--foreground", metavar="MASK", help="white = foreground")
    rho.add_argument(
        "--objects", metavar="LABELS", help="label image: 0 background, 1..N, larger = nearer"
    )
    rho.add_argument("--auto-mask", action="store_true", help="foreground from saliency")

    out = p.add_argument_group("output")
    out.add_argument(
        "--layers",
        metavar="PATH",
        help="also write the layers: FILE.ora, FILE.psd or FILE.tif (layered), or a folder "
        "of PNGs (a path ending in /, or an existing folder); with several inputs use "
        "{stem} in the name, or a folder (one subfolder per input)",
    )
    out.add_argument(
        "--bit-depth",
        type=int,
        choices=(8, 16),
        default=8,
        help="bits per channel of the drawing and layers (8); JPEG holds 8 only",
    )
    out.add_argument("--quality", type=int, help="JPEG quality 1-100 (95); JPEG outputs only")
    out.add_argument(
        "--max-pixels",
        type=int,
        metavar="N",
        help="refuse larger images before decoding them (100000000: 100 megapixels)",
    )
    existing = out.add_mutually_exclusive_group()
    existing.add_argument(
        "--overwrite",
        action="store_true",
        help="replace existing outputs whatever they hold (by default only images of "
        "the output's format are replaced)",
    )
    existing.add_argument(
        "--no-overwrite",
        action="store_true",
        help="skip an input whose drawing or layers exist, one line per input skipped",
    )
    out.add_argument(
        "--jobs",
        type=int,
        default=1,
        metavar="N",
        help="files rendered at once, in N processes that share the cores",
    )
    out.add_argument("-q", "--quiet", action="store_true", help="report failures only")
    return p


def _denoise(text: str) -> str | float:
    """--denoise: auto, off, or a noise level as a fraction (0.03) or percentage (3%)."""
    if text in ("auto", "off"):
        return text
    try:
        return float(text[:-1]) / 100 if text.endswith("%") else float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected auto, off or a noise level such as 0.03 or 3%, not {text!r}"
        ) from None


@dataclass(frozen=True)
class Job:
    """One input to render: everything a worker process needs (picklable)."""

    input: Path
    output: Path
    layers: Path | None
    params: dict = field(default_factory=dict)  # explicitly given Params fields
    rho: Path | None = None
    foreground: Path | None = None
    objects: Path | None = None
    auto_mask: bool = False
    bit_depth: int = 8
    quality: int = 95
    max_pixels: int | None = None  # None: the loaders' own limit
    layers_folder: bool = False  # the layers are a folder of PNGs
    #: names the staging folders of this job's files (see _Staged); unique per run
    token: str = field(default_factory=lambda: os.urandom(6).hex())

    def staging(self) -> list[Path]:
        """The folders where this job's files are written before they are put in place."""
        homes = [self.output.parent]
        if self.layers is not None:
            homes.append(self.layers if self.layers_folder else self.layers.parent)
        return [home / f".pencilstudio-{self.token}.tmp" for home in dict.fromkeys(homes)]


@dataclass(frozen=True)
class Outcome:
    input: Path
    output: Path
    error: str | None  # None when rendered: the whole line to print otherwise
    seconds: float
    short: str | None = None  # the reason in the summary of several inputs


@dataclass
class Plan:
    jobs: list[Job]
    skipped: list[str] = field(default_factory=list)  # a line per input skipped
    notes: list[str] = field(default_factory=list)


def _render_command(argv: list[str], *, program: bool = False) -> int:
    """``program``: the process is this command (see :func:`_imports_kept`)."""
    from pencilstudio.errors import PencilError

    args = render_parser().parse_args(argv)
    _quiet_libraries()
    if program:
        _arrays_in_heap()
        _blas_on_one_thread()
    with _imports_kept(program):
        try:
            plan = _plan(args)  # (it imports numpy, OpenCV and the image readers)
        except (UsageError, PencilError) as e:  # kappa 0.9, an unknown texture, ...
            print(f"{PROG} render: error: {_one_line(str(e))}", file=sys.stderr)
            return 2
        if program:
            from pencilstudio import engine  # noqa: F401 (and what a render imports)
    for note in plan.notes:
        print(f"{PROG} render: note: {note}", file=sys.stderr)
    if not args.quiet:
        for line in plan.skipped:
            print(f"{PROG} render: {line}", file=sys.stderr)
    jobs = plan.jobs
    report = _Report(len(jobs), quiet=args.quiet, skipped=len(plan.skipped))
    try:
        if args.jobs == 1 or len(jobs) <= 1:
            outcomes = [report.done(render_job(job, progress=report.stage)) for job in jobs]
        else:
            outcomes = _render_in_processes(jobs, args.jobs, report)
    except KeyboardInterrupt:
        report.clear()
        print(f"{PROG} render: interrupted", file=sys.stderr)
        return 130
    return report.summary(outcomes)


@contextlib.contextmanager
def _imports_kept(program: bool = True):
    """In a process that is a render (``program``), the garbage collector is off
    while the block imports numpy, OpenCV and the engine, and what they made is
    then left out of its passes (``gc.freeze``), the pass at exit too.

    Imports make some 45,000 objects to keep and no garbage; the collector's
    passes over them, and the one over all of them at exit, took 60 million
    instructions of a 0.3 MP photo's 1,400 million.
    """
    if not program:
        yield
        return
    import gc

    gc.disable()
    try:
        yield
    finally:
        gc.freeze()
        gc.enable()


#: arrays smaller than this a render process takes from the heap (glibc's largest
#: threshold of its own)
HEAP_ARRAYS = 32 << 20


def _arrays_in_heap() -> None:
    """A render process takes arrays under HEAP_ARRAYS from the heap, reusing
    those freed, instead of mapping each afresh and faulting its pages in again.

    glibc maps every block from 128 KB up until one of that size is freed, and
    gives the heap's top back over twice that: a render's arrays, made and freed
    stage after stage, were mapped or trimmed and faulted in over and over
    (26,500 page faults for a 0.3 MP photo, 19,400 from the heap, the peer
    cv2.pencilSketch's 18,600; at 12 MP 101,000 against 58,000, 20 % of its
    time, for 5 % more resident memory)."""
    from pencilstudio.allocator import map_large_arrays

    map_large_arrays(HEAP_ARRAYS)


#: the variables numpy's BLAS (OpenBLAS, or MKL) reads its thread count from
BLAS_THREADS = ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")


def _blas_on_one_thread() -> None:
    """A render process's BLAS runs its calls on the calling thread (unless the
    user's environment says otherwise).

    The engine's BLAS calls are the texture solve's dot products and the noise
    estimate's: OpenBLAS splits each over its threads, which then spin waiting
    for more work, taking cores from the engine's own threads (a 0.3 MP photo's
    process used 0.63 s of CPU, 0.44 s without them); the bits are the same.
    """
    for name in BLAS_THREADS:
        os.environ.setdefault(name, "1")  # read when numpy is first imported


def _quiet_libraries() -> None:
    """Our one-line errors say what went wrong; OpenCV's and tifffile's logs would
    only repeat it in their words (a decoder that fails is often retried by another)."""
    import logging

    os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")  # read when cv2 is first imported
    logging.getLogger("tifffile").setLevel(logging.CRITICAL)


def _one_line(text: str) -> str:
    """A message as one line (OpenCV's end in a newline, some span several)."""
    return " ".join(text.split())


#: options whose paths may hold {stem}; --texture and --preset are one for all inputs
_TEMPLATES = ("output", "out_dir", "layers", "rho", "foreground", "objects")
_PLACEHOLDER = re.compile(r"\{[A-Za-z_]*\}")


def _check_placeholders(args: argparse.Namespace) -> None:
    for name in (*_TEMPLATES, "texture", "preset"):
        value = getattr(args, name)
        flag = "-o" if name == "output" else "--" + name.replace("_", "-")
        for found in _PLACEHOLDER.findall(value or ""):
            if name not in _TEMPLATES:
                raise UsageError(
                    f"{flag} {value}: {found} has no meaning here: one {name} is used for "
                    "every input ({stem} is replaced in -o, --out-dir, --layers and the masks)"
                )
            if found != "{stem}":
                raise UsageError(
                    f"{flag} {value}: unknown placeholder {found}; the only one is {{stem}}, "
                    "the input's name without its extension"
                )


def _wrap_angle(degrees: float) -> float:
    """An angle in [0, 180): a stroke at 180 degrees is the stroke at 0."""
    wrapped = degrees % 180.0
    return 0.0 if wrapped == 180.0 else wrapped  # -1e-20 % 180 rounds to 180


def _plan(args: argparse.Namespace) -> Plan:
    """Check the whole command line and every file it names before any rendering, and
    make one Job per input."""
    from pencilstudio.io import PROJECT_SUFFIX

    inputs = [Path(p) for p in args.inputs]
    several = len(inputs) > 1
    _check_placeholders(args)
    if args.output is not None and several and "{stem}" not in args.output:
        raise UsageError(
            f"-o takes one input, not {len(inputs)}; use --out-dir, or {{stem}} in the "
            "name (-o 'drawings/{stem}.jpg')"
        )
    if args.format is not None and args.output is not None:
        raise UsageError("--format goes with --out-dir; -o takes the type from its extension")
    for name, low, high in (("quality", 1, 100), ("jobs", 1, 256), ("max-pixels", 1, None)):
        value = getattr(args, name.replace("-", "_"))
        if value is not None and (value < low or (high is not None and value > high)):
            bounds = f"from {low} to {high}" if high is not None else f"at least {low}"
            raise UsageError(f"--{name} must be {bounds}, not {value}")

    plan = Plan([])
    given = {k: getattr(args, k) for k in param_flags() if getattr(args, k) is not None}
    if "texture_angle" in given:
        given["texture_angle"] = _wrap_angle(given["texture_angle"])
    if args.preset is not None:  # the flags override the preset
        from pencilstudio.io.presets import find_preset, others_named

        preset = find_preset(args.preset)
        for other in others_named(args.preset):
            which = "the bundled one" if preset.bundled else str(preset.path)
            plan.notes.append(
                f"--preset {args.preset} is {which}; {other} has the same name "
                "(give its file to use it)"
            )
        given = {**preset.values(), **given}
    _check_params(given, auto_mask=args.auto_mask)
    projects = [p for p in inputs if p.suffix.lower() == PROJECT_SUFFIX]
    if projects and (args.rho or args.foreground or args.objects or args.auto_mask):
        raise UsageError(f"{projects[0]} is a project: it brings its own masks")

    outputs = _outputs(args, inputs)
    layers_folder = args.layers is not None and _layers_folder(args.layers, several)
    jobs = []
    for src, dst in zip(inputs, outputs, strict=True):
        layers = None
        if args.layers is not None:
            layers = _per_input(args.layers, src)
            if layers_folder and several and "{stem}" not in args.layers:
                layers = layers / src.stem
        jobs.append(
            Job(
                input=src,
                output=dst,
                layers=layers,
                params=given,
                rho=_per_input(args.rho, src),
                foreground=_per_input(args.foreground, src),
                objects=_per_input(args.objects, src),
                auto_mask=args.auto_mask,
                bit_depth=args.bit_depth,
                quality=95 if args.quality is None else args.quality,
                max_pixels=args.max_pixels,
                layers_folder=layers_folder,
            )
        )
    shared = [_File(Path(args.preset), "the preset")] if args.preset else []
    texture = _texture_file(given.get("texture"))
    shared += [_File(texture, "the texture")] if texture is not None else []
    _check_clashes(jobs, [f for f in shared if f.path.is_file()])  # (a preset's name: none)
    policy = "overwrite" if args.overwrite else "skip" if args.no_overwrite else "images"
    for job in jobs:
        existing = _existing(job, policy)
        if existing is None:
            plan.jobs.append(job)
        else:
            plan.skipped.append(f"skipped {job.input}: {existing} exists (--no-overwrite)")
    if args.quality is not None and not any(_is_jpeg(job.output) for job in jobs):
        plan.notes.append("--quality applies to JPEG outputs only")
    _prepare_folders(plan.jobs)
    return plan


def _layers_folder(text: str, several: bool) -> bool:
    """Whether --layers names a folder of PNGs, not a layered file (UsageError if neither)."""
    from pencilstudio.io.layers import LAYER_FORMATS

    folder = text.endswith(("/", os.sep)) or Path(text).is_dir()
    if not folder and Path(text).suffix.lower() not in LAYER_FORMATS:
        raise UsageError(
            f"--layers {text}: a layered file ends in .ora, .psd, .tif or .tiff, and a "
            f"folder of PNGs in / ({text}/), not in {Path(text).suffix or 'no suffix'}"
        )
    if several and not folder and "{stem}" not in text:
        raise UsageError(
            "with several inputs, --layers needs {stem} in its file name "
            "(layers/{stem}.ora) or a folder"
        )
    return folder


def _is_jpeg(path: Path) -> bool:
    return path.suffix.lower() in (".jpg", ".jpeg")


def _check_params(given: dict, *, auto_mask: bool) -> None:
    """Bad values (kappa 0.9, an unknown texture) fail once, before any rendering."""
    from pencilstudio.core.params import Params

    params = Params(**given, auto_mask=auto_mask)
    if "texture" in given:
        from pencilstudio.io.textures import load_texture

        load_texture(params.texture)


def _texture_file(spec: str | None) -> Path | None:
    """The file a texture spec reads (None for "none" and the bundled textures)."""
    if spec is None or spec.strip().lower() == "none":
        return None
    from pencilstudio.io.textures import bundled_textures

    return None if spec.strip().lower() in bundled_textures() else Path(spec).expanduser()


def _outputs(args: argparse.Namespace, inputs: list[Path]) -> list[Path]:
    from pencilstudio.io.images import SAVE_FORMATS

    if args.output is not None:
        outputs = [_per_input(args.output, src) for src in inputs]
    else:
        ext = "." + (args.format or "png")
        outputs = [_per_input(args.out_dir, src) / (src.stem + ext) for src in inputs]
        for folder in {out.parent for out in outputs}:
            if folder.exists() and not folder.is_dir():
                raise UsageError(f"--out-dir {folder} is a file, not a folder")
    for out in outputs:
        if args.output is not None and out.is_dir():
            raise UsageError(f"-o {out} is a folder; give a file name or use --out-dir")
        ext = out.suffix.lower()
        if ext not in SAVE_FORMATS:
            known = ", ".join(SAVE_FORMATS)
            raise UsageError(f"cannot write {out}: the name must end in one of {known}")
        if args.bit_depth not in SAVE_FORMATS[ext]:
            raise UsageError(f"cannot write {out} with 16 bits: JPEG holds 8; use png or tif")
    return outputs


def _per_input(template: str | None, src: Path) -> Path | None:
    return None if template is None else Path(template.replace("{stem}", src.stem))


# ---------------------------------------------------------------------------
# render: what a run reads and writes, checked before it renders

#: the files of a folder of PNG layers (io.layers.write_png_folder), and the object
#: masks' prefix (mask-01-cup.png)
FOLDER_LAYERS = ("tone", "outline_multiply", "outline", "outline_strength", "rho", "photo")
MASK_PREFIX = "mask-"


@dataclass(frozen=True)
class _File:
    path: Path
    role: str  # "the drawing of a.png"

    def __str__(self) -> str:
        return f"{self.role} ({self.path})"


def _identity(path: Path):
    """What two paths share when they are one file: its device and inode where it
    exists (links, hard links, case-blind file systems), else its resolved path."""
    try:
        st = os.stat(path)
    except OSError:
        return os.path.normcase(os.path.realpath(path))
    return (st.st_dev, st.st_ino)


def _written(job: Job) -> list[_File]:
    """The files (and the folder of PNG layers) a job writes, the drawing last."""
    files = []
    if job.layers is not None:
        of = f"of {job.input}"
        if job.layers_folder:
            files.append(_File(job.layers, f"the layers folder {of}"))
            for name in (*FOLDER_LAYERS, "drawing"):
                files.append(_File(job.layers / f"{name}.png", f"the {name} layer {of}"))
        else:
            files.append(_File(job.layers, f"the layers {of}"))
    files.append(_File(job.output, f"the drawing of {job.input}"))
    return files


def _read(job: Job) -> list[_File]:
    from pencilstudio.io import PROJECT_SUFFIX

    kind = "project" if job.input.suffix.lower() == PROJECT_SUFFIX else "photo"
    files = [_File(job.input, f"the {kind}")]
    for name in ("rho", "foreground", "objects"):
        mask = getattr(job, name)
        if mask is not None:
            what = "label image" if name == "objects" else f"{name} mask"
            files.append(_File(mask, f"the {what} of {job.input}"))
    return files


def _check_clashes(jobs: list[Job], shared: list[_File]) -> None:
    """Refuse a run in which two outputs are one file, or an output is an input."""
    written: dict[object, _File] = {}
    for job in jobs:
        for out in _written(job):
            key = _identity(out.path)
            if key in written:
                first = written[key].role
                raise UsageError(f"{first} and {out.role} would both be {out.path}")
            written[key] = out
    read = [*shared, *(f for job in jobs for f in _read(job))]
    for f in read:
        key = _identity(f.path)
        if key in written:
            raise UsageError(f"{written[key]} would overwrite {f.role} {f.path}")
    folders = {_identity(j.layers): j for j in jobs if j.layers_folder}
    for f in [*read, *(out for job in jobs for out in _written(job))]:
        name = f.path.name
        job = folders.get(_identity(f.path.parent))
        if job is not None and name.startswith(MASK_PREFIX) and name.endswith(".png"):
            raise UsageError(
                f"{f} could be overwritten by an object mask layer of {job.input} "
                f"({MASK_PREFIX}NN-name.png); write the layers elsewhere"
            )


#: the first bytes of each output format
_SIGNATURES = {
    ".png": (b"\x89PNG\r\n\x1a\n",),
    ".jpg": (b"\xff\xd8\xff",),
    ".jpeg": (b"\xff\xd8\xff",),
    ".tif": (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"),
    ".tiff": (b"II*\x00", b"MM\x00*", b"II+\x00", b"MM\x00+"),
    ".psd": (b"8BPS",),
    ".ora": (b"PK\x03\x04",),
}
_KINDS = {".png": "PNG", ".jpg": "JPEG", ".jpeg": "JPEG", ".tif": "TIFF", ".tiff": "TIFF"}
_KINDS.update({".psd": "Photoshop", ".ora": "OpenRaster"})


def _holds_format(path: Path) -> bool:
    """Whether an existing file is an image of the format its name says."""
    ext = path.suffix.lower()
    try:
        with open(path, "rb") as f:
            head = f.read(64)
    except OSError:
        return False
    if not head.startswith(_SIGNATURES[ext]):
        return False
    return ext != ".ora" or b"mimetypeimage/openraster" in head  # its first entry


def _existing(job: Job, policy: str) -> Path | None:
    """Check the files a job would replace; returns the first that exists when the
    policy is to skip such jobs, else None.

    A folder in a file's place, or a file in the PNG layers folder's place, is refused
    whatever the policy; an existing file that is not an image of the output's
    format only with ``overwrite``.
    """
    found = None
    for out in _written(job):
        path = out.path
        if job.layers_folder and path == job.layers:
            if path.exists() and not path.is_dir():
                raise UsageError(f"cannot write {out}: it is a file, not a folder")
            continue
        if path.is_dir():
            raise UsageError(f"cannot write {out}: it is a folder")
        if not (path.exists() or path.is_symlink()):
            continue
        found = found or path
        if policy == "images" and not _holds_format(path):
            kind = _KINDS[path.suffix.lower()]
            raise UsageError(
                f"{path} exists and is not a {kind} image: it would be lost as "
                f"{out.role}; --overwrite replaces it anyway"
            )
    return found if policy == "skip" else None


def _prepare_folders(jobs: list[Job]) -> None:
    """Make the folders the outputs go to, and check each can be written to."""
    folders = []
    for job in jobs:
        folders.append(job.output.parent)
        if job.layers is not None:
            folders.append(job.layers if job.layers_folder else job.layers.parent)
    for folder in dict.fromkeys(folders):
        try:
            folder.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            raise UsageError(f"cannot create the folder {folder}: a file has that name") from None
        except OSError as e:
            raise UsageError(f"cannot create the folder {folder}: {e.strerror or e}") from None
        # permissions, a read-only disk, an immutable folder: what a write meets
        probe = folder / f".pencilstudio-{os.urandom(6).hex()}.probe"
        try:
            fd = os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except OSError as e:
            raise UsageError(f"cannot write to the folder {folder}: {e.strerror or e}") from None
        os.close(fd)
        os.unlink(probe)


# ---------------------------------------------------------------------------
# presets


def _presets_command(argv: list[str]) -> int:
    p = argparse.ArgumentParser(
        prog=f"{PROG} presets",
        formatter_class=_Help,
        description="List the drawing styles: the bundled presets, then your own.",
        epilog=f"Use one with '{PROG} render --preset NAME' (or --preset FILE.json).",
    )
    p.parse_args(argv)
    from pencilstudio.io.presets import BUNDLED, presets_dir, user_presets

    own, refused = user_presets()
    width = max(len(preset.name) for preset in (*BUNDLED, *own))
    for preset in BUNDLED:
        print(f"{preset.name:<{width}}  {preset.description}")
    print(
        f"\nyour presets ({presets_dir()}):" if own else f"\nno presets of yours in {presets_dir()}"
    )
    for preset in own:
        print(f"{preset.name:<{width}}  {preset.description or preset.path.name}")
    for reason in refused:
        print(f"{PROG} presets: {reason}", file=sys.stderr)
    return 0


# ---------------------------------------------------------------------------
# render: one input


def render_job(job: Job, progress=None) -> Outcome:
    """Render one input and write its files; failures become the Outcome's error.

    Parameters
    ----------
    job : Job
    progress : callable, optional
        ``progress(input, stage, done, total)`` after each pipeline stage.
    """
    from pencilstudio.errors import PencilError

    start = time.perf_counter()
    facts: dict = {}  # what is known of the input when it fails: its size
    error = short = None
    try:
        _render(job, progress, facts)
    except PencilError as e:
        short = _reason(job.input, _one_line(str(e)))
        error = f"{job.input}: {short}"
    except MemoryError:
        short = "out of memory"
        error = f"{job.input}{_size(facts)}: out of memory; try fewer --jobs, or a smaller photo"
    except Exception as e:  # a bug, not the user's mistake: one line, then the next file
        short = "internal error, a bug"
        error = _bug_report(job.input, facts, e)
    return Outcome(job.input, job.output, error, time.perf_counter() - start, short)


def _reason(src: Path, message: str) -> str:
    """A message without the file name it starts with (the line names the file)."""
    for prefix in (f"{src}: ", f"cannot open {src}: "):
        if message.startswith(prefix):
            return message[len(prefix) :]
    return message


def _size(facts: dict) -> str:
    if "size" in facts:
        return " ({} x {} px)".format(*facts["size"])
    return f" ({facts['bytes']:,} bytes)" if "bytes" in facts else ""


def _bug_report(src: Path, facts: dict, error: Exception) -> str:
    """The one line an internal error prints: what failed, on which file, where in
    the code, the versions, and where to report it."""
    import platform
    import traceback

    import cv2
    import numpy

    from pencilstudio import __version__
    from pencilstudio.about import ISSUES_URL

    package = Path(__file__).parent
    where = ""
    for frame in traceback.extract_tb(error.__traceback__):
        path = Path(frame.filename)
        if path.is_relative_to(package):
            where = f" at {path.relative_to(package.parent).as_posix()}:{frame.lineno}"
    if "size" not in facts:
        with contextlib.suppress(OSError):
            facts["bytes"] = src.stat().st_size
    what = _one_line(f"{type(error).__name__}: {error}")
    return (
        f"{src}{_size(facts)}: internal error{where}: {what} -- a bug in PencilStudio "
        f"{__version__} (OpenCV {cv2.__version__}, numpy {numpy.__version__}, Python "
        f"{platform.python_version()}, {platform.system()}); please report it with this "
        f"line at {ISSUES_URL}"
    )


def _render(job: Job, progress, facts: dict) -> None:
    from pencilstudio import engine
    from pencilstudio.errors import PencilError

    sources, params, objects = _inputs(job, facts)
    report = None if progress is None else lambda *stage: progress(job.input, *stage)
    depth, quality = job.bit_depth, job.quality
    stack = None
    if job.layers is None:  # rendered in bands into the file's pixels: no float drawing
        pixels = engine.drawing_pixels(
            job.output, sources, params, bit_depth=depth, quality=quality, progress=report
        )
    else:  # ... into the layers' integers, the drawing's among them
        from pencilstudio.io.images import Pixels

        stack = engine.layer_stack(
            sources,
            params,
            objects=objects,
            bit_depth=depth,
            plain_outline=job.layers_folder,
            progress=report,
        )
        drawing = stack.drawing
        pixels = Pixels(job.output, drawing.shape, bit_depth=depth, quality=quality, pixels=drawing)
    reads = [f.path for f in _read(job)] + [_texture_file(params.texture)]  # a project's too
    with _Staged(job, reads=[p for p in reads if p is not None]) as staged:
        try:
            out = staged.path(job.output)
            if stack is not None:
                from pencilstudio.io.layers import write_layers

                target = staged.path(job.layers)
                write_layers(f"{target}{os.sep}" if job.layers_folder else target, stack)
            pixels.save(out)
        except PencilError as e:  # "cannot write .../.pencilstudio-*.tmp/d.png": say d.png
            raise PencilError(staged.unstaged(str(e))) from None
        staged.commit()


def _inputs(job: Job, facts: dict):
    """The Sources, Params and objects of a job (None: the label image's), the seam
    between files and the engine. A project brings its own; the flags given go on top."""
    from dataclasses import replace

    from pencilstudio import engine
    from pencilstudio.core.params import Params
    from pencilstudio.io import PROJECT_SUFFIX

    if job.input.suffix.lower() == PROJECT_SUFFIX:
        from pencilstudio.io.project import load_project

        project = load_project(job.input)
        project = replace(project, params=project.params.replace(**job.params))
        sources = engine.project_sources(project)
        facts["size"] = sources.image.shape[1::-1]
        return sources, project.params, project.objects

    from pencilstudio.io.images import MAX_PIXELS, load_labels, load_mask, load_photo

    params = Params(**job.params, auto_mask=job.auto_mask)
    limit = MAX_PIXELS if job.max_pixels is None else job.max_pixels
    image = load_photo(job.input, max_pixels=limit)
    shape = image.shape[:2]
    facts["size"] = shape[::-1]
    rho = foreground = labels = None
    if job.rho is not None:
        rho = load_mask(job.rho, shape, max_pixels=limit)
    if job.foreground is not None:
        foreground = load_mask(job.foreground, shape, max_pixels=limit)
    if job.objects is not None:
        labels = load_labels(job.objects, shape, max_pixels=limit)
    sources = engine.sources_from(
        image, params.texture, rho=rho, foreground=foreground, labels=labels
    )
    # the layers show the objects of a label image (by label); a foreground is none
    return sources, params, None if labels is not None else ()


class _Staged:
    """A job's files, written beside their places and put in place together.

    Each file is written into a hidden staging folder (``.pencilstudio-TOKEN.tmp``)
    in the folder it goes to; :meth:`commit` moves them all into place (the layers
    first, the drawing last) with Ctrl-C held off, so a photo gets all its files or
    none; leaving the ``with`` block removes what is left of the staging folders,
    after a failure or an interruption too. ``reads``: the files the render read,
    which a file put in place must not be (a project's texture, a link made since).
    """

    def __init__(self, job: Job, *, reads: list[Path]) -> None:
        self.job = job
        self.reads = {_identity(p) for p in reads}
        self.moves: list[tuple[Path, Path]] = []

    def __enter__(self) -> _Staged:
        return self

    def __exit__(self, *exc) -> None:
        _discard(self.job)

    def path(self, final: Path) -> Path:
        """Where to write ``final`` (a file, or the folder of PNG layers) for now."""
        folder = final if final == self.job.layers and self.job.layers_folder else final.parent
        staging = folder / f".pencilstudio-{self.job.token}.tmp"
        staging.mkdir(exist_ok=True)
        tmp = staging / ("layers" if folder == final else final.name)  # a drawing has a suffix
        self.moves.append((tmp, final))
        return tmp

    def unstaged(self, message: str) -> str:
        """A message with the staged paths it names turned into their places."""
        for tmp, final in self.moves:
            message = message.replace(str(tmp), str(final))
        return message

    def commit(self) -> None:
        from pencilstudio.errors import PencilError

        pairs = []
        for tmp, final in self.moves:
            if tmp.is_dir():  # a folder of PNGs: its files go into the folder
                pairs += [(f, final / f.name) for f in sorted(tmp.iterdir())]
            else:
                pairs.append((tmp, final))
        for _, final in pairs:
            if _identity(final) in self.reads:
                raise PencilError(f"{final} is a file this render read; it is not overwritten")
        with _signals_held():
            for tmp, final in pairs:
                try:
                    os.replace(tmp, final)
                except OSError as e:
                    raise PencilError(f"cannot write {final}: {e.strerror or e}") from None


def _discard(job: Job) -> None:
    """Remove a job's staging folders and what they hold (after a kill too)."""
    for staging in job.staging():
        try:
            staging.rmdir()  # (empty once its files are in place)
        except FileNotFoundError:
            pass
        except OSError:
            import shutil  # (what a failure left there; shutil costs a render 6 ms)

            shutil.rmtree(staging, ignore_errors=True)


@contextlib.contextmanager
def _signals_held():
    """Ctrl-C (SIGINT) and SIGTERM wait until the block has run (in the main thread;
    elsewhere they cannot be caught anyway)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    got: list[int] = []
    held = [signal.SIGINT] + ([signal.SIGTERM] if hasattr(signal, "SIGTERM") else [])
    old = {s: signal.signal(s, lambda signum, frame: got.append(signum)) for s in held}
    try:
        yield
    finally:
        for s, handler in old.items():
            signal.signal(s, handler)
        if got:
            signal.raise_signal(got[0])


# ---------------------------------------------------------------------------
# render: many inputs

#: how long stopped workers get to clean up before they are killed
STOP_GRACE = 0.5


def _render_in_processes(jobs: list[Job], workers: int, report: _Report) -> list[Outcome]:
    """Several files at once, one process each (the engine holds the GIL in places).

    Each process gets its share of the cores (core.threads) and one job at a time,
    so that Ctrl-C stops the batch at once: the workers are told to stop (SIGTERM),
    given STOP_GRACE seconds to remove their unfinished files, then killed, and what
    a killed one left is removed here. A worker that dies (killed, out of memory)
    fails its own input only; another takes its place.
    """
    import multiprocessing
    from collections import deque
    from multiprocessing.connection import wait

    from pencilstudio.core.threads import cores

    workers = min(workers, len(jobs))
    budget = max(1, cores() // workers)
    # spawn, not fork: a clean interpreter on every platform, no inherited threads
    context = multiprocessing.get_context("spawn")
    todo = deque(enumerate(jobs))
    outcomes: list[Outcome | None] = [None] * len(jobs)
    busy: dict[object, int] = {}  # connection -> the index of its job
    processes: dict[object, multiprocessing.process.BaseProcess] = {}  # working
    retired: list = []  # told that there is no more (or dead)
    connections: list = []

    def start() -> None:
        here, there = context.Pipe()
        process = context.Process(target=_worker, args=(there, budget), daemon=True)
        with _sigint_ignored():  # inherited: Ctrl-C reaches the workers through us
            process.start()
        there.close()
        processes[here] = process
        connections.append(here)
        feed(here)

    def feed(conn) -> None:
        item = todo.popleft() if todo else None
        if item is None:
            retired.append(processes.pop(conn))
        else:
            busy[conn] = item[0]
        with contextlib.suppress(OSError):  # it died: found by the wait below
            conn.send(item)

    def finish(i: int, outcome: Outcome) -> None:
        outcomes[i] = report.done(outcome)

    try:
        for _ in range(workers):
            start()
        while busy:
            sentinels = {p.sentinel: conn for conn, p in processes.items()}
            for ready in wait([*busy, *sentinels]):
                conn = sentinels.get(ready, ready)
                if conn not in busy:
                    continue  # (seen twice: its connection and its sentinel)
                try:
                    i, outcome = conn.recv()
                except (EOFError, OSError):  # it died: its job fails, another takes over
                    i = busy.pop(conn)
                    _discard(jobs[i])
                    process = processes.pop(conn)
                    retired.append(process)
                    finish(i, _died(jobs[i], process))
                    if todo:
                        start()
                    continue
                del busy[conn]
                finish(i, outcome)
                feed(conn)
    except KeyboardInterrupt:
        _stop([*processes.values(), *retired])
        for i in busy.values():
            _discard(jobs[i])
        raise
    finally:
        for conn in connections:
            conn.close()
        for process in [*processes.values(), *retired]:
            process.join(STOP_GRACE)
    return outcomes


def _worker(conn, budget: int) -> None:
    """A worker process: render the jobs the connection brings until None."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, _interrupt)
    with _imports_kept():
        _worker_init(budget)
        from pencilstudio import engine  # noqa: F401 (and what a render imports)
    try:
        while (item := conn.recv()) is not None:
            i, job = item
            conn.send((i, render_job(job)))
    except (KeyboardInterrupt, EOFError, OSError):  # stopped, or the batch is gone
        pass


def _interrupt(signum, frame) -> None:
    raise KeyboardInterrupt


def _worker_init(threads: int) -> None:
    """N processes share the cores: each pool of the engine, and OpenCV's, gets
    ``threads`` threads at most (before anything starts them)."""
    for name in ("OMP_NUM_THREADS", *BLAS_THREADS):
        os.environ.setdefault(name, str(threads))  # read when numpy is first imported
    _quiet_libraries()
    _arrays_in_heap()
    import cv2

    from pencilstudio.core import threads as budget

    budget.set_budget(threads)
    cv2.setNumThreads(threads)


@contextlib.contextmanager
def _sigint_ignored():
    """Ctrl-C ignored while a worker starts: it inherits that, and leaves stopping to us."""
    old = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, old)


def _stop(processes: list) -> None:
    """Tell the workers to stop, give them STOP_GRACE seconds to clean up, kill the rest."""
    from multiprocessing.connection import wait

    alive = [p for p in processes if p.is_alive()]
    for process in alive:
        process.terminate()
    deadline = time.monotonic() + STOP_GRACE
    while alive and (left := deadline - time.monotonic()) > 0:
        wait([p.sentinel for p in alive], left)
        alive = [p for p in alive if p.is_alive()]
    for process in alive:
        process.kill()
        process.join()


def _died(job: Job, process) -> Outcome:
    process.join()
    code = process.exitcode
    if code is not None and code < 0:
        try:
            how = f"was killed ({signal.Signals(-code).name}"
        except ValueError:
            how = f"was killed (signal {-code}"
        how += ", perhaps for want of memory)" if -code == getattr(signal, "SIGKILL", 9) else ")"
    else:
        how = f"stopped (exit status {code})"
    short = f"its process {how}"
    return Outcome(job.input, job.output, f"{job.input}: {short}", 0.0, short)


class _Report:
    """Progress and the final summary, on stderr.

    On a terminal one line is redrawn (file count, current stage); otherwise,
    one line per finished file. Failures always get their own line, one each.
    """

    def __init__(self, total: int, *, quiet: bool, skipped: int = 0) -> None:
        self.total = total
        self.quiet = quiet
        self.skipped = skipped
        self.finished = 0
        self.tty = sys.stderr.isatty()
        self._shown = False

    def _line(self, text: str) -> None:
        if self.tty:
            sys.stderr.write("\r\033[K" + text)
            sys.stderr.flush()
            self._shown = True
        else:
            print(text, file=sys.stderr)

    def clear(self) -> None:
        if self._shown:
            sys.stderr.write("\r\033[K")
            sys.stderr.flush()
            self._shown = False

    def stage(self, src: Path, stage: str, done: int, total: int) -> None:
        if self.tty and not self.quiet:
            self._line(f"[{self.finished + 1}/{self.total}] {src.name}: {stage} ({done}/{total})")

    def done(self, outcome: Outcome) -> Outcome:
        self.finished += 1
        count = f"[{self.finished}/{self.total}]"
        if outcome.error is not None:
            self.clear()
            print(f"{PROG} render: {outcome.error}", file=sys.stderr)
        elif not self.quiet:
            self._line(f"{count} {outcome.input} -> {outcome.output} ({outcome.seconds:.1f} s)")
            if self.tty and self.finished == self.total:
                sys.stderr.write("\n")
                self._shown = False
        return outcome

    def summary(self, outcomes: list[Outcome]) -> int:
        """The last line (none for one input: its own line said it all); the exit status."""
        self.clear()
        failed = [o for o in outcomes if o.error is not None]
        total = len(outcomes) + self.skipped
        skipped = f", {self.skipped} skipped (--no-overwrite)" if self.skipped else ""
        if not failed:
            if total > 1 and not self.quiet:
                print(f"{len(outcomes)} of {total} rendered{skipped}", file=sys.stderr)
            return 0
        if total > 1:
            reasons = ", ".join(f"{o.input} ({o.short})" for o in failed)
            rendered = len(outcomes) - len(failed)
            print(f"{rendered} of {total} rendered{skipped}; failed: {reasons}", file=sys.stderr)
        return 1
