"""Layered export: each format's visible layers composite, as its specification says,
to the rendered drawing P = C^gamma T (Eq. 12)."""

import io
import xml.etree.ElementTree as ET
import zipfile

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
from pencilstudio.io.layers import LayerStack, encode_png, object_masks, write_layers

H, W = 90, 300  # wider than the 256 px thumbnail


def synthetic(gamma=2.0, seed=0, masks=True) -> LayerStack:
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
    return LayerStack.from_arrays(result, photo=photo, gamma=gamma, masks=objects)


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


def drawing_png(tmp_path, stack, bit_depth) -> np.ndarray:
    """The drawing as save_image writes it (the CLI's -o), read back as stored numbers."""
    path = tmp_path / f"drawing-{bit_depth}.png"
    save_image(path, stack.drawing, bit_depth=bit_depth)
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
    stack = synthetic()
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
    assert np.abs(merged[..., :3] - stack.drawing).max() <= 0.5 / 255 + 1e-6


@pytest.mark.parametrize(("bit_depth", "tolerance"), [(8, 2 / 255), (16, 2 / 65535)])
@pytest.mark.parametrize("gamma", [2.0, 1.3, 0.0])
def test_ora_visible_layers_composite_to_the_drawing(tmp_path, bit_depth, tolerance, gamma):
    stack = synthetic(gamma=gamma)
    path = tmp_path / "drawing.ora"
    write_layers(path, stack, bit_depth=bit_depth)
    color, alpha = ora_composite(path)
    assert np.all(alpha == 1)
    assert np.abs(color - stack.drawing).max() <= tolerance


def test_ora_hidden_layers_hold_the_photo_strength_rho_and_masks(tmp_path):
    stack = synthetic()
    path = tmp_path / "drawing.ora"
    write_layers(path, stack, bit_depth=16)
    _, elements, images, _, _ = read_ora(path)
    src = {el.get("name"): el.get("src") for el in elements}
    assert np.abs(images[src["Photograph"]][..., :3] - stack.photo).max() <= 0.5 / 65535 + 1e-7
    d = images[src["Outline strength D"]][..., 0]
    assert np.abs(d - stack.outline_strength).max() <= 0.5 / 65535 + 1e-7
    assert np.array_equal(images[src["rho (1 = max operator)"]][..., 0], stack.rho)
    assert np.array_equal(images[src["cup ☕"]][..., 0] == 1, stack.masks[1][1])


@pytest.mark.parametrize("bit_depth", [8, 16])
def test_ora_every_png_is_tagged_and_the_merged_image_is_the_drawing_png(tmp_path, bit_depth):
    stack = synthetic()
    path = tmp_path / "drawing.ora"
    write_layers(path, stack, bit_depth=bit_depth)
    with zipfile.ZipFile(path) as z:
        pngs = {name: z.read(name) for name in z.namelist() if name.endswith(".png")}
    assert len(pngs) == 7 + 2  # the layers, the merged image, the thumbnail
    kinds = {name: png[25] for name, png in pngs.items()}
    assert kinds["data/tone.png"] == 2 and kinds["data/rho.png"] == 0  # RGB, grey
    for name, png in pngs.items():
        assert profile_of(png) == expected_profile(png), name
    merged = cv2.imdecode(np.frombuffer(pngs["mergedimage.png"], np.uint8), cv2.IMREAD_UNCHANGED)
    assert np.array_equal(merged[..., ::-1], drawing_png(tmp_path, stack, bit_depth))


# --- Photoshop ------------------------------------------------------------------------------


@pytest.mark.parametrize(("bit_depth", "tolerance"), [(8, 2 / 255), (16, 2 / 65535)])
def test_psd_visible_layers_composite_to_the_drawing(tmp_path, bit_depth, tolerance):
    stack = synthetic(gamma=1.7)
    path = tmp_path / "drawing.psd"
    write_layers(path, stack, bit_depth=bit_depth)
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
    assert np.abs(color - stack.drawing).max() <= tolerance
    # the merged image, which viewers without layers show, is the drawing PNG's numbers
    top = 255 if bit_depth == 8 else 65535
    merged = np.rint(psd.numpy()[..., :3].astype(np.float64) * top)
    assert np.array_equal(merged, drawing_png(tmp_path, stack, bit_depth))
    assert psd.image_resources.get_data(Resource.ICC_PROFILE) == SRGB_PROFILE


def test_psd_tools_own_composite_matches_the_drawing(tmp_path):
    stack = synthetic()
    path = tmp_path / "drawing.psd"
    write_layers(path, stack)
    rendered = PSDImage.open(path).composite(ignore_preview=True)
    rgb = np.asarray(rendered.convert("RGB"), np.float64) / 255
    assert np.abs(rgb - stack.drawing).max() <= 2 / 255


def test_psd_hidden_photo_layer_holds_the_photo(tmp_path):
    stack = synthetic(masks=False)
    path = tmp_path / "drawing.psd"
    write_layers(path, stack, bit_depth=16)
    photo = next(layer for layer in PSDImage.open(path) if layer.name == "Photograph")
    assert np.abs(photo.numpy()[..., :3] - stack.photo).max() <= 0.5 / 65535 + 1e-7


# --- TIFF ------------------------------------------------------------------------------------


@pytest.mark.parametrize(("bit_depth", "tolerance"), [(8, 2 / 255), (16, 2 / 65535)])
def test_tiff_is_the_drawing_with_photoshop_layers_in_a_tag(tmp_path, bit_depth, tolerance):
    stack = synthetic()
    path = tmp_path / "drawing.tif"
    write_layers(path, stack, bit_depth=bit_depth)
    with tifffile.TiffFile(path) as tif:
        assert len(tif.pages) == 1  # readers that ignore the layers show the drawing
        page = tif.pages.first
        assert np.array_equal(page.asarray(), drawing_png(tmp_path, stack, bit_depth))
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
    assert np.abs(color - stack.drawing).max() <= tolerance
    photo = rgba(layers[2])[..., :3]
    assert np.abs(photo - stack.photo).max() <= 0.5 / top + 1e-7
    assert np.array_equal(rgba(layers[-1])[..., 0] == 1, stack.masks[1][1])


# --- folder of PNGs -----------------------------------------------------------------------------


@pytest.mark.parametrize("spelling", ["existing", "trailing-slash"])
def test_png_folder_holds_every_layer(tmp_path, spelling):
    stack = synthetic()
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
    assert np.abs(multiply - stack.outline**2).max() <= 0.5 / 255 + 1e-6  # C^gamma
    assert np.abs(tone * multiply - stack.drawing).max() <= 2 / 255
    outline = decode((folder / "outline.png").read_bytes())[..., :3]
    assert np.abs(outline - stack.outline).max() <= 0.5 / 255 + 1e-6  # C itself
    drawing = decode((folder / "drawing.png").read_bytes())[..., :3]
    assert np.abs(drawing - stack.drawing).max() <= 0.5 / 255 + 1e-6
    for name in files:
        png = (folder / name).read_bytes()
        assert profile_of(png) == expected_profile(png), name


# --- errors and atomicity ---------------------------------------------------------------------


@pytest.mark.parametrize("name", ["d.ora", "d.psd", "d.tif", "pngs/"])
def test_writing_reports_each_layer(tmp_path, name):
    stack = synthetic()
    steps = []
    write_layers(
        f"{tmp_path}/{name}", stack, progress=lambda done, total: steps.append((done, total))
    )
    total = steps[-1][1]
    assert total >= len(stack.layers()) + 1  # the layers and the merged drawing
    assert steps == [(k, total) for k in range(1, total + 1)]


def test_unknown_extension_is_refused(tmp_path):
    with pytest.raises(PencilError, match=r"drawing\.xcf: unknown extension '\.xcf'"):
        write_layers(tmp_path / "drawing.xcf", synthetic())
    with pytest.raises(PencilError, match="unknown extension '\\(none\\)'"):
        write_layers(tmp_path / "drawing", synthetic())
    assert list(tmp_path.iterdir()) == []


def test_missing_folder_is_refused(tmp_path):
    with pytest.raises(PencilError, match="does not exist"):
        write_layers(tmp_path / "nowhere" / "drawing.ora", synthetic())
    with pytest.raises(PencilError, match="does not exist"):
        write_layers(f"{tmp_path}/nowhere/deeper/", synthetic())


def test_a_file_cannot_be_a_png_folder(tmp_path):
    (tmp_path / "taken").write_bytes(b"x")
    with pytest.raises(PencilError, match="it is a file, not a folder"):
        write_layers(f"{tmp_path}/taken/", synthetic())


def test_bad_bit_depth_is_refused(tmp_path):
    with pytest.raises(PencilError, match="bit depth must be 8 or 16, not 12"):
        write_layers(tmp_path / "drawing.psd", synthetic(), bit_depth=12)


@pytest.mark.parametrize("name", ["drawing.ora", "drawing.tif", "drawing.psd"])
def test_failed_write_keeps_the_previous_file(tmp_path, monkeypatch, name):
    path = tmp_path / name
    path.write_bytes(b"previous export")
    calls = []

    def failing_quantize(image, bit_depth):
        calls.append(1)
        if len(calls) == 3:  # midway through the layers
            raise MemoryError("out of memory")
        return original(image, bit_depth)

    original = layers_module.quantize
    monkeypatch.setattr(layers_module, "quantize", failing_quantize)
    with pytest.raises(MemoryError):
        write_layers(path, synthetic())
    assert path.read_bytes() == b"previous export"
    assert sorted(p.name for p in tmp_path.iterdir()) == [name]


def test_unwritable_folder_is_a_pencil_error(tmp_path, monkeypatch):
    def refuse(*args, **kwargs):
        raise PermissionError(13, "Permission denied")

    monkeypatch.setattr("builtins.open", refuse)
    with pytest.raises(PencilError, match=r"cannot write .*drawing\.ora: permission denied"):
        write_layers(tmp_path / "drawing.ora", synthetic())


# --- the stack itself ----------------------------------------------------------------------------


def test_layer_stack_checks_shapes():
    stack = synthetic()
    with pytest.raises(ValueError, match=r"tone must be float32 \(90, 300, 3\)"):
        LayerStack.from_arrays(
            {**vars(stack), "tone": stack.tone[:10]}, photo=stack.photo, gamma=2.0
        )
    with pytest.raises(ValueError, match="mask 'x' must be an"):
        LayerStack.from_arrays(
            vars(stack), photo=stack.photo, gamma=2.0, masks=[("x", np.zeros((3, 3), bool))]
        )


def test_object_layers_are_named_after_the_visible_objects():
    from pencilstudio.core.objects import SceneObject

    mask = np.zeros((H, W), bool)
    mask[:5, :5] = True
    objects = [
        SceneObject("  ", (0, 0, 0), True, mask),
        SceneObject("hidden", (0, 0, 0), False, ~mask),
        SceneObject("x" * 150, (0, 0, 0), True, ~mask),
    ]
    plain = synthetic(masks=False)
    stack = LayerStack.from_arrays(
        vars(plain), photo=plain.photo, gamma=2.0, masks=object_masks(objects)
    )
    top = stack.layers()[:2]
    assert [layer.name for layer in top] == ["x" * 100, "Object 1"]  # nearest first
    assert np.array_equal(top[0].pixels, ~mask) and np.array_equal(top[1].pixels, mask)


def test_rho_none_means_ones():
    stack = synthetic()
    result = {**vars(stack), "rho": None}
    assert np.all(LayerStack.from_arrays(result, photo=stack.photo, gamma=2.0).rho == 1)


def test_bool_masks_encode_as_one_bit_png():
    mask = np.zeros((8, 8), bool)
    mask[2:5, 3:7] = True
    data = encode_png(mask)
    assert data[24:26] == b"\x01\x00"  # IHDR: bit depth 1, greyscale
    assert np.array_equal(decode(data)[..., 0] == 1, mask)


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
    drawing = stack.drawing
    if name.endswith(".tif"):
        assert np.array_equal(tifffile.imread(path), quantize(drawing, 8))
        return
    color, _ = ora_composite(path) if name.endswith(".ora") else psd_composite(PSDImage.open(path))
    assert color.shape == (h, w, 3)
    assert np.abs(color - drawing).max() <= 2 / 255
