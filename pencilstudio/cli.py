"""The command line: ``pencilstudio`` opens the editor, ``pencilstudio render`` draws in batch.

    pencilstudio [PHOTO]
    pencilstudio render INPUT... (-o OUTPUT | --out-dir DIR) [options]
    pencilstudio presets

Exit status of ``render``: 0 when every input rendered, 1 when any failed (the
others are still rendered, and a summary names the failures), 2 for a usage
error, 130 when interrupted. A user's mistake is one line on stderr, never a
traceback. Output folders (of -o, --out-dir and --layers) are created as needed.

This module imports only the standard library at start, so ``--help`` is quick
and a one-shot render pays for numpy and OpenCV alone (no Qt, scipy or
scikit-image).
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

PROG = "pencilstudio"
OUT_FORMATS = ("png", "jpg", "tif")
#: Params fields settable from the command line (None = keep the default / the project's)
PARAM_FLAGS = (
    "kappa",
    "gamma",
    "neighborhood",
    "neighborhood_shape",
    "denoise",
    "texture",
    "texture_strength",
    "texture_direction",
    "texture_angle",
    "smoothness",
    "saturation",
)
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
    argv = sys.argv[1:] if argv is None else list(argv)
    try:
        if argv and argv[0] == "render":
            return _render_command(argv[1:])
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


def _editor_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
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


def _render_parser() -> argparse.ArgumentParser:
    from pencilstudio.core.params import SATURATIONS  # (no numpy: --help stays quick)

    p = argparse.ArgumentParser(
        prog=f"{PROG} render",
        description="Render photographs (or .pencil projects) as colour pencil drawings.",
        epilog=(
            "Mask and layer paths may contain {stem}, replaced by each input's name without "
            "its extension (masks/{stem}.png). Output folders are created as needed. "
            "Exit status: 0 all rendered, 1 some failed, 2 usage error, 130 interrupted."
        ),
    )
    p.add_argument(
        "inputs",
        nargs="+",
        metavar="INPUT",
        help="photos (transparent parts drawn on white paper) or .pencil projects",
    )
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("-o", "--output", metavar="OUTPUT", help="the drawing (one input only)")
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
        help="stroke angle, degrees counter-clockwise from horizontal; when following, "
        "that of the photo's smooth areas (45)",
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
        help="also write the layers: FILE.ora, FILE.psd or FILE.tif (layered), else a folder "
        "of PNGs; with several inputs use {stem} in the name or give a folder",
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
    out.add_argument("--jobs", type=int, default=1, metavar="N", help="files rendered at once")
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


@dataclass(frozen=True)
class Outcome:
    input: Path
    output: Path
    error: str | None  # None when rendered
    seconds: float


def _render_command(argv: list[str]) -> int:
    from pencilstudio.errors import PencilError

    args = _render_parser().parse_args(argv)
    _quiet_libraries()
    try:
        jobs = _plan(args)
    except (UsageError, PencilError) as e:  # kappa 0.9, an unknown texture, ...
        print(f"{PROG} render: error: {e}", file=sys.stderr)
        return 2
    if args.quality is not None and not any(_is_jpeg(job.output) for job in jobs):
        print(f"{PROG} render: note: --quality applies to JPEG outputs only", file=sys.stderr)
    report = _Report(len(jobs), quiet=args.quiet)
    try:
        if args.jobs == 1 or len(jobs) == 1:
            outcomes = [report.done(render_job(job, progress=report.stage)) for job in jobs]
        else:
            outcomes = _render_in_processes(jobs, args.jobs, report)
    except KeyboardInterrupt:
        report.clear()
        print(f"{PROG} render: interrupted", file=sys.stderr)
        return 130
    return report.summary(outcomes)


def _quiet_libraries() -> None:
    """Our one-line errors say what went wrong; OpenCV's and tifffile's logs would
    only repeat it in their words (a decoder that fails is often retried by another)."""
    import logging

    os.environ.setdefault("OPENCV_LOG_LEVEL", "OFF")  # read when cv2 is first imported
    logging.getLogger("tifffile").setLevel(logging.CRITICAL)


def _plan(args: argparse.Namespace) -> list[Job]:
    """Check the whole command line before any rendering, and make one Job per input."""
    inputs = [Path(p) for p in args.inputs]
    if args.output is not None and len(inputs) > 1:
        raise UsageError(f"-o takes one input, not {len(inputs)}; use --out-dir for several")
    if args.format is not None and args.output is not None:
        raise UsageError("--format goes with --out-dir; -o takes the type from its extension")
    for name, low, high in (("quality", 1, 100), ("jobs", 1, 256), ("max-pixels", 1, None)):
        value = getattr(args, name.replace("-", "_"))
        if value is not None and (value < low or (high is not None and value > high)):
            bounds = f"from {low} to {high}" if high is not None else f"at least {low}"
            raise UsageError(f"--{name} must be {bounds}, not {value}")

    from pencilstudio.io.layers import LAYER_FORMATS
    from pencilstudio.io.project import PROJECT_SUFFIX

    given = {k: getattr(args, k) for k in PARAM_FLAGS if getattr(args, k) is not None}
    if args.preset is not None:  # the flags override the preset
        from pencilstudio.io.presets import find_preset

        given = {**find_preset(args.preset).values(), **given}
    _check_params(given, auto_mask=args.auto_mask)
    projects = [p for p in inputs if p.suffix.lower() == PROJECT_SUFFIX]
    if projects and (args.rho or args.foreground or args.objects or args.auto_mask):
        raise UsageError(f"{projects[0]} is a project: it brings its own masks")

    outputs = _outputs(args, inputs)
    several = len(inputs) > 1
    layered = args.layers is not None and Path(args.layers).suffix.lower() in LAYER_FORMATS
    if layered and several and "{stem}" not in args.layers:
        raise UsageError(
            "with several inputs, --layers needs {stem} in its file name "
            "(layers/{stem}.ora) or a folder"
        )
    jobs = []
    for src, dst in zip(inputs, outputs, strict=True):
        layers = None
        if args.layers is not None:
            if "{stem}" in args.layers:
                layers = _per_input(args.layers, src)
            else:
                layers = Path(args.layers) / src.stem if several else Path(args.layers)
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
            )
        )
    for job in jobs:  # everything checked: make the folders the outputs go to
        _make_folder(job.output.parent)
        if job.layers is not None:
            layered = job.layers.suffix.lower() in LAYER_FORMATS
            _make_folder(job.layers.parent if layered else job.layers)
    return jobs


def _is_jpeg(path: Path) -> bool:
    return path.suffix.lower() in (".jpg", ".jpeg")


def _check_params(given: dict, *, auto_mask: bool) -> None:
    """Bad values (kappa 0.9, an unknown texture) fail once, before any rendering."""
    from pencilstudio.core.params import Params

    params = Params(**given, auto_mask=auto_mask)
    if "texture" in given:
        from pencilstudio.io.textures import load_texture

        load_texture(params.texture)


def _outputs(args: argparse.Namespace, inputs: list[Path]) -> list[Path]:
    from pencilstudio.io.images import SAVE_FORMATS

    if args.output is not None:
        outputs = [Path(args.output)]
        if outputs[0].is_dir():
            raise UsageError(f"-o {outputs[0]} is a folder; give a file name or use --out-dir")
    else:
        folder = Path(args.out_dir)
        if folder.exists() and not folder.is_dir():
            raise UsageError(f"--out-dir {folder} is a file, not a folder")
        ext = "." + (args.format or "png")
        outputs = [folder / (p.stem + ext) for p in inputs]
    for out in outputs:
        ext = out.suffix.lower()
        if ext not in SAVE_FORMATS:
            known = ", ".join(SAVE_FORMATS)
            raise UsageError(f"cannot write {out}: the name must end in one of {known}")
        if args.bit_depth not in SAVE_FORMATS[ext]:
            raise UsageError(f"cannot write {out} with 16 bits: JPEG holds 8; use png or tif")
    seen: dict[Path, Path] = {}
    for src, out in zip(inputs, outputs, strict=True):
        key = Path(os.path.abspath(out))
        if key in seen:
            raise UsageError(f"{seen[key]} and {src} would both be drawn into {out}")
        if key == Path(os.path.abspath(src)):
            raise UsageError(f"{src} would be overwritten by its own drawing")
        seen[key] = src
    return outputs


def _make_folder(folder: Path) -> None:
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except FileExistsError:
        raise UsageError(f"cannot create the folder {folder}: a file has that name") from None
    except OSError as e:
        raise UsageError(f"cannot create the folder {folder}: {e.strerror or e}") from None


def _per_input(template: str | None, src: Path) -> Path | None:
    return None if template is None else Path(template.replace("{stem}", src.stem))


# ---------------------------------------------------------------------------
# presets


def _presets_command(argv: list[str]) -> int:
    p = argparse.ArgumentParser(
        prog=f"{PROG} presets",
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
    try:
        _render(job, progress)
        error = None
    except PencilError as e:
        error = str(e)
    except MemoryError:
        error = "internal error: out of memory"
    except Exception as e:  # a bug, not the user's mistake: one line, then the next file
        error = f"internal error: {type(e).__name__}: {e}"
    return Outcome(job.input, job.output, error, time.perf_counter() - start)


def _render(job: Job, progress) -> None:
    from pencilstudio import engine
    from pencilstudio.io.images import save_image

    sources, params, objects = _inputs(job)
    report = None if progress is None else lambda *stage: progress(job.input, *stage)
    if job.layers is None:
        drawing = engine.render(sources, params, ("drawing",), progress=report)["drawing"]
    else:
        from pencilstudio.io.layers import write_layers

        stack = engine.layer_stack(sources, params, objects=objects, progress=report)
        write_layers(job.layers, stack, bit_depth=job.bit_depth)
        drawing = stack.drawing
    save_image(job.output, drawing, bit_depth=job.bit_depth, quality=job.quality)


def _inputs(job: Job):
    """The Sources, Params and objects of a job (None: the label image's), the seam
    between files and the engine. A project brings its own; the flags given go on top."""
    from dataclasses import replace

    from pencilstudio import engine
    from pencilstudio.core.params import Params
    from pencilstudio.io.project import PROJECT_SUFFIX, load_project

    if job.input.suffix.lower() == PROJECT_SUFFIX:
        project = load_project(job.input)
        project = replace(project, params=project.params.replace(**job.params))
        return engine.project_sources(project), project.params, project.objects

    from pencilstudio.io.images import MAX_PIXELS, load_image, load_labels, load_mask

    params = Params(**job.params, auto_mask=job.auto_mask)
    limit = MAX_PIXELS if job.max_pixels is None else job.max_pixels
    image = load_image(job.input, max_pixels=limit)
    shape = image.shape[:2]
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


# ---------------------------------------------------------------------------
# render: many inputs


def _render_in_processes(jobs: list[Job], workers: int, report: _Report) -> list[Outcome]:
    """Several files at once, one process each (the engine holds the GIL in places)."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    workers = min(workers, len(jobs))
    threads = max(1, (os.cpu_count() or 1) // workers)
    # spawn, not fork: a clean interpreter on every platform, no inherited threads
    context = multiprocessing.get_context("spawn")
    outcomes: list[Outcome | None] = [None] * len(jobs)
    with ProcessPoolExecutor(
        workers, context, initializer=_worker_init, initargs=(threads,)
    ) as pool:
        futures = {pool.submit(render_job, job): i for i, job in enumerate(jobs)}
        try:
            for future in as_completed(futures):
                i = futures[future]
                try:
                    outcome = future.result()
                except Exception as e:  # the worker died (killed, out of memory)
                    job = jobs[i]
                    outcome = Outcome(job.input, job.output, f"internal error: {e}", 0.0)
                outcomes[i] = report.done(outcome)
        except KeyboardInterrupt:
            pool.shutdown(wait=False, cancel_futures=True)
            raise
    return outcomes


def _worker_init(threads: int) -> None:
    _quiet_libraries()
    import cv2

    cv2.setNumThreads(threads)  # N processes share the cores


class _Report:
    """Progress and the final summary, on stderr.

    On a terminal one line is redrawn (file count, current stage); otherwise,
    one line per finished file. Failures always get their own line.
    """

    def __init__(self, total: int, *, quiet: bool) -> None:
        self.total = total
        self.quiet = quiet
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
        self.clear()
        failed = [o for o in outcomes if o.error is not None]
        if not failed:
            if len(outcomes) > 1 and not self.quiet:
                print(f"{len(outcomes)} of {len(outcomes)} rendered", file=sys.stderr)
            return 0
        reasons = ", ".join(f"{o.input} ({_reason(o)})" for o in failed)
        rendered = len(outcomes) - len(failed)
        print(f"{rendered} of {len(outcomes)} rendered; failed: {reasons}", file=sys.stderr)
        return 1


def _reason(outcome: Outcome) -> str:
    """The error without the file name it starts with (the summary names the file)."""
    for prefix in (f"{outcome.input}: ", f"cannot open {outcome.input}: "):
        if outcome.error.startswith(prefix):
            return outcome.error[len(prefix) :]
    return outcome.error
