"""Hint sampling, protocols, perturbation and checks."""

import numpy as np
import pytest

from gstereo import hints as H
from gstereo.errors import GStereoError


def _gt(h=100, w=200, frac=0.3, seed=1):
    rng = np.random.default_rng(seed)
    disp = rng.uniform(1, 50, (h, w)).astype(np.float32)
    valid = np.zeros((h, w), bool)
    valid[int(h * (1 - frac)):] = True  # GT only in the lower part, like KITTI
    return np.where(valid, disp, 0), valid


def test_sample_of_gt_density_and_values():
    disp, valid = _gt()
    g, m = H.sample_from_gt(disp, valid, 0.05, seed=0)
    assert m.sum() == round(0.05 * valid.sum())
    assert not (m & ~valid).any()
    assert np.array_equal(g[m], disp[m]) and (g[~m] == 0).all()


def test_seeded_and_distinct():
    disp, valid = _gt()
    a = H.sample_from_gt(disp, valid, 0.05, seed=3)[1]
    b = H.sample_from_gt(disp, valid, 0.05, seed=3)[1]
    c = H.sample_from_gt(disp, valid, 0.05, seed=4)[1]
    assert np.array_equal(a, b) and not np.array_equal(a, c)


def test_pair_seed_is_a_stable_hash_of_seed_dataset_and_name():
    s = H.pair_seed(0, "kitti15", "000001_10")
    assert s == H.pair_seed(0, "kitti15", "000001_10") == 0xaabb91c5e9e03e5b  # same on every machine and run
    others = {H.pair_seed(1, "kitti15", "000001_10"), H.pair_seed(0, "kitti12", "000001_10"),
              H.pair_seed(0, "kitti15", "000000_10")}
    assert s not in others and len(others) == 3 and all(0 <= x < 2**64 for x in others | {s})


def test_kitti_protocol_15_percent_then_gt_only():
    disp, valid = _gt(h=300, w=400, frac=0.3)
    _, m = H.sample_from_gt(disp, valid, H.KITTI_DENSITY, 0, of="image")  # the paper's KITTI protocol
    assert not (m & ~valid).any()
    assert H.density(m, valid) == pytest.approx(0.15, abs=0.01)  # 15% of the GT area
    assert H.density(m) == pytest.approx(0.15 * 0.3, abs=0.005)


def test_density_zero_gives_empty_mask():
    disp, valid = _gt()
    for of in ("gt", "image"):
        g, m = H.sample_from_gt(disp, valid, 0.0, of=of)
        assert not m.any() and not g.any()


def test_depth_to_disparity():
    z = np.array([[10.0, 0.0, -1.0, np.inf]])
    d = H.depth_to_disparity(z, focal=721.5, baseline=0.54)
    assert d[0, 0] == pytest.approx(721.5 * 0.54 / 10.0)
    assert (d[0, 1:] == 0).all()


def test_perturb_noise_and_outliers():
    disp, valid = _gt()
    g, m = H.sample_from_gt(disp, valid, 0.2, seed=0)
    gn, _ = H.perturb(g, m, noise_std=1.0, seed=0)
    diff = (gn - g)[m]
    assert 0.8 < diff.std() < 1.2 and (gn[~m] == 0).all()
    go, _ = H.perturb(g, m, outlier_frac=0.1, max_disp=64, seed=0)
    changed = (go != g)[m].mean()
    assert changed == pytest.approx(0.1, abs=0.01)
    assert go.max() < 64


def test_check_hints_rejects_bad_values():
    m = np.ones((2, 2), bool)
    with pytest.raises(GStereoError, match="NaN"):
        H.check_hints(np.array([[1.0, np.nan], [1, 1]]), m)
    with pytest.raises(GStereoError, match="negative"):
        H.check_hints(np.array([[1.0, -2], [1, 1]]), m)
    with pytest.raises(GStereoError, match="image size"):
        H.check_hints(np.ones((2, 2)), m, shape=(3, 3))
    with pytest.raises(GStereoError, match="density"):
        H.sample_from_gt(np.ones((2, 2)), m, 1.5)
    H.check_hints(np.ones((2, 2)), m, shape=(2, 2))
