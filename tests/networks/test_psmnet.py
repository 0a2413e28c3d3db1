"""PSMNet: official checkpoint layout, volume, padding, guidance on the 4D volume, gradients."""

from __future__ import annotations

import copy
import os
from pathlib import Path

import pytest
import torch

from gstereo import guidance
from gstereo.errors import GStereoError
from gstereo.networks import create_model
from gstereo.networks.base import InputPadder, count_parameters
from gstereo.networks.psmnet import ConvBN, concat_conv3d, concat_volume, guided_correction

ROOT = Path(__file__).resolve().parents[2]
KEYS_TSV = Path(os.environ.get("GSTEREO_SHARED_REFERENCE", ROOT.parent / "shared" / "reference")) / "psmnet_checkpoint_keys.tsv"


def _pair(B=1, H=45, W=71, seed=0):
    g = torch.Generator().manual_seed(seed)
    left = torch.rand(B, 3, H, W, generator=g)
    right = torch.roll(left, -3, dims=-1)
    hints = torch.rand(B, 1, H, W, generator=g) * 40
    valid = (torch.rand(B, 1, H, W, generator=g) < 0.2).float()
    return left, right, hints, valid


@pytest.fixture(scope="module")
def tiny():
    torch.manual_seed(0)
    return create_model("psmnet-tiny", maxdisp=64).eval()


def test_keys_and_shapes_match_official_layout():
    if not KEYS_TSV.is_file():
        pytest.skip(f"official key layout not found at {KEYS_TSV}")
    ref = {}
    for line in KEYS_TSV.read_text().splitlines():
        if line.startswith("#") or not line.strip():
            continue
        key, shape = line.split("\t")
        ref[key] = tuple(int(s) for s in shape.strip("()").split(",") if s.strip())
    sd = {f"module.{k}": tuple(v.shape) for k, v in create_model("psmnet").state_dict().items()}
    assert sorted(set(ref) - set(sd)) == [] and sorted(set(sd) - set(ref)) == []
    assert {k: s for k, s in sd.items() if ref[k] != s} == {}


def test_full_model_size():
    m = create_model("psmnet")
    assert count_parameters(m) == 5_224_768
    assert len(m.state_dict()) == 514
    assert m.cfg["maxdisp"] == 192 and m.cfg["loss_weights"] == (0.5, 0.7, 1.0) and m.cfg["multiple"] == 16


def test_concat_volume_equals_official_loop():
    g = torch.Generator().manual_seed(1)
    fl, fr = torch.randn(2, 3, 4, 9, generator=g), torch.randn(2, 3, 4, 9, generator=g)
    D = 5
    ref = torch.zeros(2, 6, D, 4, 9)
    for i in range(D):  # the official construction (models/stackhourglass.py)
        ref[:, :3, i, :, i:] = fl[:, :, :, i:]
        ref[:, 3:, i, :, i:] = fr[:, :, :, : 9 - i]
    assert torch.equal(concat_volume(fl, fr, D), ref)


def test_padding_top_right_and_undone():
    p = InputPadder(45, 71, 16)
    x = torch.ones(1, 1, 45, 71)
    y = p.pad(x)
    assert y.shape == (1, 1, 48, 80)
    assert y[0, 0, :3].sum() == 0 and y[0, 0, 3:, 71:].sum() == 0 and y[0, 0, 3:, :71].all()
    assert torch.equal(p.unpad(y), x)


def test_odd_sizes_give_input_size(tiny):
    left, right, hints, valid = _pair(H=45, W=71)
    with torch.no_grad():
        assert tiny(left, right).shape == (1, 1, 45, 71)
        assert tiny(left, right, hints, valid).shape == (1, 1, 45, 71)


def test_full_psmnet_forward_odd_size():
    torch.manual_seed(0)
    m = create_model("psmnet", maxdisp=64).eval()
    left, right, hints, valid = _pair(H=33, W=50)
    with torch.no_grad():
        out = m(left, right, hints, valid)
    assert out.shape == (1, 1, 33, 50) and torch.isfinite(out).all()
    assert 0 <= out.min() and out.max() <= 63


@pytest.mark.parametrize("train,amp", [(False, False), (True, False), (False, True)])
def test_all_zero_mask_is_bit_identical_to_no_guide(train, amp):
    torch.manual_seed(0)
    m = create_model("psmnet-tiny", maxdisp=64).train(train)
    left, right, hints, _ = _pair(B=2, H=40, W=56)
    zero = torch.zeros_like(hints)
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16, enabled=amp):
        a, b = m(left, right), m(left, right, hints, zero)
        a, b = (a if train else [a]), (b if train else [b])
    assert all(torch.equal(x, y) for x, y in zip(a, b))


def test_guide_changes_output(tiny):
    left, right, hints, valid = _pair()
    with torch.no_grad():
        assert not torch.equal(tiny(left, right), tiny(left, right, hints, valid))


def test_nearest_mode_keeps_only_hints_on_the_stride_grid():
    torch.manual_seed(0)
    left, right, hints, _ = _pair(H=32, W=48)
    off = torch.zeros_like(hints)
    off[..., 5, 9] = 1  # not at (4i, 4j): the official demo's nearest sampling drops it
    outs = {}
    for mode in ("average", "nearest"):
        torch.manual_seed(0)
        m = create_model("psmnet-tiny", maxdisp=64, guide_mode=mode).eval()
        with torch.no_grad():
            outs[mode] = (m(left, right), m(left, right, hints, off))
    assert torch.equal(*outs["nearest"])
    assert not torch.equal(*outs["average"])


def test_gradient_reaches_features_through_modulated_volume():
    torch.manual_seed(0)
    m = create_model("psmnet-tiny", maxdisp=64).train()
    left, right, hints, valid = _pair(B=2, H=32, W=48)
    grads = []
    for h, v in ((None, None), (hints, valid)):
        m.zero_grad()
        outs = m(left, right, h, v)
        assert len(outs) == len(m.cfg["loss_weights"])
        sum(w * o.mean() for w, o in zip(m.cfg["loss_weights"], outs)).backward()
        grads.append(m.feature_extraction.firstconv[0][0].weight.grad.clone())
    assert all(torch.isfinite(g).all() and g.abs().sum() > 0 for g in grads)
    assert not torch.allclose(grads[0], grads[1])  # the modulation is in the graph


@pytest.mark.parametrize("mode", guidance.RESAMPLE_MODES)
def test_guided_volume_is_the_foundation_modulation(mode):
    """The 4D volume is modulated by gstereo.guidance.guide (stride 4), out of place under autograd."""
    torch.manual_seed(0)
    m = create_model("psmnet-tiny", maxdisp=64, guide_mode=mode).train()
    left, right, hints, valid = _pair(B=2, H=32, W=48)
    plain = m.cost_volume(left, right)
    guided = m.cost_volume(left, right, hints, valid, k=10.0, c=1.0)
    expected = guidance.guide(plain.detach(), hints, valid, stride=4, k=10.0, c=1.0, mode=mode)
    assert guided.shape == (2, 16, 16, 8, 12)
    torch.testing.assert_close(guided, expected)
    guided.square().mean().backward()
    assert m.feature_extraction.lastconv[2].weight.grad.abs().sum() > 0


def test_paper_defaults_nearest_and_the_demos_align_corners():
    for name in ("psmnet", "psmnet-tiny"):
        assert create_model(name).cfg["guide_mode"] == "nearest"
    full = create_model("psmnet")
    assert full.cfg["align_corners"] == "demo"
    assert (full.feature_extraction.align_corners, full._final_corners) == (False, True)
    for setting, flags in (("demo", (False, True)), (True, (True, True)), (False, (False, False))):
        m = create_model("psmnet-tiny", align_corners=setting)
        assert (m.feature_extraction.align_corners, m._final_corners) == flags


@pytest.mark.parametrize("b", [10.0, 25.3, 40.0])
def test_align_corners_moves_a_synthetic_cost_peak(b):
    """A log-Gaussian cost peak at 1/4-resolution bin b, regressed at full resolution: with the final
    trilinear upsampling aligned on corners ("demo", True) bin b lands at b * 191/47 px, without it at
    4b + 1.5 px (PyTorch's half-pixel convention), -0.86 px apart at b = 10 and +1.05 px at b = 40."""
    d = torch.arange(48.0).view(1, 1, 48, 1, 1)
    cost = (-(d - b) ** 2 / 2.0).expand(1, 1, 48, 4, 6).contiguous()
    out = {}
    for setting in ("demo", True, False):
        with torch.no_grad():
            out[setting] = create_model("psmnet", align_corners=setting).eval()._regress(cost, (16, 24))
    assert torch.equal(out["demo"], out[True])  # the placements differ only in the SPP module
    assert out["demo"].sub(b * 191 / 47).abs().max() < 0.01
    assert out[False].sub(4 * b + 1.5).abs().max() < 0.01


def test_demo_align_corners_leaves_the_spp_at_the_default():
    x = torch.rand(1, 3, 64, 96)
    feats = {}
    for setting in ("demo", True, False):
        torch.manual_seed(0)
        with torch.no_grad():
            feats[setting] = create_model("psmnet-tiny", align_corners=setting).eval().feature_extraction(x)
    assert torch.equal(feats["demo"], feats[False]) and not torch.equal(feats["demo"], feats[True])


def test_bf16_autocast_forward(tiny):
    left, right, hints, valid = _pair(H=32, W=48)
    with torch.no_grad(), torch.autocast("cpu", dtype=torch.bfloat16):
        out = tiny(left, right, hints, valid)
    assert out.shape == (1, 1, 32, 48) and torch.isfinite(out.float()).all()


def test_exceptions(tiny):
    with pytest.raises(GStereoError, match="multiple of 16"):
        create_model("psmnet-tiny", maxdisp=100)
    with pytest.raises(GStereoError, match="unknown option .channels. for psmnet-tiny"):
        create_model("psmnet-tiny", channels=3)
    with pytest.raises(GStereoError, match="guide_mode must be one of nearest, average, got 'bilinear'"):
        create_model("psmnet-tiny", guide_mode="bilinear")
    with pytest.raises(GStereoError, match="align_corners must be one of 'demo', True, False, got 'yes'"):
        create_model("psmnet", align_corners="yes")
    left = torch.rand(1, 3, 32, 48)
    with pytest.raises(ValueError, match=r"\(B, 3, H, W\)"):
        tiny(left[:, :1], left[:, :1])
    with pytest.raises(ValueError, match="must match left"):
        tiny(left, left[..., :40])
    with pytest.raises(ValueError, match="hints must be"):
        tiny(left, left, torch.zeros(1, 1, 16, 48), torch.zeros(1, 1, 16, 48))


@pytest.mark.parametrize("shape", [(1, 4, 5, 9, 4, 3), (2, 3, 4, 7, 6, 2), (1, 3, 4, 5, 12, 2), (2, 2, 1, 2, 2, 1)])
def test_concat_conv3d_is_the_convolution_of_the_volume(shape):
    B, C, H, W, D, O = shape  # D > W + 2 included: planes entirely in the masked zone
    g = torch.Generator().manual_seed(3)
    fl, fr = (torch.randn(B, C, H, W, generator=g, dtype=torch.float64) for _ in range(2))
    w = torch.randn(O, 2 * C, 3, 3, 3, generator=g, dtype=torch.float64)
    ref = torch.nn.functional.conv3d(concat_volume(fl, fr, D), w, padding=1)
    assert torch.allclose(concat_conv3d(fl, fr, w, D), ref, rtol=0, atol=1e-10)


@pytest.mark.parametrize("name,maxdisp", [("psmnet", 64), ("psmnet-tiny", 192)])
def test_optimised_inference_equals_the_plain_path(name, maxdisp):
    """Folded BatchNorm, the one-channel classifier convolution, batched features and the fused
    first 3D convolution against the plain modules (grad enabled, ``nn.Sequential`` conv + BN), in
    float64 so that a random network's amplification of float32 rounding cannot hide a wrong formula."""
    torch.manual_seed(0)
    m = create_model(name, maxdisp=maxdisp).double()
    for mod in m.modules():  # realistic BatchNorm statistics instead of the identity
        if isinstance(mod, torch.nn.modules.batchnorm._BatchNorm):
            mod.momentum = 1.0
    left, right, _, _ = _pair(B=2, H=64, W=128)
    with torch.no_grad():
        m.train()(left.double(), right.double())
    m.eval()
    plain = copy.deepcopy(m)
    for mod in plain.modules():
        if isinstance(mod, ConvBN):
            mod.__class__ = torch.nn.Sequential
    left, right = left[:1].double(), right[:1].double()
    with torch.enable_grad():
        ref = plain(left, right).detach()
    with torch.inference_mode():
        out = m(left, right)
    assert (out - ref).abs().max() < 1e-6 and ref.std() > 0.1


@pytest.mark.parametrize("transposed,stride", [(False, 1), (False, 2), (True, 2)])
def test_small_3d_convolutions_through_onednn_equal_the_plain_ones(transposed, stride):
    """One image whose C * D * H is at most 20480 (PyTorch's reference 3D kernel) convolves with its
    spatial axes reversed (oneDNN): the same convolution, up to float32 rounding."""
    from gstereo.networks.psmnet import _reference_kernel

    torch.manual_seed(0)
    C = 8
    conv = (torch.nn.ConvTranspose3d(C, C, 3, stride, padding=1, output_padding=1, bias=False) if transposed
            else torch.nn.Conv3d(C, C, 3, stride, padding=1, bias=False))
    block = ConvBN(conv, torch.nn.BatchNorm3d(C)).eval()
    block[1].running_mean.uniform_(-1, 1), block[1].running_var.uniform_(0.5, 2), block[1].weight.data.uniform_(0.5, 2)
    x = torch.randn(1, C, 12, 24, 128)
    assert _reference_kernel(x)
    with torch.no_grad():
        ref = torch.nn.Sequential.forward(block, x)
    with torch.inference_mode():
        out = block(x)
    assert out.shape == ref.shape and out.is_contiguous()
    assert torch.allclose(out, ref, rtol=1e-4, atol=1e-4)


def test_guided_correction_gives_the_convolution_of_the_guided_volume():
    torch.manual_seed(0)
    m = create_model("psmnet-tiny", maxdisp=64).eval()
    left, right, hints, _ = _pair(B=2, H=32, W=48)
    valid = (torch.rand(hints.shape, generator=torch.Generator().manual_seed(5)) < 0.03).float()
    cells, weights = m._hinted_cells(hints, valid, left.shape, 10.0, 1.0)  # nearest: few 1/4 cells hold a hint
    gain = guidance.guide(torch.ones(2, 16, 8, 12), hints, valid, stride=4, k=10.0, c=1.0, mode="nearest")
    hinted = torch.zeros(2, 8, 12, dtype=torch.bool)
    hinted[cells] = True
    assert 0 < hinted.sum() < hinted.numel() / 4
    assert torch.equal(weights, gain[cells[0], :, cells[1], cells[2]]) and bool((gain[~hinted.unsqueeze(1).expand_as(gain)] == 1).all())
    g = torch.Generator().manual_seed(6)
    fl, fr = (torch.randn(2, 8, 8, 12, generator=g, dtype=torch.float64) for _ in range(2))
    w = torch.randn(4, 16, 3, 3, 3, generator=g, dtype=torch.float64)
    ref = torch.nn.functional.conv3d(concat_volume(fl, fr, 16) * gain.double().unsqueeze(1), w, padding=1)
    out = guided_correction(concat_conv3d(fl, fr, w, 16), fl, fr, w, cells, gain[cells[0], :, cells[1], cells[2]].double())
    assert torch.allclose(out, ref, rtol=0, atol=1e-10)
