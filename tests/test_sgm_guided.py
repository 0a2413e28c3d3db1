"""Guided SGM through the post-processing: hints moved to the right view, hinted pixels kept
through the LR check and fill, rSGM's preset, uniqueness and equiangular sub-pixel fit."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from gstereo.errors import GStereoError
from gstereo.evaluate import RunConfig, run_split
from gstereo.pipelines import create_pipeline
from gstereo.sgm import (
    PRESETS, SGMParams, agrees_with_hints, aggregate_wta, census_cost, census_transform, fill_invalid, hamming_cost,
    hints_to_right, lr_check, modulate_cost, modulation_plan, p2_maps, preset_params, right_view_disparity, sgm,
    sgm_from_cost, winner_takes_all,
)
from gstereo.sgm.modulate import right_view_plan
from gstereo.sgm import wta
from tests.test_sgm import _random_dot_pair


def _square_hints(disp, rate=0.2, seed=1):
    """Hints on ``rate`` of the raised square's pixels (true disparity 16)."""
    mask = np.zeros(disp.shape, bool)
    mask[20:44, 50:80] = np.random.default_rng(seed).random((24, 30)) < rate
    return np.where(mask, disp, 0).astype(np.float32), mask


def _unmatched_square_pair():
    """:func:`_random_dot_pair` whose square in the left image does not match the right image
    (fresh texture, like a reflection): no view can find its disparity without hints."""
    left, right, disp = _random_dot_pair()
    rng = np.random.default_rng(7)
    left[20:44, 50:80] = cv2.GaussianBlur(rng.integers(0, 256, (24, 30)).astype(np.float32), (3, 3), 0.8).astype(np.uint8)
    return left, right, disp


class TestHintsToRight:
    def test_feature_warp_and_occlusion(self):
        g = np.zeros((2, 10), np.float32)
        m = np.zeros((2, 10), bool)
        g[1, 5], m[1, 5] = 3.0, True  # -> right (1, 2)
        g[0, 6], m[0, 6] = 2.0, True  # -> right (0, 4), hidden by the nearer hint below
        g[0, 7], m[0, 7] = 3.0, True  # -> right (0, 4)
        g[0, 1], m[0, 1] = 4.0, True  # -> x = -3: outside, dropped
        gr, mr = hints_to_right(g, m)
        assert sorted(zip(*np.nonzero(mr))) == [(0, 4), (1, 2)]
        assert gr[1, 2] == 3.0 and gr[0, 4] == 3.0 and gr[~mr].max() == 0

    def test_feature_right_view_plan_is_the_plan_of_the_moved_hints(self):
        # what the right-view SGM is guided by: the moved hints on the mirrored grid, same weights
        rng = np.random.default_rng(4)
        g = rng.choice([0.5, 2.0, 3.0, 3.5, 7.25, 30.0], (9, 40)).astype(np.float32)
        m = rng.random((9, 40)) < 0.4
        gr, mr = hints_to_right(g, m)
        want = modulation_plan(np.ascontiguousarray(gr[:, ::-1]), np.ascontiguousarray(mr[:, ::-1]), 10, 1)
        got = right_view_plan(modulation_plan(g, m, 10, 1))
        np.testing.assert_array_equal(got.index >= 0, want.index >= 0)
        np.testing.assert_array_equal(got.ys, want.ys)
        np.testing.assert_array_equal(got.xs, want.xs)
        i, j = got.index[got.ys, got.xs], want.index[want.ys, want.xs]
        np.testing.assert_array_equal(got.g[i], want.g[j])
        np.testing.assert_array_equal(got.win[i], want.win[j])
        np.testing.assert_array_equal(got.base[i], want.base[j])

    def test_exception(self):
        with pytest.raises(GStereoError):
            hints_to_right(np.zeros((3, 4), np.float32), np.zeros((3, 5), bool))


class TestFusedModulation:
    @pytest.mark.parametrize("k, c", [(10.0, 1.0), (3.0, 0.4), (4000.0, 2.5)])  # 4000: saturates uint16
    def test_feature_cost_kernel_equals_modulate_cost(self, k, c):
        rng = np.random.default_rng(5)
        left, right = (rng.integers(0, 256, (13, 47), dtype=np.uint8) for _ in range(2))
        cl, cr = census_transform(left, (5, 5)), census_transform(right, (5, 5))
        g = rng.uniform(0, 20, (13, 47)).astype(np.float32)
        m = rng.random((13, 47)) < 0.3
        m[0, 0] = m[12, 46] = True  # first pixel (x - d < 0 for d > 0) and last
        want = modulate_cost(hamming_cost(cl, cr, 16), g, m, k, c)
        got = hamming_cost(cl, cr, 16, modulation=modulation_plan(g, m, k, c))
        np.testing.assert_array_equal(got, want)
        assert k < 1000 or got.max() == 65535

    def test_exception(self):
        c = census_transform(np.zeros((6, 9), np.uint8), (3, 3))
        with pytest.raises(GStereoError, match="modulation"):
            hamming_cost(c, c, 4, modulation=modulation_plan(np.zeros((6, 8), np.float32), np.ones((6, 8), bool)))


class TestAgreesWithHints:
    def test_feature_radius_disk(self):
        disp = np.full((7, 7), 5.0, np.float32)
        g = np.zeros((7, 7), np.float32)
        m = np.zeros((7, 7), bool)
        g[3, 3], m[3, 3] = 5.4, True
        assert agrees_with_hints(disp, g, m, 0).sum() == 1
        assert agrees_with_hints(disp, g, m, 2).sum() == 13  # Euclidean disk of radius 2
        disp[3, 3] = np.nan  # NaN never agrees
        assert not agrees_with_hints(disp, g, m, 0).any()

    def test_feature_nearest_hint_only(self):
        disp = np.full((1, 6), 9.0, np.float32)
        g = np.zeros((1, 6), np.float32)
        m = np.zeros((1, 6), bool)
        g[0, 0], m[0, 0] = 5.0, True
        g[0, 4], m[0, 4] = 9.0, True
        # x=1 is nearest to the hint 5 (which it contradicts); x=2 is as near to both (the first
        # hint in raster order counts); x=3.. nearest to the hint 9
        for method in ("spread", "search"):
            assert agrees_with_hints(disp, g, m, 3, method=method).tolist() == [[False, False, False, True, True, True]]

    @pytest.mark.parametrize("radius", [0, 1, 3, 6])
    def test_feature_search_equals_spread(self, radius):
        # the two ways to find each pixel's nearest hint (ties: the first in raster order)
        rng = np.random.default_rng(radius)
        for density in (0.02, 0.3, 1.0):
            g = rng.integers(0, 4, (23, 31)).astype(np.float32)
            m = rng.random((23, 31)) < density
            disp = (g + rng.integers(-1, 2, (23, 31))).astype(np.float32)
            disp[rng.random((23, 31)) < 0.1] = np.nan
            where = rng.random((23, 31)) < 0.2
            spread = agrees_with_hints(disp, g, m, radius, 0.5, method="spread")
            np.testing.assert_array_equal(agrees_with_hints(disp, g, m, radius, 0.5, method="search"), spread)
            for method in (None, "spread", "search"):
                np.testing.assert_array_equal(agrees_with_hints(disp, g, m, radius, 0.5, where, method), spread & where)

    def test_exception(self):
        z = np.zeros((3, 4), np.float32)
        with pytest.raises(GStereoError, match="method"):
            agrees_with_hints(z, z, np.zeros((3, 4), bool), 1, method="nearest")
        with pytest.raises(GStereoError):
            agrees_with_hints(z, z, np.zeros((3, 4), bool), -1)
        with pytest.raises(GStereoError):
            agrees_with_hints(z, z[:, :3], np.zeros((3, 4), bool))


class TestGuidanceSurvivesPostProcessing:
    def test_feature_protected_hints_survive_lr_and_fill(self):
        # a right-view map that is wrong on the square: its left pixels fail the check and the
        # fill would give them the background (8 px) unless the hints vouch for them
        left, right, disp = _random_dot_pair()
        g, m = _square_hints(disp)
        gray, cost = census_cost(left, right, 32)
        cost = modulate_cost(cost, g, m, 10, 1)
        right_map = np.full(disp.shape, 8.0, np.float32)
        for name, params in (("off", SGMParams(median=0, protect_hints=False)), ("r0", SGMParams(median=0, protect_radius=0)),
                             ("r2", SGMParams(median=0, protect_radius=2))):
            out = sgm_from_cost(cost, params, gray, right=right_map, hints=g, hint_mask=m)
            kept = np.abs(out - 16) <= 1
            square = np.zeros(disp.shape, bool)
            square[20:44, 52:80] = True
            if name == "off":
                assert kept[m].mean() < 0.05  # filled with background
            elif name == "r0":
                assert kept[m].all()
                r0 = kept[square & ~m].mean()
            else:
                assert kept[m].all() and kept[square & ~m].mean() > max(0.95, r0 + 0.2)  # the neighbourhood too

    def test_feature_right_view_is_guided(self):
        left, right, disp = _unmatched_square_pair()
        g, m = _square_hints(disp)
        _, mr = hints_to_right(g, m)
        plain = right_view_disparity(left, right, 32)
        guided = right_view_disparity(left, right, 32, g, m)
        assert np.mean(np.abs(plain[mr] - 16) <= 1) < 0.2
        assert np.mean(np.abs(guided[mr] - 16) <= 1) > 0.95

    def test_feature_defaults_keep_more_hints_than_landed(self):
        left, right, disp = _unmatched_square_pair()
        g, m = _square_hints(disp)
        landed = sgm(left, right, 32, g, m, params=SGMParams(right_view="shared", protect_hints=False))
        now = sgm(left, right, 32, g, m)
        k_landed, k_now = (float(np.mean(np.abs(o[m] - 16) <= 1)) for o in (landed, now))
        assert k_now >= k_landed + 0.05, (k_landed, k_now)

    def test_feature_shared_unguided_is_the_stage_composition(self):
        # right_view="shared" without hints is the landed algorithm: aggregation + WTA from one
        # volume, LR check, background fill, median 3
        left, right, _ = _random_dot_pair(seed=3)
        p = SGMParams(right_view="shared")
        gray, cost = census_cost(left, right, 32)
        L, R = aggregate_wta(cost, p.P1, p2_maps(gray, cost.shape[:2], p.P1, p.P2, p.p2_gamma, np.uint16), 8, True)
        want = cv2.medianBlur(fill_invalid(L, lr_check(L, R, 1.0)), 3)
        np.testing.assert_array_equal(sgm(left, right, 32, params=p), want)

    def test_feature_own_right_view_changes_only_the_check(self):
        # no hints: same left map, only the LR reference differs; lr_check=False ignores right_view
        left, right, _ = _random_dot_pair(seed=3)
        a = sgm(left, right, 32, params=SGMParams(lr_check=False))
        b = sgm(left, right, 32, params=SGMParams(lr_check=False, right_view="shared"))
        np.testing.assert_array_equal(a, b)


class TestRSGMPreset:
    def test_feature_values(self):
        p = preset_params("rsgm")
        # what rSGM's wrapper executes (StereoSGMParams_t defaults), not what its callers pass
        assert (p.P1, p.p2_min, p.p2_gamma, p.P2, p.uniqueness, p.subpixel_fit) == (7, 17, 0.25, 50, 1.0, "equiangular")
        assert p.census == (5, 5) and p.paths == 8 and p.adaptive_p2 and p.p2_rounding == "trunc"
        assert (p.invalid_cost, p.census_border, p.refine_order, p.right_view) == (12, "wrap", "median_first", "shared")
        # P2 = max(P2min, trunc(gamma - alpha |dI|)): 50 flat, 47 at a step of 10 (47.5 truncated), 17 from 132 on
        gray = np.array([[100, 100, 110, 146, 250]], np.uint8)
        p2 = p2_maps(gray, gray.shape, p.p2_min, p.P2, p.p2_gamma, np.uint16, p.p2_rounding)[0]  # left -> right
        assert p2[0, 1:].tolist() == [50, 47, 41, 24]
        assert p2_maps(gray, gray.shape, p.p2_min, p.P2, p.p2_gamma, np.uint16)[0][0, 2] == 48  # nearest: 47.5 -> 48
        b = preset_params("banz-noiseless")
        assert (b.P1, b.P2, b.p2_gamma, b.p2_min) == (11, 35, 0.5, 17) and b.p2_rounding == "trunc"
        assert preset_params("rsgm", P1=9).P1 == 9 and set(PRESETS) >= {"default", "rsgm", "banz-noiseless"}

    def test_feature_pipeline_and_record(self):
        pipe = create_pipeline("sgm", preset="rsgm")
        assert pipe.describe()["preset"] == "rsgm" and pipe.describe()["params"]["refine_order"] == "median_first"
        rec = run_split(RunConfig(dataset="synthetic", dataset_kwargs={"n": 1, "height": 48, "width": 96},
                                  model="sgm", model_kwargs={"preset": "rsgm"}, guide="test", max_disp=32),
                        results_dir=None, progress=False)
        assert rec["config"]["model_kwargs"]["preset"] == "rsgm" and rec["pipeline"]["preset"] == "rsgm"
        assert rec["pipeline"]["params"]["P1"] == 7 and rec["pipeline"]["params"]["p2_rounding"] == "trunc"

    def test_exception(self):
        with pytest.raises(GStereoError, match="rsgm"):
            preset_params("rsgn")
        with pytest.raises(GStereoError):
            create_pipeline("sgm", preset="nope")
        for bad in (dict(uniqueness=0), dict(subpixel_fit="cubic"), dict(right_view="left"), dict(p2_min=200),
                    dict(protect_radius=-1)):
            with pytest.raises(GStereoError):
                SGMParams(**bad)


class TestWTAOptions:
    def test_feature_equiangular_and_parabola(self):
        S = np.full((1, 2, 5), 50, np.uint16)
        S[0, 1, 1:4] = [20, 10, 15]
        par = winner_takes_all(S, True)[0][0, 1]
        equ = winner_takes_all(S, True, fit="equiangular")[0][0, 1]
        assert par == pytest.approx(2 + 5 / 30) and equ == pytest.approx(2 + 5 / 20)

    def test_feature_uniqueness(self):
        S = np.full((1, 3, 6), 500, np.uint16)
        S[0, 2, [0, 4]] = [100, 104]  # two distant near-equal minima: ambiguous at 0.95
        S[0, 1, [0, 1]] = [100, 100]  # the runner-up is the neighbour: kept
        left, right = winner_takes_all(S, False, uniqueness=0.95)
        assert np.isnan(left[0, 2]) and left[0, 1] == 0
        assert winner_takes_all(S, False, uniqueness=0.97)[0][0, 2] == 0  # 100 <= 0.97 * 104
        assert not np.isnan(winner_takes_all(S, False)[0]).any()

    def test_feature_visible_only_and_drop_zero(self):
        S = np.full((1, 3, 4), 50, np.uint16)
        S[0, :, 3] = 10  # d = 3 cheapest everywhere, but only visible from x = 3 on
        S[0, :, 0] = 20
        left, _ = winner_takes_all(S, False, visible_only=True)
        assert left[0].tolist() == [0, 0, 0]
        assert winner_takes_all(S, False)[0][0].tolist() == [3, 3, 3]
        assert np.isnan(winner_takes_all(S, False, visible_only=True, drop_zero=True)[0]).all()

    def test_feature_general_kernel_equals_fused(self):
        rng = np.random.default_rng(4)
        S = rng.integers(0, 300, (6, 20, 9)).astype(np.uint16)
        l0, r0 = wta._wta(S, S, False, True)
        l1, r1 = wta._wta_unique(S, S, False, True, False, np.float32(1.0), False, False)
        np.testing.assert_allclose(l1, l0, atol=1e-5)
        np.testing.assert_array_equal(r1, r0)

    def test_feature_lr_check_nan(self):
        left = np.array([[np.nan, 1.0, 1.0]], np.float32)
        right = np.array([[1.0, np.nan, 1.0]], np.float32)
        assert lr_check(left, right).tolist() == [[False, True, False]]

    def test_exception(self):
        S = np.zeros((2, 3, 4), np.uint16)
        with pytest.raises(GStereoError):
            winner_takes_all(S, fit="cubic")
        with pytest.raises(GStereoError):
            winner_takes_all(S, uniqueness=1.5)
