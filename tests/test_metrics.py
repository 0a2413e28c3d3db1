"""Metrics on hand-computed cases."""

import numpy as np
import pytest

from gstereo import metrics as M


def test_bad_strictly_greater_avg_d1():
    gt = np.array([[10.0, 10.0, 100.0, 50.0]])
    pred = np.array([[12.0, 13.0, 104.0, 50.5]])  # errors 2, 3, 4, 0.5
    valid = np.ones_like(gt, bool)
    c = M.error_counts(pred, gt, valid, (2, 3, 4))
    m = M.counts_to_metrics(c, (2, 3, 4))
    assert m["bad2"] == pytest.approx(50.0)  # 3 and 4 only: 2 is not > 2
    assert m["bad3"] == pytest.approx(25.0)
    assert m["bad4"] == pytest.approx(0.0)
    assert m["avg"] == pytest.approx((2 + 3 + 4 + 0.5) / 4)
    # D1: err > 3 and > 5%: only none (4 px at gt 100 is 4% -> not D1; 3 px is not > 3)
    assert m["d1"] == pytest.approx(0.0)
    c2 = M.error_counts(np.array([[14.0]]), np.array([[10.0]]), np.ones((1, 1), bool), (2,))
    assert M.counts_to_metrics(c2, (2,))["d1"] == 100.0


def test_nonfinite_predictions_count_bad_not_in_avg():
    gt = np.array([[1.0, 2.0]])
    pred = np.array([[1.0, np.nan]])
    m = M.counts_to_metrics(M.error_counts(pred, gt, np.ones_like(gt, bool), (0.5,)), (0.5,))
    assert m["bad0.5"] == 50.0 and m["avg"] == 0.0


def test_regions_all_nog_noc_occ():
    valid = np.array([[True, True, True, False]])
    noc = np.array([[True, False, True, True]])
    hint = np.array([[True, False, False, False]])
    r = M.region_masks(valid, noc, hint)
    assert r["all"].tolist() == [[True, True, True, False]]
    assert r["nog"].tolist() == [[False, True, True, False]]
    assert r["noc"].tolist() == [[True, False, True, False]]
    assert r["occ"].tolist() == [[False, True, False, False]]
    assert set(M.region_masks(valid)) == {"all", "nog"}


def test_evaluate_image_equals_error_counts_on_each_region():
    # the errors are taken once on the valid pixels and each region drawn there: the same sums, bit for bit
    rng = np.random.default_rng(0)
    gt = rng.uniform(1, 80, (30, 41)).astype(np.float32)
    pred = (gt + rng.normal(0, 4, gt.shape)).astype(np.float32)
    pred[rng.random(gt.shape) < 0.05] = np.nan
    pred[rng.random(gt.shape) < 0.01] = np.inf
    valid = (rng.random(gt.shape) < 0.6).astype(np.uint8)  # any truthy mask, as datasets give
    noc, hint = rng.random(gt.shape) < 0.8, rng.random(gt.shape) < 0.05
    th = (0.5, 2, 3)
    for n, h in ((None, None), (noc, hint), (noc, None)):
        got = M.evaluate_image(pred, gt, valid, th, n, h)
        want = {r: M.error_counts(pred, gt, m, th) for r, m in M.region_masks(valid, n, h).items()}
        assert got == want
    with pytest.raises(ValueError, match="shape mismatch"):
        M.evaluate_image(pred, gt, valid[:, 1:], th)


def test_aggregation_mean_vs_pooled():
    th = (1.0,)
    gt1, p1 = np.zeros((1, 2)), np.array([[2.0, 2.0]])  # 100% bad, 2 px
    gt2, p2 = np.zeros((1, 8)), np.zeros((1, 8))  # 0% bad
    c1 = M.evaluate_image(p1, gt1, np.ones_like(gt1, bool), th)
    c2 = M.evaluate_image(p2, gt2, np.ones_like(gt2, bool), th)
    mean = M.aggregate([c1, c2], th, "mean")["all"]
    pooled = M.aggregate([c1, c2], th, "pooled")["all"]
    assert mean["bad1"] == pytest.approx(50.0) and mean["avg"] == pytest.approx(1.0)
    assert pooled["bad1"] == pytest.approx(20.0) and pooled["avg"] == pytest.approx(0.4)
    with pytest.raises(ValueError):
        M.aggregate([c1], th, "median")


def test_exception_shape_mismatch():
    with pytest.raises(ValueError, match="shape mismatch"):
        M.error_counts(np.zeros((2, 2)), np.zeros((2, 3)), np.ones((2, 3), bool), (1,))


def test_bad_key():
    assert M.bad_key(2) == "bad2" and M.bad_key(0.5) == "bad0.5"
