"""The procedural ``synthetic`` dataset: determinism, exact geometry, occlusion, domains."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from gstereo.datasets import create_dataset, list_datasets
from gstereo.datasets.synthetic import Layer, _box_sdf, generate, render
from gstereo.errors import GStereoError
from gstereo.hints import sample_from_gt


def _warp_right(sample) -> np.ndarray:
    """The right image sampled at x - GT disparity: (H, W, 3) float32, the left view if GT is right."""
    h, w = sample.disp.shape
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float32)
    return cv2.remap(sample.right.astype(np.float32), xs - sample.disp, ys, cv2.INTER_LINEAR)


def _interior(sample) -> np.ndarray:
    """Non-occluded pixels at least 2 px away from depth edges and occlusions."""
    gy, gx = np.gradient(sample.disp)
    bad = ((np.abs(gx) > 0.5) | (np.abs(gy) > 0.5) | ~sample.noc).astype(np.uint8)
    return ~(cv2.dilate(bad, np.ones((5, 5), np.uint8)) > 0)


class TestSyntheticDataset:
    def test_smoke_registered(self):
        assert "synthetic" in list_datasets()
        ds = create_dataset("synthetic", n=3, root=None, split="train")
        assert len(ds) == 3 and len(set(ds.names())) == 3

    def test_cardinality(self):
        ds = create_dataset("synthetic", n=2, height=64, width=160, max_disp=32)
        s = ds[0]
        assert s.left.shape == s.right.shape == (64, 160, 3)
        assert s.left.dtype == s.right.dtype == np.uint8
        assert s.disp.shape == (64, 160) and s.disp.dtype == np.float32
        assert s.valid.dtype == bool and s.valid.all()
        assert s.noc.dtype == bool and s.noc.shape == (64, 160)
        assert s.max_disp == 32
        assert 0 < s.disp.min() and s.disp.max() < 32
        assert s.calib["focal"] > 0 and s.calib["baseline"] > 0

    def test_deterministic(self):
        a = create_dataset("synthetic", n=2, height=64, width=128, max_disp=24, seed=5)
        b = create_dataset("synthetic", n=2, height=64, width=128, max_disp=24, seed=5)
        for x, y in ((a[0], b[0]), (a[1], b[1])):
            assert np.array_equal(x.left, y.left) and np.array_equal(x.right, y.right)
            assert np.array_equal(x.disp, y.disp) and np.array_equal(x.noc, y.noc)
        assert not np.array_equal(a[0].disp, a[1].disp)
        c = create_dataset("synthetic", n=1, height=64, width=128, max_disp=24, seed=6)
        assert not np.array_equal(a[0].left, c[0].left)

    def test_splits_disjoint(self):
        kw = dict(n=2, height=48, width=96, max_disp=16, seed=0)
        train = create_dataset("synthetic", split="train", **kw)
        test = create_dataset("synthetic", split="test", **kw)
        assert not set(train.names()) & set(test.names())
        assert not np.array_equal(train[0].left, test[0].left)

    def test_exception(self):
        with pytest.raises(GStereoError, match="split"):
            create_dataset("synthetic", split="val")
        with pytest.raises(GStereoError, match="domain"):
            create_dataset("synthetic", domain="sim")
        with pytest.raises(GStereoError, match="n >= 1"):
            create_dataset("synthetic", n=0)
        with pytest.raises(GStereoError, match="max_disp"):
            generate(0, height=32, width=32, max_disp=40)

    def test_depth_disparity_consistent(self):
        s = generate(1, height=48, width=96, max_disp=16)
        depth = s.calib["focal"] * s.calib["baseline"] / s.disp
        assert np.allclose(s.calib["focal"] * s.calib["baseline"] / depth, s.disp, rtol=1e-5)
        hints, mask = sample_from_gt(s.disp, s.valid, 0.05, seed=0)
        assert abs(mask.mean() - 0.05) < 0.005 and np.all(hints[mask] > 0)


class TestSyntheticGeometry:
    def test_feature_photometric_consistency(self):
        """Warping the right view by GT reproduces the left view on visible pixels; GT+3 does not."""
        errs, shifted = [], []
        for i in range(3):
            s = generate((0, 0, 0, i))
            m = _interior(s)
            assert m.mean() > 0.3
            left = s.left.astype(np.float32)
            errs.append(np.abs(_warp_right(s) - left).mean(-1)[m])
            s.disp = s.disp + 3.0
            shifted.append(np.abs(_warp_right(s) - left).mean(-1)[m])
        err = np.concatenate(errs)
        assert err.mean() < 1.0, err.mean()
        assert np.percentile(err, 99) < 6.0
        assert np.concatenate(shifted).mean() > 4 * err.mean()

    def test_feature_occlusion_band(self):
        """A fronto-parallel box at d=30 over a background at d=10 hides 20 px on its left."""
        flat = lambda x, y: np.full(x.shape, 0.5, np.float32)[..., None] * np.ones(3, np.float32)  # noqa: E731
        bg = Layer((0.0, 0.0, 10.0), lambda x, y: np.full(x.shape, -1e3, np.float32), flat, "background")
        box = Layer((0.0, 0.0, 30.0), _box_sdf(129.5, 31.5, 30.0, 20.0, 0.0), flat, "box", (99, 11, 160, 52))
        out = render([bg, box], 64, 200)
        disp, noc = out["disp"], out["noc"]
        row = 31
        assert np.all(disp[row, 100:160] == 30) and np.all(disp[row, 99] == 10) and np.all(disp[row, 160] == 10)
        assert np.array_equal(np.flatnonzero(~noc[row]), np.r_[0:10, 80:100])
        assert noc[0].sum() == 200 - 10  # rows without the box: only the out-of-frame strip
        assert np.all(noc[row, 100:160])  # the front box is fully visible

    def test_feature_slanted_plane_exact(self):
        """A slanted background: right view maps back exactly through x_l = (x_r + b*y + c)/(1 - a)."""
        bg = Layer((0.05, 0.02, 4.0), lambda x, y: np.full(x.shape, -1e3, np.float32),
                   lambda x, y: np.stack([np.sin(x / 3.0) * 0.4 + 0.5] * 3, -1).astype(np.float32), "background")
        out = render([bg], 32, 128)
        ys, xs = np.mgrid[0:32, 0:128].astype(np.float32)
        assert np.allclose(out["disp"], 0.05 * xs + 0.02 * ys + 4.0, atol=1e-4)
        xr = xs - out["disp"]  # the left pixel's position in the right view, texture must agree
        expect = np.sin(bg.left_x(xr, ys) / 3.0) * 0.4 + 0.5
        assert np.allclose(expect, out["left"][..., 0], atol=1e-5)
        assert np.array_equal(out["noc"], xr >= -0.5)


class TestSyntheticDomains:
    def test_feature_target_differs(self):
        """The target domain is muted, noisier and photometrically inconsistent between views."""
        stats = {}
        for dom in ("source", "target"):
            sat, resid = [], []
            for s in create_dataset("synthetic", n=3, domain=dom, height=96, width=192, max_disp=32):
                hsv = cv2.cvtColor(s.left, cv2.COLOR_RGB2HSV)
                sat.append(hsv[..., 1].mean())
                resid.append(np.abs(_warp_right(s) - s.left).mean(-1)[_interior(s)].mean())
                assert s.extra["domain"] == dom
            stats[dom] = (np.mean(sat), np.mean(resid))
        assert stats["target"][0] < 0.7 * stats["source"][0]
        assert stats["target"][1] > 3 * stats["source"][1]


def test_rendered_pairs_are_cached_and_copied(monkeypatch):
    """A pair is rendered once per process; each read is a copy, so a caller that writes into it
    changes nothing for the next; beyond the byte budget the oldest pairs are dropped."""
    from gstereo.datasets import synthetic

    monkeypatch.setattr(synthetic, "_RENDERED", synthetic.OrderedDict())
    monkeypatch.setattr(synthetic, "_RENDERED_BYTES", [0])
    calls = []
    real = synthetic.generate
    monkeypatch.setattr(synthetic, "generate", lambda *a: calls.append(a) or real(*a))
    ds = create_dataset("synthetic", n=3, height=32, width=64, max_disp=16, seed=5)
    a = ds[0]
    a.left[:] = 0
    b = ds[0]
    assert len(calls) == 1 and b.left.any() and np.array_equal(b.disp, real(*calls[0]).disp)
    one = synthetic._nbytes(b)
    monkeypatch.setattr(synthetic, "CACHE_BYTES", 2 * one)
    ds[1], ds[2], ds[0]
    assert len(calls) == 4 and len(synthetic._RENDERED) == 2  # pair 0 had left the cache
    assert synthetic._RENDERED_BYTES[0] == sum(map(synthetic._nbytes, synthetic._RENDERED.values())) == 2 * one
