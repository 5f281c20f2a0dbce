"""Export benchmark: layered files and project files at 12 MP.

    python bench/export.py [--megapixels 12] [--repeat 3] [--depths 8 16]

Renders one real photograph (scikit-image's coffee, scaled, with film grain)
into the layers of each bit depth, then times each layered format, and a project
save and load, printing medians and file sizes. The peer is a flat PNG of the
drawing alone written by cv2.imwrite in the same process, so the ratios hold on a
noisy machine.
"""

from __future__ import annotations

import argparse
import io
import shutil
import statistics
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from pencilstudio import engine  # noqa: E402
from pencilstudio.core.objects import SceneObject  # noqa: E402
from pencilstudio.core.params import Params  # noqa: E402
from pencilstudio.io.layers import write_layers  # noqa: E402
from pencilstudio.io.project import Project, load_project, save_project  # noqa: E402


def photo(megapixels: float) -> np.ndarray:
    """RGB uint8 coffee scaled to the size, with film grain."""
    from skimage import data

    w = int(round((megapixels * 1e6 * 1.5) ** 0.5))
    h = int(round(w / 1.5))
    big = cv2.resize(data.coffee(), (w, h), interpolation=cv2.INTER_CUBIC)
    noise = np.random.default_rng(0).normal(0, 3, big.shape)
    return np.clip(big + noise, 0, 255).astype(np.uint8)


def size_of(path: Path) -> int:
    if path.is_dir():
        return sum(p.stat().st_size for p in path.iterdir())
    return path.stat().st_size


def median_time(repeat: int, action, *args, **kwargs) -> float:
    times = []
    for _ in range(repeat):
        t = time.perf_counter()
        action(*args, **kwargs)
        times.append(time.perf_counter() - t)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--megapixels", type=float, default=12)
    parser.add_argument("--repeat", type=int, default=3)
    parser.add_argument("--depths", type=int, nargs="+", default=[8, 16])
    args = parser.parse_args()

    rgb = photo(args.megapixels)
    h, w = rgb.shape[:2]
    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, "JPEG", quality=92)
    jpeg = buf.getvalue()
    image = rgb.astype(np.float32) / 255
    cup = np.zeros((h, w), bool)
    cup[h // 5 : 4 * h // 5, w // 4 : 3 * w // 4] = True
    saucer = np.zeros((h, w), bool)
    saucer[h // 2 :, w // 8 : 7 * w // 8] = True
    objects = (
        SceneObject("saucer", (200, 60, 60), True, saucer),
        SceneObject("cup", (60, 200, 60), True, cup),
    )
    paint = np.zeros((h, w, 2), np.float32)
    paint[: h // 3, : w // 3] = (0.0, 1.0)  # a painted corner

    params = Params()
    sources = engine.sources_from(image, params.texture, objects=objects, paint=paint)
    t = time.perf_counter()
    stacks = {
        depth: engine.layer_stack(
            sources, params, objects=objects, bit_depth=depth, plain_outline=True
        )
        for depth in args.depths
    }
    render_s = (time.perf_counter() - t) / len(stacks)
    print(f"{w} x {h} ({w * h / 1e6:.1f} MP), render {render_s:.1f} s, {args.repeat} runs each\n")

    folder = Path(tempfile.mkdtemp(prefix="pencil-bench-"))
    try:
        peer_path = folder / "flat.png"
        drawing_bgr = engine.layer_stack(sources, params).drawing  # 8-bit, as OpenCV takes it
        peer = median_time(args.repeat, cv2.imwrite, str(peer_path), drawing_bgr)
        rows = [("flat PNG, drawing only (cv2.imwrite)", 8, peer, size_of(peer_path))]
        for depth, stack in stacks.items():
            for label, name in [
                ("OpenRaster .ora", "d.ora"),
                ("Photoshop .psd", "d.psd"),
                ("layered TIFF", "d.tif"),
                ("folder of PNGs", "pngs/"),
            ]:
                target = folder / f"{depth}-{name}"
                spelled = f"{target}/" if name.endswith("/") else target
                seconds = median_time(args.repeat, write_layers, spelled, stack)
                rows.append((label, depth, seconds, size_of(target)))

        project = Project(jpeg, "coffee.jpg", params, paint, objects)
        path = folder / "coffee.pencil"
        drawing = engine.render(sources, params, ("drawing",))["drawing"]
        save_s = median_time(args.repeat, save_project, path, project, drawing=drawing)
        rows.append(("project save (.pencil)", None, save_s, size_of(path)))
        load_s = median_time(args.repeat, load_project, path)
        rows.append(("project load (.pencil)", None, load_s, size_of(path)))
    finally:
        shutil.rmtree(folder, ignore_errors=True)

    print("| export | bits | median s | vs flat PNG | size MB |")
    print("|---|---|---|---|---|")
    for label, depth, seconds, size in rows:
        bits = "" if depth is None else str(depth)
        print(f"| {label} | {bits} | {seconds:.2f} | {seconds / peer:.1f}x | {size / 1e6:.1f} |")


if __name__ == "__main__":
    main()
