"""PSMNet (Chang and Chen, CVPR 2018), stacked hourglass, guided on its 4D concatenation volume.

Module names follow the official code (JiaRenChang/PSMNet ``models/stackhourglass.py`` and
``models/submodule.py``) so official checkpoints load strictly (see
``shared/reference/psmnet_checkpoint_keys.tsv``). Pipeline:

    SPP feature extraction (1/4 res, F = width channels) -> concatenation volume (B, 2F, D/4, H/4, W/4)
    -> guided stereo modulation (Poggi et al. 2019, as in the official guided demo: before the
    first 3D convolution, hints at 1/4 resolution, disparity and c divided by 4)
    -> dres0/dres1 -> stacked hourglasses -> classifiers -> soft-argmin.

Inference without autograd takes shortcuts that change only float rounding (tested in float64
against the plain modules): BatchNorm folded into the convolutions (:class:`ConvBN`), the
one-channel classifier convolution as a matrix product (:class:`ScoreConv3d`), both views' features
in one batch, and the first 3D convolution computed from the 2D features without the 4D volume
(:func:`concat_conv3d`; guided, plus :func:`guided_correction` from the hinted cells' columns, when
at most a quarter of the 1/4-resolution cells hold hints). Training runs the official computation.

Variants (``default_cfgs``): ``psmnet`` is the official network (5,224,768 parameters at maxdisp
192); ``psmnet-tiny`` has 1/4 channels, residual blocks 1-2-1-1, one hourglass and regresses
disparity at 1/4 resolution before upsampling it (it trains in minutes on a CPU).

Options the paper's numbers depend on: ``guide_mode`` (:data:`gstereo.guidance.RESAMPLE_MODES`;
``nearest`` = the official demo's, the default) and ``align_corners`` (:data:`ALIGN_CORNERS`):
``"demo"`` (the default of ``psmnet``) is the official guided demo's placement, ``align_corners=True``
on the final (trilinear) upsampling only and the SPP bilinear upsampling at PyTorch's default
(False), the setting the official weights are run with; ``True`` / ``False`` set both.
"""

from __future__ import annotations

import math
from typing import Any, Dict, List, Optional, Sequence, Tuple

import torch
import torch.nn as nn
import torch.nn.functional as F
from torch.nn.modules.utils import _triple

from .. import guidance
from ..errors import GStereoError
from ..memory import PSMNET_BYTES_AT_WIDTH_32
from . import MODELS
from .base import StereoNet, build_model_with_cfg, soft_argmin

_PAPER = "Chang and Chen, Pyramid Stereo Matching Network, CVPR 2018"
_SOURCE = "https://github.com/JiaRenChang/PSMNet (README: Google Drive links)"

default_cfgs: Dict[str, Dict[str, Any]] = {
    "psmnet": dict(
        maxdisp=192, width=32, blocks=(3, 16, 3, 3), hourglasses=3, regression="full",
        mean=(0.485, 0.456, 0.406), std=(0.229, 0.224, 0.225), multiple=16, pad="top_right",
        volume_stride=4, loss_weights=(0.5, 0.7, 1.0), guide_mode="nearest", align_corners="demo",
    ),
    "psmnet-tiny": dict(
        maxdisp=192, width=8, blocks=(1, 2, 1, 1), hourglasses=1, regression="quarter",
        mean=(0.485, 0.456, 0.406), std=(0.229, 0.224, 0.225), multiple=16, pad="top_right",
        volume_stride=4, loss_weights=(1.0,), guide_mode="nearest", align_corners=False,
    ),
}
# Provenance, not options: where each variant comes from and its official weight files.
pretrained_cfgs: Dict[str, Dict[str, Any]] = {
    "psmnet": dict(paper=_PAPER, source=_SOURCE, license="MIT",
                   weights={"sceneflow": "pretrained_sceneflow.tar", "kitti2015": "pretrained_model_KITTI2015.tar",
                            "kitti2012": "pretrained_model_KITTI2012.tar"}),
    "psmnet-tiny": dict(paper=_PAPER + " (gstereo small preset)", source="gstereo", license="MIT"),
}


# align_corners setting -> (SPP bilinear upsampling, final upsampling of the regression)
ALIGN_CORNERS: Dict[Any, Tuple[bool, bool]] = {"demo": (False, True), True: (True, True), False: (False, False)}


def upsampling_corners(setting: Any) -> Tuple[bool, bool]:
    """``align_corners`` option -> (SPP, final) flags; GStereoError naming the allowed values."""
    if isinstance(setting, bool) or setting == "demo":
        return ALIGN_CORNERS[setting]
    raise GStereoError(f"PSMNet align_corners must be one of 'demo', True, False, got {setting!r}")


# ---------------------------------------------------------------- blocks (official names)

class ConvBN(nn.Sequential):
    """``nn.Sequential(conv, bn)`` of the official code (same keys ``0.*``, ``1.*``), a bias-free
    Conv2d, Conv3d or ConvTranspose3d then BatchNorm; in eval mode the BatchNorm (running statistics)
    is folded into the convolution's weight and bias: one pass over the output instead of two,
    equal up to float rounding."""

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        conv, bn = self[0], self[1]
        if self.training or bn.training or bn.running_var is None:
            return super().forward(x)
        scale = bn.weight * torch.rsqrt(bn.running_var + bn.eps)
        bias = bn.bias - bn.running_mean * scale
        transposed = isinstance(conv, nn.ConvTranspose3d)
        shape = [1] * conv.weight.dim()
        shape[1 if transposed else 0] = -1  # the output-channel axis of the weight
        weight = conv.weight * scale.view(shape)
        if x.dim() == 5:
            return conv3d(x, weight, bias, conv.stride, conv.padding, conv.dilation, conv.groups,
                          conv.output_padding if transposed else None)
        return conv._conv_forward(x, weight, bias)


# PyTorch's CPU convolution takes its reference kernel (several times slower than oneDNN's) for a
# float32 3D convolution of one image when N * C * size(2) * size(3) <= 20480 (ConvParams::use_mkldnn,
# "for some case, native is faster"): the small hourglass levels and the volume's edge planes at
# inference. Reversing the spatial axes (D, H, W) -> (W, H, D) computes the same convolution through
# oneDNN, several times faster there (benchmarks/bench_psmnet.py measures the network's forward).
_ONEDNN_MIN = 20480


def _reference_kernel(x: torch.Tensor) -> bool:
    """Whether CPU conv3d of the (B, C, D, H, W) float32 ``x`` would take the reference kernel."""
    B, C, D, H, W = x.shape
    return B == 1 and x.dtype == torch.float32 and B * C * D * H <= _ONEDNN_MIN < B * C * W * H


def conv3d(x: torch.Tensor, weight: torch.Tensor, bias: Optional[torch.Tensor] = None, stride=1, padding=0,
           dilation=1, groups: int = 1, output_padding=None) -> torch.Tensor:
    """``F.conv3d`` (``F.conv_transpose3d`` when ``output_padding`` is given) of (B, C, D, H, W) ``x``;
    without autograd on CPU, where PyTorch would take its reference kernel, computed with the
    spatial axes reversed (the same convolution, through oneDNN; output contiguous)."""
    args = [_triple(a) for a in (stride, padding, dilation)] + ([_triple(output_padding)] if output_padding is not None else [])
    rev = x.device.type == "cpu" and not torch.is_grad_enabled() and _reference_kernel(x)
    if rev:
        x, weight = x.permute(0, 1, 4, 3, 2), weight.permute(0, 1, 4, 3, 2)
        args = [a[::-1] for a in args]
    if output_padding is None:
        out = F.conv3d(x, weight, bias, *args, groups)
    else:
        st, pad, dil, opad = args
        out = F.conv_transpose3d(x, weight, bias, st, pad, opad, groups, dil)
    return out.permute(0, 1, 4, 3, 2).contiguous() if rev else out


class ScoreConv3d(nn.Conv3d):
    """The classifiers' last layer, 3x3x3 to one channel (``nn.Conv3d(C, 1, 3, padding=1, bias=False)``).

    Without autograd on CPU it runs as one matrix product (27 taps x C) @ (C x DHW) and 27 shifted
    sums in float32 or wider: oneDNN runs a one-output-channel 3D convolution at a few GFLOP/s
    (0.21 s per 1/4-resolution volume of a 192x624 image, 0.07 s this way). Elsewhere the plain
    convolution.
    """

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        if x.device.type != "cpu" or torch.is_grad_enabled() or self.kernel_size != (3, 3, 3) \
                or self.out_channels != 1 or self.padding != (1, 1, 1) or self.stride != (1, 1, 1):
            return super().forward(x)
        B, C = x.shape[:2]
        size = x.shape[2:]
        taps = self.weight[0].permute(1, 2, 3, 0).reshape(27, C)  # (a, b, e) x C
        y = torch.stack([torch.mm(taps, xb.reshape(C, -1)) for xb in x]).view(B, 3, 3, 3, *size)
        out = y[:, 1, 1, 1].to(torch.promote_types(y.dtype, torch.float32), copy=True)
        for a in range(3):
            for b in range(3):
                for e in range(3):
                    if a == b == e == 1:
                        continue
                    dst, src = zip(*(_shifted(off - 1, n) for off, n in zip((a, b, e), size)))
                    out[(slice(None),) + dst] += y[(slice(None), a, b, e) + src]
        return out.unsqueeze(1).to(y.dtype)


def _shifted(offset: int, n: int):
    """Output and input index ranges of a tap at ``offset`` (-1, 0, 1) along an axis of n, zero padding."""
    return slice(max(0, -offset), n - max(0, offset)), slice(max(0, offset), n + min(0, offset))


def convbn(cin: int, cout: int, kernel: int, stride: int, pad: int, dilation: int) -> ConvBN:
    return ConvBN(
        nn.Conv2d(cin, cout, kernel, stride, padding=dilation if dilation > 1 else pad,
                  dilation=dilation, bias=False),
        nn.BatchNorm2d(cout),
    )


def convbn_3d(cin: int, cout: int, kernel: int, stride: int, pad: int) -> ConvBN:
    return ConvBN(nn.Conv3d(cin, cout, kernel, stride, padding=pad, bias=False), nn.BatchNorm3d(cout))


class BasicBlock(nn.Module):
    """Residual block of the feature extractor (no ReLU after the sum, as the official code)."""

    def __init__(self, cin: int, cout: int, stride: int, downsample: Optional[nn.Module], pad: int, dilation: int):
        super().__init__()
        self.conv1 = nn.Sequential(convbn(cin, cout, 3, stride, pad, dilation), nn.ReLU(inplace=True))
        self.conv2 = convbn(cout, cout, 3, 1, pad, dilation)
        self.downsample = downsample

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.conv2(self.conv1(x))
        return out + (x if self.downsample is None else self.downsample(x))


class SPPPool(nn.Module):
    """Average pooling with a square window and equal stride (official SPP branches).

    Where the feature map is smaller than the window (inputs under 4x the window), the window
    shrinks to the map, so small test and training crops work; at official sizes it is
    ``nn.AvgPool2d(size, size)``. A map pooled to 1x1 needs batch >= 2 in train mode (BatchNorm).
    """

    def __init__(self, size: int):
        super().__init__()
        self.size = size

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        kh, kw = min(self.size, x.shape[-2]), min(self.size, x.shape[-1])
        return F.avg_pool2d(x, (kh, kw), (kh, kw))


class feature_extraction(nn.Module):  # noqa: N801 -- official module name (checkpoint keys)
    """SPP feature extractor: (B, 3, H, W) normalised -> (B, width, H/4, W/4)."""

    def __init__(self, width: int = 32, blocks: Sequence[int] = (3, 16, 3, 3), align_corners: bool = False):
        super().__init__()
        w = width
        self.align_corners = align_corners
        self.inplanes = w
        self.firstconv = nn.Sequential(
            convbn(3, w, 3, 2, 1, 1), nn.ReLU(inplace=True),
            convbn(w, w, 3, 1, 1, 1), nn.ReLU(inplace=True),
            convbn(w, w, 3, 1, 1, 1), nn.ReLU(inplace=True),
        )
        self.layer1 = self._make_layer(w, blocks[0], 1, 1, 1)
        self.layer2 = self._make_layer(2 * w, blocks[1], 2, 1, 1)
        self.layer3 = self._make_layer(4 * w, blocks[2], 1, 1, 1)
        self.layer4 = self._make_layer(4 * w, blocks[3], 1, 1, 2)
        for i, size in enumerate((64, 32, 16, 8), start=1):
            setattr(self, f"branch{i}", nn.Sequential(SPPPool(size), convbn(4 * w, w, 1, 1, 0, 1), nn.ReLU(inplace=True)))
        self.lastconv = nn.Sequential(
            convbn(10 * w, 4 * w, 3, 1, 1, 1), nn.ReLU(inplace=True),
            nn.Conv2d(4 * w, w, kernel_size=1, padding=0, stride=1, bias=False),
        )

    def _make_layer(self, planes: int, blocks: int, stride: int, pad: int, dilation: int) -> nn.Sequential:
        downsample = None
        if stride != 1 or self.inplanes != planes:
            downsample = nn.Sequential(
                nn.Conv2d(self.inplanes, planes, kernel_size=1, stride=stride, bias=False), nn.BatchNorm2d(planes)
            )
        layers = [BasicBlock(self.inplanes, planes, stride, downsample, pad, dilation)]
        self.inplanes = planes
        layers += [BasicBlock(planes, planes, 1, None, pad, dilation) for _ in range(1, blocks)]
        return nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        out = self.layer1(self.firstconv(x))
        raw = self.layer2(out)
        skip = self.layer4(self.layer3(raw))
        size = skip.shape[-2:]
        branches = [
            F.interpolate(getattr(self, f"branch{i}")(skip), size, mode="bilinear", align_corners=self.align_corners)
            for i in (4, 3, 2, 1)
        ]
        return self.lastconv(torch.cat([raw, skip] + branches, 1))


class hourglass(nn.Module):  # noqa: N801 -- official module name
    """3D encoder-decoder (1/4 -> 1/16 -> 1/4) with the official pre/post skip connections."""

    def __init__(self, inplanes: int):
        super().__init__()
        c2 = 2 * inplanes
        self.conv1 = nn.Sequential(convbn_3d(inplanes, c2, 3, 2, 1), nn.ReLU(inplace=True))
        self.conv2 = convbn_3d(c2, c2, 3, 1, 1)
        self.conv3 = nn.Sequential(convbn_3d(c2, c2, 3, 2, 1), nn.ReLU(inplace=True))
        self.conv4 = nn.Sequential(convbn_3d(c2, c2, 3, 1, 1), nn.ReLU(inplace=True))
        self.conv5 = ConvBN(
            nn.ConvTranspose3d(c2, c2, 3, padding=1, output_padding=1, stride=2, bias=False), nn.BatchNorm3d(c2)
        )
        self.conv6 = ConvBN(
            nn.ConvTranspose3d(c2, inplanes, 3, padding=1, output_padding=1, stride=2, bias=False),
            nn.BatchNorm3d(inplanes),
        )

    def forward(self, x: torch.Tensor, presqu: Optional[torch.Tensor], postsqu: Optional[torch.Tensor]):
        out = self.conv1(x)
        pre = self.conv2(out)
        pre = F.relu(pre + postsqu if postsqu is not None else pre, inplace=True)
        out = self.conv4(self.conv3(pre))
        post = F.relu(self.conv5(out) + (presqu if presqu is not None else pre), inplace=True)
        return self.conv6(post), pre, post


def concat_volume(left: torch.Tensor, right: torch.Tensor, num_disp: int) -> torch.Tensor:
    """PSMNet's 4D volume without a loop over disparities.

    Args:
        left, right: (B, F, H, W) features.
        num_disp: D, number of disparity bins at the features' resolution.

    Returns:
        (B, 2F, D, H, W): channels [:F] = left[..., x], [F:] = right[..., x - d], both zero where
        x < d (as the official loop leaves them).
    """
    if left.shape != right.shape or left.dim() != 4:
        raise ValueError(f"features must be two equal (B, F, H, W), got {tuple(left.shape)}, {tuple(right.shape)}")
    B, C, H, W = left.shape
    D = num_disp
    x = torch.arange(W, device=left.device)
    mask = (x.view(1, W) >= torch.arange(D, device=left.device).view(D, 1)).to(left.dtype)  # D x W
    lv = left.unsqueeze(2) * mask.view(1, 1, D, 1, W)  # B x F x D x H x W
    # windows of the zero-padded right map: window i starts at i, i.e. shift D-1-i; flip -> shift d
    rv = F.pad(right, (D - 1, 0)).unfold(3, W, 1).flip(3).permute(0, 1, 3, 2, 4)  # B x F x D x H x W
    return torch.cat([lv, rv], 1)


def concat_conv3d(left: torch.Tensor, right: torch.Tensor, weight: torch.Tensor, num_disp: int) -> torch.Tensor:
    """``conv3d(concat_volume(left, right, D), weight, padding=1)`` without building the volume.

    Args:
        left, right: (B, C, H, W) features; weight: (O, 2C, 3, 3, 3), no bias; num_disp: D >= 2.

    Returns:
        (B, O, D, H, W), equal to the convolution of the volume up to float rounding.

    The volume's left half is ``left`` masked to x >= d, its right half ``right`` shifted by d, so
    away from the first and last disparity planes and the last column the convolution reduces to
    2D ones: with s = a - e (disparity tap a, column tap e), the left half gives
    ``sum_{s <= x - d} Q_s(x)`` (Q_s: ``left`` through the taps with a - e = s) and the right half
    ``Fr(x - d)`` with ``Fr(t) = sum_{s <= t} T_s(t - s)`` (T_s: ``right`` through the same taps,
    summed over columns). Planes d = 0, D - 1 and column W - 1, where the zero padding of the
    volume cuts taps differently, are convolved directly from their few volume slices.
    """
    B, C, H, W = left.shape
    D = num_disp
    O = weight.shape[0]
    wl, wr = weight[:, :C], weight[:, C:]
    shifts = range(-2, 3)  # s = a - e
    zero = weight.new_zeros(O, C, 3)
    # left: Q_s (3x3 2D kernels, taps (b, e) of disparity tap a = s + e)
    kl = torch.stack([torch.stack([wl[:, :, s + e, :, e] if 0 <= s + e <= 2 else zero for e in range(3)], -1)
                      for s in shifts])  # 5 x O x C x 3(b) x 3(e)
    q = F.conv2d(left, kl.reshape(5 * O, C, 3, 3), padding=1)
    dtype = q.dtype  # what a convolution gives here (bf16 under autocast); sums in float32 at least
    acc = torch.promote_types(dtype, torch.float32)
    q = q.to(acc).view(B, 5, O, H, W)
    g = q.cumsum(1)  # g[:, i] = sum_{s <= i - 2} Q_s
    # right: T_s (3x1 kernels: the taps with a - e = s summed over e)
    kr = torch.stack([sum(wr[:, :, s + e, :, e] for e in range(3) if 0 <= s + e <= 2) for s in shifts])
    t_ = F.conv2d(right, kr.reshape(5 * O, C, 3, 1), padding=(1, 0)).to(acc).view(B, 5, O, H, W)
    fr = t_.new_zeros(B, O, H, W + 2)  # fr[..., t + 2] = Fr(t), t = -2 .. W - 1
    for i, s in enumerate(shifts):
        n = W - max(s, 0)
        fr[..., s + 2 : s + 2 + n] += t_[:, i, ..., :n]
    out = q.new_empty(B, O, D, H, W)
    for d in range(D):
        lo = min(max(0, d - 2), W)
        plane = out[:, :, d]
        plane[..., :lo] = 0
        if lo == W:
            continue
        plane[..., lo:] = fr[..., lo - d + 2 : W - d + 2]
        if d + 2 < W:
            plane[..., d + 2 :] += g[:, 4, ..., d + 2 :]
        for i in range(4):  # t = x - d = -2 .. 1: the taps with s <= t
            x = d + i - 2
            if 0 <= x < W:
                plane[..., x] += g[:, i, ..., x]

    # exact slices where the volume's zero padding cuts taps: planes 0 and D-1, column W-1
    def planes(ds: Sequence[int]) -> torch.Tensor:
        vols = []
        for d in ds:
            mask = (torch.arange(W, device=left.device) >= d).to(left.dtype)
            vols.append(torch.cat((left * mask, F.pad(right, (d, 0))[..., :W]), 1))
        return torch.stack(vols, 2)  # B x 2C x len(ds) x H x W
    out[:, :, :1] = conv3d(planes((0, 1)), weight[:, :, 1:], padding=(0, 1, 1)).to(acc)
    out[:, :, D - 1 :] = conv3d(planes((D - 2, D - 1)), weight[:, :, :2], padding=(0, 1, 1)).to(acc)
    xs = torch.arange(W - 2, W, device=left.device)
    src = xs.view(1, 2) - torch.arange(D, device=left.device).view(D, 1)  # D x 2: x - d
    mask = (src >= 0).to(left.dtype)
    lcol = left[..., W - 2 :].unsqueeze(2) * mask.view(1, 1, D, 1, 2)
    rcol = right[..., src.clamp(min=0)].permute(0, 1, 3, 2, 4) * mask.view(1, 1, D, 1, 2)  # B x C x D x H x 2
    out[..., W - 1 :] = conv3d(torch.cat((lcol, rcol), 1), weight[..., :2], padding=(1, 1, 0)).to(acc)
    return out.to(dtype)


def guided_correction(out: torch.Tensor, left: torch.Tensor, right: torch.Tensor, weight: torch.Tensor,
                      cells: Tuple[torch.Tensor, torch.Tensor, torch.Tensor], gain: torch.Tensor) -> torch.Tensor:
    """Turn ``out`` = ``conv3d(V, weight, padding=1)`` of the concatenation volume V into the
    convolution of the guided volume ``V * w``: adds ``conv3d(V * (w - 1))``, which only the
    volume columns of the hinted cells feed (one matrix product over those columns, added to
    their 3x3 neighbours).

    Args:
        out: (B, O, D, H, W) contiguous, updated in place and returned; left, right: (B, C, H, W)
        features; weight: (O, 2C, 3, 3, 3); cells: (bi, yi, xi), each (N,) long, the cells where w
        differs from 1; gain: (N, D) their modulation weight w.
    """
    B, O, D, H, W = out.shape
    C = left.shape[1]
    bi, yi, xi = cells
    if bi.numel() == 0:
        return out
    d = torch.arange(D, device=out.device)
    src = xi.view(-1, 1) - d.view(1, -1)  # N x D: right-view column x - d
    u = (gain - 1).to(left.dtype) * (src >= 0).to(left.dtype)  # N x D
    zl = left[bi, :, yi, xi].unsqueeze(2) * u.unsqueeze(1)  # N x C x D
    zr = right[bi.view(-1, 1), :, yi.view(-1, 1), src.clamp(min=0)].permute(0, 2, 1) * u.unsqueeze(1)
    z = F.pad(torch.cat((zl, zr), 1), (1, 1)).unfold(2, 3, 1)  # N x 2C x D x 3(a)
    z = z.permute(1, 3, 0, 2).reshape(6 * C, -1)  # (c, a) x (N, D)
    taps = weight.permute(3, 4, 0, 1, 2).reshape(9 * O, 6 * C)  # (b, e, o) x (c, a)
    contrib = torch.mm(taps.to(z.dtype), z).view(3, 3, O, -1, D)  # b x e x O x N x D
    # tap (b, e) of cell (y, x) lands on (y - b + 1, x - e + 1); a tap off the map adds 0 at a
    # clamped position, so one index_add per batch image needs no mask of the columns
    tap = torch.arange(3, device=out.device)
    yo = yi.view(1, 1, -1) + 1 - tap.view(3, 1, 1)
    xo = xi.view(1, 1, -1) + 1 - tap.view(1, 3, 1)
    on = (yo >= 0) & (yo < H) & (xo >= 0) & (xo < W)  # 3 x 3 x N
    vals = out.new_empty(O, D, 3, 3, yi.numel())  # (O, D) x (b, e, N): the mask and the transpose in one pass
    torch.mul(contrib.permute(2, 4, 0, 1, 3), on.view(1, 1, 3, 3, -1), out=vals)
    vals = vals.view(O * D, -1)
    pos = (yo.clamp(0, H - 1) * W + xo.clamp(0, W - 1)).reshape(-1)  # (b, e, N), as vals' columns
    bo = bi.view(1, 1, -1).expand(3, 3, -1).reshape(-1)
    flat = out.view(B, O * D, H * W)
    for b in range(B):
        sel = (bo == b).nonzero()[:, 0] if B > 1 else None
        flat[b].index_add_(1, pos if sel is None else pos[sel], vals if sel is None else vals[:, sel])
    return out


class PSMNet(StereoNet):
    """Stacked-hourglass PSMNet; ``cfg`` is one of :data:`default_cfgs` (plus overrides). No weight
    depends on ``maxdisp`` (a multiple of :attr:`MAXDISP_STEP`): one checkpoint serves any range."""

    MAXDISP_STEP = 16

    @property
    def bytes_per_voxel(self) -> float:
        """Memory per pixel x disparity of a pair (:mod:`gstereo.memory`): it scales with the feature width."""
        return PSMNET_BYTES_AT_WIDTH_32 * float(self.cfg["width"]) / 32.0

    def __init__(self, cfg: Dict[str, Any]):
        super().__init__()
        if cfg["maxdisp"] % self.MAXDISP_STEP or cfg["maxdisp"] <= 0:
            raise GStereoError(f"PSMNet maxdisp must be a positive multiple of {self.MAXDISP_STEP}, got {cfg['maxdisp']}")
        if cfg["regression"] not in ("full", "quarter"):
            raise GStereoError(f"PSMNet regression must be 'full' or 'quarter', got {cfg['regression']!r}")
        if cfg["guide_mode"] not in guidance.RESAMPLE_MODES:
            raise GStereoError(f"PSMNet guide_mode must be one of {', '.join(guidance.RESAMPLE_MODES)}, "
                               f"got {cfg['guide_mode']!r}")
        spp_corners, self._final_corners = upsampling_corners(cfg["align_corners"])
        if len(cfg["loss_weights"]) != cfg["hourglasses"]:
            raise GStereoError(f"{cfg['hourglasses']} hourglasses need as many loss_weights, got {cfg['loss_weights']}")
        self.cfg = dict(cfg)
        self.maxdisp = cfg["maxdisp"]
        w = cfg["width"]
        self.feature_extraction = feature_extraction(w, cfg["blocks"], spp_corners)
        self.dres0 = nn.Sequential(
            convbn_3d(2 * w, w, 3, 1, 1), nn.ReLU(inplace=True), convbn_3d(w, w, 3, 1, 1), nn.ReLU(inplace=True)
        )
        self.dres1 = nn.Sequential(convbn_3d(w, w, 3, 1, 1), nn.ReLU(inplace=True), convbn_3d(w, w, 3, 1, 1))
        for i in range(cfg["hourglasses"]):
            setattr(self, f"dres{i + 2}", hourglass(w))
            setattr(self, f"classif{i + 1}", nn.Sequential(
                convbn_3d(w, w, 3, 1, 1), nn.ReLU(inplace=True), ScoreConv3d(w, 1, 3, padding=1, stride=1, bias=False)
            ))
        self._init_weights()

    def _init_weights(self) -> None:
        """The official initialisation (He normal on conv weights with fan-out, BN to identity)."""
        for m in self.modules():
            if isinstance(m, (nn.Conv2d, nn.Conv3d)):
                n = math.prod(m.kernel_size) * m.out_channels
                m.weight.data.normal_(0, math.sqrt(2.0 / n))
            elif isinstance(m, (nn.BatchNorm2d, nn.BatchNorm3d)):
                m.weight.data.fill_(1)
                m.bias.data.zero_()

    def features(self, left: torch.Tensor, right: torch.Tensor) -> Tuple[torch.Tensor, torch.Tensor]:
        """Normalised padded (B, 3, H, W) images -> their (B, F, H/4, W/4) features."""
        if self.training:  # BatchNorm statistics per view, as the official code
            return self.feature_extraction(left), self.feature_extraction(right)
        # one batch of 2B: the same result (running statistics), larger convolutions
        return self.feature_extraction(torch.cat((left, right))).chunk(2)

    def cost_volume(
        self,
        left: torch.Tensor,
        right: torch.Tensor,
        hints: Optional[torch.Tensor] = None,
        valid: Optional[torch.Tensor] = None,
        k: float = 10.0,
        c: float = 1.0,
    ) -> torch.Tensor:
        """Normalised padded images -> (B, 2F, D/4, H/4, W/4) volume, guided when hints are given.

        The modulation runs in float32 (bf16 would quantise 1/4-resolution hints by up to 0.25 px,
        the size of c/4) and in place when no gradient is needed.
        """
        cost = concat_volume(*self.features(left, right), self.maxdisp // 4)
        if hints is None or valid is None:
            return cost
        work = cost if cost.dtype == torch.float32 else cost.float()
        inplace = not (torch.is_grad_enabled() and work.requires_grad)
        work = guidance.guide(work, hints, valid, stride=4, k=k, c=c, kind="similarity",
                              mode=self.cfg["guide_mode"], inplace=inplace)
        return work.to(cost.dtype)

    def predict_padded(
        self,
        left: torch.Tensor,
        right: torch.Tensor,
        hints: Optional[torch.Tensor],
        valid: Optional[torch.Tensor],
        k: float,
        c: float,
    ) -> List[torch.Tensor]:
        sparse = self._hinted_cells(hints, valid, left.shape, k, c) if not torch.is_grad_enabled() else None
        if sparse is not None:  # inference: the first 3D convolution without the 4D volume
            first = self.dres0[0]
            fl, fr = self.features(left, right)
            cost0 = concat_conv3d(fl, fr, first[0].weight, self.maxdisp // 4)
            cost0 = guided_correction(cost0, fl, fr, first[0].weight, *sparse)
            cost0 = self.dres0[1:](first[1](cost0))
        else:
            cost0 = self.dres0(self.cost_volume(left, right, hints, valid, k, c))
        cost0 = self.dres1(cost0) + cost0
        pre1 = post = None
        out = cost0
        costs = []
        for i in range(self.cfg["hourglasses"]):
            hg = getattr(self, f"dres{i + 2}")
            out, pre, post = hg(out, pre1, post)
            if i == 0:
                pre1 = pre
            out = out + cost0
            ci = getattr(self, f"classif{i + 1}")(out)
            costs.append(ci if not costs else ci + costs[-1])
        if not self.training:
            costs = costs[-1:]
        return [self._regress(ci, left.shape[-2:]) for ci in costs]

    def _hinted_cells(self, hints, valid, shape, k: float, c: float):
        """The 1/4-resolution cells that hold a hint and their modulation weights, ``((bi, yi, xi),
        (N, D/4) w)`` (none unguided), when at most a quarter of the cells do (the sparse
        correction is then cheaper than convolving the guided volume), else None. The weights are
        those :func:`gstereo.guidance.guide` gives the volume, computed at the N cells only."""
        B, _, H, W = shape
        D = self.maxdisp // 4
        device = self.dres0[0][0].weight.device
        if hints is None or valid is None:
            none = torch.zeros(0, dtype=torch.long, device=device)
            return (none, none, none), torch.ones(0, D, device=device)
        g, v = guidance.resample_hints(hints, valid, 4, self.cfg["guide_mode"])
        g, v = g[..., : H // 4, : W // 4], v[..., : H // 4, : W // 4]
        bi, _, yi, xi = (v > 0).nonzero(as_tuple=True)
        if bi.numel() > v.numel() / 4:
            return None
        w = guidance.modulation_weight(g[bi, :, yi, xi].view(1, 1, -1, 1).float(), v[bi, :, yi, xi].view(1, 1, -1, 1),
                                       torch.arange(D, device=device, dtype=torch.float32), k, c / 4, "similarity")
        return (bi, yi, xi), w[0, :, :, 0].t()

    def _regress(self, cost: torch.Tensor, size) -> torch.Tensor:
        """(B, 1, D/4, H/4, W/4) scores -> (B, 1, H, W) disparity in full-resolution px."""
        H, W = size
        if self.cfg["regression"] == "full":
            up = F.interpolate(cost, (self.maxdisp, H, W), mode="trilinear", align_corners=self._final_corners)
            disp = torch.arange(self.maxdisp, device=cost.device, dtype=torch.float32)
            return soft_argmin(up.squeeze(1), disp)
        d4 = torch.arange(self.maxdisp // 4, device=cost.device, dtype=torch.float32)
        disp4 = soft_argmin(cost.squeeze(1), d4) * 4.0
        return F.interpolate(disp4, (H, W), mode="bilinear", align_corners=self._final_corners)


def _create(variant: str, **overrides: Any) -> PSMNet:
    return build_model_with_cfg(PSMNet, variant, default_cfgs, overrides, pretrained_cfgs,
                                tuples=("blocks", "loss_weights", "mean", "std"))


@MODELS.register("psmnet")
def psmnet(**overrides: Any) -> PSMNet:
    """PSMNet, official stacked-hourglass layout (5.2M parameters, maxdisp 192)."""
    return _create("psmnet", **overrides)


@MODELS.register("psmnet-tiny")
def psmnet_tiny(**overrides: Any) -> PSMNet:
    """PSMNet small preset: 1/4 channels, blocks 1-2-1-1, one hourglass, 1/4-res regression."""
    return _create("psmnet-tiny", **overrides)
