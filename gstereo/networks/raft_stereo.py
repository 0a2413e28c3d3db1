"""RAFT-Stereo (Lipson, Teed, Deng, 3DV 2021), guided on its level-0 all-pairs correlation volume.

    fnet (both views, 1/s, s = 2^n_downsample) -> C[b, y, x, x'] = <f_L, f_R> / sqrt(C)
    -> guided stereo modulation, C *= k exp(-((x - x') - g/s)^2 / (2 c^2)) at hinted pixels,
       before the avg-pool pyramid (so every level inherits it; the weight is a function of the
       hypothesis x - x', as in the VPP reference's guided RAFT-Stereo; k scales the signed score)
    -> ``iters`` GRU updates of the match x' = x - d, sampling 9 taps on each of 4 levels
    -> convex upsampling; disparity = -flow_x.

Defaults are the VPP reference's guided RAFT-Stereo: hints reach 1/s by nearest sampling
(:func:`gstereo.guidance.resample_hints`; ``guide_mode=average`` is gstereo's option) and ``c`` is
in the volume's pixels, c = 1 at 1/s (``c_units=volume``; ``c_units=image`` divides c by s as
gstereo's PSMNet and iResNet and the official guided PSMNet do). Images are padded to a multiple
of 32 centred, replicating the border, as the official ``demo.py`` / ``evaluate_stereo.py``
(``pad=centred``; ``bottom_right`` is the previous default); hints are padded with zeros. Under ``--guidance vpp``
the context encoder keeps the *original* left image, the feature encoder sees the painted pair
(``context=`` in :meth:`RAFTStereo.forward`), as the VPP reference does.

Variants (``default_cfgs``): ``raft-stereo`` loads ``raftstereo-sceneflow.pth``,
``-middlebury.pth`` and ``-eth3d.pth`` (337 keys in their ``module.`` layout, 11,116,176
parameters; ``shared/reference/raftstereo_checkpoint_keys.tsv``); ``raft-stereo-realtime`` loads
``raftstereo-realtime.pth`` (shared backbone, n_downsample 3, 2 GRUs, slow-fast, 7 iterations);
``raft-stereo-rvc`` loads ``iraftstereo_rvc.pth`` (instance-norm context); ``raft-stereo-tiny`` is
a small preset (1/4 widths, correlation at 1/8, 4 training / 8 test iterations) that trains
in minutes on a CPU. ``--model-opt iters=N`` sets the iterations.
"""

from __future__ import annotations

from typing import Any, Dict, List, Mapping, Optional

import torch
import torch.nn as nn

from .. import guidance
from ..errors import GStereoError
from . import MODELS
from .base import PAD_SIDES, InputPadder, StereoNet, build_model_with_cfg, check_inputs, normalize
from .raft_blocks import (BasicEncoder, BasicMultiUpdateBlock, CorrPyramid1D, MultiBasicEncoder, ResidualBlock,
                          convex_upsample, correlation)

_PAPER = "Lipson, Teed, Deng, RAFT-Stereo: Multilevel Recurrent Field Transforms for Stereo Matching, 3DV 2021"
_SOURCE = "https://github.com/princeton-vl/RAFT-Stereo (download_models.sh: models.zip)"
_BASE: Dict[str, Any] = dict(
    hidden_dims=(128, 128, 128), context_norm="batch", n_downsample=2, n_gru_layers=3, slow_fast_gru=False,
    shared_backbone=False, corr_levels=4, corr_radius=4, iters=32, train_iters=16, gamma=0.9,
    widths=(64, 96, 128), fdim=256, motion=(64, 128), head=256, maxdisp=700,
    mean=(0.5, 0.5, 0.5), std=(0.5, 0.5, 0.5), multiple=32, pad="centred", guide_mode="nearest", c_units="volume",
)
default_cfgs: Dict[str, Dict[str, Any]] = {
    "raft-stereo": dict(_BASE),
    "raft-stereo-realtime": dict(_BASE, shared_backbone=True, n_downsample=3, n_gru_layers=2, slow_fast_gru=True, iters=7),
    "raft-stereo-rvc": dict(_BASE, context_norm="instance"),
    "raft-stereo-tiny": dict(_BASE, hidden_dims=(32, 32, 32), n_downsample=3, widths=(16, 24, 32),
                             fdim=64, motion=(32, 48), head=64, iters=8, train_iters=4, maxdisp=192),
}
# Provenance, not options: where each variant comes from and its official weight files.
_ORIGIN = dict(paper=_PAPER, source=_SOURCE, license="MIT")
pretrained_cfgs: Dict[str, Dict[str, Any]] = {
    "raft-stereo": dict(_ORIGIN, weights={"sceneflow": "raftstereo-sceneflow.pth",
                                          "middlebury": "raftstereo-middlebury.pth", "eth3d": "raftstereo-eth3d.pth"}),
    "raft-stereo-realtime": dict(_ORIGIN, weights={"realtime": "raftstereo-realtime.pth"}),
    "raft-stereo-rvc": dict(_ORIGIN, weights={"rvc": "iraftstereo_rvc.pth"}),
    "raft-stereo-tiny": dict(_ORIGIN, paper=_PAPER + " (gstereo small preset)", source="gstereo"),
}
# The arguments each variant needs, in the reference's own words (README.md of R).
_NEEDS = {
    "raft-stereo": "default arguments",
    "raft-stereo-realtime": "--shared_backbone --n_downsample 3 --n_gru_layers 2 --slow_fast_gru --valid_iters 7",
    "raft-stereo-rvc": "--context_norm instance",
    "raft-stereo-tiny": "gstereo's tiny preset",
}


class RAFTStereo(StereoNet):
    """RAFT-Stereo behind gstereo's network interface (:mod:`gstereo.networks.base`)."""

    #: under VPP the context encoder reads the original left image (``context=`` of forward)
    vpp_inputs = {"feature encoder": "VPP pair", "context encoder": "original left"}
    context_from_original = True

    def __init__(self, cfg: Dict[str, Any]):
        super().__init__()
        for key in ("iters", "train_iters"):
            if isinstance(cfg[key], bool) or not isinstance(cfg[key], int) or cfg[key] < 1:
                raise GStereoError(f"{cfg.get('name', 'raft-stereo')} {key} must be an integer >= 1, got {cfg[key]!r}")
        if cfg["guide_mode"] not in ("average", "nearest"):
            raise GStereoError(f"guide_mode must be average or nearest, got {cfg['guide_mode']!r}")
        if cfg["c_units"] not in ("volume", "image"):
            raise GStereoError(f"c_units must be volume (c at 1/s, the reference) or image (c / s), got {cfg['c_units']!r}")
        if cfg["pad"] not in PAD_SIDES:
            raise GStereoError(f"pad must be one of {', '.join(PAD_SIDES)}, got {cfg['pad']!r}")
        n = cfg["train_iters"]  # RAFT-Stereo's sequence loss: prediction i of n weighs gamma^(n - 1 - i)
        self.cfg = cfg = dict(cfg, loss_weights=tuple(cfg["gamma"] ** (n - 1 - i) for i in range(n)))
        dims, n_gru = list(cfg["hidden_dims"]), cfg["n_gru_layers"]
        self.cnet = MultiBasicEncoder(dims, cfg["context_norm"], cfg["n_downsample"], cfg["widths"])
        planes = cfg["corr_levels"] * (2 * cfg["corr_radius"] + 1)
        self.update_block = BasicMultiUpdateBlock(dims, n_gru, planes, tuple(cfg["motion"]), cfg["head"],
                                                  2 ** cfg["n_downsample"])
        self.context_zqr_convs = nn.ModuleList(
            [nn.Conv2d(dims[i], dims[i] * 3, 3, padding=1) for i in range(n_gru)])
        w = cfg["widths"][2]
        if cfg["shared_backbone"]:
            self.conv2 = nn.Sequential(ResidualBlock(w, w, "instance", 1), nn.Conv2d(w, cfg["fdim"], 3, padding=1))
        else:
            self.fnet = BasicEncoder(cfg["fdim"], "instance", cfg["n_downsample"], cfg["widths"])

    # ------------------------------------------------------------------ checkpoints
    def explain_checkpoint(self, sd: Mapping[str, torch.Tensor]) -> Optional[str]:
        """Which variant a state dict (no ``module.`` prefix) belongs to, when not this one."""
        variant = checkpoint_variant(sd)
        if variant is None or variant == self.cfg.get("name"):
            return None
        return f"it is a {variant} checkpoint: load it with --model {variant} (the reference's {_NEEDS[variant]})"

    # ------------------------------------------------------------------ forward
    def forward(self, left, right, hints=None, valid=None, k: float = 10.0, c: float = 1.0,
                context: Optional[torch.Tensor] = None):
        """(B, 3, H, W) RGB in [0, 1] (+ (B, 1, H, W) hints / valid) -> (B, 1, H, W) disparity px in
        eval mode, or the ``train_iters`` predictions in train mode. ``context``: (B, 3, H, W) image
        for the context encoder (default ``left``)."""
        check_inputs(left, right, hints, valid)
        if context is not None and context.shape != left.shape:
            raise ValueError(f"context {tuple(context.shape)} must match left {tuple(left.shape)}")
        cfg = self.cfg
        padder = InputPadder(left.shape[-2], left.shape[-1], cfg["multiple"], cfg["pad"])  # images: replicate

        def prep(x: torch.Tensor) -> torch.Tensor:
            return padder.pad(normalize(x, cfg["mean"], cfg["std"]), mode="replicate")

        x1, x2 = prep(left), prep(right)
        xc = prep(context) if context is not None else None
        g = v = None
        if hints is not None and valid is not None:
            v = padder.pad(valid.to(torch.float32))
            g = torch.where(v > 0, padder.pad(hints.to(torch.float32)), torch.zeros_like(v))
        iters = cfg["train_iters"] if self.training else cfg["iters"]
        outs = [padder.unpad(-f) for f in self.refine(x1, x2, xc, g, v, k, c, iters)]
        return outs if self.training else outs[-1]

    def modulation(self, g: torch.Tensor, v: torch.Tensor, W1: int, W2: int, k: float, c: float) -> torch.Tensor:
        """(B, 1, H, W) full-res hints -> (B, H', W1, W2) weight of C[b, y, x, x'] at 1/s.

        The weight of hypothesis x - x' against hint h = g/s equals the paper's Gaussian over x'
        centred on the target column x - h, so :func:`gstereo.guidance.modulation_weight` gives it
        with ``disparities = arange(W2)`` and ``hints = x - h``.
        """
        s = 2 ** self.cfg["n_downsample"]
        gs, vs = guidance.resample_hints(g, v, s, self.cfg["guide_mode"])
        gs, vs = gs[..., :W1], vs[..., :W1]
        cols = torch.arange(W1, device=g.device, dtype=gs.dtype).view(1, 1, 1, -1)
        target = torch.where(vs > 0, cols - gs, torch.zeros_like(gs))
        width = c / s if self.cfg["c_units"] == "image" else c
        w = guidance.modulation_weight(target, vs, torch.arange(W2, device=g.device, dtype=gs.dtype), k, width)
        return w.permute(0, 2, 3, 1)  # B x H x W1 x W2

    def refine(self, x1, x2, xc, g, v, k, c, iters: int) -> List[torch.Tensor]:
        """Normalised, padded images -> list of (B, 1, H, W) upsampled flow_x (one per kept iteration)."""
        cfg = self.cfg
        n_gru, s = cfg["n_gru_layers"], 2 ** cfg["n_downsample"]
        B = x1.shape[0]
        if cfg["shared_backbone"]:
            ctx, trunk = self.cnet(torch.cat([x1, x2]), levels=n_gru, dual=True)
            f1, f2 = self.conv2(trunk).split(B)
            if xc is not None:
                ctx = self.cnet(xc, levels=n_gru)
        else:
            ctx = self.cnet(x1 if xc is None else xc, levels=n_gru)
            f1, f2 = self.fnet(torch.cat([x1, x2])).split(B)
        net = [torch.tanh(h) for h, _ in ctx]
        inp = [list(conv(torch.relu(cx)).split(conv.out_channels // 3, dim=1))
               for (_, cx), conv in zip(ctx, self.context_zqr_convs)]
        vol = correlation(f1, f2)  # B x H x W1 x W2, float32
        if g is not None:
            vol = vol * self.modulation(g, v, vol.shape[2], vol.shape[3], k, c)
        corr = CorrPyramid1D(vol, cfg["corr_levels"], cfg["corr_radius"])
        del vol
        _, _, h, w = f1.shape
        x0 = torch.arange(w, device=x1.device, dtype=torch.float32).view(1, 1, w).expand(B, h, w)
        x = x0.clone()
        zeros = torch.zeros_like(x0)
        ub, out = self.update_block, []
        for it in range(iters):
            x = x.detach()
            taps = corr.lookup(x).to(net[0].dtype)
            flow = torch.stack([x - x0, zeros], dim=1).to(net[0].dtype)
            if n_gru == 3 and cfg["slow_fast_gru"]:
                net = ub(net, inp, iter32=True, iter16=False, iter08=False, update=False)
            if n_gru >= 2 and cfg["slow_fast_gru"]:
                net = ub(net, inp, iter32=n_gru == 3, iter16=True, iter08=False, update=False)
            net, mask, delta = ub(net, inp, taps, flow, iter32=n_gru == 3, iter16=n_gru >= 2)
            x = x + delta[:, 0].float()  # the y update is dropped: matches stay on the row
            if not self.training and it < iters - 1:
                continue
            out.append(convex_upsample(torch.stack([x - x0, zeros], dim=1), mask.float(), s)[:, :1])
        return out


def checkpoint_variant(sd: Mapping[str, Any]) -> Optional[str]:
    """The variant a RAFT-Stereo state dict was saved from, by its keys and shapes (None: not RAFT-Stereo)."""
    keys = {k[len("module."):] if k.startswith("module.") else k: v for k, v in sd.items()}
    if "cnet.conv1.weight" not in keys or "update_block.gru08.convz.weight" not in keys:
        return None
    if "conv2.0.conv1.weight" in keys and not any(k.startswith("fnet.") for k in keys):
        return "raft-stereo-realtime"
    if "cnet.norm1.weight" not in keys:
        return "raft-stereo-rvc"
    f = keys.get("fnet.conv2.weight")
    if f is not None and tuple(f.shape)[0] == default_cfgs["raft-stereo-tiny"]["fdim"]:
        return "raft-stereo-tiny"
    return "raft-stereo"


def _create(variant: str, **overrides: Any) -> RAFTStereo:
    return build_model_with_cfg(RAFTStereo, variant, default_cfgs, overrides, pretrained_cfgs,
                                tuples=("hidden_dims", "widths", "motion", "mean", "std"))


def _register(variant: str, doc: str) -> None:
    def make(**overrides: Any) -> RAFTStereo:
        return _create(variant, **overrides)

    make.__doc__ = doc
    MODELS.register(variant)(make)


_register("raft-stereo", "RAFT-Stereo, released layout (sceneflow / middlebury / eth3d checkpoints, 11.1M parameters).")
_register("raft-stereo-realtime", "RAFT-Stereo realtime: shared backbone, 1/8 resolution, 2 GRUs, slow-fast, 7 iterations.")
_register("raft-stereo-rvc", "iRAFT-Stereo (RVC): instance-norm context encoder.")
_register("raft-stereo-tiny", "RAFT-Stereo small preset: 1/4 widths, 1/8 resolution, 8 iterations (CPU training).")
