"""``preset=rsgm`` against stages of rSGM as the VPP reference runs it, stored by
``benchmarks/bench_rsgm_reference.py --synthetic --max-disp 16`` from a scratch build of the
reference (values measured there; no reference code here)."""

from pathlib import Path

import numpy as np
import pytest

from gstereo.sgm import aggregate, census_cost, p2_maps, preset_params, sgm, winner_takes_all

REF = np.load(Path(__file__).parent / "data" / "rsgm_reference_48x96.npz")
D = int(REF["max_disp"])
H, W = REF["left"].shape
INNER = (slice(8, H - 8), slice(8, W - 8))


def _aggregated(cost, name):
    p = preset_params(name)
    return aggregate(cost, int(p.P1), p2_maps(REF["left"], (H, W), p.p2_min, p.P2, p.p2_gamma, np.uint16, p.p2_rounding),
                     p.paths)


def test_feature_cost_and_aggregation_equal_the_reference():
    p = preset_params("rsgm")
    _, cost = census_cost(REF["left"], REF["right"], D, p.census, invalid_cost=p.invalid_cost, border=p.census_border)
    np.testing.assert_array_equal(cost[3:-3], REF["dsi"][3:-3])  # the reference's census skips 2 px on rows 2, H-3
    np.testing.assert_array_equal(_aggregated(REF["dsi"], "rsgm")[2:-2, 2:-2], REF["agg"][2:-2, 2:-2])
    assert (_aggregated(cost, "rsgm")[INNER] == REF["agg"][INNER]).mean() > 0.99
    # the penalties the callers pass (and gstereo once called rSGM's) are not what runs
    assert (_aggregated(REF["dsi"], "banz-noiseless")[INNER] == REF["agg"][INNER]).mean() < 0.2


def test_feature_winner_takes_all_equals_the_reference():
    left, right = winner_takes_all(REF["agg"], False, None, "equiangular", 1.0, visible_only=True)
    np.testing.assert_array_equal(left, REF["wta"])
    np.testing.assert_array_equal(right, REF["wta_right"])


@pytest.mark.parametrize("guided", [False, True])
def test_feature_final_disparity_equals_the_reference(guided):
    kw = dict(hints=REF["hints"], hint_mask=REF["valid"]) if guided else {}
    out = sgm(REF["left"], REF["right"], D, params=preset_params("rsgm", protect_hints=False), **kw)
    want = REF["guided" if guided else "plain"]
    # equal up to rSGM's approximate reciprocal (_mm_rcp_ss) in its sub-pixel fit
    assert (np.abs(out - want)[INNER] < 2e-3).mean() > 0.98
    old = sgm(REF["left"], REF["right"], D, params=preset_params("banz-noiseless", protect_hints=False), **kw)
    assert (np.abs(old - want)[INNER] < 2e-3).mean() < 0.5
