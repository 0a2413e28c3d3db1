"""SGM aggregation on two threads: the result does not depend on the thread count, and it is
still the numpy oracle's (the two path chains split the rows in half, see gstereo.sgm.aggregate)."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from gstereo.io import read_image
from gstereo.sgm import (
    aggregate, aggregate_halves, aggregate_numpy, aggregate_wta, census_cost, p2_maps, winner_takes_all,
)
from tests.conftest import need


@pytest.fixture
def two_threads():
    """Runs the test body's calls with 1 and then 2 numba threads via ``run(fn)``."""
    if numba.config.NUMBA_NUM_THREADS < 2:
        pytest.skip("numba has one thread here (NUMBA_NUM_THREADS)")
    before = numba.get_num_threads()

    def run(fn):
        out = []
        for n in (1, 2):
            numba.set_num_threads(n)
            out.append(fn())
        return out

    yield run
    numba.set_num_threads(before)


def _case(dtype, shape, seed):
    rng = np.random.default_rng(seed)
    H, W, _ = shape
    gray = rng.integers(0, 256, (H, W)).astype(np.uint8)
    if dtype == np.uint16:
        return rng.integers(0, 40, shape).astype(np.uint16), 5, p2_maps(gray, (H, W), 5, 40, 0.7, np.uint16)
    return rng.random(shape).astype(np.float32), 0.1, p2_maps(gray, (H, W), 0.1, 0.6, 0.002, np.float32)


def _same(a, b):
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)


# odd and even heights (the chains meet in the middle row), one and two rows; D below one vector
# (the scalar tail alone), whole vectors of both dtypes (32), vectors plus a tail (37)
SHAPES = [(9, 11, 7), (8, 13, 5), (1, 6, 4), (2, 9, 3), (4, 17, 32), (5, 23, 37)]


@pytest.mark.parametrize("paths", [4, 8])
@pytest.mark.parametrize("shape", SHAPES)
def test_aggregate_threads_and_oracle_uint16(two_threads, shape, paths):
    cost, P1, p2 = _case(np.uint16, shape, sum(shape) + paths)
    one, two = two_threads(lambda: aggregate(cost, P1, p2, paths))
    np.testing.assert_array_equal(one, two)
    np.testing.assert_array_equal(one, aggregate_numpy(cost, P1, p2, paths))
    (A, B), halves = two_threads(lambda: aggregate_halves(cost, P1, p2, paths))
    _same((A, B), halves)
    np.testing.assert_array_equal(A + B, one)


@pytest.mark.parametrize("paths", [4, 8])
@pytest.mark.parametrize("dtype", [np.uint16, np.float32])
@pytest.mark.parametrize("shape", SHAPES)
def test_fused_wta_threads_and_two_pass(two_threads, shape, dtype, paths):
    cost, P1, p2 = _case(dtype, shape, 3 * sum(shape) + paths)
    one, two = two_threads(lambda: aggregate_wta(cost, P1, p2, paths, True))
    _same(one, two)
    # the same as aggregating first, float32 included (each chain's sum is added once: A + B)
    S = aggregate(cost, P1, p2, paths)
    _same(one, winner_takes_all(S, True))
    if dtype == np.float32:
        np.testing.assert_allclose(S, aggregate_numpy(cost, P1, p2, paths), rtol=1e-5, atol=1e-5)
        _same(*two_threads(lambda: aggregate_halves(cost, P1, p2, paths)))


def test_real_pair_threads(shared_data, two_threads):
    root = need(shared_data, "kitti2015/training")
    left = read_image(need(root, "image_2/000000_10.png"))[150:230]
    right = read_image(need(root, "image_3/000000_10.png"))[150:230]
    gray, cost = census_cost(left, right, 64)
    p2 = p2_maps(gray, gray.shape, 7, 100, 1.0, np.uint16)
    one, two = two_threads(lambda: aggregate_wta(cost, 7, p2, 8, True))
    _same(one, two)
    _same(one, winner_takes_all(aggregate(cost, 7, p2, 8), True))
    assert 5 < float(np.median(one[0])) < 60  # a road scene, not a constant


@pytest.mark.parametrize("env, want", [({}, "20000"), ({"GOMP_SPINCOUNT": "300000"}, "300000"),
                                       ({"OMP_WAIT_POLICY": "active"}, None)])
def test_openmp_idle_spin_is_short_unless_the_user_chose(env, want):
    """``import gstereo`` shortens GNU OpenMP's idle spinning (read when OpenMP loads, so before
    torch or a numba kernel), and leaves a user's own OpenMP wait settings alone."""
    import os
    import subprocess
    import sys

    base = {k: v for k, v in os.environ.items() if k not in ("GOMP_SPINCOUNT", "OMP_WAIT_POLICY")}
    code = "import gstereo, os; print(os.environ.get('GOMP_SPINCOUNT'))"
    out = subprocess.run([sys.executable, "-c", code], env={**base, **env}, capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == str(want)
