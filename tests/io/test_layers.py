"""Layered export: each format's visible layers composite, as its specification says,
to the rendered drawing P = C^gamma T (Eq. 12)."""

import io
import xml.etree.ElementTree as ET
import zipfile
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import tifffile
from PIL import Image, ImageCms
from psd_tools import PSDImage
from psd_tools.constants import BlendMode, Resource
from psdtags import PsdBlendMode, PsdLayerFlag, TiffImageSourceData

from pencilstudio.core.fusion import fuse
from pencilstudio.core.params import Params
from pencilstudio.core.pipeline import Pipeline, Sources
from pencilstudio.errors import PencilError
from pencilstudio.io import layers as layers_module
from pencilstudio.io.icc import GREY_PROFILE, SRGB_PROFILE
from pencilstudio.io.images import quantize, save_image
from pencilstudio.io.layers import (
    Layer,
    LayerStack,
    encode_png,
    object_masks,
    thumbnail,
    write_layers,
)

H, W = 90, 300  # wider than the 256 px thumbnail


def synthetic(gamma=2.0, seed=0, masks=True, bit_depth=8):
    """A stack of random layers, and the floats it was made of (``floats.drawing`` ...)."""
    rng = np.random.default_rng(seed)
    tone = rng.uniform(0.3, 1.0, (H, W, 3)).astype(np.float32)
    outline = rng.uniform(0.0, 1.0, (H, W, 3)).astype(np.float32)
    photo = rng.uniform(0.0, 1.0, (H, W, 3)).astype(np.float32)
    strength = rng.uniform(0.0, 1.0, (H, W)).astype(np.float32)
    rho = (rng.uniform(0.0, 1.0, (H, W)) > 0.3).astype(np.float32)
    objects = []
    if masks:
        cup = np.zeros((H, W), bool)
        cup[10:60, 40:120] = True
        saucer = np.zeros((H, W), bool)
        saucer[50:80, 20:200] = True
        objects = [("saucer", saucer), ("cup ☕", cup)]
    result = {
        "drawing": fuse(outline, tone, gamma),
        "tone": tone,
        "outline": outline,
        "outline_strength": strength,
        "rho": rho,
    }
    stack = LayerStack.from_arrays(
        result, photo=photo, gamma=gamma, masks=objects, bit_depth=bit_depth
    )
    return stack, SimpleNamespace(**result, photo=photo, masks=objects)


def decode(data: bytes) -> np.ndarray:
    """PNG bytes to float64 RGBA in [0, 1]."""
    a = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    top = np.iinfo(a.dtype).max
    a = a.astype(np.float64) / top
    if a.ndim == 2:
        a = np.repeat(a[..., None], 3, axis=2)
    elif a.shape[2] == 3:
        a = a[..., ::-1]
    else:
        a = a[..., [2, 1, 0, 3]]
    if a.shape[2] == 3:
        a = np.concatenate([a, np.ones((*a.shape[:2], 1))], axis=2)
    return a


def profile_of(png: bytes) -> bytes:
    """The PNG's embedded ICC profile, checked to parse (LittleCMS through Pillow)."""
    with Image.open(io.BytesIO(png)) as im:
        icc = im.info.get("icc_profile")
    assert icc, "no iCCP chunk"
    ImageCms.getProfileDescription(ImageCms.ImageCmsProfile(io.BytesIO(icc)))
    return icc


def expected_profile(png: bytes) -> bytes:
    """Grey PNGs (IHDR colour type 0) carry the grey profile, the others sRGB."""
    return GREY_PROFILE if png[25] == 0 else SRGB_PROFILE


def drawing_png(tmp_path, drawing, bit_depth) -> np.ndarray:
    """The drawing as save_image writes it (the CLI's -o), read back as stored numbers."""
    path = tmp_path / f"drawing-{bit_depth}.png"
    save_image(path, drawing, bit_depth=bit_depth)
    return cv2.imread(str(path), cv2.IMREAD_UNCHANGED)[..., ::-1]


def composite(stack_bottom_up):
    """W3C Compositing and Blending Level 1 over a transparent backdrop (an isolated root).

    ``stack_bottom_up``: list of (RGBA float array, "normal" | "multiply", opacity).
    """
    shape = stack_bottom_up[0][0].shape[:2]
    cb = np.zeros((*shape, 3))
    ab = np.zeros((*shape, 1))
    for rgba, blend, opacity in stack_bottom_up:
        cs, a_s = rgba[..., :3], rgba[..., 3:] * opacity
        mixed = cs * cb if blend == "multiply" else cs
        cs = (1 - ab) * cs + ab * mixed
        co = a_s * cs + (1 - a_s) * ab * cb
        ab = a_s + ab * (1 - a_s)
        cb = np.divide(co, ab, out=np.zeros_like(co), where=ab > 0)
    return cb, ab


def read_ora(path):
    with zipfile.ZipFile(path) as z:
        root = ET.fromstring(z.read("stack.xml"))
        elements = list(root.find("stack"))
        images = {el.get("src"): decode(z.read(el.get("src"))) for el in elements}
        merged = decode(z.read("mergedimage.png"))
        thumb = decode(z.read("Thumbnails/thumbnail.png"))
    return root, elements, images, merged, thumb


def ora_composite(path):
    """The ORA's image as its spec defines it: first child of the stack is the top."""
    _, elements, images, _, _ = read_ora(path)
    ops = {"svg:src-over": "normal", "svg:multiply": "multiply"}
    bottom_up = [
        (
            images[el.get("src")],
            ops[el.get("composite-op", "svg:src-over")],
            float(el.get("opacity")),
        )
        for el in reversed(elements)
        if el.get("visibility", "visible") == "visible"
    ]
    return composite(bottom_up)


def psd_composite(psd):
    blends = {BlendMode.NORMAL: "normal", BlendMode.MULTIPLY: "multiply"}
    bottom_up = [
        (layer.numpy().astype(np.float64), blends[layer.blend_mode], layer.opacity / 255)
        for layer in psd  # psd-tools lists the bottom layer first
        if layer.visible
    ]
    return composite(bottom_up)


# --- OpenRaster ----------------------------------------------------------------------------


def test_ora_container_follows_the_spec(tmp_path):
    stack, floats = synthetic()
    path = tmp_path / "drawing.ora"
    write_layers(path, stack)
    with zipfile.ZipFile(path) as z:
        first = z.infolist()[0]
        assert first.filename == "mimetype"
        assert first.compress_type == zipfile.ZIP_STORED and first.extra == b""
        assert z.read("mimetype") == b"image/openraster"
        names = z.namelist()
        assert "stack.xml" in names and "mergedimage.png" in names
    # the raw bytes start with the stored mimetype, so file(1) can identify it
    assert path.read_bytes()[30:38] == b"mimetype"
    assert path.read_bytes()[38:54] == b"image/openraster"

    root, elements, images, merged, thumb = read_ora(path)
    assert (root.get("w"), root.get("h")) == (str(W), str(H))
    by_name = {el.get("name"): el for el in elements}
    assert [el.get("name") for el in elements] == [
        "cup ☕",
        "saucer",
        "rho (1 = max operator)",
        "Outline strength D",
        "Photograph",
        "Outline C^2",
        "Tone T",
    ]
    assert by_name["Outline C^2"].get("composite-op") == "svg:multiply"
    assert by_name["Tone T"].get("composite-op") == "svg:src-over"
    visible = [el.get("name") for el in elements if el.get("visibility") == "visible"]
    assert visible == ["Outline C^2", "Tone T"]
    assert all(el.get("src").startswith("data/") for el in elements)
    assert max(thumb.shape[:2]) == 256 and thumb.shape[1] == 256
    assert np.abs(thumb[..., :3] - thumbnail(floats.drawing)).max() <= 0.5 / 255 + 1e-6
    assert np.abs(merged[..., :3] - floats.drawing).max() <= 0.5 / 255 + 1e-6


@pytest.mark.parametrize(("bit_depth", "tolerance"), [(8, 2 / 255), (16, 2 / 65535)])
@pytest.mark.parametrize("gamma", [2.0, 1.3, 0.0])
def test_ora_visible_layers_composite_to_the_drawing(tmp_path, bit_depth, tolerance, gamma):
    stack, floats = synthetic(gamma=gamma, bit_depth=bit_depth)
    path = tmp_path / "drawing.ora"
    write_layers(path, stack)
    color, alpha = ora_composite(path)
    assert np.all(alpha == 1)
    assert np.abs(color - floats.drawing).max() <= tolerance


def test_ora_hidden_layers_hold_the_photo_strength_rho_and_masks(tmp_path):
    stack, floats = synthetic(bit_depth=16)
    path = tmp_path / "drawing.ora"
    write_layers(path, stack)
    _, elements, images, _, _ = read_ora(path)
    src = {el.get("name"): el.get("src") for el in elements}
    assert np.abs(images[src["Photograph"]][..., :3] - floats.photo).max() <= 0.5 / 65535 + 1e-7
    d = images[src["Outline strength D"]][..., 0]
    assert np.abs(d - floats.outline_strength).max() <= 0.5 / 65535 + 1e-7
    assert np.array_equal(images[src["rho (1 = max operator)"]][..., 0], floats.rho)
    assert np.array_equal(images[src["cup ☕"]][..., 0] == 1, floats.masks[1][1])


@pytest.mark.parametrize("bit_depth", [8, 16])
def test_ora_every_png_is_tagged_and_the_merged_image_is_the_drawing_png(tmp_path, bit_depth):
    stack, floats = synthetic(bit_depth=bit_depth)
    path = tmp_path / "drawing.ora"
    write_layers(path, stack)
    with zipfile.ZipFile(path) as z:
        pngs = {name: z.read(name) for name in z.namelist() if name.endswith(".png")}
    assert len(pngs) == 7 + 2  # the layers, the merged image, the thumbnail
    kinds = {name: png[25] for name, png in pngs.items()}
    assert kinds["data/tone.png"] == 2 and kinds["data/rho.png"] == 0  # RGB, grey
    for name, png in pngs.items():
        assert profile_of(png) == expected_profile(png), name
    merged = cv2.imdecode(np.frombuffer(pngs["mergedimage.png"], np.uint8), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(merged[..., ::-1], drawing_png(tmp_path, floats.drawing, bit_depth))


# --- Photoshop ------------------------------------------------------------------------------


@pytest.mark.parametrize(("bit_depth", "tolerance"), [(8, 2 / 255), (16, 2 / 65535)])
def test_psd_visible_layers_composite_to_the_drawing(tmp_path, bit_depth, tolerance):
    stack, floats = synthetic(gamma=1.7, bit_depth=bit_depth)
    path = tmp_path / "drawing.psd"
    write_layers(path, stack)
    psd = PSDImage.open(path)
    assert psd.depth == bit_depth and psd.size == (W, H)
    names = [(layer.name, layer.blend_mode, layer.visible) for layer in psd]
    assert names == [
        ("Tone T", BlendMode.NORMAL, True),
        ("Outline C^1.7", BlendMode.MULTIPLY, True),
        ("Photograph", BlendMode.NORMAL, False),
        ("Outline strength D", BlendMode.NORMAL, False),
        ("rho (1 = max operator)", BlendMode.NORMAL, False),
        ("saucer", BlendMode.NORMAL, False),
        ("cup ☕", BlendMode.NORMAL, False),
    ]
    color, alpha = psd_composite(psd)
    assert np.all(alpha == 1)
    assert np.abs(color - floats.drawing).max() <= tolerance
    # the merged image, which viewers without layers show, is the drawing PNG's numbers
    top = 255 if bit_depth == 8 else 65535
    merged = np.rint(psd.numpy()[..., :3].astype(np.float64) * top)
    assert np.array_equal(merged, drawing_png(tmp_path, floats.drawing, bit_depth))
    assert psd.image_resources.get_data(Resource.ICC_PROFILE) == SRGB_PROFILE


def test_psd_tools_own_composite_matches_the_drawing(tmp_path):
    stack, floats = synthetic()
    path = tmp_path / "drawing.psd"
    write_layers(path, stack)
    rendered = PSDImage.open(path).composite(ignore_preview=True)
    rgb = np.asarray(rendered.convert("RGB"), np.float64) / 255
    assert np.abs(rgb - floats.drawing).max() <= 2 / 255


def test_psd_hidden_photo_layer_holds_the_photo(tmp_path):
    stack, floats = synthetic(masks=False, bit_depth=16)
    path = tmp_path / "drawing.psd"
    write_layers(path, stack)
    photo = next(layer for layer in PSDImage.open(path) if layer.name == "Photograph")
    assert np.abs(photo.numpy()[..., :3] - floats.photo).max() <= 0.5 / 65535 + 1e-7


# --- TIFF ------------------------------------------------------------------------------------


@pytest.mark.parametrize(("bit_depth", "tolerance"), [(8, 2 / 255), (16, 2 / 65535)])
def test_tiff_is_the_drawing_with_photoshop_layers_in_a_tag(tmp_path, bit_depth, tolerance):
    stack, floats = synthetic(bit_depth=bit_depth)
    path = tmp_path / "drawing.tif"
    write_layers(path, stack)
    with tifffile.TiffFile(path) as tif:
        assert len(tif.pages) == 1  # readers that ignore the layers show the drawing
        page = tif.pages.first
        assert np.array_equal(page.asarray(), drawing_png(tmp_path, floats.drawing, bit_depth))
        assert page.tags.valueof(34675) == SRGB_PROFILE

    layers = TiffImageSourceData.fromtiff(path).layers.layers  # bottom first
    hidden = [bool(layer.flags & PsdLayerFlag.VISIBLE) for layer in layers]  # set = hidden
    assert [layer.name for layer in layers][-1] == "cup ?"  # MacRoman; the Unicode name:
    assert [layer.info[0].value for layer in layers] == [
        "Tone T",
        "Outline C^2",
        "Photograph",
        "Outline strength D",
        "rho (1 = max operator)",
        "saucer",
        "cup ☕",
    ]
    assert [layer.blendmode for layer in layers[:2]] == [PsdBlendMode.NORMAL, PsdBlendMode.MULTIPLY]
    assert hidden == [False, False] + [True] * 5
    top = 255 if bit_depth == 8 else 65535

    def rgba(layer):
        pixels = layer.asarray().astype(np.float64) / top
        assert pixels.shape == (H, W, 4)  # R, G, B and the transparency channel
        return pixels

    bottom_up = [(rgba(la), "multiply" if i else "normal", 1.0) for i, la in enumerate(layers[:2])]
    color, alpha = composite(bottom_up)
    assert np.all(alpha == 1)
    assert np.abs(color - floats.drawing).max() <= tolerance
    photo = rgba(layers[2])[..., :3]
    assert np.abs(photo - floats.photo).max() <= 0.5 / top + 1e-7
    assert np.array_equal(rgba(layers[-1])[..., 0] == 1, floats.masks[1][1])


# --- folder of PNGs -----------------------------------------------------------------------------


@pytest.mark.parametrize("spelling", ["existing", "trailing-slash"])
def test_png_folder_holds_every_layer(tmp_path, spelling):
    stack, floats = synthetic()
    if spelling == "existing":
        folder = tmp_path / "layers"
        folder.mkdir()
        target = folder
    else:
        folder = tmp_path / "new"
        target = f"{folder}/"
    write_layers(target, stack)
    files = sorted(p.name for p in folder.iterdir())
    assert files == [
        "drawing.png",
        "mask-01-saucer.png",
        "mask-02-cup.png",
        "outline.png",
        "outline_multiply.png",
        "outline_strength.png",
        "photo.png",
        "rho.png",
        "tone.png",
    ]
    tone = decode((folder / "tone.png").read_bytes())[..., :3]
    multiply = decode((folder / "outline_multiply.png").read_bytes())[..., :3]
    assert np.abs(multiply - floats.outline**2).max() <= 0.5 / 255 + 1e-6  # C^gamma
    assert np.abs(tone * multiply - floats.drawing).max() <= 2 / 255
    outline = decode((folder / "outline.png").read_bytes())[..., :3]
    assert np.abs(outline - floats.outline).max() <= 0.5 / 255 + 1e-6  # C itself
    drawing = decode((folder / "drawing.png").read_bytes())[..., :3]
    assert np.abs(drawing - floats.drawing).max() <= 0.5 / 255 + 1e-6
    for name in files:
        png = (folder / name).read_bytes()
        assert profile_of(png) == expected_profile(png), name


# --- errors and atomicity ---------------------------------------------------------------------


@pytest.mark.parametrize("name", ["d.ora", "d.psd", "d.tif", "pngs/"])
def test_writing_reports_each_layer(tmp_path, name):
    stack, _ = synthetic()
    steps = []
    write_layers(
        f"{tmp_path}/{name}", stack, progress=lambda done, total: steps.append((done, total))
    )
    total = steps[-1][1]
    assert total >= len(stack.layers()) + 1  # the layers and the merged drawing
    assert steps == [(k, total) for k in range(1, total + 1)]


def test_unknown_extension_is_refused(tmp_path):
    with pytest.raises(PencilError, match=r"drawing\.xcf: unknown extension '\.xcf'"):
        write_layers(tmp_path / "drawing.xcf", synthetic()[0])
    with pytest.raises(PencilError, match="unknown extension '\\(none\\)'"):
        write_layers(tmp_path / "drawing", synthetic()[0])
    assert list(tmp_path.iterdir()) == []


def test_missing_folder_is_refused(tmp_path):
    with pytest.raises(PencilError, match="does not exist"):
        write_layers(tmp_path / "nowhere" / "drawing.ora", synthetic()[0])
    with pytest.raises(PencilError, match="does not exist"):
        write_layers(f"{tmp_path}/nowhere/deeper/", synthetic()[0])


def test_a_file_cannot_be_a_png_folder(tmp_path):
    (tmp_path / "taken").write_bytes(b"x")
    with pytest.raises(PencilError, match="it is a file, not a folder"):
        write_layers(f"{tmp_path}/taken/", synthetic()[0])


def test_bad_bit_depth_is_refused():
    with pytest.raises(PencilError, match="bit depth must be 8 or 16, not 12"):
        synthetic(bit_depth=12)


@pytest.mark.parametrize(
    ("name", "encoder"),
    [("drawing.ora", "_png"), ("drawing.tif", "_planes"), ("drawing.psd", "_planes")],
)
def test_failed_write_keeps_the_previous_file(tmp_path, monkeypatch, name, encoder):
    path = tmp_path / name
    path.write_bytes(b"previous export")
    calls = []
    original = getattr(layers_module, encoder)

    def failing(*args):
        calls.append(1)
        if len(calls) == 3:  # midway through the layers
            raise MemoryError("out of memory")
        return original(*args)

    monkeypatch.setattr(layers_module, encoder, failing)
    with pytest.raises(MemoryError):
        write_layers(path, synthetic()[0])
    assert len(calls) >= 3  # (two are encoded at once)
    assert path.read_bytes() == b"previous export"
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


def test_unwritable_folder_is_a_pencil_error(tmp_path, monkeypatch):
    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr("builtins.open", refuse)
    with pytest.raises(PencilError, match=r"cannot write .*drawing\.ora: permission denied"):
        write_layers(tmp_path / "drawing.ora", synthetic()[0])


# --- the stack itself ----------------------------------------------------------------------------


def test_layer_stack_checks_shapes():
    _, floats = synthetic()
    with pytest.raises(ValueError, match=r"tone must be float32 \(90, 300, 3\)"):
        LayerStack.from_arrays(
            {**vars(floats), "tone": floats.tone[:10]}, photo=floats.photo, gamma=2.0
        )
    with pytest.raises(ValueError, match="mask 'x' must be an"):
        LayerStack.from_arrays(
            vars(floats), photo=floats.photo, gamma=2.0, masks=[("x", np.zeros((3, 3), bool))]
        )
    stack = LayerStack(floats.photo, gamma=2.0)
    with pytest.raises(ValueError, match=r"rho must be float32 \(10, 300\)"):
        band = {k: v[:10] for k, v in vars(floats).items() if k != "masks"}
        stack.put(0, {**band, "rho": floats.rho[:10, :5]})


def test_object_layers_are_named_after_the_visible_objects():
    from pencilstudio.core.objects import SceneObject

    mask = np.zeros((H, W), bool)
    mask[:5, :5] = True
    objects = [
        SceneObject("  ", (0, 0, 0), True, mask),
        SceneObject("hidden", (0, 0, 0), False, ~mask),
        SceneObject("x" * 150, (0, 0, 0), True, ~mask),
    ]
    _, plain = synthetic(masks=False)
    stack = LayerStack.from_arrays(
        vars(plain), photo=plain.photo, gamma=2.0, masks=object_masks(objects)
    )
    top = stack.layers()[:2]
    assert [layer.name for layer in top] == ["x" * 100, "Object 1"]  # nearest first
    assert np.array_equal(top[0].pixels, ~mask) and np.array_equal(top[1].pixels, mask)


@pytest.mark.parametrize("bit_depth", [8, 16])
def test_rho_none_means_ones(bit_depth):
    _, floats = synthetic()
    result = {**vars(floats), "rho": None}
    stack = LayerStack.from_arrays(result, photo=floats.photo, gamma=2.0, bit_depth=bit_depth)
    assert np.all(stack.rho == (255 if bit_depth == 8 else 65535))


def test_bool_masks_encode_as_one_bit_png():
    mask = np.zeros((8, 8), bool)
    mask[2:5, 3:7] = True
    data = encode_png(mask)
    assert data[24:26] == b"\x01\x00"  # IHDR: bit depth 1, greyscale
    assert np.array_equal(decode(data)[..., 0] == 1, mask)


def test_bool_mask_encodes_without_a_copy_of_its_size():
    """A mask is encoded from its own bytes (the 1-bit encoder takes any non-zero
    byte as white): a 0/255 copy was 48 MB more for each mask of a 48 MP project
    an autosave writes. The same bytes as the 0/255 copy's PNG."""
    import tracemalloc

    rng = np.random.default_rng(3)
    mask = rng.random((1000, 1200)) < 0.4
    mask[100:400, 200:900] = True
    data = encode_png(mask)
    tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        encode_png(mask)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < mask.nbytes // 2
    assert np.array_equal(decode(data)[..., 0] == 1, mask)
    options = [*layers_module._PNG_OPTIONS, cv2.IMWRITE_PNG_BILEVEL, 1]
    ok, old = cv2.imencode(".png", mask.view(np.uint8) * np.uint8(255), options)
    assert ok and data.endswith(old.tobytes()[64:])


# --- end to end, with the engine ---------------------------------------------------------


def test_rendered_photo_exports_to_layers_that_composite_to_the_drawing(tmp_path):
    from skimage.data import coffee

    photo = cv2.resize(coffee(), (W, H), interpolation=cv2.INTER_AREA).astype(np.float32) / 255
    texture = np.random.default_rng(3).uniform(0.7, 1.0, (32, 32)).astype(np.float32)
    labels = np.zeros((H, W), np.uint8)
    labels[20:80, 100:220] = 1
    params = Params()
    result = Pipeline(cache_bytes=0).run(Sources(photo, texture, labels), params)
    stack = LayerStack.from_arrays(
        result, photo=photo, gamma=params.gamma, masks=[("cup", labels == 1)]
    )
    path = tmp_path / "coffee.ora"
    write_layers(path, stack)
    color, _ = ora_composite(path)
    assert np.abs(color - result["drawing"]).max() <= 2 / 255
    psd_path = tmp_path / "coffee.psd"
    write_layers(psd_path, stack)
    color, _ = psd_composite(PSDImage.open(psd_path))
    assert np.abs(color - result["drawing"]).max() <= 2 / 255


@pytest.mark.parametrize("name", ["d.ora", "d.psd", "d.tif"])
@pytest.mark.parametrize("shape", [(1, 1), (4, 1), (1, 4), (100, 8), (257, 1700)], ids=str)
def test_layered_export_at_odd_sizes(tmp_path, shape, name):
    """Each side of the sizes the engine switches on (see tests/core/test_sizes.py):
    every layer of the size of the photo, and the visible ones composite to it."""
    from pencilstudio import engine

    h, w = shape
    rng = np.random.default_rng(7)
    photo = np.clip(rng.normal(0.5, 0.2, (h, w, 3)), 0, 1).astype(np.float32)
    labels = np.zeros(shape, np.uint8)
    labels[h // 2 :, w // 2 :] = 1
    params = Params()
    sources = engine.sources_from(photo, params.texture, labels=labels)
    stack = engine.layer_stack(sources, params)
    path = tmp_path / name
    write_layers(path, stack)
    drawing = engine.render(sources, params, ("drawing",))["drawing"]
    if name.endswith(".tif"):
        assert np.array_equal(tifffile.imread(path), quantize(drawing, 8))
        return
    color, _ = ora_composite(path) if name.endswith(".ora") else psd_composite(PSDImage.open(path))
    assert color.shape == (h, w, 3)
    assert np.abs(color - drawing).max() <= 2 / 255


# --- the files are the libraries' own, written a layer at a time --------------------------


def planes_of(layer, bit_depth):
    """A layer's R, G, B planes as its document holds them (grey repeated)."""
    pixels = layer.array()
    if pixels.dtype.kind in "bf":
        pixels = quantize(pixels, bit_depth)
    return [pixels] * 3 if pixels.ndim == 2 else [pixels[..., c] for c in (2, 1, 0)]


def psd_tools_writes(path, stack):
    """The PSD of the stack through psd-tools' own API, every layer whole."""
    from psd_tools.api.layers import PixelLayer
    from psd_tools.psd.image_resources import ImageResource

    h, w = stack.shape
    psd = PSDImage.new("RGB", (w, h), color=(1.0, 1.0, 1.0), depth=stack.bit_depth)
    psd.image_resources[Resource.ICC_PROFILE] = ImageResource(
        key=Resource.ICC_PROFILE, data=SRGB_PROFILE
    )
    for layer in reversed(stack.layers()):
        made = PixelLayer.fromarray(np.stack(planes_of(layer, stack.bit_depth), axis=-1), psd)
        made.name = layer.name
        if layer.blend == "multiply":
            made.blend_mode = BlendMode.MULTIPLY
        made.visible = layer.visible
    record = psd._record  # (save() would composite the layers for the merged image)
    big = ">u1" if stack.bit_depth == 8 else ">u2"
    merged = [c.astype(big).tobytes() for c in planes_of(Layer("", "", stack.drawing), 8)]
    record.image_data.set_data(merged, record.header)
    with open(path, "wb") as f:
        record.write(f)


def psdtags_writes(path, stack):
    """The layered TIFF of the stack through tifffile and psdtags, the tag given whole."""
    import zlib

    from psdtags import (
        PsdChannel,
        PsdChannelId,
        PsdColorSpaceType,
        PsdCompressionType,
        PsdFormat,
        PsdKey,
        PsdLayer,
        PsdLayerFlag,
        PsdLayerMask,
        PsdLayers,
        PsdRectangle,
        PsdString,
        PsdUserMask,
    )

    class Packed(PsdChannel):
        def __init__(self, channelid, plane):
            super().__init__(channelid, PsdCompressionType.ZIP)
            self.packed = zlib.compress(plane.astype(plane.dtype.newbyteorder(">")), 1)

        def tobytes(self, psdformat, /, compression=None):
            data = psdformat.pack("H", self.compression) + self.packed
            return psdformat.pack("h", self.channelid) + psdformat.pack_size(len(data)), data

    h, w = stack.shape
    top = np.iinfo(stack.drawing.dtype).max
    opaque = np.full((h, w), top, stack.drawing.dtype)
    records = []
    for layer in reversed(stack.layers()):
        planes = [opaque, *planes_of(layer, stack.bit_depth)]
        flags = PsdLayerFlag.PHOTOSHOP5 | (0 if layer.visible else PsdLayerFlag.VISIBLE)
        records.append(
            PsdLayer(
                name=layer.name.encode("macroman", "replace").decode("macroman"),
                rectangle=PsdRectangle(0, 0, h, w),
                channels=[
                    Packed(PsdChannelId(i), p) for i, p in zip((-1, 0, 1, 2), planes, strict=True)
                ],
                mask=PsdLayerMask(),
                blendmode=PsdBlendMode.MULTIPLY
                if layer.blend == "multiply"
                else PsdBlendMode.NORMAL,
                flags=flags,
                info=[PsdString(PsdKey.UNICODE_LAYER_NAME, layer.name)],
            )
        )
    source = TiffImageSourceData(
        name="PencilStudio drawing",
        psdformat=PsdFormat.LE32BIT,
        layers=PsdLayers(
            key=PsdKey.LAYER if stack.bit_depth == 8 else PsdKey.LAYER_16,
            has_transparency=False,
            layers=records,
        ),
        usermask=PsdUserMask(
            colorspace=PsdColorSpaceType.RGB, components=(65535, 0, 0, 0), opacity=50
        ),
    )
    with tifffile.TiffWriter(path, byteorder="<") as tif:
        tif.write(stack.drawing[..., ::-1], **layers_module.TIFF_PAGE, extratags=[source.tifftag()])


@pytest.mark.parametrize("bit_depth", [8, 16])
@pytest.mark.parametrize(
    ("shape", "gamma"), [((90, 300), 2.0), ((1, 1), 1.3), ((65, 7), 0.0), ((128, 33), 2.0)]
)
@pytest.mark.parametrize(
    ("name", "library"),
    [("d.psd", psd_tools_writes), ("d.tif", psdtags_writes)],
    ids=["psd", "tif"],
)
def test_layered_files_are_the_libraries_own(tmp_path, bit_depth, shape, gamma, name, library):
    """A layer at a time, the channels compressed here, the same bytes as the file
    psd-tools (or tifffile with psdtags) writes when given every layer whole."""
    h, w = shape
    rng = np.random.default_rng(5)
    floats = {
        name: rng.uniform(
            0, 1, (h, w, 3) if name in ("drawing", "tone", "outline") else (h, w)
        ).astype(np.float32)
        for name in ("drawing", "tone", "outline", "outline_strength", "rho")
    }
    photo = rng.uniform(0, 1, (h, w, 3)).astype(np.float32)
    masks = [("cup ☕", rng.uniform(0, 1, (h, w)) > 0.5), ("soft", floats["rho"])]
    stack = LayerStack.from_arrays(
        floats, photo=photo, gamma=gamma, bit_depth=bit_depth, masks=masks
    )
    write_layers(tmp_path / name, stack)
    library(tmp_path / f"library-{name}", stack)
    assert (tmp_path / name).read_bytes() == (tmp_path / f"library-{name}").read_bytes()


def test_png_folder_needs_the_plain_outline(tmp_path):
    _, floats = synthetic()
    stack = LayerStack.from_arrays(vars(floats), photo=floats.photo, gamma=2.0, plain_outline=False)
    assert stack.outline is None
    with pytest.raises(ValueError, match="plain_outline"):
        write_layers(f"{tmp_path}/pngs/", stack)


STACKED = ("drawing", "tone", "outline_multiply", "outline", "outline_strength", "rho", "photo")


@pytest.mark.parametrize("bit_depth", [8, 16])
@pytest.mark.parametrize("rows", [1, 7, 64])
def test_a_stack_filled_in_bands_holds_the_whole_stacks_numbers(bit_depth, rows):
    stack, floats = synthetic(bit_depth=bit_depth, gamma=1.7)
    banded = LayerStack(floats.photo, gamma=1.7, bit_depth=bit_depth, plain_outline=True)
    for y0 in range(0, H, rows):
        banded.put(y0, {k: v[y0 : y0 + rows] for k, v in vars(floats).items() if k != "masks"})
    for name in STACKED:
        assert np.array_equal(getattr(banded, name), getattr(stack, name)), name
    # W = 300 is no whole multiple of the thumbnail's 256: the very same numbers
    assert np.array_equal(banded.thumbnail, stack.thumbnail)
    assert np.array_equal(stack.thumbnail, thumbnail(floats.drawing))


def test_a_thumbnail_in_bands_of_a_side_a_whole_multiple_of_its_own():
    """OpenCV's faster path for whole multiples rounds its sums otherwise: the
    thumbnail of a picture in bands is then within 1e-6 of the whole one's."""
    drawing = np.random.default_rng(2).uniform(0, 1, (300, 512, 3)).astype(np.float32)
    stack = LayerStack(drawing, gamma=1.0)
    zero = np.zeros((100, 512), np.float32)
    for y0 in range(0, 300, 100):
        rows = drawing[y0 : y0 + 100]
        stack.put(y0, dict(drawing=rows, tone=rows, outline=rows, outline_strength=zero, rho=None))
    assert stack.thumbnail.shape == (150, 256, 3)
    assert np.abs(stack.thumbnail - thumbnail(drawing)).max() <= 1e-6


def test_the_engines_stack_in_bands_is_its_whole_render_rounded(monkeypatch):
    """Past WHOLE_PIXELS, layer_stack renders in bands into the integers: every layer
    holds the numbers of the whole render's floats, rounded."""
    from pencilstudio import engine
    from pencilstudio.core.objects import SceneObject

    h, w = 150, 200
    rng = np.random.default_rng(4)
    photo = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)  # as the command line keeps it
    cup = np.zeros((h, w), bool)
    cup[30:90, 40:160] = True
    objects = [SceneObject("cup", (1, 2, 3), True, cup)]
    paint = np.zeros((h, w, 2), np.float32)
    paint[:60, :80] = (0.0, 1.0)
    params = Params(gamma=1.5)
    sources = engine.sources_from(photo, params.texture, objects=objects, paint=paint)
    whole = engine.render(sources, params)
    monkeypatch.setattr(engine, "WHOLE_PIXELS", 0)
    monkeypatch.setattr(engine, "BAND_PIXELS", 37 * w)  # bands of 37 rows
    for bit_depth in (8, 16):
        stack = engine.layer_stack(
            sources, params, objects=objects, bit_depth=bit_depth, plain_outline=True
        )
        expected = LayerStack.from_arrays(
            whole,
            photo=np.arange(256, dtype=np.float32)[photo] / np.float32(255),
            gamma=params.gamma,
            bit_depth=bit_depth,
            masks=[("cup", cup)],
        )
        for name in STACKED:
            assert np.array_equal(getattr(stack, name), getattr(expected, name)), name
        assert np.abs(stack.thumbnail - expected.thumbnail).max() <= 1e-6
        assert [layer.name for layer in stack.layers()][0] == "cup"


def test_a_small_picture_in_bands_is_its_own_thumbnail():
    drawing = np.random.default_rng(3).uniform(0, 1, (40, 50, 3)).astype(np.float32)
    stack = LayerStack(drawing, gamma=1.0)
    grey = np.zeros((8, 50), np.float32)
    for y0 in range(0, 40, 8):
        rows = drawing[y0 : y0 + 8]
        stack.put(y0, dict(drawing=rows, tone=rows, outline=rows, outline_strength=grey, rho=grey))
    assert np.array_equal(stack.thumbnail, drawing)
