"""iResNet-i2 (Liang et al., "Learning for Disparity Estimation through Feature Constancy",
CVPR 2018) in PyTorch, rebuilt layer by layer from the Caffe deploy file of the original
(leonzfa/iResNet, models/model/deploy_iresnet.tpl.prototxt); no public PyTorch port exists and no
weights are converted. The guided stereo modulation acts on the 1/4-resolution correlation
(similarity form; hints brought there by :func:`gstereo.guidance.guide` with stride 4).

Follows the Caffe original:
- stem: conv1 7x7/2 (64), conv2 5x5/2 (128), weights shared by both views, LeakyReLU(0.1);
  deconvolutions (4x4/2 and 8x8/4, 32 maps) bring both to full resolution and separate 1x1
  convolutions per view fuse them into the multi-scale shared features (``up_conv1a2a/1b2b``);
- ``Correlation1D`` of conv2a/conv2b at 1/4 resolution, max displacement 40 in both directions
  (the prototxt sets no ``single_direction``, default 0): 81 channels in Caffe's order, channel c
  = displacement c - 40 of the right map, so channels 40..0 hold disparities 0..40 at 1/4
  (0..160 px at full resolution) and channels 41..80 the negative ones; mean over feature
  channels, no activation, concatenated with conv_redir (1x1, 64). The guided modulation
  (similarity form) weights the whole volume, as the paper's Sec. 3 writes it for an
  H x W x (2D+1) correlation: every channel with its signed disparity, so at a hinted pixel the
  negative-disparity channels are damped to ~0 (``guide_channels=all``, the default);
  ``guide_channels=nonnegative`` weights only the 41 disparity channels, the 40 others keep weight 1;
- disparity estimation (multi-scale): conv3 5x5/2 (256) .. conv6_1 (1024, 1/64), predictions at
  1/64 .. 1/1, each decoder level = conv(concat(skip, deconv, learned x2 upsampling of the
  coarser prediction)) without activation; skips conv5_1, conv4_1, conv3_1, conv2a, conv1a and
  the shared features at full resolution;
- disparity refinement by feature constancy (``zoom_*``): input [F_L, d, |W(F_R, d) - F_L|] at
  full resolution, with the disparity input detached (``propagate_down: false``), ``corr_mini``
  (Correlation1D, max displacement 20 both ways: 41 channels, of a 3x3/16 compression of conv1, 1/2
  resolution) joined at 1/2, residuals at 1/4, 1/2, 1/1 with learned upsampling, final = max(d + res0, 0);
  run twice with the same weights at test time (i2);
- input times 1/255 (gstereo's [0, 1] images are exactly that) minus a per-channel mean;
  L1 losses; Adam lr 4e-5 halved at 80k/130k iterations, wd 4e-4, crops 350x694 (recipe ``iresnet-sceneflow``).

Differs: the Caffe DataAugmentation layer subtracts a dataset mean recomputed over 1000 images,
here each view's own per-channel mean is subtracted; Caffe resizes inputs to a multiple of 64
and rescales the output, here they are zero-padded at the bottom/right and cropped back; our
disparities are positive (Caffe warps with negative flow, hence its NegReLU); one refinement
iteration in training, with 1/4 and 1/2 training targets ``pool(d) + res`` and our loss weights
``cfg["loss_weights"]`` (DES 1/64..1/2: 0.2 x5, 0.5; DES 1/1: 1.0; DRS 1/4, 1/2: 0.5; final 1.0).
``width`` scales every channel count: ``iresnet`` 43.35 M parameters, ``iresnet-tiny`` (1/4) 2.82 M.
``guide_mode`` (:data:`gstereo.guidance.RESAMPLE_MODES`, default ``nearest``, the paper's) picks how
hints reach the 1/4-resolution correlation.
"""

from __future__ import annotations

from typing import Any, Dict, List

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..errors import GStereoError
from ..guidance import RESAMPLE_MODES, guide
from . import MODELS
from .base import StereoNet, build_model_with_cfg, check_inputs
from .correlation import band_correlation

# DES outputs 1/64 .. 1/1 (7), DRS outputs 1/4, 1/2, 1/1 (3): train mode returns all 10.
_LOSS_WEIGHTS = (0.2, 0.2, 0.2, 0.2, 0.2, 0.5, 1.0, 0.5, 0.5, 1.0)

default_cfgs: Dict[str, Dict[str, Any]] = {
    "iresnet": dict(width=1.0, max_disp=192, corr_disp=40, fc_disp=20, corr_stride=4, refine_iters=2,
                    guide_mode="nearest", guide_channels="all", multiple=64, pad="bottom_right", mean=None, std=None,
                    loss_weights=_LOSS_WEIGHTS),
    "iresnet-tiny": dict(width=0.25, max_disp=192, corr_disp=40, fc_disp=20, corr_stride=4, refine_iters=2,
                         guide_mode="nearest", guide_channels="all", multiple=64, pad="bottom_right", mean=None,
                         std=None, loss_weights=_LOSS_WEIGHTS),
}
# Provenance, not options (inputs: x / 255, the mean of each image and channel subtracted).
pretrained_cfgs: Dict[str, Dict[str, Any]] = {
    "iresnet": dict(paper="Liang et al., CVPR 2018", source="leonzfa/iResNet (Caffe), re-implemented"),
    "iresnet-tiny": dict(paper="Liang et al., CVPR 2018", source="gstereo preset: 1/4 channels"),
}


def conv(cin: int, cout: int, k: int = 3, s: int = 1) -> nn.Sequential:
    return nn.Sequential(nn.Conv2d(cin, cout, k, s, k // 2), nn.LeakyReLU(0.1, inplace=True))


def deconv(cin: int, cout: int) -> nn.Sequential:
    """x2 upsampling (4x4/2 transposed conv)."""
    return nn.Sequential(nn.ConvTranspose2d(cin, cout, 4, 2, 1), nn.LeakyReLU(0.1, inplace=True))


def correlation1d(left: torch.Tensor, right: torch.Tensor, max_disp: int) -> torch.Tensor:
    """Caffe ``Correlation1D`` (kernel 1, strides 1, pad = max_disp, both directions).

    ``C[c, x] = mean_ch L[ch, x] * R[ch, x + c - max_disp]`` for c = 0..2 max_disp:
    (B, C, H, W) x 2 -> (B, 2 max_disp + 1, H, W), 0 where x + c - max_disp is outside the map
    (Caffe's zero padding). Channel ``max_disp - d`` holds disparity d >= 0 (see
    :func:`disparity_channels`). Tiled GEMMs: :func:`gstereo.networks.correlation.band_correlation`.
    """
    return band_correlation(left, right, -max_disp, max_disp) / left.shape[1]


GUIDE_CHANNELS = ("all", "nonnegative")  # which correlation channels the modulation weights


def disparity_channels(max_disp: int, signed: bool = False) -> torch.Tensor:
    """Disparity (px at the correlation's resolution) of channels 0..max_disp of
    :func:`correlation1d`: ``max_disp - c``; ``signed``: of all 2 max_disp + 1 channels, the ones
    above max_disp negative."""
    return torch.arange(max_disp, -max_disp - 1 if signed else -1, -1, dtype=torch.float32)


def warp(right: torch.Tensor, disp: torch.Tensor) -> torch.Tensor:
    """Sample ``right`` (B, C, H, W) at x - disp (B, 1, H, W) px, bilinear, zeros outside."""
    B, _, H, W = right.shape
    ys, xs = torch.meshgrid(
        torch.arange(H, device=right.device, dtype=right.dtype),
        torch.arange(W, device=right.device, dtype=right.dtype),
        indexing="ij",
    )
    gx = (xs - disp[:, 0]) * (2.0 / max(W - 1, 1)) - 1.0  # B x H x W
    gy = (ys * (2.0 / max(H - 1, 1)) - 1.0).expand_as(gx)
    return F.grid_sample(right, torch.stack((gx, gy), dim=-1), align_corners=True, padding_mode="zeros")


def upsample_pred(cin: int = 1) -> nn.ConvTranspose2d:
    """Learned x2 upsampling of a prediction (Caffe ``upsample_flow*``: 4x4/2, no activation)."""
    return nn.ConvTranspose2d(cin, 1, 4, 2, 1)


def msra_init(module: nn.Module) -> None:
    """Caffe's initialisation of every iResNet (de)convolution: ``weight_filler msra`` (normal,
    std sqrt(2 / fan_in), fan_in = weight.numel() / weight.shape[0] as in Caffe's MSRAFiller, which
    is PyTorch's fan_in for both Conv2d and ConvTranspose2d) and ``bias_filler constant`` (0).
    PyTorch's default (std 1/sqrt(3 fan_in)) shrinks the signal about 2.4x per layer in this
    BN-free net: at init the 1/64 prediction's response to the correlation is ~40x weaker."""
    for m in module.modules():
        if isinstance(m, (nn.Conv2d, nn.ConvTranspose2d)):
            nn.init.kaiming_normal_(m.weight, mode="fan_in", nonlinearity="relu")
            if m.bias is not None:
                nn.init.zeros_(m.bias)


class Stem(nn.Module):
    """conv1 (1/2), conv2 (1/4) of both views and the full-resolution multi-scale shared features
    (``up_conv1a2a`` / ``up_conv1b2b``: separate 1x1 fusions for the left and the right view)."""

    def __init__(self, ch: Dict[str, int]):
        super().__init__()
        self.conv1 = conv(3, ch["c1"], 7, 2)
        self.conv2 = conv(ch["c1"], ch["c2"], 5, 2)
        self.up1 = deconv(ch["c1"], ch["sh"])
        self.up2 = nn.Sequential(nn.ConvTranspose2d(ch["c2"], ch["sh"], 8, 4, 2), nn.LeakyReLU(0.1, inplace=True))
        self.fuse_l = conv(2 * ch["sh"], ch["sh"], 1)
        self.fuse_r = conv(2 * ch["sh"], ch["sh"], 1)

    def forward(self, left: torch.Tensor, right: torch.Tensor):
        B = left.shape[0]
        c1 = self.conv1(torch.cat((left, right), dim=0))
        c2 = self.conv2(c1)
        up = torch.cat((self.up1(c1), self.up2(c2)), dim=1)
        return c1, c2, self.fuse_l(up[:B]), self.fuse_r(up[B:])


class DES(nn.Module):
    """Disparity estimation: DispNetC-style encoder-decoder on [correlation, redir], 7 scales."""

    def __init__(self, ch: Dict[str, int], corr_ch: int):
        super().__init__()
        self.redir = conv(ch["c2"], ch["redir"], 1)
        self.conv3 = conv(corr_ch + ch["redir"], ch["c3"], 5, 2)
        self.conv3_1 = conv(ch["c3"], ch["c3"])
        self.conv4 = conv(ch["c3"], ch["c4"], 3, 2)
        self.conv4_1 = conv(ch["c4"], ch["c4"])
        self.conv5 = conv(ch["c4"], ch["c5"], 3, 2)
        self.conv5_1 = conv(ch["c5"], ch["c5"])
        self.conv6 = conv(ch["c5"], ch["c6"], 3, 2)
        self.conv6_1 = conv(ch["c6"], ch["c6"])
        self.pr6 = nn.Conv2d(ch["c6"], 1, 3, 1, 1)
        # decoder: (input channels of deconv, skip channels, output channels), scales 1/32 .. 1/1
        dec = [(ch["c6"], ch["c5"], ch["d5"]), (ch["d5"], ch["c4"], ch["d4"]), (ch["d4"], ch["c3"], ch["d3"]),
               (ch["d3"], ch["c2"], ch["d2"]), (ch["d2"], ch["c1"], ch["d1"]), (ch["d1"], ch["sh"], ch["d0"])]
        self.deconv = nn.ModuleList(deconv(cin, cout) for cin, _, cout in dec)
        self.up_pred = nn.ModuleList(upsample_pred() for _ in dec)
        # Caffe's "concat" convolutions (Convolution2, 4, ..., 21) have no activation
        self.iconv = nn.ModuleList(nn.Conv2d(skip + cout + 1, cout, 3, 1, 1) for _, skip, cout in dec)
        self.pr = nn.ModuleList(nn.Conv2d(cout, 1, 3, 1, 1) for _, _, cout in dec)

    def forward(self, corr, c1, c2, shared) -> List[torch.Tensor]:
        x3 = self.conv3_1(self.conv3(torch.cat((corr, self.redir(c2)), dim=1)))
        x4 = self.conv4_1(self.conv4(x3))
        x5 = self.conv5_1(self.conv5(x4))
        x = self.conv6_1(self.conv6(x5))
        preds = [self.pr6(x)]
        for dc, upp, ic, pr, skip in zip(self.deconv, self.up_pred, self.iconv, self.pr, (x5, x4, x3, c2, c1, shared)):
            x = ic(torch.cat((skip, dc(x), upp(preds[-1])), dim=1))
            preds.append(pr(x))
        return preds  # 1/64 .. 1/1, full-resolution pixels


class DRS(nn.Module):
    """Disparity refinement by feature constancy (Caffe ``zoom_*`` layers): residuals at 1/4,
    1/2, 1/1 from [F_L, d, |F_L - W(F_R, d)|] and the 1/2-resolution ``corr_mini``."""

    def __init__(self, ch: Dict[str, int], fc_ch: int):
        super().__init__()
        r = ch["r"]
        self.conv0 = conv(2 * ch["sh"] + 1, r)
        self.conv1 = conv(r, 2 * r, 3, 2)
        self.conv1b = conv(2 * r + fc_ch, 2 * r)
        self.conv2 = conv(2 * r, 4 * r, 3, 2)
        self.conv2b = conv(4 * r, 4 * r)
        self.res2 = nn.Conv2d(4 * r, 1, 3, 1, 1)
        self.deconv2 = deconv(4 * r, 2 * r)
        self.up2 = upsample_pred()
        self.fused1 = nn.Conv2d(2 * r + 2 * r + 1, 2 * r, 3, 1, 1)
        self.res1 = nn.Conv2d(2 * r, 1, 3, 1, 1)
        self.deconv1 = deconv(2 * r, r)
        self.up1 = upsample_pred()
        self.fused0 = nn.Conv2d(r + r + 1, r, 3, 1, 1)
        self.res0 = nn.Conv2d(r, 1, 3, 1, 1)

    def forward(self, shared_l, shared_r, corr_mini, disp) -> List[torch.Tensor]:
        d = disp.detach()  # Caffe: propagate_down false on the disparity input of the DRS-net
        re = (warp(shared_r, d) - shared_l).abs()
        x0 = self.conv0(torch.cat((shared_l, d, re), dim=1))
        x1 = self.conv1b(torch.cat((corr_mini, self.conv1(x0)), dim=1))
        x2 = self.conv2b(self.conv2(x1))
        r2 = self.res2(x2)
        y1 = self.fused1(torch.cat((x1, self.deconv2(x2), self.up2(r2)), dim=1))
        r1 = self.res1(y1)
        y0 = self.fused0(torch.cat((x0, self.deconv1(y1), self.up1(r1)), dim=1))
        final = F.relu(disp + self.res0(y0))  # Caffe's NegReLU on its negative-flow convention
        return [F.avg_pool2d(d, 4) + r2, F.avg_pool2d(d, 2) + r1, final]


class IResNet(StereoNet):
    """iResNet-i2 with guided 1/4-resolution correlation. See the module docstring."""

    def __init__(self, cfg: Dict[str, Any]):
        super().__init__()
        self.cfg = cfg
        w = float(cfg["width"])
        base = dict(c1=64, c2=128, sh=32, redir=64, c3=256, c4=512, c5=512, c6=1024,
                    d5=512, d4=256, d3=128, d2=64, d1=32, d0=32, r=32, mini=16)
        ch = {k: max(4, int(round(v * w))) for k, v in base.items()}
        if cfg["guide_mode"] not in RESAMPLE_MODES:
            raise GStereoError(f"iResNet guide_mode must be one of {', '.join(RESAMPLE_MODES)}, "
                               f"got {cfg['guide_mode']!r}")
        self.stem = Stem(ch)
        self.des = DES(ch, 2 * cfg["corr_disp"] + 1)
        self.mini = conv(ch["c1"], ch["mini"])  # compress_conv1a1b, shared by both views
        self.drs = DRS(ch, 2 * cfg["fc_disp"] + 1)
        if cfg["guide_channels"] not in GUIDE_CHANNELS:
            raise GStereoError(f"iResNet guide_channels must be one of {', '.join(GUIDE_CHANNELS)}, "
                               f"got {cfg['guide_channels']!r}")
        # signed disparity (px at 1/4 resolution, x4 at full resolution) of the modulated channels
        bins = disparity_channels(cfg["corr_disp"], signed=cfg["guide_channels"] == "all")
        self.register_buffer("corr_bins", bins, persistent=False)
        msra_init(self)
        # NHWC weights make oneDNN run the whole net channels-last (a KITTI-size CPU forward of the tiny
        # preset: 0.73-0.75 of the time, benchmarks/bench_kernels.py); loading a checkpoint keeps the layout
        self.to(memory_format=torch.channels_last)

    def forward(self, left, right, hints=None, valid=None, k: float = 10.0, c: float = 1.0):
        """StereoNet's forward after subtracting each view's per-channel mean (a per-image
        stand-in for the Caffe DataAugmentation layer's recomputed dataset mean)."""
        check_inputs(left, right, hints, valid)
        left = left - left.mean(dim=(2, 3), keepdim=True)
        right = right - right.mean(dim=(2, 3), keepdim=True)
        return super().forward(left, right, hints, valid, k, c)

    def guide_correlation(self, corr, hints, valid, k: float, c: float) -> torch.Tensor:
        """Modulate the (B, 81, H/4, W/4) correlation with full-resolution (B, 1, H, W) hints by
        :func:`gstereo.guidance.guide`: every channel at its signed disparity 40..-40 (``all``), or
        channels 0..40 only, the 40 negative-disparity channels keeping weight 1 (``nonnegative``)."""
        n = self.corr_bins.numel()
        matched = guide(corr[:, :n], hints, valid, self.cfg["corr_stride"], self.corr_bins, k=k, c=c,
                        kind="similarity", mode=self.cfg["guide_mode"])
        return torch.cat((matched, corr[:, n:]), dim=1)

    def predict_padded(self, left, right, hints, valid, k, c) -> List[torch.Tensor]:
        B = left.shape[0]
        c1, c2, sh_l, sh_r = self.stem(left, right)
        corr = correlation1d(c2[:B], c2[B:], self.cfg["corr_disp"])  # B x 81 x H/4 x W/4
        if hints is not None and valid is not None:
            corr = self.guide_correlation(corr, hints, valid, k, c)
        preds = self.des(corr, c1[:B], c2[:B], sh_l)
        mini = self.mini(c1)
        corr_mini = correlation1d(mini[:B], mini[B:], self.cfg["fc_disp"])  # B x 41 x H/2 x W/2
        disp = preds[-1]
        iters = 1 if self.training else int(self.cfg["refine_iters"])
        for _ in range(iters):
            refined = self.drs(sh_l, sh_r, corr_mini, disp)
            disp = refined[-1]
        if not self.training:
            return [disp]
        full = left.shape[-2:]
        up = lambda p: F.interpolate(p, size=full, mode="bilinear", align_corners=False)
        return [up(p) for p in preds[:-1]] + [preds[-1]] + [up(p) for p in refined[:-1]] + [refined[-1]]


def _create(name: str, **overrides: Any) -> IResNet:
    return build_model_with_cfg(IResNet, name, default_cfgs, overrides, pretrained_cfgs)


@MODELS.register("iresnet")
def iresnet(**overrides: Any) -> IResNet:
    """iResNet-i2 (Liang et al. CVPR 2018), guided on the 1/4-resolution correlation."""
    return _create("iresnet", **overrides)


@MODELS.register("iresnet-tiny")
def iresnet_tiny(**overrides: Any) -> IResNet:
    """iResNet-i2 at 1/4 channel width: trains on a CPU."""
    return _create("iresnet-tiny", **overrides)
