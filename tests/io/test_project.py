"""Project files: exact round trips, atomic saves, and crafted files refused."""

import io
import json
import struct
import subprocess
import sys
import warnings
import zipfile
from dataclasses import fields

import cv2
import numpy as np
import pytest
from PIL import Image
from skimage.data import coffee

from pencilstudio import engine
from pencilstudio.core.grid import image_box
from pencilstudio.core.objects import SceneObject, labels_from_masks
from pencilstudio.core.params import Params
from pencilstudio.core.pipeline import LAYERS, Pipeline, Sources
from pencilstudio.core.texture import TEXTURES
from pencilstudio.errors import PencilError
from pencilstudio.io import images
from pencilstudio.io import project as project_module
from pencilstudio.io.images import load_image
from pencilstudio.io.layers import write_layers
from pencilstudio.io.project import (
    FORMAT_VERSION,
    Project,
    load_project,
    save_project,
)
from pencilstudio.io.textures import load_texture

H, W = 64, 96


def jpeg_bytes(orientation: int = 1) -> bytes:
    """A small coffee photo as a JPEG, optionally with an EXIF orientation."""
    small = cv2.resize(coffee(), (W, H), interpolation=cv2.INTER_AREA)
    exif = Image.Exif()
    if orientation != 1:
        exif[0x0112] = orientation
    buf = io.BytesIO()
    Image.fromarray(small).save(buf, "JPEG", quality=90, exif=exif.tobytes())
    return buf.getvalue()


def objects(shape=(H, W)) -> tuple[SceneObject, ...]:
    h, w = shape
    cup = np.zeros(shape, bool)
    cup[h // 4 : 3 * h // 4, w // 4 : 3 * w // 4] = True
    saucer = np.zeros(shape, bool)
    saucer[h // 2 :, :] = True
    spoon = np.zeros(shape, bool)
    spoon[:5, :5] = True
    return (
        SceneObject("saucer", (200, 40, 40), True, saucer),
        SceneObject("tasse à café ☕", (40, 200, 40), True, cup),
        SceneObject("spoon", (0, 0, 255), False, spoon),
    )


def paint(shape=(H, W), seed=0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    value = rng.random(shape, dtype=np.float32)
    alpha = rng.random(shape, dtype=np.float32)
    alpha[shape[0] // 2 :] = 0  # the lower half unpainted
    return np.stack([value, alpha], axis=-1)


PARAMS = Params(
    kappa=0.1,
    gamma=1.7,
    neighborhood=7,
    neighborhood_shape="round",
    texture="grain",
    smoothness=0.3,
    denoise=0.04,
)


@pytest.fixture
def project() -> Project:
    return Project(jpeg_bytes(), "IMG 0042.JPG", PARAMS, paint(), objects())


@pytest.fixture
def saved(tmp_path, project):
    path = tmp_path / "coffee.pencil"
    save_project(path, project)
    return path


# --- round trips --------------------------------------------------------------------------


def test_round_trip_keeps_everything_exactly(saved, project):
    back = load_project(saved)
    assert back.photo == project.photo
    assert back.photo_name == "IMG 0042.JPG"
    assert back.params == project.params
    assert back.rho_paint.dtype == np.float32
    assert np.array_equal(back.rho_paint, project.rho_paint)
    assert back.version == FORMAT_VERSION
    assert [(o.name, o.colour, o.visible) for o in back.objects] == [
        ("saucer", (200, 40, 40), True),
        ("tasse à café ☕", (40, 200, 40), True),
        ("spoon", (0, 0, 255), False),
    ]
    for got, want in zip(back.objects, project.objects, strict=True):
        assert got.mask.dtype == bool and np.array_equal(got.mask, want.mask)


def test_a_project_of_tiles_saves_the_same_bytes_as_of_arrays(tmp_path):
    """The editor saves its layers' tiles: the paint is written a band of rows at a
    time, never put together whole (here bands that cross rows of tiles, of a photo
    taller than one band), the masks one at a time: the same file."""
    import dataclasses

    from pencilstudio.core.tiles import Tiles

    shape = (1100, 24)  # (bands of 512 rows; tiles of 96)
    photo = io.BytesIO()
    Image.fromarray(np.full((*shape, 3), 128, np.uint8)).save(photo, "JPEG")
    project = Project(photo.getvalue(), "tall.jpg", PARAMS, paint(shape), objects(shape))
    tiled = dataclasses.replace(
        project,
        rho_paint=Tiles.from_array(project.rho_paint, 96),
        objects=tuple(
            dataclasses.replace(o, mask=Tiles.from_array(o.mask, 96)) for o in project.objects
        ),
    )
    save_project(tmp_path / "arrays.pencil", project)
    save_project(tmp_path / "tiles.pencil", tiled)
    assert (tmp_path / "tiles.pencil").read_bytes() == (tmp_path / "arrays.pencil").read_bytes()


def test_manifest_is_versioned_and_lists_every_parameter(saved):
    with zipfile.ZipFile(saved) as z:
        manifest = json.loads(z.read("manifest.json"))
        names = z.namelist()
        thumb = cv2.imdecode(np.frombuffer(z.read("thumbnail.png"), np.uint8), 1)
    assert manifest["format"] == "pencilstudio-project" and manifest["version"] == 1
    assert set(manifest["params"]) == {f.name for f in fields(Params)}
    assert manifest["params"]["gamma"] == 1.7 and manifest["params"]["texture"] == "grain"
    assert manifest["photo"]["name"] == "IMG 0042.JPG" and manifest["photo"]["entry"] == "photo.jpg"
    assert [o["mask"] for o in manifest["objects"]] == [
        "masks/001.png",
        "masks/002.png",
        "masks/003.png",
    ]
    assert names[0] == "manifest.json"
    assert {"photo.jpg", "rho_paint.npy", "thumbnail.png"} <= set(names)
    assert thumb.shape[:2] == (H, W)  # small photos are not enlarged


def test_project_without_paint_or_objects(tmp_path):
    path = tmp_path / "plain.pencil"
    save_project(path, Project(jpeg_bytes(), "plain.jpg"))
    back = load_project(path)
    assert back.rho_paint is None and back.objects == () and back.params == Params()


def test_thumbnail_comes_from_the_drawing_when_given(tmp_path, project):
    path = tmp_path / "drawn.pencil"
    drawing = np.zeros((H * 4, W * 4, 3), np.float32)
    drawing[..., 2] = 1.0  # blue
    save_project(path, project, drawing=drawing)
    with zipfile.ZipFile(path) as z:
        thumb = cv2.imdecode(np.frombuffer(z.read("thumbnail.png"), np.uint8), 1)
    assert thumb.shape == (171, 256, 3)
    assert np.all(thumb[..., 0] == 255) and np.all(thumb[..., 1:] == 0)  # BGR


def test_saving_one_photo_again_decodes_it_once(tmp_path, monkeypatch):
    """An autosave every few seconds shows the same photo's thumbnail: it is decoded
    at the first save only (a 4 MP PNG costs 24-36 MB and a tenth of a second)."""
    photo = io.BytesIO()  # (a photo no other test saved: not yet decoded)
    Image.fromarray(np.random.default_rng(7).integers(0, 256, (H, W, 3), np.uint8)).save(
        photo, "JPEG"
    )
    project = Project(photo.getvalue(), "new.jpg", PARAMS, paint(), objects())
    opened = []
    real_open = project_module.Image.open
    monkeypatch.setattr(project_module.Image, "open", lambda f: opened.append(1) or real_open(f))
    for i in range(3):
        save_project(tmp_path / f"auto{i}.pencil", project)
    thumbs = []
    for i in range(3):
        with zipfile.ZipFile(tmp_path / f"auto{i}.pencil") as z:
            thumbs.append(z.read("thumbnail.png"))
    # (the photo's header is read for its size at each save; its pixels once)
    assert len(opened) == 3 + 1
    assert thumbs[0] == thumbs[1] == thumbs[2]


def document_render(photo_path, params, masks, visible, rho_paint):
    """What the editor renders for an open document: the photo as load_image reads it."""
    image = load_image(photo_path)
    labels = labels_from_masks(masks, visible)
    sources = Sources(image, load_texture(params.texture), labels, rho_paint)
    return Pipeline().run(sources, params)


@pytest.mark.parametrize("orientation", [1, 6])
def test_reopened_project_renders_the_same_drawing_bit_for_bit(tmp_path, orientation):
    photo_path = tmp_path / "coffee.jpg"
    photo_path.write_bytes(jpeg_bytes(orientation))
    shape = load_image(photo_path).shape[:2]
    assert shape == ((H, W) if orientation == 1 else (W, H))
    things = objects(shape)
    original = Project(photo_path.read_bytes(), photo_path.name, PARAMS, paint(shape), things)
    expected = document_render(
        photo_path, PARAMS, [o.mask for o in things], [o.visible for o in things], paint(shape)
    )

    path = tmp_path / "coffee.pencil"
    save_project(path, original)
    project = load_project(path)
    sources = engine.project_sources(project)
    reopened = engine.render(sources, project.params)
    for name in LAYERS:
        assert np.array_equal(reopened[name], expected[name]), name
    # the photo as decoded, as the editor opens the original (not 4 bytes a sample)
    assert sources.image.dtype == np.uint8
    assert np.array_equal(sources.image, images.load_photo(photo_path))
    whole = image_box(sources.image, (0, shape[0], 0, shape[1]))
    assert np.array_equal(whole, load_image(photo_path))
    # the visible objects, as the editor exports them ("spoon" is hidden)
    masks = render_project(project).masks
    assert [name for name, _ in masks] == ["saucer", "tasse à café ☕"]
    np.testing.assert_array_equal(masks[1][1], things[1].mask)


def render_project(project):
    return engine.layer_stack(
        engine.project_sources(project), project.params, objects=project.objects
    )


def test_rendered_project_exports_layers(tmp_path, saved):
    stack = render_project(load_project(saved))
    write_layers(tmp_path / "coffee.ora", stack)
    with zipfile.ZipFile(tmp_path / "coffee.ora") as z:
        assert "data/mask-02-tasse_caf.png" in z.namelist()


def test_render_refuses_a_photo_that_does_not_match_its_masks(project):
    other = Project(jpeg_bytes(), "x.jpg", objects=objects((W, H)))
    with pytest.raises(PencilError, match=r"x\.jpg is 96 x 64 but the project's masks are 64 x 96"):
        engine.project_sources(other)


def test_an_empty_paint_layer_is_not_saved():
    empty = np.zeros((H, W, 2), np.float32)
    assert engine.project_from(jpeg_bytes(), "a.jpg", PARAMS, empty, ()).rho_paint is None
    painted = empty.copy()
    painted[3, 4] = (0.0, 0.25)
    kept = engine.project_from(jpeg_bytes(), "a.jpg", PARAMS, painted, objects())
    assert kept.rho_paint is painted and len(kept.objects) == 3


# --- saving ---------------------------------------------------------------------------------


def test_failed_save_keeps_the_previous_file(tmp_path, saved, monkeypatch, project):
    before = saved.read_bytes()
    calls = []

    def failing(image, bit_depth=8):
        calls.append(1)
        if len(calls) == 2:  # the second mask, midway through the archive
            raise OSError(28, "No space left on device")
        return original(image, bit_depth)

    original = project_module.encode_png
    monkeypatch.setattr(project_module, "encode_png", failing)
    changed = Project(project.photo, "other.jpg", PARAMS.replace(gamma=3.0), None, project.objects)
    with pytest.raises(PencilError, match="coffee.pencil: No space left on device"):
        save_project(saved, changed)
    assert saved.read_bytes() == before
    assert sorted(p.name for p in saved.parent.iterdir()) == ["coffee.pencil"]
    assert load_project(saved).params == PARAMS


KILLED_MIDWAY = """
import sys, time
from pencilstudio.io import project as m
real = m.encode_png
def slow(image, bit_depth=8):
    print("writing", flush=True)
    time.sleep(60)  # killed here, with the archive half written
    return real(image, bit_depth)
m.encode_png = slow
p = m.load_project(sys.argv[1])
m.save_project(sys.argv[1], m.Project(p.photo, "new.jpg", p.params, None, p.objects))
"""


def test_killed_save_keeps_the_previous_file(saved):
    before = saved.read_bytes()
    child = subprocess.Popen(
        [sys.executable, "-c", KILLED_MIDWAY, str(saved)], stdout=subprocess.PIPE, text=True
    )
    try:
        assert child.stdout.readline() == "writing\n"
        temps = [p for p in saved.parent.iterdir() if p.name.startswith(".coffee.pencil.")]
        assert len(temps) == 1  # the save is under way, beside the file
    finally:
        child.kill()
        child.wait()
        child.stdout.close()
    assert saved.read_bytes() == before
    assert load_project(saved).photo_name == "IMG 0042.JPG"


@pytest.mark.parametrize(
    ("name", "message"),
    [("coffee.zip", "the name must end in .pencil"), ("nowhere/coffee.pencil", "does not exist")],
)
def test_save_refuses_bad_paths(tmp_path, project, name, message):
    with pytest.raises(PencilError, match=message):
        save_project(tmp_path / name, project)


def test_save_refuses_a_photo_that_is_not_an_image(tmp_path):
    with pytest.raises(PencilError, match="notes.txt is not an image file"):
        save_project(tmp_path / "x.pencil", Project(b"hello", "notes.txt"))


def test_save_refuses_masks_of_another_size(tmp_path):
    bad = Project(jpeg_bytes(), "coffee.jpg", objects=objects((10, 10)))
    with pytest.raises(PencilError, match="masks are 10 x 10 pixels but the photograph"):
        save_project(tmp_path / "x.pencil", bad)


def test_project_checks_its_fields():
    with pytest.raises(PencilError, match="masks and the rho paint differ in size"):
        Project(b"x", "a.jpg", rho_paint=paint((4, 4)), objects=objects((5, 5)))
    with pytest.raises(PencilError, match="rho paint layer must be a float32"):
        Project(b"x", "a.jpg", rho_paint=paint().astype(np.float64))
    assert Project(b"x", "C:\\photos\\a.jpg").photo_name == "a.jpg"


# --- opening crafted files --------------------------------------------------------------------


def rebuild(src, dst, *, edit=None, drop=(), add=None, rename=None):
    """Copy a project archive, changing its manifest or entries."""
    with zipfile.ZipFile(src) as z:
        items = [(info.filename, z.read(info)) for info in z.infolist()]
    with zipfile.ZipFile(dst, "w") as out:
        for name, data in items:
            if name in drop:
                continue
            if name == "manifest.json" and edit is not None:
                manifest = json.loads(data)
                edit(manifest)
                data = json.dumps(manifest).encode()
            out.writestr((rename or {}).get(name, name), data)
        for name, data in (add or {}).items():
            out.writestr(name, data, compress_type=zipfile.ZIP_DEFLATED, compresslevel=9)
    return dst


def swapped(saved, tmp_path, name, data):
    """A copy of the project with one entry's bytes replaced (deflated)."""
    return rebuild(saved, tmp_path / "x.pencil", drop={name}, add={name: data})


def refused(path, message):
    with pytest.raises(PencilError, match=message) as info:
        load_project(path)
    assert str(info.value).startswith(f"cannot open {path}: ")
    assert "\n" not in str(info.value)


def test_not_a_zip(tmp_path):
    path = tmp_path / "x.pencil"
    path.write_bytes(b"PencilStudio? no, just text")
    refused(path, "damaged or not a project")


def test_truncated_zip(tmp_path, saved):
    path = tmp_path / "cut.pencil"
    path.write_bytes(saved.read_bytes()[: saved.stat().st_size // 2])
    refused(path, "damaged or not a project")


def test_missing_file_and_folder(tmp_path):
    refused(tmp_path / "gone.pencil", "no such file")
    refused(tmp_path, "it is a folder")


def test_missing_manifest(tmp_path, saved):
    refused(
        rebuild(saved, tmp_path / "x.pencil", drop={"manifest.json"}), "manifest.json is missing"
    )


def test_missing_mask_entry(tmp_path, saved):
    path = rebuild(saved, tmp_path / "x.pencil", drop={"masks/002.png"})
    refused(path, r"mask of object 'tasse à café ☕' \('masks/002.png'\) is missing")


def test_missing_photo_entry(tmp_path, saved):
    refused(rebuild(saved, tmp_path / "x.pencil", drop={"photo.jpg"}), "photograph .* is missing")


def test_newer_format_version(tmp_path, saved):
    path = rebuild(saved, tmp_path / "x.pencil", edit=lambda m: m.update(version=2))
    refused(path, r"newer PencilStudio \(format version 2; this one reads up to 1\)")


def test_the_texture_generation_is_recorded(saved):
    with zipfile.ZipFile(saved) as z:
        assert json.loads(z.read("manifest.json"))["textures"] == TEXTURES
    assert load_project(saved).textures == TEXTURES


def test_a_project_from_before_the_new_textures_opens_with_them(tmp_path, saved):
    """No texture generation and none of the texture settings: the old textures'
    project, which opens with the defaults of the new ones."""

    def old(manifest):
        del manifest["textures"]
        for name in ("texture_strength", "texture_direction", "texture_angle"):
            del manifest["params"][name]

    project = load_project(rebuild(saved, tmp_path / "old.pencil", edit=old))
    assert project.textures == 1 < TEXTURES
    assert project.params.texture == "grain"
    defaults = Params()
    assert project.params.texture_strength == defaults.texture_strength
    assert project.params.texture_direction == defaults.texture_direction


def test_a_bad_texture_generation_is_refused(tmp_path, saved):
    path = rebuild(saved, tmp_path / "x.pencil", edit=lambda m: m.update(textures="two"))
    refused(path, "texture generation must be a positive whole number")


def test_foreign_manifest(tmp_path, saved):
    path = rebuild(saved, tmp_path / "x.pencil", edit=lambda m: m.update(format="krita"))
    refused(path, "not a PencilStudio project")


def test_invalid_json(tmp_path, saved):
    path = swapped(saved, tmp_path, "manifest.json", b"{")
    refused(path, "manifest.json is not valid JSON")


@pytest.mark.parametrize(
    "name",
    [
        "../evil.png",
        "/etc/evil.png",
        "masks/../../evil.png",
        "C:/evil.png",
        "masks\\evil.png",
        "a//b",
    ],
)
def test_entry_names_outside_the_folder(tmp_path, saved, name):
    path = rebuild(saved, tmp_path / "x.pencil", add={name: b"x"})
    refused(path, "would land outside the project's folder")


def test_entry_named_twice(tmp_path, saved):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # zipfile warns of the duplicate
        path = rebuild(saved, tmp_path / "x.pencil", add={"masks/001.png": b"x"})
    refused(path, "entry 'masks/001.png' appears twice")


def test_zip_bomb_is_refused_by_its_declared_size(tmp_path, saved):
    bomb = b"\0" * (20 << 20)  # 20 MB of zeros deflate to about 20 kB
    path = swapped(saved, tmp_path, "masks/001.png", bomb)
    assert path.stat().st_size < saved.stat().st_size + (1 << 20)
    refused(path, r"masks/001\.png claims 20,971,520 bytes, out of proportion to a 96 x 64")


def patch_sizes(path, entry, size):
    """Rewrite an entry's uncompressed size in both its local and central headers."""
    data = bytearray(path.read_bytes())
    with zipfile.ZipFile(path) as z:
        info = z.getinfo(entry)
    struct.pack_into("<I", data, info.header_offset + 22, size)
    at = data.find(b"PK\x01\x02" + b"\0" * 0, 0)
    while at != -1:
        name_len = struct.unpack_from("<H", data, at + 28)[0]
        if data[at + 46 : at + 46 + name_len] == entry.encode():
            struct.pack_into("<I", data, at + 24, size)
        at = data.find(b"PK\x01\x02", at + 4)
    path.write_bytes(bytes(data))


def test_lying_header_cannot_inflate_past_its_claim(tmp_path, saved):
    bomb = b"\0" * (20 << 20)
    path = swapped(saved, tmp_path, "masks/001.png", bomb)
    patch_sizes(path, "masks/001.png", 1000)  # within budget; the data is far larger
    refused(path, "damaged or not a project")


def test_photo_declaring_too_many_pixels(tmp_path, saved):
    def huge(m):
        m["photo"].update(width=100_000, height=100_000)

    refused(rebuild(saved, tmp_path / "x.pencil", edit=huge), "over 100,000,000")


def test_photo_declaring_fewer_pixels_than_it_has(tmp_path, saved):
    def small(m):
        m["photo"].update(width=8, height=6)
        m["shape"] = [6, 8]

    # the masks and paint are then out of proportion ...
    path = rebuild(saved, tmp_path / "x.pencil", edit=small)
    refused(path, "rho_paint.npy claims 49,280 bytes, out of proportion to a 8 x 6 photograph")
    # ... and without them the photo's own header gives the lie away
    plain = tmp_path / "plain.pencil"
    save_project(plain, Project(jpeg_bytes(), "plain.jpg"))
    path = rebuild(plain, tmp_path / "y.pencil", edit=small)
    refused(path, "the photograph is 96 x 64, not the 8 x 6 declared")


def test_damaged_photo_bytes(tmp_path, saved):
    with zipfile.ZipFile(saved) as z:
        photo = bytearray(z.read("photo.jpg"))
    photo[-100] ^= 0xFF
    path = swapped(saved, tmp_path, "photo.jpg", bytes(photo))
    refused(path, "checksum does not match")


@pytest.mark.parametrize(
    ("params", "message"),
    [
        ({"kappa": 0.1, "colour_boost": 2}, "unknown parameter 'colour_boost'"),
        ({"kappa": "0.1"}, "kappa must be a finite number, not '0.1'"),
        ({"neighborhood": 5.0}, "neighborhood must be an odd whole number from 1 to 99, not 5.0"),
        ({"auto_mask": 1}, "auto_mask must be true or false, not 1"),
        ({"kappa": 5.0}, "kappa must lie strictly between 0 and"),
    ],
)
def test_bad_parameters(tmp_path, saved, params, message):
    path = rebuild(saved, tmp_path / "x.pencil", edit=lambda m: m.update(params=params))
    refused(path, message)


def test_missing_parameters_take_their_defaults(tmp_path, saved):
    path = rebuild(saved, tmp_path / "x.pencil", edit=lambda m: m.update(params={"gamma": 3}))
    assert load_project(path).params == Params(gamma=3.0)


def test_nan_in_manifest(tmp_path, saved):
    def nan(m):
        m["params"]["gamma"] = float("nan")

    refused(rebuild(saved, tmp_path / "x.pencil", edit=nan), "NaN is not a number")


def test_paint_of_the_wrong_type(tmp_path, saved):
    buf = io.BytesIO()
    np.save(buf, paint().astype(np.float16))
    path = swapped(saved, tmp_path, "rho_paint.npy", buf.getvalue())
    refused(path, "rho_paint.npy must hold float32 values")


def test_paint_that_is_a_pickle(tmp_path, saved):
    buf = io.BytesIO()
    np.save(buf, np.array([{"x": 1}], dtype=object), allow_pickle=True)
    path = swapped(saved, tmp_path, "rho_paint.npy", buf.getvalue())
    refused(path, "rho_paint.npy is not a readable array")


def test_mask_of_the_wrong_size(tmp_path, saved):
    ok, small = cv2.imencode(".png", np.zeros((10, 10), np.uint8))
    path = swapped(saved, tmp_path, "masks/003.png", small.tobytes())
    refused(path, r"masks/003\.png is 10 x 10 pixels, not 96 x 64")


def test_bad_object_colour(tmp_path, saved):
    def bad(m):
        m["objects"][0]["colour"] = [1, 2]

    refused(rebuild(saved, tmp_path / "x.pencil", edit=bad), "colour must be three whole numbers")
