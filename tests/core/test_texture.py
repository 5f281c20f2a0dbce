import hashlib
from concurrent.futures import ThreadPoolExecutor

import cv2
import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from skimage import data

from pencilstudio.core import texture, threads
from pencilstudio.core.grid import resample, texture_grid, tile_scale
from pencilstudio.core.orientation import StrokeField, stroke_field
from pencilstudio.core.texture import (
    TEXTURE_KINDS,
    GridTexture,
    pencil_canvas,
    solve_exponent,
    textured_lightness,
    tile_angle,
)
from pencilstudio.core.tone import map_lightness

LAMBDA = 0.2
#: local std of a flat tone T_L* = 0.45 / 0.60 / 0.75 under scanned graphite (9 x 9 px)
GRAPHITE = {0.45: 0.046, 0.60: 0.038, 0.75: 0.026}
SMALL = (408, 612)  # 0.25 MP


def tiled(tile, shape):
    yy, xx = np.mgrid[: shape[0], : shape[1]]
    return tile[yy % tile.shape[0], xx % tile.shape[1]]


def lu_system(log_h, smoothness=LAMBDA):
    """Lu et al.'s normal equations, assembled from diagonals:
    (diag((ln H)^2) + lambda L) beta = ln H ln J, L the Neumann 5-point Laplacian."""
    rows, cols = log_h.shape
    a = log_h.astype(np.float64).ravel()
    right = np.ones(rows * cols)
    right[cols - 1 :: cols] = 0.0  # no neighbour beyond the last column
    down = np.ones((rows - 1) * cols)
    degree = np.full((rows, cols), 4.0)
    degree[0] -= 1
    degree[-1] -= 1
    degree[:, 0] -= 1
    degree[:, -1] -= 1
    laplacian = sp.diags(
        [degree.ravel(), -right[:-1], -right[:-1], -down, -down], [0, 1, -1, cols, -cols]
    )
    return (sp.diags(a * a) + smoothness * laplacian).tocsc(), a


def exact_beta(target, log_h, smoothness=LAMBDA):
    matrix, a = lu_system(log_h, smoothness)
    b = np.log(np.clip(target.astype(np.float64), texture.TARGET_FLOOR, 1.0)).ravel()
    return spla.spsolve(matrix, a * b).reshape(target.shape)


def on_grid(lightness):
    """A whole picture's lightness area-averaged onto its texture grid."""
    return resample(lightness, texture_grid(lightness.shape))


def fixed_field(shape, angle):
    return StrokeField(np.full(shape, angle, np.float32), np.zeros(shape, np.float32), angle)


def tiled_canvas(tile, shape, smoothness=LAMBDA):
    """The tile laid unrotated (a fixed field at the tile's own angle)."""
    field = fixed_field(shape, tile_angle(np.log(tile)))
    return pencil_canvas(field, tile, smoothness=smoothness)


def smooth_target(shape, seed=0):
    """A photo-like tone: smooth regions with a few hard edges, spanning [0, 1]."""
    rng = np.random.default_rng(seed)
    yy, xx = np.mgrid[: shape[0], : shape[1]] / max(shape)
    tone = 0.5 + 0.3 * np.sin(6 * xx + 2 * rng.random()) * np.cos(5 * yy)
    tone += 0.25 * (xx > 0.5) - 0.2 * ((yy - 0.4) ** 2 + (xx - 0.3) ** 2 < 0.02)
    return np.clip(tone, 0.0, 1.0).astype(np.float32)


def astronaut_lightness():
    rgb = data.astronaut().astype(np.float32) / 255
    return (rgb.max(axis=2) + rgb.min(axis=2)) / 2  # HSL L, 512 x 512


def block_means(image, n=16):
    h, w = (image.shape[0] // n) * n, (image.shape[1] // n) * n
    return image[:h, :w].reshape(h // n, n, w // n, n).mean(axis=(1, 3), dtype=np.float64)


def local_std(image, n=9):
    x = image.astype(np.float64)
    mean, square = cv2.blur(x, (n, n)), cv2.blur(x * x, (n, n))
    return float(np.sqrt(np.maximum(square - mean * mean, 0.0)).mean())


def drawn(lightness, tile, target=None, **settings):
    """T_L of a photo lightness (and its mapped tone ``target``, default the same)."""
    target = lightness if target is None else target
    direction = settings.pop("texture_direction", "follow")
    angle = settings.pop("texture_angle", 45.0)
    field = stroke_field(on_grid(lightness), texture_direction=direction, texture_angle=angle)
    scale = tile_scale(field.angle.shape)  # as the engine lays it
    canvas = pencil_canvas(field, tile, smoothness=LAMBDA, scale=scale)
    return textured_lightness(target, canvas, field, **settings)


def flat(tone, shape, tile, **settings):
    return drawn(np.full(shape, tone, np.float32), tile, **settings)


@pytest.fixture(scope="module")
def bundled(generate_texture):
    return {kind: generate_texture(kind) for kind in TEXTURE_KINDS}


# ------------------------------------------------------------------ the grid


@pytest.mark.parametrize(
    ("shape", "grid"),
    [
        ((2829, 4243), (683, 1024)),  # 12 MP
        ((4000, 3000), (1024, 768)),
        ((408, 612), (408, 612)),  # 0.25 MP: its own grid, the tile shrunk to match
        ((300, 450), (300, 450)),
        ((1, 30), (2, 30)),  # (a solve needs neighbours)
        ((1, 1), (2, 2)),
    ],
)
def test_the_texture_grid_is_a_fixed_size_or_the_picture(shape, grid):
    assert texture_grid(shape) == grid


def test_a_small_pictures_tile_is_shrunk_to_the_same_fraction_of_it(bundled):
    """A 0.25 MP picture is its own grid: the tile is laid at 0.6 of its size, so
    that its strokes span what they span on the 1024 px grid of a large picture."""
    field = fixed_field((408, 612), 45.0)
    scale = tile_scale((408, 612))
    assert scale == pytest.approx(612 / 1024)
    canvas = pencil_canvas(field, bundled["hatching"], smoothness=LAMBDA, scale=scale)
    large = pencil_canvas(fixed_field((683, 1024), 45.0), bundled["hatching"], smoothness=LAMBDA)

    # strokes as many across the picture: the dominant wavelength scales with it
    def period(log_h):
        row = log_h[log_h.shape[0] // 2] - log_h.mean()
        spectrum = np.abs(np.fft.rfft(row))
        return log_h.shape[1] / (1 + np.argmax(spectrum[1:]))

    assert period(canvas.log_h) == pytest.approx(scale * period(large.log_h), rel=0.1)
    assert canvas.smoothness < LAMBDA  # lambda follows the tile's scale


def nine_copies_shrunk(tile, scale):
    """The tile shrunk for a small picture as the middle copy of it tiled 3 x 3 and
    area-averaged by OpenCV (what texture._shrunk's bits are)."""
    h, w = tile.shape
    sh, sw = max(2, round(h * scale)), max(2, round(w * scale))
    copies = cv2.resize(np.tile(tile, (3, 3)), (3 * sw, 3 * sh), interpolation=cv2.INTER_AREA)
    return copies[sh : 2 * sh, sw : 2 * sw]


def test_a_tile_is_shrunk_from_one_period_with_the_bits_of_nine(bundled):
    """A small picture's tile has the bits of its 3 x 3 copies area-averaged, for
    every bundled tile at scales over the range and random tiles of any size, but
    is made without them: numpy's traced peak stays under three tiles' bytes (the
    nine copies alone are nine)."""
    import tracemalloc

    rng = np.random.default_rng(23)
    cases = [(tile, s) for tile in bundled.values() for s in np.linspace(0.58, 0.99, 9)]
    cases += [
        (rng.uniform(0.05, 1.0, tuple(rng.integers(2, 300, 2))).astype(np.float32), s)
        for s in rng.uniform(0.58, 1.0, 60)
    ]
    for tile, s in cases:
        shrunk = texture._shrunk(tile, float(s))
        assert shrunk.dtype == np.float32
        assert shrunk.tobytes() == nine_copies_shrunk(tile, s).tobytes(), (tile.shape, s)
    tile = bundled["hatching"]
    tracemalloc.start()
    try:
        texture._shrunk(tile, 0.58)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak < 3 * tile.nbytes


class DictStore:
    """A TileStore in memory, counting what is asked of it."""

    def __init__(self):
        self.data, self.gets, self.puts = {}, 0, 0

    def get(self, key):
        self.gets += 1
        return self.data.get(key)

    def put(self, key, data):
        self.puts += 1
        self.data[key] = data


def same_tile(a, b):
    assert np.array_equal(a.log_tile, b.log_tile)
    assert a.log_tile.dtype == b.log_tile.dtype == np.float32
    assert (a.angle, a.smoothness) == (b.angle, b.smoothness)
    assert (a.corrector is None) == (b.corrector is None)
    if a.corrector is not None:
        assert np.array_equal(a.corrector.gamma, b.corrector.gamma)
        assert (a.corrector.radius, a.corrector.coupling) == (
            b.corrector.radius,
            b.corrector.coupling,
        )


@pytest.mark.parametrize(
    ("kind", "scale"), [("crosshatch", 1.0), ("crosshatch", 0.75), ("hatching", 600 / 1024)]
)
def test_a_stored_tile_is_the_tile_prepared_again(monkeypatch, bundled, kind, scale):
    """A fresh process takes a tile's preparation from the store: the same numbers,
    so the same canvas, as preparing it (its arrays aligned as numpy aligns them:
    the hatching's mean over a misaligned ln h was another float)."""
    store = DictStore()
    monkeypatch.setattr(texture, "_STORE", store)
    monkeypatch.setattr(texture, "_TILES", texture.OrderedDict())
    tile = bundled[kind]
    prepared = texture._tile(tile, LAMBDA, scale)
    assert (store.gets, store.puts) == (1, 1)
    texture._TILES.clear()  # a new process
    stored = texture._tile(tile, LAMBDA, scale)
    assert (store.gets, store.puts) == (2, 1)
    same_tile(stored, prepared)
    same_tile(stored, texture._prepared(tile, LAMBDA, scale))
    field = stroke_field(
        on_grid(astronaut_lightness()), texture_direction="follow", texture_angle=45.0
    )
    canvas = pencil_canvas(field, tile, smoothness=LAMBDA, scale=scale)
    monkeypatch.setattr(texture, "_STORE", None)
    texture._TILES.clear()
    fresh = pencil_canvas(field, tile, smoothness=LAMBDA, scale=scale)
    for got, want in zip(canvas, fresh, strict=True):
        assert np.array_equal(got, want)


def test_a_white_tile_is_stored_as_blank_paper(monkeypatch):
    white = np.ones((16, 16), np.float32)
    store = DictStore()
    monkeypatch.setattr(texture, "_STORE", store)
    monkeypatch.setattr(texture, "_TILES", texture.OrderedDict())
    assert texture._tile(white, LAMBDA).corrector is None
    texture._TILES.clear()
    same_tile(texture._tile(white, LAMBDA), texture._prepared(white, LAMBDA, 1.0))
    assert store.puts == 1


@pytest.mark.parametrize(
    "damage",
    [
        lambda b: b[:-1],
        lambda b: b[:10],
        lambda b: b"",
        lambda b: b"PSTILE2" + b[7:],
        lambda b: b + b"\0\0\0\0",
    ],
    ids=["short", "header-only", "empty", "other-format", "long"],
)
def test_stored_bytes_that_are_not_a_tile_are_prepared_again(monkeypatch, bundled, damage):
    store = DictStore()
    monkeypatch.setattr(texture, "_STORE", store)
    monkeypatch.setattr(texture, "_TILES", texture.OrderedDict())
    tile = bundled["hatching"]
    prepared = texture._tile(tile, LAMBDA, 0.58)
    (key,) = store.data
    store.data[key] = damage(store.data[key])
    texture._TILES.clear()
    same_tile(texture._tile(tile, LAMBDA, 0.58), prepared)
    assert store.puts == 2  # and stored again


def test_a_stored_tile_is_one_of_this_texture_lambda_and_scale(monkeypatch, bundled):
    store = DictStore()
    monkeypatch.setattr(texture, "_STORE", store)
    monkeypatch.setattr(texture, "_TILES", texture.OrderedDict())
    for tile, smoothness, scale in [
        (bundled["hatching"], LAMBDA, 0.58),
        (bundled["hatching"], LAMBDA, 0.6),
        (bundled["hatching"], 0.3, 0.58),
        (bundled["grain"], LAMBDA, 0.58),
    ]:
        texture._tile(tile, smoothness, scale)
    assert len(store.data) == 4
    monkeypatch.setattr(texture, "PREPARATION", texture.PREPARATION + 1)
    texture._TILES.clear()
    texture._tile(bundled["grain"], LAMBDA, 0.58)
    assert len(store.data) == 5  # another generation of the preparation: made again


def test_a_tile_is_kept_by_its_values_whatever_their_layout(monkeypatch, bundled):
    """A tile's key is the digest of its values in C order (the bytes of
    ``tobytes()``, which keys the tiles stored so far), whether its array is C
    ordered, Fortran ordered or a strided view."""
    dict_store = DictStore()
    monkeypatch.setattr(texture, "_STORE", dict_store)
    monkeypatch.setattr(texture, "_TILES", texture.OrderedDict())
    tile = bundled["hatching"]
    for layout in (tile, np.asfortranarray(tile), np.pad(tile, ((0, 0), (0, 1)))[:, :-1]):
        texture._tile(layout, LAMBDA, 0.58)
    assert dict_store.puts == 1 and len(texture._TILES) == 1
    key = (hashlib.blake2b(tile.tobytes(), digest_size=16).digest(), tile.shape, LAMBDA, 0.58)
    assert list(dict_store.data) == [texture._stored_name(key)]


def test_resample_averages_when_shrinking_and_interpolates_when_growing():
    image = np.arange(16, dtype=np.float32).reshape(4, 4)
    assert resample(image, (4, 4)) is image
    np.testing.assert_allclose(resample(image, (2, 2)), [[2.5, 4.5], [10.5, 12.5]])
    grown = resample(image, (8, 8))
    assert grown.shape == (8, 8) and grown.min() >= 0 and grown.max() <= 15


# ------------------------------------------------------------------ the canvas


def _wrapped_in_double(v, period):
    """The texel coordinates' wrapping as the canvas always took it."""
    w = v.astype(np.float64)
    w -= np.floor(w / period) * period
    np.add(w, period, out=w, where=w < 0)
    np.subtract(w, period, out=w, where=w >= period)
    return w.astype(np.float32)


@pytest.mark.parametrize("period", [297, 1024, 256, 61])
def test_texel_coordinates_wrap_as_they_did_in_double(period):
    """Float32 wrapping gives the double arithmetic's bits, its remainders rounded
    to the period (just below 0: the period in float32, 0 in double) too; every
    float32 from 2^-149 to 2^22 was checked once for 297, 301 and 1024."""
    rng = np.random.default_rng(period)
    multiples = period * np.arange(-40, 41, dtype=np.float32)
    tiny = np.float32(2.0) ** -np.arange(1, 150, dtype=np.float32)
    v = np.concatenate(
        [
            rng.uniform(-3000, 3000, 100_000).astype(np.float32),
            multiples,
            np.nextafter(multiples, np.float32(-np.inf)),
            np.nextafter(multiples, np.float32(np.inf)),
            tiny,
            -tiny,
            np.nextafter(-tiny, np.float32(0)),
            np.nextafter(-tiny, np.float32(-1)),
            [0.0, -0.0],
        ]
    ).astype(np.float32)
    got, want = texture._wrapped(v, period), _wrapped_in_double(v, period)
    assert np.array_equal(got.view(np.uint32), want.view(np.uint32))
    assert (got == 0).any() and (got == period).any()  # (both roundings are met)


def test_tile_angle_reads_the_stroke_direction():
    yy, xx = np.mgrid[:64, :64]
    vertical = (0.8 + 0.1 * np.cos(2 * np.pi * xx / 8)).astype(np.float32)
    horizontal = vertical.T.copy()
    assert tile_angle(np.log(vertical)) == pytest.approx(90, abs=1e-6)
    assert tile_angle(np.log(horizontal)) % 180 == pytest.approx(0, abs=1e-6)


def test_a_field_at_the_tiles_own_angle_tiles_it_unrotated(bundled):
    tile = bundled["hatching"]
    canvas = tiled_canvas(tile, (600, 700))
    np.testing.assert_allclose(canvas.log_h, np.log(tiled(tile, (600, 700))), atol=1e-5)
    assert canvas.gamma.shape == (600, 700) and canvas.smoothness == LAMBDA


def test_no_texture_lays_nothing():
    assert pencil_canvas(fixed_field((8, 8), 45.0), None, smoothness=LAMBDA) is None


@pytest.mark.parametrize("angle", [90.0, 0.0, 135.0])
def test_the_canvas_turns_the_strokes_to_the_field(bundled, angle):
    canvas = pencil_canvas(fixed_field((512, 512), angle), bundled["hatching"], smoothness=LAMBDA)
    assert tile_angle(canvas.log_h[:256, :256]) == pytest.approx(angle, abs=4)


def test_directions_meet_without_losing_contrast(bundled):
    tile = bundled["hatching"]
    step = 180.0 / texture.DIRECTIONS
    own = np.log(tile).std()
    for angle in (45.0, 45.0 + step / 2, 45.0 + step):  # one copy, two blended, the next
        field = fixed_field((683, 1024), angle)._replace(base=45.0)
        log_h = pencil_canvas(field, tile, smoothness=LAMBDA).log_h
        assert log_h.std() == pytest.approx(own, rel=0.1), angle
        assert log_h.max() <= 0.0


# ------------------------------------------------------------------ the solve


@pytest.mark.parametrize("kind", TEXTURE_KINDS)
def test_the_solve_matches_a_direct_sparse_solve(kind, generate_texture):
    target = smooth_target((90, 140))
    canvas = tiled_canvas(generate_texture(kind, 64), target.shape)
    reference = exact_beta(target, canvas.log_h)
    beta, _ = solve_exponent(target, canvas)
    scale = np.abs(reference).max()
    assert np.abs(beta - reference).max() < 0.01 * scale
    tight, _ = solve_exponent(target, canvas, rtol=1e-6, max_iter=1000)
    assert np.abs(tight - reference).max() < 1e-4 * scale


def test_the_solve_solves_lu_et_al_system(bundled):
    target = smooth_target((80, 120), seed=3)
    canvas = pencil_canvas(
        stroke_field(on_grid(target), texture_direction="follow", texture_angle=30.0)._replace(
            angle=np.linspace(0, 180, 120, dtype=np.float32)[None, :].repeat(80, 0)
        ),
        bundled["tooth"],
        smoothness=LAMBDA,
    )  # a canvas of every direction, blended
    matrix, a = lu_system(canvas.log_h)
    b = np.log(np.clip(target.astype(np.float64), texture.TARGET_FLOOR, 1.0)).ravel()
    for rtol in (1e-5, texture.RTOL):
        beta, _ = solve_exponent(target, canvas, rtol=rtol, max_iter=1000)
        residual = np.linalg.norm(matrix @ beta.ravel() - a * b) / np.linalg.norm(a * b)
        assert residual < 3 * rtol


def test_smoothness_enters_the_system(generate_texture):
    target = smooth_target((60, 70), seed=5)
    tile = generate_texture("grain", 32)
    for smoothness in (0.05, 1.0):
        canvas = tiled_canvas(tile, target.shape, smoothness)
        beta, _ = solve_exponent(target, canvas, rtol=1e-6, max_iter=1000)
        reference = exact_beta(target, canvas.log_h, smoothness)
        assert np.abs(beta - reference).max() < 1e-4 * np.abs(reference).max()


def test_blocks_agree_with_one_global_solve(monkeypatch, generate_texture):
    target = smooth_target((300, 420), seed=7)
    canvas = tiled_canvas(generate_texture("crosshatch", 96), target.shape)
    reference = exact_beta(target, canvas.log_h)
    monkeypatch.setattr(texture, "BLOCK", 160)
    beta, iterations = solve_exponent(target, canvas, rtol=1e-5)
    assert len(iterations) == 6
    assert np.abs(beta - reference).max() < 1e-3 * np.abs(reference).max()
    # Where the overlap would be large (a stiff lambda), the grid is one block.
    stiff = tiled_canvas(generate_texture("crosshatch", 96), target.shape, 5.0)
    _, iterations = solve_exponent(target, stiff, rtol=1e-5, max_iter=500)
    assert len(iterations) == 1


@pytest.mark.parametrize("block", [160, texture.BLOCK], ids=["sixteen-blocks", "two-blocks"])
def test_blocks_solved_on_several_threads_are_those_solved_on_one(monkeypatch, bundled, block):
    """Blocks solved on the pool's threads (while the caller does the rest of the
    exponent) have the bits and iterations of one thread solving them in turn."""
    target = astronaut_lightness()
    canvas = tiled_canvas(bundled["hatching"], target.shape)
    monkeypatch.setattr(texture, "BLOCK", block)
    beta, iterations = solve_exponent(target, canvas)
    assert len(iterations) == len(texture._blocks(*target.shape)) > 1
    monkeypatch.setattr(threads, "_budget", 1)  # one thread: the blocks in turn
    alone, in_turn = solve_exponent(target, canvas)
    assert np.array_equal(beta, alone) and iterations == in_turn


def test_the_coarse_preconditioner_saves_iterations(bundled):
    target = astronaut_lightness()[::2, ::2].copy()
    canvas = tiled_canvas(bundled["hatching"], target.shape)
    _, steered = solve_exponent(target, canvas)
    _, jacobi = solve_exponent(target, canvas._replace(gamma=None))
    assert max(steered) * 2 < max(jacobi)


@pytest.mark.parametrize("shape", [(1, 30), (5, 7), (12, 40)])
def test_tiny_grids_match_a_direct_solve(shape, generate_texture):
    target = smooth_target(shape, seed=1)
    canvas = tiled_canvas(generate_texture("grain", 16), shape)
    beta, _ = solve_exponent(target, canvas, rtol=1e-6, max_iter=1000)
    reference = exact_beta(target, canvas.log_h)
    assert np.abs(beta - reference).max() < 1e-4 * max(np.abs(reference).max(), 1e-6)


@pytest.mark.parametrize("shape", [(90, 140), (1, 30), (7, 5)])
def test_blank_paper_is_lu_et_al_solve_with_a_constant_texture(shape):
    target = smooth_target(shape, seed=4)
    log_h = np.full(shape, -0.17, np.float32)
    log_j = np.log(np.clip(target, texture.TARGET_FLOOR, 1.0)).astype(np.float32)
    expected = -0.17 * exact_beta(target, log_h)
    np.testing.assert_allclose(texture.blank_paper(log_j, -0.17, LAMBDA), expected, atol=1e-4)


def test_the_target_must_be_on_the_canvas(bundled):
    canvas = tiled_canvas(bundled["grain"], (20, 30))
    with pytest.raises(ValueError, match="canvas"):
        solve_exponent(np.zeros((30, 20), np.float32), canvas)


# ------------------------------------------------------------------ textured_lightness


def test_no_texture_or_no_strength_is_identity(bundled):
    target = smooth_target((40, 50))
    field = fixed_field(texture_grid(target.shape), 45.0)
    assert textured_lightness(target, None, field) is target
    canvas = pencil_canvas(field, bundled["grain"], smoothness=LAMBDA)
    assert textured_lightness(target, canvas, field, texture_strength=0.0) is target


def test_where_the_picture_is_its_grid_it_is_lu_et_al_h_to_the_beta_on_the_tone(bundled):
    target = smooth_target((683, 1024), seed=2)
    field = stroke_field(on_grid(target), texture_direction="follow", texture_angle=45.0)
    field = field._replace(calm=np.zeros_like(field.calm))
    canvas = pencil_canvas(field, bundled["hatching"], smoothness=LAMBDA)
    result = textured_lightness(target, canvas, field)
    beta, _ = solve_exponent(target, canvas)
    mean = float(canvas.log_h.mean())
    paper = texture.blank_paper(np.log(np.clip(target, texture.TARGET_FLOOR, 1)), mean, LAMBDA)
    # T_L = J H^(beta / c) / Hbar^beta0: Lu et al.'s rendering (the exponent over
    # the coupling c, so that flat tones keep their level) over the same solve on
    # blank paper of the mean ln H, which smooths the tone across edges alike
    expected = target * np.exp(beta * canvas.log_h / canvas.coupling - paper)
    inside = (target > 0.05) & (target < 0.5)  # where ln^2 J >> STEADY
    difference = np.abs(result[inside] - expected[inside])
    assert difference.max() < 0.006 and difference.mean() < 6e-4
    assert np.abs(result - target).mean() > 0.005  # the texture is there


@pytest.mark.parametrize("kind", TEXTURE_KINDS)
def test_every_bundled_texture_has_the_contrast_of_graphite(bundled, kind):
    for tone, graphite in GRAPHITE.items():
        std = local_std(flat(tone, SMALL, bundled[kind]))
        assert std == pytest.approx(graphite, rel=0.2), tone


def test_the_texture_is_a_fraction_of_the_picture_not_of_the_pixel(bundled):
    tile = bundled["hatching"]
    small = local_std(flat(0.6, SMALL, tile))
    large = flat(0.6, (1633, 2449), tile)  # 4 MP
    shrunk = cv2.resize(large, SMALL[::-1], interpolation=cv2.INTER_AREA)
    assert local_std(shrunk) == pytest.approx(small, rel=0.15)


@pytest.mark.parametrize("tone", [0.3, 0.6, 0.9])
def test_flat_tones_keep_their_level(bundled, tone):
    result = flat(tone, SMALL, bundled["hatching"])
    assert np.abs(block_means(result) - tone).max() < 0.03
    assert result.std() > 0.004  # and they do get grain


@pytest.mark.parametrize("kind", TEXTURE_KINDS)
def test_block_averages_keep_the_tone_of_a_photo(bundled, kind):
    photo = astronaut_lightness()
    target = map_lightness(photo, 0.15)
    result = drawn(photo, bundled[kind], target)
    error = np.abs(block_means(result) - block_means(target))
    assert error.mean() < 0.005 and np.quantile(error, 0.95) < 0.015
    assert np.abs(result - target).mean() > 0.006  # and it does add grain


def test_strength_scales_the_contrast_and_keeps_the_tone(bundled):
    tile = bundled["hatching"]
    weak, calibrated, strong = (flat(0.6, SMALL, tile, texture_strength=s) for s in (0.5, 1.0, 2.0))
    assert local_std(weak) == pytest.approx(0.5 * local_std(calibrated), rel=0.15)
    assert local_std(strong) == pytest.approx(2.0 * local_std(calibrated), rel=0.15)
    for result in (weak, strong):
        assert np.abs(block_means(result) - 0.6).max() < 0.03


def test_smooth_mid_and_dark_areas_of_a_photo_get_less_texture(bundled):
    """A blurred dark background behind a sharp subject: softer texture there."""
    rng = np.random.default_rng(4)
    photo = np.full((400, 600), 0.35, np.float32)
    photo[:, :300] = np.clip(0.35 + 0.15 * rng.standard_normal((400, 300)), 0, 1)
    photo[:, :300] = cv2.GaussianBlur(photo[:, :300], (0, 0), 1.5)
    result = drawn(photo, bundled["hatching"])
    alone = drawn(np.full((400, 600), 0.35, np.float32), bundled["hatching"])
    background = np.s_[50:350, 400:550]
    assert local_std(result[background]) < 0.7 * local_std(alone[background])
    assert local_std(result[background]) > 0.2 * local_std(alone[background])  # not off


def test_strokes_follow_the_photo(generate_texture):
    """Vertical bars: with "follow" the strokes turn vertical, with "fixed" they stay."""
    photo = np.zeros((683, 1024), np.float32)
    photo[:, ::24] = 1.0
    photo = cv2.GaussianBlur(photo, (0, 0), 3.0)
    photo = 0.4 + 0.3 * photo / photo.max()
    tile = generate_texture("hatching")
    target = np.full_like(photo, 0.6)
    follow = drawn(photo, tile, target)
    fixed = drawn(photo, tile, target, texture_direction="fixed", texture_angle=45.0)
    assert tile_angle(np.log(follow)) == pytest.approx(90, abs=10)
    assert tile_angle(np.log(fixed)) == pytest.approx(45, abs=5)


def test_extreme_targets(bundled):
    target = np.zeros((64, 160), np.float32)
    target[:, 80:] = 1.0
    target[:8] = 0.5
    result = drawn(target, bundled["hatching"])
    assert result.dtype == np.float32 and np.isfinite(result).all()
    assert result.min() >= 0 and result.max() <= 1
    assert result[12:, 100:].min() == 1.0  # white stays white
    assert result[24:, :60].max() < 0.01  # and black black


def test_a_user_texture_with_white_pixels(generate_texture):
    tile = generate_texture("grain", 32)
    tile[::4, ::4] = 1.0  # ln H = 0 there
    result = drawn(smooth_target((70, 90), seed=2), tile)
    assert np.isfinite(result).all() and 0 <= result.min() and result.max() <= 1


@pytest.mark.parametrize("white", [1.0, 0.9999, 1.2])
def test_a_white_texture_is_no_texture(white):
    """ln H = 0 draws no tone: blank paper lightened the drawing (a mean of 230 for
    198 without texture)."""
    tile = np.full((64, 64), white, np.float32)
    target = smooth_target((120, 160), seed=3)
    result = drawn(target, tile)
    assert np.abs(result - target).max() < 0.002


def test_a_tile_over_2048_px_keeps_the_tone_as_a_smaller_one(bundled):
    """Tiles over 2048 x 2048 px were laid without their corrector, whose coupling
    keeps a flat tone's level: the drawing came out lighter."""
    small = bundled["hatching"]
    large = np.tile(small, (5, 5))[:2052, :2052]
    for tone in (0.3, 0.6):  # (1 % lighter, 2.5 levels)
        shift = flat(tone, (300, 400), large).mean() - flat(tone, (300, 400), small).mean()
        assert abs(shift) < 0.001


def test_deterministic(monkeypatch, bundled):
    target = astronaut_lightness()
    once = drawn(target, bundled["hatching"])
    assert np.array_equal(once, drawn(target, bundled["hatching"]))
    monkeypatch.setattr(texture, "BLOCK", 128)  # many blocks, on the thread pool
    assert np.array_equal(drawn(target, bundled["hatching"]), drawn(target, bundled["hatching"]))


def test_concurrent_calls_agree(generate_texture):
    target = smooth_target((120, 160), seed=9)
    tiles = [generate_texture(kind, 48) for kind in TEXTURE_KINDS]
    alone = [drawn(target, tile) for tile in tiles]
    texture._TILES.clear()
    with ThreadPoolExecutor(3) as pool:
        together = list(pool.map(lambda tile: drawn(target, tile), tiles * 2))
    for i, result in enumerate(together):
        assert np.array_equal(result, alone[i % len(tiles)])


def test_empty_target(bundled):
    field = fixed_field((0, 5), 45.0)
    canvas = GridTexture(np.zeros((0, 5), np.float32), None, 0.0, 1.0, LAMBDA)
    result = textured_lightness(np.zeros((0, 5), np.float32), canvas, field)
    assert result.shape == (0, 5) and result.dtype == np.float32


def test_rejects_colour_input(bundled):
    field = fixed_field((8, 8), 45.0)
    canvas = pencil_canvas(field, bundled["grain"], smoothness=LAMBDA)
    with pytest.raises(ValueError, match="2-D"):
        textured_lightness(np.ones((8, 8, 3), np.float32), canvas, field)
    with pytest.raises(ValueError, match="2-D"):
        pencil_canvas(field, np.ones((8, 8, 3), np.float32), smoothness=LAMBDA)


@pytest.mark.parametrize("angle", [45.0, 67.5, 150.0])
def test_a_small_tile_is_laid_over_a_large_grid_everywhere(angle, generate_texture):
    """Each texel coordinate is reduced to the tile before the bicubic lookup:
    OpenCV wraps only nearby ones correctly, and far ones came out constant."""
    tile = generate_texture("tooth", 64)
    field = fixed_field((683, 1024), angle)._replace(base=45.0)
    log_h = pencil_canvas(field, tile, smoothness=LAMBDA).log_h
    for block in (log_h[:64, :64], log_h[-64:, -64:], log_h[300:364, 900:964]):
        assert block.std() == pytest.approx(np.log(tile).std(), rel=0.3)


def fine_detail(image):
    """Deviation of what a 3 x 3 box blur removes: detail at the picture's own pixels."""
    x = image.astype(np.float32)
    return float((x - cv2.blur(x, (3, 3))).std())


def test_a_large_picture_shows_the_paper_tooth_at_its_own_pixels(bundled, monkeypatch):
    shape = (1000, 3300)  # about 3.2 picture px per texel: the tooth at full strength
    grained = flat(0.6, shape, bundled["hatching"])
    assert np.array_equal(grained, flat(0.6, shape, bundled["hatching"]))  # seeded
    monkeypatch.setattr(texture, "TOOTH", 0.0)
    smooth = flat(0.6, shape, bundled["hatching"])
    assert fine_detail(grained) > 2 * fine_detail(smooth)
    # grains of the paper, not of the tone: the 16 px blocks keep their level
    shift = block_means(grained) - block_means(smooth)
    assert abs(shift.mean()) < 0.001 and np.abs(shift).max() < 0.02


def test_no_tooth_where_a_texel_is_about_a_pixel(bundled, monkeypatch):
    kept = flat(0.6, (700, 1400), bundled["hatching"])  # 1.37 px per texel
    monkeypatch.setattr(texture, "TOOTH", 0.0)
    assert np.array_equal(kept, flat(0.6, (700, 1400), bundled["hatching"]))


_CORES_RENDER = """
import hashlib, os, sys
cores = int(sys.argv[1])
os.cpu_count = lambda: cores  # the machine as the engine's modules see it
os.sched_getaffinity = lambda pid: set(range(cores))
import numpy as np
from pencilstudio import engine
from pencilstudio.core.params import Params
rng = np.random.default_rng(3)
photo = np.repeat(np.repeat(rng.random((75, 138, 3), dtype=np.float32), 8, 0), 8, 1)
out = engine.render(engine.sources_from(photo, "hatching"), Params(), ("tone",))
print(hashlib.sha256(np.ascontiguousarray(out["tone"]).data).hexdigest())
"""


def test_a_drawing_does_not_depend_on_the_machines_cores():
    """The solve's blocks (and so the last bits at their seams) are the same on 1 core
    as on 8: a 600 x 1104 picture's grid is over a quarter megapixel, split in blocks."""
    import subprocess
    import sys

    digests = {
        cores: subprocess.run(
            [sys.executable, "-c", _CORES_RENDER, str(cores)],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        for cores in (1, 2, 8)
    }
    assert digests[1] == digests[2] == digests[8]
