"""Census SGM: each stage on known inputs, numba == numpy oracle, synthetic accuracy, guided bars on real data."""

from __future__ import annotations

import threading
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from gstereo import hints as H
from gstereo.errors import GStereoError
from gstereo.guidance import modulation_weight
from gstereo.io import read_image, read_kitti_png, read_middlebury_calib, read_pfm
from gstereo.sgm import (
    SGMParams, aggregate, aggregate_numpy, aggregate_wta, census_transform, fill_invalid, hamming_cost,
    lr_check, modulate_cost, modulation_plan, p2_maps, sgm, sgm_from_cost, winner_takes_all,
)
from gstereo.sgm import workspace
from gstereo.sgm.workspace import aligned_empty
from tests.conftest import need


def _bad(pred, gt, valid, tau):
    return 100.0 * float(np.mean(np.abs(pred[valid] - gt[valid]) > tau))


def _random_dot_pair(h=64, w=128, seed=0):
    """Left image built from a textured right image through a known disparity map:
    background 8 px, a raised square 16 px; ``left(x) = right(x - d(x))``, except the background
    the square hides from the right camera (left x 42..49 in its rows), which gets its own texture
    (copying the square's texture there would give right pixels 34..41 two perfect matches)."""
    rng = np.random.default_rng(seed)
    right = cv2.GaussianBlur(rng.integers(0, 256, (h, w)).astype(np.float32), (3, 3), 0.8)
    disp = np.full((h, w), 8.0, np.float32)
    disp[20:44, 50:80] = 16.0
    xs = np.arange(w)[None, :] - disp
    left = np.empty_like(right)
    for y in range(h):
        left[y] = np.interp(xs[y], np.arange(w), right[y])
    left[20:44, 42:50] = cv2.GaussianBlur(rng.integers(0, 256, (24, 8)).astype(np.float32), (3, 3), 0.8)
    return left.clip(0, 255).astype(np.uint8), right.clip(0, 255).astype(np.uint8), disp


class TestCensus:
    def test_feature_known_pattern(self):
        img = np.array([[1, 5, 1], [9, 4, 0], [4, 7, 3]], np.uint8)
        code = int(census_transform(img, (3, 3))[1, 1])
        # neighbours row-major without the centre: 1 5 1 9 0 4 7 3; darker than 4 -> 1 0 1 0 1 0 0 1
        assert code == 0b10101001

    def test_feature_code_width(self):
        img = np.random.default_rng(4).integers(0, 256, (6, 9)).astype(np.uint8)
        assert census_transform(img, (5, 5)).dtype == np.uint32  # 24 neighbours: 32-bit codes
        assert census_transform(img, (7, 9)).dtype == np.uint64

    def test_feature_constant_image_is_zero(self):
        assert not census_transform(np.full((6, 7), 50, np.uint8), (5, 5)).any()

    @pytest.mark.parametrize("window", [(5, 5), (3, 3), (1, 3), (9, 7), (7, 9)])
    def test_feature_equals_the_definition(self, window):
        # the definition on an edge-padded image: neighbours row-major, the first in the highest bit
        rng = np.random.default_rng(window[0] * 10 + window[1])
        for img in (rng.integers(0, 256, (11, 23), dtype=np.uint8), rng.random((4, 3)).astype(np.float32)):
            ry, rx = window[0] // 2, window[1] // 2
            pad = np.pad(img, ((ry, ry), (rx, rx)), mode="edge")
            H, W = img.shape
            want = np.zeros((H, W), np.uint64)
            for dy in range(-ry, ry + 1):
                for dx in range(-rx, rx + 1):
                    if dy or dx:
                        bit = pad[ry + dy : ry + dy + H, rx + dx : rx + dx + W] < img
                        want = (want << np.uint64(1)) | bit.astype(np.uint64)
            np.testing.assert_array_equal(census_transform(img, window), want)

    def test_exception(self):
        with pytest.raises(GStereoError):
            census_transform(np.zeros((5, 5), np.uint8), (4, 5))
        with pytest.raises(GStereoError):
            census_transform(np.zeros((5, 5), np.uint8), (9, 9))  # 80 neighbours > 64 bits
        with pytest.raises(GStereoError):
            census_transform(np.zeros((5, 5, 3), np.uint8))


def _keep_low_bits(codes: np.ndarray, width: np.ndarray) -> np.ndarray:
    """``codes`` (H, W) with row r cut to its low ``width[r]`` bits."""
    mask = np.array([(1 << int(w)) - 1 for w in width.ravel()], dtype=np.uint64)[:, None]
    return (codes.astype(np.uint64) & mask).astype(codes.dtype)


class TestHamming:
    def test_feature_popcount(self):
        rng = np.random.default_rng(1)
        cl = rng.integers(0, 2**63, (4, 9), dtype=np.uint64)
        cr = rng.integers(0, 2**63, (4, 9), dtype=np.uint64)
        cost = hamming_cost(cl, cr, 5)
        assert cost.shape == (4, 9, 5) and cost.dtype == np.uint16
        for y, x, d in [(0, 8, 0), (3, 4, 4), (2, 6, 3)]:
            assert cost[y, x, d] == bin(int(cl[y, x]) ^ int(cr[y, x - d])).count("1")
        # x - d < 0 repeats the cost of the largest visible disparity (right column 0)
        assert (cost[1, 2, 3:] == cost[1, 2, 2]).all()

    @pytest.mark.parametrize("codes", [np.uint32, np.uint64])
    def test_feature_vectors_and_tail_equal_the_definition(self, codes):
        # D = 70: two 32-cost vectors and a scalar tail per pixel (x >= 63); row r's codes use
        # r + 1 bytes (the kernel takes as many byte planes as a row needs), the last row all of them
        rng = np.random.default_rng(3)
        width = np.array([8, 16, 24, np.iinfo(codes).bits])[:, None]
        cl, cr = (rng.integers(0, 2**63, (4, 80), dtype=np.uint64).astype(codes) * codes(2) + codes(1) for _ in range(2))
        cl, cr = (_keep_low_bits(c, width) for c in (cl, cr))
        bits = np.vectorize(lambda v: bin(int(v)).count("1"))
        for out in (None, np.empty((4, 80, 70), np.uint8)):
            cost = hamming_cost(cl, cr, 70, out)
            for x in (0, 20, 63, 64, 79):
                want = bits(cl[:, x, None] ^ cr[:, np.maximum(x - np.arange(70), 0)])
                np.testing.assert_array_equal(cost[:, x], want)

    @pytest.mark.parametrize("codes", [np.uint32, np.uint64])
    def test_feature_mirror_equals_the_flipped_swapped_pair(self, codes):
        # the right view's volume from the codes as they are, guided, with rSGM's invalid cost and edge rows
        rng = np.random.default_rng(4)
        cl, cr = (rng.integers(0, 2**24, (5, 70), dtype=np.uint64).astype(codes) for _ in range(2))
        hints = rng.uniform(0, 30, (5, 70)).astype(np.float32)
        plan = modulation_plan(hints, rng.random((5, 70)) < 0.2, 10.0, 1.0)
        for modulation, invalid, edge in ((None, None, 0), (plan, 12, 1)):
            want = hamming_cost(np.ascontiguousarray(cr[:, ::-1]), np.ascontiguousarray(cl[:, ::-1]), 40, None,
                                modulation, invalid, edge)
            np.testing.assert_array_equal(hamming_cost(cl, cr, 40, None, modulation, invalid, edge, mirror=True), want)

    def test_feature_uint8_volume_equals_uint16(self):
        # one byte a cost where they fit (sgm's default: 24 bits x k = 10), guided rows included
        rng = np.random.default_rng(2)
        cl, cr = (rng.integers(0, 2**24, (6, 30), dtype=np.uint64) for _ in range(2))
        hints = rng.uniform(0, 12, (6, 30)).astype(np.float32)
        plan = modulation_plan(hints, rng.random((6, 30)) < 0.3, 10.0, 1.0)
        for modulation, invalid in ((None, None), (plan, 12)):
            wide = hamming_cost(cl, cr, 17, None, modulation, invalid, 1)
            narrow = hamming_cost(cl, cr, 17, np.empty((6, 30, 17), np.uint8), modulation, invalid, 1)
            assert narrow.dtype == np.uint8 and wide.max() <= 240
            np.testing.assert_array_equal(narrow, wide)

    def test_exception(self):
        c = np.zeros((3, 4), np.uint64)
        with pytest.raises(GStereoError):
            hamming_cost(c, np.zeros((3, 5), np.uint64), 4)
        with pytest.raises(GStereoError):
            hamming_cost(c, c, 1)
        with pytest.raises(GStereoError, match="does not fit"):
            hamming_cost(c, c, 3, np.empty((3, 4, 3), np.uint8), invalid_cost=300)
        with pytest.raises(GStereoError, match="uint16 or uint8"):
            hamming_cost(c, c, 3, np.empty((3, 4, 3), np.int32))


class TestAggregate:
    @pytest.mark.parametrize("paths", [4, 8])
    def test_numba_equals_numpy_uint16(self, paths):
        rng = np.random.default_rng(paths)
        cost = rng.integers(0, 60, (9, 11, 7)).astype(np.uint16)
        gray = rng.integers(0, 256, (9, 11)).astype(np.uint8)
        p2 = p2_maps(gray, cost.shape[:2], 5, 40, 0.7, np.uint16)
        np.testing.assert_array_equal(aggregate(cost, 5, p2, paths), aggregate_numpy(cost, 5, p2, paths))

    @pytest.mark.parametrize("paths", [4, 8])
    def test_fused_wta_equals_two_pass(self, paths):
        rng = np.random.default_rng(10 + paths)
        cost = rng.integers(0, 30, (12, 40, 9)).astype(np.uint16)
        p2 = p2_maps(rng.integers(0, 256, (12, 40)).astype(np.uint8), cost.shape[:2], 4, 30, 0.5, np.uint16)
        left, right = winner_takes_all(aggregate(cost, 4, p2, paths), True)
        fl, fr = aggregate_wta(cost, 4, p2, paths, True)
        np.testing.assert_array_equal(fl, left)
        np.testing.assert_array_equal(fr, right)
        for dtype in (np.uint16, np.float32):  # without the right view: the same left map, no right one
            only, none = aggregate_wta(cost.astype(dtype), 4, p2.astype(dtype), paths, True, right=False)
            assert none is None
            np.testing.assert_array_equal(only, aggregate_wta(cost.astype(dtype), 4, p2.astype(dtype), paths, True)[0])

    @pytest.mark.parametrize("paths", [4, 8])
    def test_uint8_cost_equals_uint16(self, paths):
        # uint8 costs aggregate in uint16, as the same costs in uint16 do (D = 37: vectors and a tail)
        rng = np.random.default_rng(20 + paths)
        cost = rng.integers(0, 60, (7, 26, 37)).astype(np.uint16)
        p2 = p2_maps(rng.integers(0, 256, (7, 26)).astype(np.uint8), cost.shape[:2], 5, 40, 0.7, np.uint16)
        narrow = cost.astype(np.uint8)
        assert aggregate(narrow, 5, p2, paths).dtype == np.uint16
        np.testing.assert_array_equal(aggregate(narrow, 5, p2, paths), aggregate_numpy(cost, 5, p2, paths))
        for right in (True, False):
            for a, b in zip(aggregate_wta(narrow, 5, p2, paths, right=right), aggregate_wta(cost, 5, p2, paths, right=right)):
                assert (a is None and b is None) or np.array_equal(a, b)
        with pytest.raises(GStereoError, match="uint16"):
            aggregate(narrow, 5, p2.astype(np.uint8), paths)

    @pytest.mark.parametrize("dtype, align, lead", [(np.uint16, 64, 0), (np.uint16, 32, 1), (np.float32, 64, 3)])
    def test_aligned_empty(self, dtype, align, lead):
        for shape in ((3, 5, 7), (375, 40, 128)):
            a = aligned_empty(shape, dtype, align, lead)
            assert a.shape == shape and a.dtype == dtype and a.flags.c_contiguous
            assert (a.ctypes.data + lead * a.itemsize) % align == 0

    def test_workspace_buffer_is_reused_per_key_and_thread(self):
        a = workspace.buffer("t", (4, 5), np.uint16, 32, 1)
        assert workspace.buffer("t", (4, 5), np.uint16, 32, 1) is a
        assert (a.ctypes.data + a.itemsize) % 32 == 0
        b = workspace.buffer("t", (4, 6), np.uint16, 32, 1)
        assert b is not a and b.shape == (4, 6)
        seen = []
        t = threading.Thread(target=lambda: seen.append(workspace.buffer("t", (4, 6), np.uint16, 32, 1)))
        t.start(); t.join()
        assert seen[0] is not b
        workspace.clear()
        assert workspace.buffer("t", (4, 6), np.uint16, 32, 1) is not b

    def test_p2_maps_into_out(self):
        rng = np.random.default_rng(4)
        gray = rng.integers(0, 256, (9, 13)).astype(np.uint8)
        for g in (gray, None):
            out = np.full((8, 9, 13), 7, np.uint16)
            assert p2_maps(g, (9, 13), 5, 40, 0.7, np.uint16, out=out) is out
            np.testing.assert_array_equal(out, p2_maps(g, (9, 13), 5, 40, 0.7, np.uint16))
        with pytest.raises(GStereoError, match="out must be"):
            p2_maps(gray, (9, 13), 5, 40, 0.7, np.uint16, out=np.empty((8, 9, 13), np.float32))

    @pytest.mark.parametrize("paths", [4, 8])
    def test_sweeps_on_reused_scratch_repeat(self, paths):
        # the sweeps' scratch and minima are this thread's, reused: each call starts them afresh
        rng = np.random.default_rng(5)
        a, b = (rng.integers(0, 40, (11, 37, 19)).astype(np.uint8) for _ in range(2))
        p2 = p2_maps(rng.integers(0, 256, (11, 37)).astype(np.uint8), a.shape[:2], 5, 40, 0.7, np.uint16)
        first = aggregate_wta(a, 5, p2, paths)
        aggregate_wta(b, 5, p2, paths)
        aggregate(b, 5, p2, paths)
        again = aggregate_wta(a, 5, p2, paths)
        for x, y in zip(first, again):
            np.testing.assert_array_equal(x, y)
        np.testing.assert_array_equal(aggregate(a, 5, p2, paths), aggregate_numpy(a, 5, p2, paths))

    def test_numba_equals_numpy_float32(self):
        rng = np.random.default_rng(3)
        cost = rng.random((6, 10, 5)).astype(np.float32)
        p2 = p2_maps(None, cost.shape[:2], 0.1, 0.5, 0.0, np.float32)
        np.testing.assert_allclose(aggregate(cost, 0.1, p2), aggregate_numpy(cost, 0.1, p2), rtol=1e-5, atol=1e-5)

    def test_feature_single_path_smoothing(self):
        # an isolated minimum whose margin is below P1 is overruled by its 8 neighbours
        cost = np.tile(np.array([0, 9, 9], np.uint16), (7, 7, 1))
        cost[3, 3] = [5, 0, 9]
        assert cost.argmin(axis=2)[3, 3] == 1
        S = aggregate(cost, 8, p2_maps(None, cost.shape[:2], 8, 20, 0, np.uint16), 8)
        assert (S.argmin(axis=2) == 0).all()

    def test_exception(self):
        c = np.zeros((3, 4, 5), np.uint16)
        with pytest.raises(GStereoError):
            aggregate(c, 1, np.zeros((8, 3, 4), np.uint16), paths=6)
        with pytest.raises(GStereoError):
            aggregate(c, 1, np.zeros((8, 3, 4), np.float32))
        with pytest.raises(GStereoError):
            aggregate(c.astype(np.int32), 1, np.zeros((8, 3, 4), np.int32))


class TestWTAAndRefine:
    def test_feature_subpixel_and_right_view(self):
        S = np.full((1, 4, 5), 50, np.uint16)
        S[0, 3, 1:4] = [20, 10, 20]  # symmetric parabola: exactly 2
        S[0, 2, 1:4] = [20, 5, 10]  # skewed towards d=3
        left, right = winner_takes_all(S, True)
        assert left[0, 3] == 2.0 and 2.0 < left[0, 2] < 2.5
        assert right[0, 1] == 2  # right pixel 1 = left pixel 3 at d=2 (cost 10 < 20)
        assert right[0, 0] == 2  # right pixel 0 = left pixel 2 at d=2 (cost 5)
        assert winner_takes_all(S, False)[0][0, 2] == 2.0

    def test_feature_lr_and_fill(self):
        left = np.array([[1, 1, 2, 2, 9, 2]], np.float32)
        right = np.full((1, 6), 2, np.float32)
        ok = lr_check(left, right, 1.0)  # x=0 and x=4 match outside the right image
        assert ok.tolist() == [[False, True, True, True, False, True]]
        assert not lr_check(left, np.zeros((1, 6), np.float32), 1.0)[0, 2]
        filled = fill_invalid(np.array([[5, 7, 0, 3, 4]], np.float32), np.array([[1, 1, 0, 1, 1]], bool))
        assert filled.tolist() == [[5, 7, 3, 3, 4]]  # background: min of the neighbours


class TestModulation:
    def test_feature_hinted_only(self):
        rng = np.random.default_rng(0)
        cost = rng.integers(1, 25, (5, 6, 16)).astype(np.uint16)
        hints = np.zeros((5, 6), np.float32)
        mask = np.zeros((5, 6), bool)
        hints[2, 3], mask[2, 3] = 7.0, True
        out = modulate_cost(cost, hints, mask, k=10, c=1)
        assert out.dtype == cost.dtype
        assert out[2, 3, 7] < cost[2, 3, 7] and out[2, 3, 7] == 0  # Eq. 4: weight 0 at d = g
        assert out[2, 3, 15] > cost[2, 3, 15]  # far bins amplified by about k
        untouched = ~mask
        np.testing.assert_array_equal(out[untouched], cost[untouched])
        w = modulation_weight(torch.tensor([[[[7.0]]]]), torch.ones(1, 1, 1, 1), torch.arange(16.0),
                              10, 1, "dissimilarity").flatten().numpy()
        np.testing.assert_array_equal(out[2, 3], np.rint(cost[2, 3] * w).astype(np.uint16))

    @pytest.mark.parametrize("k, c", [(10, 1), (100, 0.3), (2.5, 10)])
    def test_windowed_weights_equal_the_dense_formula(self, k, c):
        """Only bins within 7 c of a hint get the Gaussian; the others get k: the result equals
        Eq. 4 evaluated on every bin, bit for bit (hints at 0, between bins and near D included)."""
        rng = np.random.default_rng(3)
        cost = rng.integers(0, 25, (6, 40, 64)).astype(np.uint16)
        hints = (rng.random((6, 40)) * 66 - 1).clip(0).astype(np.float32)
        hints[0, :4] = [0.0, 0.5, 63.0, 63.75]
        mask = rng.random((6, 40)) < 0.5
        mask[0, :4] = True
        out = modulate_cost(cost, hints, mask, k=k, c=c)
        ys, xs = np.nonzero(mask)
        w = modulation_weight(torch.from_numpy(hints[ys, xs]).view(1, 1, 1, -1), torch.ones(1, 1, 1, len(ys)),
                              torch.arange(64.0), k, c, "dissimilarity")[0, :, 0].t().numpy()
        want = np.clip(np.rint(cost[ys, xs].astype(np.float32) * w), 0, 65535).astype(np.uint16)
        np.testing.assert_array_equal(out[ys, xs], want)

    def test_feature_density_zero_equals_unguided(self):
        left, right, _ = _random_dot_pair(seed=4)
        base = sgm(left, right, 32)
        empty = np.zeros(left.shape, bool)
        np.testing.assert_array_equal(sgm(left, right, 32, np.zeros(left.shape, np.float32), empty), base)
        np.testing.assert_array_equal(sgm(left, right, 32, None, None), base)


class TestSGM:
    def test_feature_synthetic_bad1(self):
        left, right, disp = _random_dot_pair()
        pred = sgm(left, right, 32, params=SGMParams(P1=7, P2=100))
        assert pred.shape == disp.shape and pred.dtype == np.float32 and np.isfinite(pred).all()
        # skip the left border (no match) and the 2 px around the depth edges
        edges = cv2.dilate((cv2.Laplacian(disp, cv2.CV_32F) != 0).astype(np.uint8), np.ones((5, 5), np.uint8)) > 0
        valid = ~edges
        valid[:, :32] = False
        assert _bad(pred, disp, valid, 1.0) < 1.0

    def test_feature_from_cost_float(self):
        left, right, disp = _random_dot_pair(seed=2)
        from gstereo.sgm import census_cost

        gray, cost = census_cost(left, right, 32)
        a = sgm_from_cost(cost, SGMParams(), gray)
        b = sgm_from_cost(cost.astype(np.float32), SGMParams(), gray)
        assert np.mean(np.abs(a - b) < 1e-3) > 0.99  # same algorithm in both dtypes

    def test_exception(self):
        img = np.zeros((10, 20), np.uint8)
        with pytest.raises(GStereoError):
            sgm(img, np.zeros((10, 21), np.uint8), 8)
        with pytest.raises(GStereoError):
            sgm(img, img, 40)
        with pytest.raises(GStereoError):
            SGMParams(P1=10, P2=5)
        with pytest.raises(GStereoError):
            sgm_from_cost(np.zeros((10, 20, 4), np.uint16), SGMParams(adaptive_p2=True))

    def test_pipeline_registered(self):
        from gstereo.pipelines import create_pipeline

        p = create_pipeline("sgm", P1=5, census=[5, 5])
        assert p.describe()["params"]["P1"] == 5
        left, right, _ = _random_dot_pair(seed=5)
        np.testing.assert_array_equal(p.predict(left, right, max_disp=32),
                                      sgm(left, right, 32, params=SGMParams(P1=5)))
        with pytest.raises(GStereoError):
            create_pipeline("sgm", p1=5)


def test_kitti2015_guided_bad3(shared_data):
    root = need(shared_data, "kitti2015/training")
    bad0 = bad1 = 0.0
    for frame in ("000000_10", "000001_10"):
        left = read_image(need(root, f"image_2/{frame}.png"))
        right = read_image(need(root, f"image_3/{frame}.png"))
        gt, valid = read_kitti_png(need(root, f"disp_occ_0/{frame}.png"))
        hints, mask = H.sample_from_gt(gt, valid, H.KITTI_DENSITY, 0, of="image")
        bad0 += _bad(sgm(left, right, 128), gt, valid, 3.0)
        bad1 += _bad(sgm(left, right, 128, hints, mask, k=10, c=1), gt, valid, 3.0)
    assert bad1 <= 0.55 * bad0, (bad0 / 2, bad1 / 2)  # issue 8 target


def test_middlebury_motorcycle_guided_bad2(shared_data):
    root = need(shared_data, "middlebury2014/trainingQ/Motorcycle")
    left, right = read_image(need(root, "im0.png")), read_image(need(root, "im1.png"))
    gt = read_pfm(need(root, "disp0GT.pfm"))
    valid = np.isfinite(gt)
    gt[~valid] = 0
    ndisp = int(read_middlebury_calib(need(root, "calib.txt"))["ndisp"])  # 70
    hints, mask = H.sample_from_gt(gt, valid, 0.05, seed=0)
    bad0 = _bad(sgm(left, right, ndisp), gt, valid, 2.0)
    bad1 = _bad(sgm(left, right, ndisp, hints, mask, k=10, c=1), gt, valid, 2.0)
    assert bad1 <= 0.65 * bad0, (bad0, bad1)  # issue 8 target


class TestRSGMOptions:
    """The options ``preset=rsgm`` is made of, one at a time."""

    def test_feature_census_wrap_reads_the_neighbouring_rows(self):
        gray = np.arange(5 * 6, dtype=np.uint8).reshape(5, 6) * 7 % 251
        rep, wrap = census_transform(gray, (3, 3)), census_transform(gray, (3, 3), "wrap")
        np.testing.assert_array_equal(rep[:, 1:-1], wrap[:, 1:-1])
        assert (rep[1:-1, 0] != wrap[1:-1, 0]).any()
        with pytest.raises(GStereoError, match="border"):
            census_transform(gray, (3, 3), "mirror")

    def test_feature_invalid_cost_and_edge_rows(self):
        rng = np.random.default_rng(0)
        c = census_transform(rng.integers(0, 256, (6, 10)).astype(np.uint8))
        plain = hamming_cost(c, c, 4)
        fixed = hamming_cost(c, c, 4, invalid_cost=12, edge_rows=2)
        assert (fixed[:2] == 12).all() and (fixed[-2:] == 12).all()
        assert fixed[2, 0, 1:].tolist() == [12, 12, 12] and fixed[2, 0, 0] == plain[2, 0, 0]
        np.testing.assert_array_equal(fixed[2:-2, 3:], plain[2:-2, 3:])

    def test_feature_truncated_modulation(self):
        cost = np.full((1, 2, 6), 7, np.uint16)
        g, m = np.full((1, 2), 2.3, np.float32), np.ones((1, 2), bool)
        near, trunc = modulate_cost(cost, g, m), modulate_cost(cost, g, m, rounding="trunc")
        w = 10 * (1 - np.exp(-(np.arange(6) - 2.3) ** 2 / 2))
        np.testing.assert_array_equal(trunc[0, 0], np.trunc(7 * w))
        np.testing.assert_array_equal(near[0, 0], np.rint(7 * w))

    def test_feature_speckles_and_option_errors(self):
        from gstereo.sgm import SGMParams, speckles

        disp = np.full((20, 20), 5.0, np.float32)
        disp[3:5, 3:5] = 40.0  # a 4-pixel island
        spots = speckles(disp, np.ones_like(disp, bool), 10, 1)
        assert spots.sum() == 4 and spots[3:5, 3:5].all()
        with pytest.raises(GStereoError, match="refine_order"):
            SGMParams(refine_order="later")
        with pytest.raises(GStereoError, match="invalid_cost"):
            SGMParams(invalid_cost=-1)
        with pytest.raises(GStereoError, match="p2_rounding"):
            SGMParams(p2_rounding="floor")


def test_flip_mirrors_every_layout():
    # the right view runs on mirrored images: cv2.flip where OpenCV takes the array, numpy elsewhere
    from gstereo.sgm import _flip

    rng = np.random.default_rng(0)
    rgb = rng.integers(0, 255, (5, 7, 3)).astype(np.uint8)
    for a in (rgb, rgb[:, 1:], rgb[..., 0], rng.random((5, 7)).astype(np.float32), rng.random((5, 7, 1)).astype(np.float32),
              rng.random((5, 7)), np.zeros((5, 7), bool), rng.integers(0, 9, (5, 7)).astype(np.uint16),
              rng.integers(0, 2**32, (5, 7), dtype=np.uint64).astype(np.uint32)):  # the top bit too
        f = _flip(a)
        assert f.dtype == a.dtype and f.flags.c_contiguous
        np.testing.assert_array_equal(f, a[:, ::-1])


@pytest.mark.parametrize("module", ["aggregate", "cost"])
def test_cached_kernels_name_their_sources(module):
    # numba's cache of a file's functions follows that file's text alone: the kernels they inline
    # from other files must be named there by digest, so that an edit there recompiles them
    import hashlib
    import importlib

    mod = importlib.import_module(f"gstereo.sgm.{module}")
    for name, digest in mod.KERNEL_SOURCES.items():
        have = hashlib.sha256((Path(mod.__file__).parent / name).read_bytes()).hexdigest()[:16]
        assert have == digest, f"{name} changed: set {module}.py's KERNEL_SOURCES[{name!r}] to {have!r}"


_WIDTH_CHECK = """
import numpy as np
from gstereo.sgm import aggregate, aggregate_numpy, aggregate_wta, p2_maps, simd, winner_takes_all
rng = np.random.default_rng(3)
for D in (37, 64):
    for dtype, hi in ((np.uint8, 200), (np.uint16, 3000), (np.float32, 3000)):
        C = rng.integers(0, hi, (9, 23, D)).astype(dtype)
        gray = rng.integers(0, 255, (9, 23)).astype(np.uint8)
        p2 = p2_maps(gray, C.shape[:2], 7, 90, 1.0, np.float32 if dtype == np.float32 else np.uint16)
        for paths in (4, 8):
            S = aggregate(C, 7, p2, paths)
            np.testing.assert_array_equal(S, aggregate_numpy(C, 7, p2, paths))
            for got, want in zip(aggregate_wta(C, 7, p2, paths, True), winner_takes_all(S, True)):
                np.testing.assert_array_equal(got, want)
print(simd.VECTOR_BYTES)
"""


def test_sweeps_give_the_oracle_with_256_bit_vectors_too(tmp_path):
    """The sweeps take 512-bit vectors where the CPU has AVX-512BW: compiled in a subprocess for an AVX2
    CPU (Haswell), their 256-bit vectors give the oracle's sums and the two-pass WTA (uint8, uint16 and
    float32 costs, D with and without a tail)."""
    import os
    import subprocess
    import sys

    from gstereo.sgm import simd

    if simd.VECTOR_BYTES == 32:
        pytest.skip("this CPU takes 256-bit vectors already: the rest of the suite tests them")
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CPU_FEATURES"}
    env.update(NUMBA_CPU_NAME="haswell", NUMBA_CACHE_DIR=str(tmp_path))
    out = subprocess.run([sys.executable, "-c", _WIDTH_CHECK], env=env, capture_output=True, text=True, timeout=600)
    assert out.returncode == 0, out.stderr[-3000:]
    assert out.stdout.strip() == "32"
