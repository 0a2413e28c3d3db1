"""iResNet-i2 and iresnet-tiny: shapes, train outputs, gradients through the guided correlation,
no-guide bit identity."""

from __future__ import annotations

import pytest
import torch

import gstereo.networks.iresnet as iresnet_mod
from gstereo.networks import create_model, list_models
from gstereo.errors import GStereoError
from gstereo.networks.iresnet import correlation1d, disparity_channels, warp


def _pair(B=1, H=37, W=70, seed=0):
    g = torch.Generator().manual_seed(seed)
    return torch.rand(B, 3, H, W, generator=g), torch.rand(B, 3, H, W, generator=g)


def _hints(B, H, W, seed=1, density=0.05):
    g = torch.Generator().manual_seed(seed)
    valid = (torch.rand(B, 1, H, W, generator=g) < density).float()
    return torch.rand(B, 1, H, W, generator=g) * 60 * valid, valid


class TestIResNet:
    def test_registry(self):
        assert {"iresnet", "iresnet-tiny"} <= set(list_models("iresnet*"))
        m = create_model("iresnet-tiny", refine_iters=1)
        assert m.cfg["refine_iters"] == 1 and m.cfg["multiple"] == 64 and m.cfg["corr_disp"] == 40

    @pytest.mark.parametrize("name", ["iresnet-tiny", "iresnet"])
    def test_cardinality_odd_sizes(self, name):
        torch.manual_seed(0)
        m = create_model(name).eval()
        left, right = _pair(1, 37, 70)
        with torch.no_grad():
            out = m(left, right)
        assert out.shape == (1, 1, 37, 70) and torch.isfinite(out).all()

    def test_train_outputs(self):
        torch.manual_seed(0)
        m = create_model("iresnet-tiny").train()
        left, right = _pair(2, 64, 100)
        outs = m(left, right)
        assert isinstance(outs, list) and len(outs) == len(m.cfg["loss_weights"]) == 10
        assert all(o.shape == (2, 1, 64, 100) for o in outs)

    def test_gradient_through_guided_correlation(self, monkeypatch):
        torch.manual_seed(0)
        m = create_model("iresnet-tiny").train()
        seen, original = {}, iresnet_mod.guide

        def spy(volume, *args, **kw):
            volume.retain_grad()
            seen["in"] = volume
            return original(volume, *args, **kw)

        monkeypatch.setattr(iresnet_mod, "guide", spy)
        left, right = _pair(2, 64, 128)
        hints, valid = _hints(2, 64, 128)
        outs = m(left, right, hints, valid)
        sum(w * o.abs().mean() for w, o in zip(m.cfg["loss_weights"], outs)).backward()
        g = seen["in"].grad
        assert g is not None and torch.isfinite(g).all() and g.abs().sum() > 0
        assert m.stem.conv1[0].weight.grad.abs().sum() > 0
        assert m.stem.conv2[0].weight.grad.abs().sum() > 0

    def test_no_guide_bit_identical(self):
        torch.manual_seed(0)
        m = create_model("iresnet-tiny").eval()
        left, right = _pair(1, 40, 90)
        zeros = torch.zeros(1, 1, 40, 90)
        with torch.no_grad():
            a = m(left, right)
            b = m(left, right, torch.full_like(zeros, 7.0), zeros)
            c = m(left, right, *_hints(1, 40, 90))
        assert torch.equal(a, b)
        assert not torch.equal(a, c)

    @pytest.mark.parametrize("name", ["iresnet-tiny", "iresnet"])
    def test_correlation_channels_as_caffe(self, name):
        m = create_model(name)
        assert m.cfg["guide_mode"] == "nearest"
        assert m.des.conv3[0].in_channels == 81 + m.des.redir[0].out_channels  # corr: displacements -40..40
        assert m.drs.conv1b[0].in_channels == m.drs.conv1[0].out_channels + 41  # corr_mini: -20..20

    @pytest.mark.parametrize("mode", ["nearest", "average"])
    def test_feature_shifted_pair_peaks_and_is_modulated_at_the_true_disparity(self, mode):
        """1/4-resolution features of a pair shifted by d: the correlation peaks in channel 40 - d, the
        channel of disparity d, and hints of 4d full-resolution px modulate exactly that channel (weight
        k); the 40 negative-displacement channels are damped with the whole volume (the paper's, default)
        or keep weight 1 (``guide_channels=nonnegative``)."""
        torch.manual_seed(0)
        m = create_model("iresnet-tiny", guide_mode=mode, guide_channels="nonnegative").eval()
        whole = create_model("iresnet-tiny", guide_mode=mode).eval()
        assert whole.cfg["guide_channels"] == "all"
        d = 7
        left = torch.randn(1, 32, 16, 128)
        right = torch.roll(left, -d, dims=-1)  # right(x - d) = left(x)
        corr = correlation1d(left, right, 40)
        assert corr.shape == (1, 81, 16, 128)
        inner = corr[0, :, :, 40 : 128 - 40 - d]  # x +- 40 inside the map, no wrapped column
        assert inner.shape == (81, 16, 41) and (inner.argmax(0) == 40 - d).all()
        hints = torch.full((1, 1, 64, 512), 4.0 * d)
        with torch.no_grad():
            weight = m.guide_correlation(corr, hints, torch.ones_like(hints), k=10.0, c=1.0) / corr
        w = weight[0][:, :, 40 : 128 - 40 - d]
        assert (w.argmax(0) == 40 - d).all()
        assert torch.allclose(w[40 - d], torch.full_like(w[0], 10.0))
        assert torch.equal(w[41:], torch.ones_like(w[41:]))
        with torch.no_grad():
            w_all = (whole.guide_correlation(corr, hints, torch.ones_like(hints), k=10.0, c=1.0) / corr)[0][:, :, 40 : 128 - 40 - d]
        assert torch.allclose(w_all[:41], w[:41])  # the disparity channels alike
        # channel 40 + j holds disparity -j: weight 10 exp(-(-j - d)^2 / (2 (1/4)^2)), ~0 for every j >= 1
        assert float(w_all[41:].max()) < 1e-20
        with pytest.raises(GStereoError, match="guide_channels"):
            create_model("iresnet-tiny", guide_channels="some")

    def test_exception(self):
        with pytest.raises(GStereoError, match="guide_mode must be one of nearest, average, got 'bilinear'"):
            create_model("iresnet", guide_mode="bilinear")
        with pytest.raises(GStereoError, match="unknown option .align_corners. for iresnet-tiny"):
            create_model("iresnet-tiny", align_corners=True)
        m = create_model("iresnet-tiny").eval()
        left, right = _pair(1, 32, 64)
        with pytest.raises(ValueError, match="hints"):
            m(left, right, torch.zeros(1, 1, 16, 64), torch.zeros(1, 1, 16, 64))


class TestCorrelationAndWarp:
    def test_feature(self):
        """Caffe's Correlation1D layout: channel c correlates L(x) with R(x + c - max_disp)."""
        torch.manual_seed(0)
        l, r = torch.randn(1, 4, 3, 10), torch.randn(1, 4, 3, 10)
        c = correlation1d(l, r, 5)
        assert c.shape == (1, 11, 3, 10)
        assert torch.allclose(c[0, 3, :, 7], (l[0, :, :, 7] * r[0, :, :, 5]).mean(0))  # disparity 2
        assert torch.allclose(c[0, 8, :, 1], (l[0, :, :, 1] * r[0, :, :, 4]).mean(0))  # displacement +3
        assert (c[0, 2, :, :3] == 0).all() and (c[0, 8, :, 7:] == 0).all()  # zero padding, both sides
        assert disparity_channels(5).tolist() == [5.0, 4.0, 3.0, 2.0, 1.0, 0.0]
        # warping right by an integer disparity shifts it: W(R, 2)(x) = R(x - 2)
        w = warp(r, torch.full((1, 1, 3, 10), 2.0))
        assert torch.allclose(w[..., 2:], r[..., :-2], atol=1e-5)

    @pytest.mark.parametrize("W,md", [(10, 5), (3, 5), (23, 2), (40, 4)])
    def test_matches_the_definition(self, W, md):
        """The tiled-GEMM correlation equals the definition, a loop over displacements, for widths
        below, at and between multiples of the tile; its gradients pass gradcheck (float64)."""
        torch.manual_seed(W)
        l = torch.randn(2, 3, 4, W, dtype=torch.float64, requires_grad=True)
        r = torch.randn(2, 3, 4, W, dtype=torch.float64, requires_grad=True)
        want = torch.zeros(2, 2 * md + 1, 4, W, dtype=torch.float64)
        for c in range(2 * md + 1):
            for x in range(W):
                if 0 <= x + c - md < W:
                    want[:, c, :, x] = (l[:, :, :, x] * r[:, :, :, x + c - md]).mean(1)
        assert torch.allclose(correlation1d(l, r, md), want, atol=1e-12)
        assert torch.autograd.gradcheck(lambda a, b: correlation1d(a, b, md), (l, r))


def test_feature_msra_init_matches_caffe_filler():
    """Every (de)convolution: weights ~ N(0, sqrt(2 / fan_in)), zero biases (Caffe ``msra``)."""
    import math

    net = create_model("iresnet-tiny")
    convs = [m for m in net.modules() if isinstance(m, (torch.nn.Conv2d, torch.nn.ConvTranspose2d))]
    big = max(convs, key=lambda m: m.weight.numel())
    w = big.weight.detach()
    fan_in = w.numel() // w.shape[0]  # Caffe's MSRAFiller (= PyTorch's fan_in for conv and deconv)
    assert float(w.std()) == pytest.approx(math.sqrt(2.0 / fan_in), rel=0.1)
    assert all(m.bias is None or float(m.bias.detach().abs().max()) == 0.0 for m in convs)
