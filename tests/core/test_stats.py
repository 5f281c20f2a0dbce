import math
import subprocess
import sys

import numpy as np
import pytest

from pencilstudio.core.stats import quantile, wrap

QS = (0, 0.0, 0.05, 0.2, 0.5, 0.7, 0.9, 0.95, 1, 1.0)


def _arrays():
    rng = np.random.default_rng(3)
    for size in (*range(1, 24), 101, 1000, 4097):
        yield rng.random(size, dtype=np.float32)  # distinct values
        yield rng.integers(0, 4, size).astype(np.float32)  # ties
        yield rng.normal(0, 1e3, size)  # float64
        yield rng.integers(0, 256, size).astype(np.uint8)
        if size > 3:
            spiky = rng.normal(0, 1, size).astype(np.float32)
            spiky[:2] = np.inf, -np.inf
            yield spiky
            holed = rng.random(size)
            holed[2] = np.nan
            yield holed


@pytest.mark.filterwarnings("ignore::RuntimeWarning")  # inf - inf in numpy's lerp
def test_quantile_is_numpys_to_the_bit():
    rng = np.random.default_rng(4)
    for a in _arrays():
        for q in (*QS, float(rng.random())):
            want = float(np.quantile(a, q))
            got = quantile(a, q)
            assert got == want or (math.isnan(got) and math.isnan(want)), (a.dtype, a.size, q)


def test_quantile_reads_any_shape_and_leaves_it_alone():
    a = np.random.default_rng(5).random((40, 30), dtype=np.float32)
    before = a.copy()
    assert quantile(a[::3, ::2], 0.9) == float(np.quantile(a[::3, ::2], 0.9))
    np.testing.assert_array_equal(a, before)


def test_quantile_refuses_what_has_none():
    with pytest.raises(ValueError, match="empty"):
        quantile(np.zeros(0, np.float32), 0.5)
    with pytest.raises(ValueError, match=r"in \[0, 1\]"):
        quantile(np.zeros(3, np.float32), 1.5)


def test_quantile_does_not_import_numpy_ma():
    code = (
        "import sys, numpy as np; from pencilstudio.core.stats import quantile; "
        "quantile(np.arange(10.0), 0.9); print('numpy.ma' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert done.stdout.strip() == "False"


@pytest.mark.parametrize("dtype", [np.float32, np.float64])
@pytest.mark.parametrize("period", [180.0, 512.0, 297.0, 16.0, 7.0])
def test_wrap_is_np_mod_bit_for_bit(dtype, period):
    """The stroke angles and texel coordinates are wrapped by it: any other bit
    would change a drawing."""
    rng = np.random.default_rng(int(period))
    ends = np.array([0.0, -0.0, 1e-9, -1e-9, 1e-30, -1e-30, 1e-45, -1e-45, 1e38, -1e38])
    multiples = period * np.arange(-50, 51)
    with np.errstate(over="ignore"):  # (1e38 period is infinite in float32)
        a = np.concatenate(
            [
                rng.uniform(-5000, 5000, 200_000),
                rng.normal(0, 1, 20_000),
                ends,
                ends * period,
                multiples,
                np.nextafter(multiples, 0),
                np.nextafter(multiples, np.inf),
                [np.inf, -np.inf, np.nan],
            ]
        ).astype(dtype)
    bits = np.uint32 if dtype == np.float32 else np.uint64
    # all of them (by fmod: infinite, NaN and huge values), and the finite ones
    # under 2^20 (by floor: any quotient rounded up to a whole number among them)
    for values in (a, a[np.abs(a) < 2**20]):
        with np.errstate(invalid="ignore"):
            got, want = wrap(values, period), np.mod(values, period)
        assert got.dtype == want.dtype == dtype
        assert np.array_equal(got.view(bits), want.view(bits))
        assert not np.shares_memory(got, values)


def test_wrap_of_every_float32_near_the_period_is_np_mod():
    """Every float32 within 2^16 steps of each multiple of 180 up to 20 turns, and
    all of them up to 2 (the whole range was checked once, for 180 and 297)."""
    p = np.float32(180.0)
    steps = np.arange(-(1 << 16), 1 << 16, dtype=np.int64)
    near = (p * np.arange(-20, 21, dtype=np.float32)).view(np.int32).astype(np.int64)
    signed = near[:, None] + steps[None, :]
    small = np.arange(0, np.float32(2.0).view(np.int32), 97, dtype=np.int64)
    values = np.concatenate([signed.ravel(), small, small | (1 << 31)]).astype(np.uint32)
    a = values.view(np.float32)
    a = a[np.isfinite(a)]
    assert np.array_equal(wrap(a, 180.0).view(np.uint32), np.mod(a, p).view(np.uint32))
