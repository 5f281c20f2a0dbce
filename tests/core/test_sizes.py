"""Every photo size renders, and renders right: a sweep over the sizes people have
and over each side of every size the engine switches on.

The thresholds: the texture's one-pass limit (:data:`texture.ONE_PASS` pixels) and
its strips of :data:`texture.STRIP` rows, the picture pixels per texel at which the
paper's tooth starts and is full (1.5 and 3: long sides of 1536 and 3072), the
texture grid's long side (:data:`grid.REFERENCE`), below which the picture is its
own grid, and the size below which its tile shrinks no more (``REFERENCE *
MIN_SCALE``), the noise estimate's
8 px blocks, and OpenCV's reading of an array of one to four pixels in a column as
a number. Most sizes run the texture stage alone (the only stage that pairs arrays
of different shapes: the grid, the strips and the tooth's tile); the whole engine
runs at the small ones, with every option, and at a few large ones.
"""

import numpy as np
import pytest

from pencilstudio import engine
from pencilstudio.core import texture
from pencilstudio.core.grid import texture_grid, tile_scale
from pencilstudio.core.orientation import StrokeField
from pencilstudio.core.params import Params
from pencilstudio.core.pipeline import Pipeline, Sources
from pencilstudio.core.texture import pencil_canvas, textured_lightness
from pencilstudio.io.textures import load_texture

#: (height, width): tiny and degenerate photos
TINY = [(1, 1), (1, 4), (4, 1), (2, 3), (3, 2), (2, 1), (3, 1), (5, 1), (1, 100), (100, 1)]
#: each side of the thresholds, and the sizes of screens, cameras and panoramas
SIZES = [
    *TINY,
    (8, 100), (100, 8), (8, 8), (9, 15), (16, 7),  # the noise estimate's blocks
    (593, 400), (594, 400), (595, 400),  # the tile shrinks no more below 594
    (683, 1023), (683, 1024), (683, 1025), (1025, 1024),  # the grid's long side
    (1024, 1535), (1024, 1536), (1024, 1537), (1537, 1024),  # the tooth starts (1.5 px/texel)
    (1000, 3071), (1000, 3072), (1000, 3073), (3073, 1000),  # the tooth is full (3 px/texel)
    (255, 1700), (256, 1700), (257, 1700),  # the strips of 256 rows, the tooth at 1.66
    (511, 3100), (512, 3100), (513, 3100),  # ... and at full strength
    (767, 2734), (768, 2730), (769, 2727),  # ... on each side of the one-pass limit
    (1023, 2048), (1024, 2048), (1025, 2048),  # 2,097,152 px is the one-pass limit
    (1448, 1448), (1449, 1448),
    (661, 997), (997, 661), (7, 13),  # primes
    (1080, 1920), (1920, 1080), (1200, 1600), (1600, 1200), (2048, 1024), (300, 4000),
    (2160, 3840), (3840, 2160),  # 4K
    (3024, 4032), (4000, 6000),  # 4:3 and 3:2 cameras
    (600, 8000), (8000, 600), (50, 10000), (10000, 50),  # panoramas
]  # fmt: skip


@pytest.fixture(scope="module")
def hatching():
    return load_texture("hatching")


def ramp(shape):
    """A tone from 0.2 to 0.8 across the picture, plus a little down it: any part
    of the exponent paired with the wrong rows or columns shifts it."""
    h, w = shape
    x = np.linspace(0.2, 0.8, w, dtype=np.float32)[None, :]
    y = np.linspace(0.0, 0.05, h, dtype=np.float32)[:, None]
    return np.ascontiguousarray(x + y)


def fixed_field(shape):
    grid = texture_grid(shape)
    return StrokeField(np.full(grid, 45.0, np.float32), np.zeros(grid, np.float32), 45.0)


def block_means(image, size):
    """Means over blocks of ``size`` = (rows, columns) px."""
    bh, bw = size
    h, w = image.shape[0] // bh * bh, image.shape[1] // bw * bw
    return image[:h, :w].reshape(h // bh, bh, w // bw, bw).mean(axis=(1, 3), dtype=np.float64)


@pytest.mark.parametrize("shape", SIZES, ids=lambda s: f"{s[0]}x{s[1]}")
def test_the_texture_stage_keeps_the_tone_at_every_size(shape, hatching, monkeypatch):
    target = ramp(shape)
    field = fixed_field(shape)
    canvas = pencil_canvas(field, hatching, smoothness=0.2, scale=tile_scale(field.angle.shape))
    lightness = textured_lightness(target, canvas, field)
    assert lightness.shape == shape and lightness.dtype == np.float32
    assert np.isfinite(lightness).all() and 0.0 <= lightness.min() and lightness.max() <= 1.0
    # the strokes change the tone locally, not on the whole: at the texture's scale
    # (blocks of about 40 texels, or the picture's side) every region keeps its level
    n = max(1, round(40 * shape[1] / canvas.log_h.shape[1]))
    size = (min(n, shape[0]), min(n, shape[1]))
    shift = block_means(lightness, size) - block_means(target, size)
    # (a block of few pixels is within the texture's contrast)
    assert np.abs(shift).max() < (0.03 if size[0] * size[1] >= 400 else 0.15)
    # in one pass or in strips, the same numbers: each strip meets its own rows
    monkeypatch.setattr(texture, "ONE_PASS", 0 if target.size <= texture.ONE_PASS else 1 << 40)
    assert np.array_equal(textured_lightness(target, canvas, field), lightness)


def flat_drawing(shape, **settings):
    image = np.full((*shape, 3), 0.45, np.float32)
    params = Params(**settings)
    return engine.render(engine.sources_from(image, params.texture), params, ("drawing",))[
        "drawing"
    ]


#: the engine's options whose stages see the picture's own shape
OPTIONS = {
    "default": {},
    "crosshatch": {"texture": "crosshatch"},
    "grain": {"texture": "grain"},
    "tooth": {"texture": "tooth"},
    "none": {"texture": "none"},
    "round": {"neighborhood_shape": "round"},
    "denoise": {"denoise": 0.03},
    "perceptual": {"saturation": "perceptual"},
    "grey": {"saturation": "grey"},
    "fixed": {"texture_direction": "fixed", "texture_angle": 30.0},
    "auto_mask": {"auto_mask": True},
}


@pytest.fixture(scope="module")
def flat_reference():
    """A flat grey photo of 64 x 64, with and without texture."""
    return {name: float(flat_drawing((64, 64), **o).mean()) for name, o in OPTIONS.items()}


@pytest.mark.parametrize("option", OPTIONS)
@pytest.mark.parametrize("shape", TINY + [(8, 100), (100, 8), (7, 13)], ids=str)
def test_a_tiny_flat_photo_draws_as_a_larger_one(shape, option, flat_reference):
    drawing = flat_drawing(shape, **OPTIONS[option])
    assert drawing.shape == (*shape, 3) and np.isfinite(drawing).all()
    # the texture varies each pixel a little (a 1 x 1 photo drew black, 1 x 4 [0 255 0 4])
    assert np.abs(drawing - flat_reference[option]).max() < 0.06
    assert abs(drawing.mean() - flat_reference["none"]) < 0.03


def photo(shape, seed=0):
    """A photo-like picture: smooth colours, an edge, some grain."""
    h, w = shape
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[:h, :w].astype(np.float32)
    y /= max(h - 1, 1)
    x /= max(w - 1, 1)
    image = np.stack([0.3 + 0.5 * x, 0.6 - 0.3 * y, 0.4 + 0.2 * (x > 0.5)], axis=-1)
    image += rng.normal(0, 0.01, image.shape).astype(np.float32)
    return np.clip(image, 0, 1).astype(np.float32)


def objects(shape):
    """Two depth-ordered objects: a disc over a band (labels 1 and 2)."""
    h, w = shape
    y, x = np.mgrid[:h, :w]
    labels = np.zeros(shape, np.uint8)
    labels[(y > h / 4) & (y < 3 * h / 4)] = 1
    labels[(y - h / 2) ** 2 + (x - w / 2) ** 2 < (min(h, w) / 3) ** 2] = 2
    return labels


#: whole renders at sizes each side of the thresholds (the texture stage covers the rest)
WHOLE = [(1, 1), (4, 1), (2, 3), (8, 100), (100, 8), (257, 1700), (661, 997)]


@pytest.mark.parametrize("option", [*OPTIONS, "objects"])
@pytest.mark.parametrize("shape", WHOLE, ids=str)
def test_the_engine_renders_every_option_at_odd_sizes(shape, option):
    image = photo(shape)
    settings = OPTIONS.get(option, {})
    params = Params(**settings)
    labels = objects(shape) if option == "objects" else None
    sources = engine.sources_from(image, params.texture, labels=labels)
    layers = engine.render(sources, params)
    for name, layer in layers.items():
        if layer is not None:
            assert layer.shape[:2] == shape and np.isfinite(layer).all(), name
    drawing = layers["drawing"]
    assert 0.0 <= drawing.min() and drawing.max() <= 1.0
    plain = engine.render(sources, params.replace(texture="none"), ("drawing",))["drawing"]
    assert abs(float(drawing.mean()) - float(plain.mean())) < 0.02


#: whole renders at full size: where the texture's one pass met its strips, a panorama
LARGE = [(1080, 1920), (1920, 1080), (50, 10000)]


@pytest.mark.parametrize("shape", LARGE, ids=str)
def test_full_size_renders_of_screens_and_panoramas(shape):
    """Full HD failed (OpenCV: "inputs not broadcast-compatible")."""
    image = photo(shape)
    params = Params(texture="tooth")
    drawing = engine.render(engine.sources_from(image, "tooth"), params, ("drawing",))["drawing"]
    plain = engine.render(engine.sources_from(image, "none"), params, ("drawing",))["drawing"]
    assert drawing.shape == (*shape, 3)
    shift = block_means(drawing.mean(axis=2), (50, 50)) - block_means(plain.mean(axis=2), (50, 50))
    assert np.abs(shift).max() < 0.03


@pytest.mark.parametrize("box", [(0, 1, 0, 1), (3, 4, 0, 1), (0, 4, 9, 10), (5, 7, 9, 10)])
def test_a_region_update_of_one_to_four_pixels(box):
    """A brush dab at the photo's edge updates a box this small: the pointwise stages
    see arrays that OpenCV could take for numbers."""
    image = photo((12, 10))
    texture_tile = load_texture("hatching")
    paint = np.zeros((12, 10, 2), np.float32)
    before = Sources(image, texture_tile, None, paint)
    y0, y1, x0, x1 = box
    painted = paint.copy()
    painted[y0:y1, x0:x1] = (0.0, 1.0)
    after = Sources(image, texture_tile, None, painted)
    pipe = Pipeline()
    pipe.run(before, Params())
    patched = pipe.run(after, Params(), update_from=before, box=box)
    whole = Pipeline().run(after, Params())
    for name in patched:
        assert np.array_equal(patched[name], whole[name]), name


@pytest.mark.parametrize("shape", [(65, 1), (66, 1), (68, 1), (21, 3), (80, 4)], ids=str)
def test_strips_of_pointwise_stages_end_in_rows_of_any_size(shape, monkeypatch):
    """The pointwise stages run in strips of STRIP_PIXELS: the last one may be a
    1 x 1 to 4 x 1 array, which OpenCV could take for a number."""
    from pencilstudio.core import pipeline

    image = photo(shape, seed=3)
    sources = Sources(image, load_texture("hatching"))
    whole = Pipeline(cache_bytes=0).run(sources, Params(saturation="perceptual"))
    monkeypatch.setattr(pipeline, "STRIP_PIXELS", 16)  # 16 rows of 1 px: the last 1 row
    strips = Pipeline(cache_bytes=0).run(sources, Params(saturation="perceptual"))
    assert whole["rho"] is None and strips["rho"] is None
    for name in ("drawing", "tone", "outline", "outline_strength"):
        # the same bits: the OKLab tone's OpenCV functions run in whole vectors
        np.testing.assert_array_equal(strips[name], whole[name], err_msg=name)
