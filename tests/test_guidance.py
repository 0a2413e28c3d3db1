"""The method: modulation forms, hint resampling, gradients, guards."""

import doctest

import pytest
import torch
import torch.nn.functional as F

from gstereo import guidance as G


def _hint(g=5.0, H=3, W=4, at=(1, 2)):
    hints = torch.zeros(1, 1, H, W, dtype=torch.float64)
    valid = torch.zeros_like(hints)
    hints[0, 0, at[0], at[1]] = g
    valid[0, 0, at[0], at[1]] = 1
    return hints, valid


class TestModulationWeight:
    def test_smoke_doctest(self):
        assert doctest.testmod(G).failed == 0

    def test_feature_peak_k_at_hint_and_one_elsewhere(self):
        hints, valid = _hint(5.0)
        w = G.modulation_weight(hints, valid, torch.arange(12.0, dtype=torch.float64), k=10, c=1)
        assert w.shape == (1, 12, 3, 4)
        assert w[0, 5, 1, 2].item() == pytest.approx(10.0)
        assert w[0, :, 1, 2].argmax().item() == 5
        others = torch.ones_like(valid, dtype=torch.bool)
        others[0, 0, 1, 2] = False
        assert torch.equal(w[0][:, others[0, 0]], torch.ones(12, 11, dtype=torch.float64))

    def test_feature_subpixel_hint_between_bins(self):
        hints, valid = _hint(4.5)
        w = G.modulation_weight(hints, valid, torch.arange(10.0), k=10, c=1)
        assert w[0, 4, 1, 2] == pytest.approx(w[0, 5, 1, 2].item())
        assert w[0, 4, 1, 2].item() == pytest.approx(10 * torch.exp(torch.tensor(-0.125)).item(), rel=1e-6)

    def test_feature_dissimilarity_minimum_at_hint(self):
        hints, valid = _hint(7.0)
        w = G.modulation_weight(hints, valid, torch.arange(16.0), k=10, c=1, kind="dissimilarity")
        col = w[0, :, 1, 2]
        assert col.argmin().item() == 7 and col[7].item() == pytest.approx(0.0, abs=1e-6)
        assert col[0].item() == pytest.approx(10.0, rel=1e-4)  # far from hint: k

    def test_feature_offset_disparity_axis(self):
        hints, valid = _hint(20.0)
        disps = torch.arange(16.0, 32.0, 2.0)  # bins at 16, 18, ..., 30
        w = G.modulation_weight(hints, valid, disps, k=10, c=1)
        assert disps[w[0, :, 1, 2].argmax()].item() == 20.0

    def test_feature_no_denormals(self):
        hints, valid = _hint(0.0)
        w = G.modulation_weight(hints.float(), valid.float(), torch.arange(192.0), k=10, c=1)
        x = w[0, :, 1, 2]
        tiny = torch.finfo(torch.float32).tiny
        assert bool(((x == 0) | (x.abs() >= tiny)).all())

    def test_exception(self):
        hints, valid = _hint()
        with pytest.raises(ValueError, match="hints must be"):
            G.modulation_weight(hints[0], valid[0], torch.arange(3.0))
        with pytest.raises(ValueError, match="valid must match"):
            G.modulation_weight(hints, valid[..., :2], torch.arange(3.0))
        with pytest.raises(ValueError, match="disparities must be"):
            G.modulation_weight(hints, valid, torch.zeros(2, 2))
        with pytest.raises(ValueError, match="c must be"):
            G.modulation_weight(hints, valid, torch.arange(3.0), c=0)
        with pytest.raises(ValueError, match="kind"):
            G.modulation_weight(hints, valid, torch.arange(3.0), kind="sim")


class TestModulate:
    def test_cardinality_4d_and_5d(self):
        hints, valid = _hint(3.0)
        v4 = torch.rand(1, 8, 3, 4, dtype=torch.float64)
        v5 = torch.rand(1, 6, 8, 3, 4, dtype=torch.float64)
        o4, o5 = G.modulate(v4, hints, valid), G.modulate(v5, hints, valid)
        assert o4.shape == v4.shape and o5.shape == v5.shape
        w = G.modulation_weight(hints, valid, torch.arange(8.0, dtype=torch.float64))
        assert torch.allclose(o5, v5 * w.unsqueeze(1))
        assert torch.equal(o4[0, :, 0, 0], v4[0, :, 0, 0])  # untouched where v = 0

    def test_feature_zero_mask_bit_identical(self):
        vol = torch.randn(2, 5, 8, 6, 7)
        out = G.modulate(vol, torch.rand(2, 1, 6, 7) * 8, torch.zeros(2, 1, 6, 7))
        assert torch.equal(out, vol)

    def test_feature_inplace(self):
        hints, valid = _hint(3.0)
        vol = torch.rand(1, 8, 3, 4, dtype=torch.float64)
        ref = G.modulate(vol, hints, valid)
        out = G.modulate(vol, hints, valid, inplace=True)
        assert out.data_ptr() == vol.data_ptr() and torch.equal(out, ref)

    def test_gradcheck(self):
        hints, valid = _hint(2.3, H=2, W=3, at=(0, 1))
        vol = torch.rand(1, 2, 5, 2, 3, dtype=torch.float64, requires_grad=True)
        assert torch.autograd.gradcheck(lambda x: G.modulate(x, hints, valid, k=10, c=1), (vol,))

    def test_exception(self):
        hints, valid = _hint()
        with pytest.raises(ValueError, match="volume must be"):
            G.modulate(torch.zeros(3, 4), hints, valid)
        with pytest.raises(ValueError, match="do not match volume"):
            G.modulate(torch.zeros(1, 8, 6, 4), hints, valid)
        with pytest.raises(ValueError, match="disparities given"):
            G.modulate(torch.zeros(1, 8, 3, 4), hints, valid, disparities=torch.arange(4.0))


class TestResampleHints:
    def test_feature_average_keeps_every_hint(self):
        hints = torch.zeros(1, 1, 8, 8)
        valid = torch.zeros_like(hints)
        hints[0, 0, 1, 1], valid[0, 0, 1, 1] = 8.0, 1
        hints[0, 0, 2, 3], valid[0, 0, 2, 3] = 11.0, 1  # same 4x4 cell, 0.75 px apart at 1/4
        hints[0, 0, 5, 6], valid[0, 0, 5, 6] = 40.0, 1
        g, v = G.resample_hints(hints, valid, 4, "average")
        assert g.shape == (1, 1, 2, 2)
        assert torch.equal(v[0, 0], torch.tensor([[1.0, 0.0], [0.0, 1.0]]))
        assert g[0, 0, 0, 0].item() == pytest.approx(9.5 / 4)  # mean(8, 11) / 4
        assert g[0, 0, 1, 1].item() == pytest.approx(10.0)

    def test_feature_nearest_is_official_demo(self):
        hints = torch.arange(64.0).view(1, 1, 8, 8)
        valid = torch.zeros_like(hints)
        valid[0, 0, 4, 4] = 1
        valid[0, 0, 5, 5] = 1  # dropped by nearest sampling
        g, v = G.resample_hints(hints, valid, 4, "nearest")
        assert v.sum().item() == 1 and v[0, 0, 1, 1] == 1
        assert g[0, 0, 1, 1].item() == pytest.approx(36.0 / 4)

    def test_feature_nearest_is_the_default_and_the_demos_interpolate(self):
        """The official demo: F.upsample(hints, [H/4, W/4], mode='nearest') * valid / 4."""
        torch.manual_seed(0)
        hints = torch.rand(2, 1, 16, 24) * 50
        valid = (torch.rand_like(hints) < 0.3).float()
        g, v = G.resample_hints(hints, valid, 4)
        demo_v = F.interpolate(valid, size=(4, 6), mode="nearest")
        demo_g = F.interpolate(hints, size=(4, 6), mode="nearest") * demo_v / 4.0
        assert torch.equal(v, demo_v) and torch.allclose(g, demo_g)

    def test_feature_average_does_not_mix_a_depth_edge(self):
        hints = torch.zeros(1, 1, 4, 8)
        valid = torch.zeros_like(hints)
        for (y, x), d in {(0, 2): 40.0, (3, 0): 8.0, (3, 3): 8.0,  # cell 0: 40 vs 8 px: a depth edge
                          (1, 5): 20.0, (2, 6): 22.0}.items():  # cell 1: 2 px apart = 0.5 px at 1/4
            hints[0, 0, y, x], valid[0, 0, y, x] = d, 1
        g, v = G.resample_hints(hints, valid, 4, "average")
        assert v.flatten().tolist() == [1.0, 1.0]
        assert g[0, 0, 0, 0].item() == 10.0  # hint nearest to (0, 0): (0, 2) at distance 2, not mean 18.7 / 4
        assert g[0, 0, 0, 1].item() == pytest.approx(21.0 / 4)  # agreeing hints still average
        g, _ = G.resample_hints(hints, valid, 4, "average", spread=10.0)
        assert g[0, 0, 0, 0].item() == pytest.approx(56.0 / 3 / 4)  # edge test off: the plain mean
        hints[0, 0, 0, 2] = 12.0  # spread 4 px = exactly 1 px at 1/4: not an edge
        assert G.resample_hints(hints, valid, 4, "average")[0][0, 0, 0, 0].item() == pytest.approx(28.0 / 3 / 4)

    def test_feature_average_edge_ties_break_row_major(self):
        hints = torch.zeros(1, 1, 4, 4)
        valid = torch.zeros_like(hints)
        hints[0, 0, 0, 1], hints[0, 0, 1, 0] = 40.0, 8.0  # both at distance 1 from (0, 0)
        valid[0, 0, 0, 1] = valid[0, 0, 1, 0] = 1
        assert G.resample_hints(hints, valid, 4, "average")[0].item() == 10.0

    @pytest.mark.parametrize("mode", G.RESAMPLE_MODES)
    def test_feature_partial_cells(self, mode):
        hints = torch.full((1, 1, 5, 7), 4.0)
        g, v = G.resample_hints(hints, torch.ones_like(hints), 4, mode)
        assert g.shape == (1, 1, 2, 2) and torch.allclose(g, torch.ones_like(g))
        hints[0, 0, 4, 4] = 40.0  # the partial corner cell (pixels (4, 4..6)) starts at (4, 4)
        assert G.resample_hints(hints, torch.ones_like(hints), 4, mode)[0][0, 0, 1, 1].item() == 10.0

    def test_feature_guide_divides_c(self):
        hints = torch.zeros(1, 1, 8, 8)
        valid = torch.zeros_like(hints)
        hints[0, 0, 0, 0], valid[0, 0, 0, 0] = 8.0, 1
        vol = torch.ones(1, 6, 2, 2)
        out = G.guide(vol, hints, valid, stride=4, k=10, c=4)
        # at 1/4: g = 2, c = 1 -> weight at d = 3 is 10 * exp(-0.5)
        assert out[0, 3, 0, 0].item() == pytest.approx(10 * torch.exp(torch.tensor(-0.5)).item(), rel=1e-6)
        assert out[0, 2, 0, 0].item() == pytest.approx(10.0)

    def test_exception(self):
        hints = torch.zeros(1, 1, 4, 4)
        with pytest.raises(ValueError, match="stride"):
            G.resample_hints(hints, hints, 0)
        with pytest.raises(ValueError, match="mode must be one of nearest, average, got 'bilinear'"):
            G.resample_hints(hints, hints, 2, "bilinear")
        with pytest.raises(ValueError, match="smaller than the volume"):
            G.guide(torch.zeros(1, 4, 3, 3), hints, hints, stride=2)
