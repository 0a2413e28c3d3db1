"""Virtual pattern projection (gstereo.vpp): where the paint lands, with which weights, occlusions,
seeded patterns, and VPP through the pipelines (SGM keeps the original left for its penalty)."""

from __future__ import annotations

import numpy as np
import pytest

from gstereo.errors import GStereoError
from gstereo.vpp import VPPParams, occlusion_mask, paint

H, W = 24, 48


def _pair(value=100):
    left = np.full((H, W, 3), value, np.uint8)
    return left, left.copy()


def _hint(y, x, d, shape=(H, W)):
    g = np.zeros(shape, np.float32)
    m = np.zeros(shape, bool)
    g[y, x], m[y, x] = d, True
    return g, m


class TestPaint:
    def test_no_hints_returns_equal_copies(self):
        left, right = _pair()
        vl, vr = paint(left, right, *_hint(0, 0, 0.0))
        assert (vl == left).all() and (vr == right).all() and vl is not left

    def test_subpixel_hint_lands_at_x_minus_d_with_linear_weights(self):
        left, right = _pair(0)
        g, m = _hint(10, 30, 5.25)
        p = VPPParams(wsize=1, alpha=0.4, pattern="uniform", occlusion=False)
        vl, vr = paint(left, right, g, m, p, seed=3)
        colour = np.random.default_rng(3).integers(0, 256, size=(1, 1, 1, 3))[0, 0, 0].astype(float)
        np.testing.assert_array_equal(vl[10, 30], np.floor(colour * 0.4).astype(np.uint8))
        np.testing.assert_array_equal(vr[10, 25], np.floor(colour * 0.4 * 0.75).astype(np.uint8))  # floor(x - d)
        np.testing.assert_array_equal(vr[10, 24], np.floor(colour * 0.4 * 0.25).astype(np.uint8))  # ceil(x - d)
        changed_r = np.argwhere((vr != 0).any(2))
        assert {tuple(c) for c in changed_r} <= {(10, 25), (10, 24)}

    def test_patch_is_wsize_square_shifted_by_the_hint(self):
        left, right = _pair()
        vl, vr = paint(left, right, *_hint(12, 20, 7.0), VPPParams(wsize=3, occlusion=False), seed=0)
        ys, xs = np.nonzero((vl != left).any(2))
        assert set(ys) <= {11, 12, 13} and set(xs) <= {19, 20, 21} and len(ys) >= 7
        ys, xs = np.nonzero((vr != right).any(2))
        assert set(ys) <= {11, 12, 13} and set(xs) <= {12, 13, 14}  # integer d: one write at x - d

    def test_off_image_match_paints_the_left_only(self):
        left, right = _pair()
        vl, vr = paint(left, right, *_hint(5, 3, 10.0), VPPParams(wsize=1, occlusion=False), seed=0)
        assert (vr == right).all() and (vl != left).any()

    def test_occluded_hint_leaves_the_right_untouched_and_copies_it_to_the_left(self):
        rng = np.random.default_rng(0)
        left = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
        right = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
        g = np.zeros((H, W), np.float32)
        m = np.zeros((H, W), bool)
        # a background hint (d=4) next to a foreground one (d=12) that lands 6 px away in the right view
        g[10, 20], m[10, 20] = 4.0, True
        g[10, 30], m[10, 30] = 12.0, True
        occ = occlusion_mask(g, m)
        assert occ[10, 20] and not occ[10, 30]
        only_bg = m.copy()
        only_bg[10, 30] = False
        p = VPPParams(wsize=1)
        vl, vr = paint(left, right, np.where(only_bg, g, 0), only_bg, p, seed=0)
        assert not occlusion_mask(np.where(only_bg, g, 0), only_bg).any()  # alone it is visible
        vl, vr = paint(left, right, g, m, p, seed=0)
        assert (vr[10, 16] == right[10, 16]).all()  # the occluded hint's match is not painted
        expect = np.floor(right[10, 16].astype(float) * 0.4 + left[10, 20].astype(float) * (1 - 0.4))
        np.testing.assert_array_equal(vl[10, 20], expect.astype(np.uint8))  # truncated as uint8 stores it

    def test_seeded_patterns_repeat_bit_for_bit(self):
        rng = np.random.default_rng(1)
        left = rng.integers(0, 256, (H, W, 3), dtype=np.uint8)
        g = np.where(rng.random((H, W)) < 0.1, rng.uniform(1, 10, (H, W)), 0).astype(np.float32)
        for pattern in ("random", "uniform", "histogram"):
            p = VPPParams(pattern=pattern)
            a = paint(left, left, g, g > 0, p, seed=[7, 1])
            b = paint(left, left, g, g > 0, p, seed=[7, 1])
            assert all((x == y).all() for x, y in zip(a, b)), pattern
        r1 = paint(left, left, g, g > 0, VPPParams(), seed=1)[0]
        r2 = paint(left, left, g, g > 0, VPPParams(), seed=2)[0]
        assert (r1 != r2).any()

    def test_histogram_colour_is_far_from_the_local_intensities(self):
        left = np.full((H, W, 3), 10, np.uint8)
        left[:, :, 1] = 240
        vl, _ = paint(left, left.copy(), *_hint(12, 30, 3.0), VPPParams(wsize=1, alpha=1.0, pattern="histogram"))
        assert abs(int(vl[12, 30, 0]) - 10) > 100 and abs(int(vl[12, 30, 1]) - 240) > 100

    def test_gray_images_keep_their_shape(self):
        left = np.full((H, W), 50, np.uint8)
        vl, vr = paint(left, left.copy(), *_hint(5, 20, 2.5))
        assert vl.shape == (H, W) and vr.shape == (H, W) and (vl != left).any()


class TestParams:
    @pytest.mark.parametrize("kw", [dict(wsize=4), dict(wsize=0), dict(wsize=-3), dict(alpha=1.5),
                                    dict(alpha=-0.1), dict(pattern="stripes")])
    def test_bad_values_are_one_line_errors(self, kw):
        with pytest.raises(GStereoError) as e:
            VPPParams(**kw)
        assert "\n" not in str(e.value)

    def test_unknown_option(self):
        with pytest.raises(GStereoError, match="unknown VPP option"):
            VPPParams.from_dict({"wsz": 3})


class TestPipelines:
    def test_sgm_vpp_without_hints_equals_plain_sgm(self):
        from gstereo.datasets import create_dataset
        from gstereo.pipelines import create_pipeline

        s = create_dataset("synthetic", n=1, height=48, width=96, max_disp=16)[0]
        pipe = create_pipeline("sgm")
        plain = pipe.predict(s.left, s.right, max_disp=16)
        np.testing.assert_array_equal(pipe.predict_vpp(s.left, s.right, s.left, s.right, 16), plain)
        assert pipe.vpp_inputs["adaptive P2"].startswith("original left")

    def test_sgm_penalty_reads_the_original_left(self):
        from gstereo.datasets import create_dataset
        from gstereo.pipelines import create_pipeline

        s = create_dataset("synthetic", n=1, height=48, width=96, max_disp=16)[0]
        vl, vr = paint(s.left, s.right, s.disp, s.valid & (np.random.default_rng(0).random(s.disp.shape) < 0.05))
        pipe = create_pipeline("sgm")
        a = pipe.predict_vpp(s.left, s.right, vl, vr, 16)
        b = pipe.predict(vl, vr, max_disp=16)  # penalty from the painted left instead
        assert a.shape == s.disp.shape and not np.array_equal(a, b)

    def test_run_record_says_what_each_part_saw(self, tmp_path):
        from gstereo.evaluate import RunConfig, run_id, run_split

        cfg = RunConfig(dataset="synthetic", dataset_kwargs=dict(n=1, height=48, width=96, max_disp=16),
                        model="sgm", guide="test", guidance="vpp", max_disp=16)
        rec = run_split(cfg, results_dir=tmp_path, progress=False)
        assert rec["pipeline"]["vpp_inputs"]["census"] == "VPP pair"
        assert rec["config"]["vpp"]["wsize"] == 3 and rec["config"]["vpp"]["alpha"] == 0.4
        again = run_split(cfg, results_dir=None, progress=False)
        assert again["metrics"] == rec["metrics"]  # seeded pattern: the run repeats
        base = RunConfig(dataset="synthetic", model="sgm")
        assert run_id(base) == run_id(RunConfig(dataset="synthetic", model="sgm", guidance="vpp"))  # no guide: one run
        assert run_id(cfg) != run_id(RunConfig(**{**cfg.__dict__, "guidance": "modulation", "vpp": {}}))

    def test_modulation_with_vpp_options_is_an_error(self):
        from gstereo.evaluate import RunConfig

        with pytest.raises(GStereoError, match="VPP options"):
            RunConfig(guide="test", vpp={"wsize": 5}).resolved()
