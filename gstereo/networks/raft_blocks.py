"""RAFT-Stereo's parts (Lipson, Teed, Deng, 3DV 2021): encoders, 1D correlation pyramid, GRU updates.

Written here from the paper and the public description (``shared/reference/VPP_AND_RAFT_STEREO.md``
§B); module names follow princeton-vl/RAFT-Stereo (``core/extractor.py``, ``core/corr.py``,
``core/update.py``) so the released checkpoints load strictly. Widths are arguments so a tiny preset
can train on a CPU; the defaults are the released ones.
"""

from __future__ import annotations

from typing import List, Sequence, Tuple

import torch
import torch.nn as nn
import torch.nn.functional as F


def _norm(kind: str, planes: int) -> nn.Module:
    if kind == "batch":
        return nn.BatchNorm2d(planes)
    if kind == "instance":
        return nn.InstanceNorm2d(planes)
    if kind == "group":
        return nn.GroupNorm(max(1, planes // 8), planes)
    if kind == "none":
        return nn.Sequential()
    raise ValueError(f"norm must be batch, instance, group or none, got {kind!r}")


class ResidualBlock(nn.Module):
    """Two 3x3 convs with norm + ReLU and a skip; a strided or widening block projects the skip
    with a 1x1 conv and ``norm3`` (``downsample`` = Sequential(conv, norm3): the same module twice)."""

    def __init__(self, cin: int, planes: int, norm: str, stride: int = 1):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, planes, 3, padding=1, stride=stride)
        self.conv2 = nn.Conv2d(planes, planes, 3, padding=1)
        self.relu = nn.ReLU(inplace=True)
        self.norm1, self.norm2 = _norm(norm, planes), _norm(norm, planes)
        self.downsample = None
        if stride != 1 or cin != planes:
            self.norm3 = _norm(norm, planes)
            self.downsample = nn.Sequential(nn.Conv2d(cin, planes, 1, stride=stride), self.norm3)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        y = self.relu(self.norm1(self.conv1(x)))
        y = self.relu(self.norm2(self.conv2(y)))
        return self.relu((x if self.downsample is None else self.downsample(x)) + y)


def _layer(cin: int, dim: int, norm: str, stride: int) -> nn.Sequential:
    return nn.Sequential(ResidualBlock(cin, dim, norm, stride), ResidualBlock(dim, dim, norm, 1))


class _Trunk(nn.Module):
    """conv1 (7x7) -> norm1 -> layer1..3 at 1/2^n_downsample (shared by both encoders)."""

    def _trunk(self, widths: Sequence[int], norm: str, n_down: int) -> None:
        w1, w2, w3 = widths
        self.conv1 = nn.Conv2d(3, w1, 7, stride=1 + (n_down > 2), padding=3)
        self.norm1 = _norm(norm, w1)
        self.relu1 = nn.ReLU(inplace=True)
        self.layer1 = _layer(w1, w1, norm, 1)
        self.layer2 = _layer(w1, w2, norm, 1 + (n_down > 1))
        self.layer3 = _layer(w2, w3, norm, 1 + (n_down > 0))

    def trunk(self, x: torch.Tensor) -> torch.Tensor:
        return self.layer3(self.layer2(self.layer1(self.relu1(self.norm1(self.conv1(x))))))


class BasicEncoder(_Trunk):
    """Matching features (``fnet``): (B, 3, H, W) -> (B, out_dim, H/s, W/s), instance norm."""

    def __init__(self, out_dim: int, norm: str, n_down: int, widths: Sequence[int]):
        super().__init__()
        self._trunk(widths, norm, n_down)
        self.conv2 = nn.Conv2d(widths[2], out_dim, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv2(self.trunk(x))


class MultiBasicEncoder(_Trunk):
    """Context (``cnet``): per GRU resolution (1/s, 1/2s, 1/4s) a hidden-state and a context map."""

    def __init__(self, dims: Sequence[int], norm: str, n_down: int, widths: Sequence[int]):
        super().__init__()
        self._trunk(widths, norm, n_down)
        w = widths[2]
        self.layer4 = _layer(w, w, norm, 2)
        self.layer5 = _layer(w, w, norm, 2)
        head = lambda d: nn.Sequential(ResidualBlock(w, w, norm, 1), nn.Conv2d(w, d, 3, padding=1))  # noqa: E731
        # dims = (hidden 1/4s, hidden 1/2s, hidden 1/s) as RAFT-Stereo orders hidden_dims
        self.outputs08 = nn.ModuleList([head(dims[2]) for _ in range(2)])
        self.outputs16 = nn.ModuleList([head(dims[1]) for _ in range(2)])
        self.outputs32 = nn.ModuleList([nn.Conv2d(w, dims[0], 3, padding=1) for _ in range(2)])

    def forward(self, x: torch.Tensor, levels: int = 3, dual: bool = False):
        """-> list of ``levels`` [hidden, context] pairs (1/s first); with ``dual`` also the trunk
        features of the whole batch (the shared-backbone variant feeds both views through it)."""
        t = self.trunk(x)
        v = t
        if dual:
            t = t[: t.shape[0] // 2]
        out = [[f(t) for f in self.outputs08]]
        if levels >= 2:
            t = self.layer4(t)
            out.append([f(t) for f in self.outputs16])
        if levels >= 3:
            t = self.layer5(t)
            out.append([f(t) for f in self.outputs32])
        return (out, v) if dual else out


# ------------------------------------------------------------------------------ correlation

def correlation(f1: torch.Tensor, f2: torch.Tensor) -> torch.Tensor:
    """All pairs along rows: (B, C, H, W1), (B, C, H, W2) -> (B, H, W1, W2), <f1, f2> / sqrt(C)."""
    B, C, H, W1 = f1.shape
    return torch.einsum("bchx,bchy->bhxy", f1.float(), f2.float()) / C ** 0.5


class CorrPyramid1D:
    """Level 0 = the (B, H, W1, W2) volume; level i average-pools level i-1 by 2 along W2.

    ``lookup(x)`` samples every level at x / 2^i + k, k = -r..r (linear, zero outside) at the
    current match coordinate ``x`` (B, H, W1) in level-0 columns -> (B, levels (2r+1), H, W1).
    """

    def __init__(self, volume: torch.Tensor, levels: int = 4, radius: int = 4):
        B, H, W1, W2 = volume.shape
        self.shape, self.radius = (B, H, W1), radius
        v = volume.reshape(B * H * W1, 1, 1, W2)
        self.levels = [v]
        for _ in range(levels - 1):
            v = F.avg_pool2d(v, [1, 2], stride=[1, 2])
            self.levels.append(v)

    def lookup(self, x: torch.Tensor) -> torch.Tensor:
        B, H, W1 = self.shape
        r = self.radius
        dx = torch.arange(-r, r + 1, device=x.device, dtype=torch.float32).view(1, -1, 1)
        out = []
        for i, vol in enumerate(self.levels):
            W2 = vol.shape[-1]
            xs = x.reshape(-1, 1, 1).float() / 2 ** i + dx  # BHW x (2r+1) x 1
            gx = 2.0 * xs / max(W2 - 1, 1) - 1.0
            grid = torch.stack([gx, torch.zeros_like(gx)], dim=-1).transpose(1, 2)  # BHW x 1 x (2r+1) x 2
            s = F.grid_sample(vol, grid, align_corners=True)  # BHW x 1 x 1 x (2r+1)
            out.append(s.view(B, H, W1, -1))
        return torch.cat(out, dim=-1).permute(0, 3, 1, 2).contiguous()


# ------------------------------------------------------------------------------ updates

class FlowHead(nn.Module):
    def __init__(self, cin: int, hidden: int):
        super().__init__()
        self.conv1 = nn.Conv2d(cin, hidden, 3, padding=1)
        self.conv2 = nn.Conv2d(hidden, 2, 3, padding=1)
        self.relu = nn.ReLU(inplace=True)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.conv2(self.relu(self.conv1(x)))


class ConvGRU(nn.Module):
    """h' = (1 - z) h + z q with context terms cz, cr, cq added before the gates' nonlinearities."""

    def __init__(self, hidden: int, cin: int):
        super().__init__()
        self.convz = nn.Conv2d(hidden + cin, hidden, 3, padding=1)
        self.convr = nn.Conv2d(hidden + cin, hidden, 3, padding=1)
        self.convq = nn.Conv2d(hidden + cin, hidden, 3, padding=1)

    def forward(self, h, cz, cr, cq, *xs):
        x = torch.cat(xs, dim=1)
        hx = torch.cat([h, x], dim=1)
        z = torch.sigmoid(self.convz(hx) + cz)
        r = torch.sigmoid(self.convr(hx) + cr)
        q = torch.tanh(self.convq(torch.cat([r * h, x], dim=1)) + cq)
        return (1 - z) * h + z * q


class BasicMotionEncoder(nn.Module):
    """(correlation taps, flow) -> ``out`` channels (the flow itself is the last two)."""

    def __init__(self, corr_planes: int, width: int, out: int):
        super().__init__()
        self.convc1 = nn.Conv2d(corr_planes, width, 1)
        self.convc2 = nn.Conv2d(width, width, 3, padding=1)
        self.convf1 = nn.Conv2d(2, width, 7, padding=3)
        self.convf2 = nn.Conv2d(width, width, 3, padding=1)
        self.conv = nn.Conv2d(2 * width, out - 2, 3, padding=1)

    def forward(self, flow: torch.Tensor, corr: torch.Tensor) -> torch.Tensor:
        c = F.relu(self.convc2(F.relu(self.convc1(corr))))
        f = F.relu(self.convf2(F.relu(self.convf1(flow))))
        return torch.cat([F.relu(self.conv(torch.cat([c, f], dim=1))), flow], dim=1)


def pool2x(x: torch.Tensor) -> torch.Tensor:
    return F.avg_pool2d(x, 3, stride=2, padding=1)


def interp(x: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    return F.interpolate(x, like.shape[2:], mode="bilinear", align_corners=True)


class BasicMultiUpdateBlock(nn.Module):
    """Multi-resolution GRUs (gru08 at 1/s, gru16 at 1/2s, gru32 at 1/4s), flow head, upsampling mask."""

    def __init__(self, dims: Sequence[int], n_gru: int, corr_planes: int, motion: Tuple[int, int],
                 head: int, factor: int):
        super().__init__()
        self.n_gru = n_gru
        self.encoder = BasicMotionEncoder(corr_planes, motion[0], motion[1])
        self.gru08 = ConvGRU(dims[2], motion[1] + dims[1] * (n_gru > 1))
        self.gru16 = ConvGRU(dims[1], dims[0] * (n_gru == 3) + dims[2])
        self.gru32 = ConvGRU(dims[0], dims[1])
        self.flow_head = FlowHead(dims[2], head)
        self.mask = nn.Sequential(nn.Conv2d(dims[2], head, 3, padding=1), nn.ReLU(inplace=True),
                                  nn.Conv2d(head, factor * factor * 9, 1))

    def forward(self, net: List[torch.Tensor], inp: List[List[torch.Tensor]], corr=None, flow=None,
                iter08: bool = True, iter16: bool = True, iter32: bool = True, update: bool = True):
        if iter32:
            net[2] = self.gru32(net[2], *inp[2], pool2x(net[1]))
        if iter16:
            extra = (interp(net[2], net[1]),) if self.n_gru > 2 else ()
            net[1] = self.gru16(net[1], *inp[1], pool2x(net[0]), *extra)
        if iter08:
            motion = self.encoder(flow, corr)
            extra = (interp(net[1], net[0]),) if self.n_gru > 1 else ()
            net[0] = self.gru08(net[0], *inp[0], motion, *extra)
        if not update:
            return net
        return net, 0.25 * self.mask(net[0]), self.flow_head(net[0])


def convex_upsample(flow: torch.Tensor, mask: torch.Tensor, factor: int) -> torch.Tensor:
    """(B, 2, h, w) flow and (B, 9 f^2, h, w) mask -> (B, 2, f h, f w): each fine pixel is a softmax
    mix of its coarse 3x3 neighbourhood (flow scaled by f)."""
    B, D, h, w = flow.shape
    m = torch.softmax(mask.view(B, 1, 9, factor, factor, h, w), dim=2)
    up = F.unfold(factor * flow, [3, 3], padding=1).view(B, D, 9, 1, 1, h, w)
    up = (m * up).sum(dim=2).permute(0, 1, 4, 2, 5, 3)
    return up.reshape(B, D, factor * h, factor * w)


__all__ = ["BasicEncoder", "MultiBasicEncoder", "ResidualBlock", "CorrPyramid1D", "correlation",
           "BasicMultiUpdateBlock", "convex_upsample"]
