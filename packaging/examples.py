"""Draw the README's example pictures: each photograph beside its colour pencil drawing.

    python packaging/examples.py [--out docs/examples] [--texture hatching] [--auto-mask]
    python packaging/examples.py --compare OLD_CHECKOUT   # and the textures' before/after

With ``--compare``, also ``docs/examples/texture_before_after.png``: the default drawing
made by another checkout of PencilStudio (left, e.g. ``git worktree add /tmp/old 03a21c9``,
the last commit before issue 9's textures) beside this one's (right), on a sky, a night sky
(100 % crop) and a dark smooth background (100 % crop).

The photographs are scikit-image's sample pictures (``pip install -e ".[test]"``); each
``docs/examples/NAME.png`` is the photo on the left and ``pencilstudio.render`` of it with
the default parameters on the right. Prints how long each render took. A picture whose
pixels differ from the file already there by at most one 8-bit level (the rounding of the
same render on another machine) is left alone, so only real changes show in git.
``docs/examples/presets.png`` is a row per photo: the photo, then each bundled preset.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))  # draw with this checkout's engine, installed or not

import pencilstudio  # noqa: E402
from pencilstudio.api import as_image  # noqa: E402

PHOTOS = ("astronaut", "coffee", "chelsea", "rocket")
GAP = 8  # white pixels between the photo and the drawing
#: the texture before/after picture: photo, and the (rows, columns) of the drawing shown
COMPARE = (
    ("rocket", np.s_[:, :]),
    ("hubble_deep_field", np.s_[300:727, 180:820]),
    ("retina", np.s_[984:1411, 0:640]),
)


def photograph(name: str) -> np.ndarray:
    """scikit-image's sample picture ``name`` as float32 (H, W, 3) in [0, 1]."""
    from skimage import data

    return as_image(getattr(data, name)())


def side_by_side(photo: np.ndarray, drawing: np.ndarray) -> np.ndarray:
    """The photo and the drawing next to each other on white, float32 (H, 2W + GAP, 3)."""
    h, w, _ = photo.shape
    sheet = np.ones((h, 2 * w + GAP, 3), np.float32)
    sheet[:, :w] = photo
    sheet[:, w + GAP :] = drawing
    return sheet


def unchanged(path: Path, sheet: np.ndarray) -> bool:
    """Whether ``path`` already holds ``sheet`` to within one 8-bit level."""
    if not path.is_file():
        return False
    old = pencilstudio.load_image(path)
    return old.shape == sheet.shape and float(np.abs(old - sheet).max()) <= 1.5 / 255


def write(path: Path, sheet: np.ndarray) -> str:
    """Save ``sheet`` unless ``path`` holds it already; a note for the table."""
    if unchanged(path, sheet):
        return " (unchanged)"
    pencilstudio.save_image(path, sheet)
    return ""


def presets_sheet(names=("coffee", "chelsea"), width: int = 300) -> np.ndarray:
    """A row per photo: the photo, then its drawing in each bundled preset."""
    import cv2

    from pencilstudio.io.presets import BUNDLED

    rows = []
    for name in names:
        photo = photograph(name)
        photo = cv2.resize(
            photo,
            None,
            fx=width / photo.shape[1],
            fy=width / photo.shape[1],
            interpolation=cv2.INTER_AREA,
        )
        cells = [photo] + [pencilstudio.render(photo, p.params).drawing for p in BUNDLED]
        row = np.ones((photo.shape[0], len(cells) * (width + GAP) - GAP, 3), np.float32)
        for i, cell in enumerate(cells):
            row[:, i * (width + GAP) : i * (width + GAP) + width] = cell
        rows.append(row)
    gap = np.ones((GAP, rows[0].shape[1], 3), np.float32)
    return np.concatenate([part for row in rows for part in (row, gap)][:-1])


def drawn_by(checkout: Path, photo: np.ndarray) -> np.ndarray:
    """The default drawing of ``photo`` by the PencilStudio in ``checkout`` (its CLI)."""
    import os
    import subprocess
    import tempfile

    with tempfile.TemporaryDirectory() as folder:
        src, dst = Path(folder) / "photo.png", Path(folder) / "drawing.png"
        pencilstudio.save_image(src, photo)
        env = {**os.environ, "PYTHONPATH": str(checkout)}
        command = [sys.executable, "-m", "pencilstudio", "render", str(src), "-o", str(dst), "-q"]
        subprocess.run(command, env=env, cwd=folder, check=True)  # -m puts the cwd first
        return pencilstudio.load_image(dst)


def before_after(checkout: Path, path: Path) -> None:
    """Rows of [the other checkout's drawing | this one's], white between."""
    rows = []
    for name, crop in COMPARE:
        photo = photograph(name)
        before = drawn_by(checkout, photo)[crop]
        after = pencilstudio.render(photo).drawing[crop]
        rows.append(side_by_side(before, after))
    width = max(r.shape[1] for r in rows)
    sheet = np.ones((sum(r.shape[0] + GAP for r in rows) - GAP, width, 3), np.float32)
    y = 0
    for row in rows:
        sheet[y : y + row.shape[0], : row.shape[1]] = row
        y += row.shape[0] + GAP
    print(f"before {checkout} / after this checkout: {path}{write(path, sheet)}")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "examples")
    parser.add_argument("--texture", default=pencilstudio.Params().texture)
    parser.add_argument("--auto-mask", action="store_true", help="rho from saliency")
    parser.add_argument("--compare", type=Path, metavar="CHECKOUT", help="the before/after too")
    args = parser.parse_args(argv)
    params = pencilstudio.Params(texture=args.texture, auto_mask=args.auto_mask)
    args.out.mkdir(parents=True, exist_ok=True)
    print(f"{'photo':<10} {'size':>9} {'render s':>9}  file")
    for name in PHOTOS:
        photo = photograph(name)
        start = time.perf_counter()
        drawing = pencilstudio.render(photo, params).drawing
        seconds = time.perf_counter() - start
        path = args.out / f"{name}.png"
        note = write(path, side_by_side(photo, drawing))
        size = f"{photo.shape[1]}x{photo.shape[0]}"
        print(f"{name:<10} {size:>9} {seconds:9.2f}  {path}{note}")
    path = args.out / "presets.png"
    note = write(path, presets_sheet())
    print(f"{'presets':<10} {'':>9} {'':>9}  {path}{note}")
    if args.compare is not None:
        before_after(args.compare, args.out / "texture_before_after.png")
    return 0


if __name__ == "__main__":
    sys.exit(main())
