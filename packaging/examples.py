"""Draw the README's example pictures: each photograph beside its colour pencil drawing.

    python packaging/examples.py [--out docs/examples] [--texture hatching] [--auto-mask]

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


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "examples")
    parser.add_argument("--texture", default=pencilstudio.Params().texture)
    parser.add_argument("--auto-mask", action="store_true", help="rho from saliency")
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
    return 0


if __name__ == "__main__":
    sys.exit(main())
