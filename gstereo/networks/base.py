"""The interface every stereo network shares: input checks, normalisation, padding, outputs.

A network subclasses :class:`StereoNet` and implements :meth:`StereoNet.predict_padded` on
normalised, padded tensors; :meth:`StereoNet.forward` does the rest the same way for all of them:

    forward(left, right, hints=None, valid=None, k=10.0, c=1.0)
      left, right: (B, 3, H, W) float RGB in [0, 1]
      hints, valid: (B, 1, H, W) full-resolution disparity px / validity; either None -> no guide
      eval mode  -> (B, 1, H, W) disparity (px)
      train mode -> list of (B, 1, H, W) predictions [aux..., final], one per ``cfg["loss_weights"]``

An all-zero ``valid`` gives the bit-identical output of ``valid=None`` (the modulation weight is
exactly 1 there). ``cfg`` keys used here: ``mean``/``std`` (None: no normalisation), ``multiple``
(pad H and W up to it) and ``pad`` (which sides take the padding: ``"top_right"`` as PSMNet's
official test code, ``"bottom_right"``, or ``"centred"`` as RAFT-Stereo's demo).
"""

from __future__ import annotations

from typing import Any, Callable, Dict, List, Mapping, Optional, Sequence

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..registry import check_options

# where padding goes: PSMNet's test script (top and right), bottom and right, or centred on both axes
# (RAFT-Stereo's demo.py / evaluate_stereo.py: InputPadder, mode "sintel")
PAD_SIDES = ("top_right", "bottom_right", "centred")


def check_inputs(
    left: torch.Tensor,
    right: torch.Tensor,
    hints: Optional[torch.Tensor] = None,
    valid: Optional[torch.Tensor] = None,
) -> None:
    """Raise ValueError (showing the shapes received) unless the pair and hints fit the interface."""
    if left.dim() != 4 or left.shape[1] != 3:
        raise ValueError(f"left must be (B, 3, H, W), got {tuple(left.shape)}")
    if right.shape != left.shape:
        raise ValueError(f"right {tuple(right.shape)} must match left {tuple(left.shape)}")
    if not left.is_floating_point():
        raise ValueError(f"left/right must be float RGB in [0, 1], got {left.dtype}")
    B, _, H, W = left.shape
    for name, t in (("hints", hints), ("valid", valid)):
        if t is not None and tuple(t.shape) != (B, 1, H, W):
            raise ValueError(f"{name} must be ({B}, 1, {H}, {W}) like the images, got {tuple(t.shape)}")


def normalize(x: torch.Tensor, mean: Optional[Sequence[float]], std: Optional[Sequence[float]]) -> torch.Tensor:
    """(B, 3, H, W) RGB in [0, 1] -> ``(x - mean) / std`` per channel (unchanged when mean is None)."""
    if mean is None:
        return x
    m = torch.as_tensor(mean, dtype=x.dtype, device=x.device).view(1, -1, 1, 1)
    s = torch.as_tensor(std, dtype=x.dtype, device=x.device).view(1, -1, 1, 1)
    return (x - m) / s


class InputPadder:
    """Pads (…, H, W) tensors with zeros up to a multiple and crops results back.

    >>> p = InputPadder(5, 7, 4)
    >>> p.pad(torch.ones(1, 1, 5, 7)).shape, p.unpad(torch.ones(1, 1, 8, 8)).shape
    (torch.Size([1, 1, 8, 8]), torch.Size([1, 1, 5, 7]))
    """

    def __init__(self, height: int, width: int, multiple: int, sides: str = "top_right"):
        if sides not in PAD_SIDES:
            raise ValueError(f"pad sides must be one of {PAD_SIDES}, got {sides!r}")
        self.height, self.width = height, width
        self.ph = (-height) % multiple
        self.pw = (-width) % multiple
        self.top = {"top_right": self.ph, "bottom_right": 0, "centred": self.ph // 2}[sides]
        self.left = self.pw // 2 if sides == "centred" else 0

    @property
    def pads(self) -> tuple:
        """``F.pad``'s (left, right, top, bottom)."""
        return (self.left, self.pw - self.left, self.top, self.ph - self.top)

    def pad(self, x: torch.Tensor, **kw: Any) -> torch.Tensor:
        """(…, H, W) -> (…, H + ph, W + pw), zeros in the padding (``mode="replicate"``: the border)."""
        if self.ph == 0 and self.pw == 0:
            return x
        return F.pad(x, self.pads, **kw)

    def unpad(self, x: torch.Tensor) -> torch.Tensor:
        """(…, H + ph, W + pw) -> (…, H, W): drops what :meth:`pad` added."""
        return x[..., self.top : self.top + self.height, self.left : self.left + self.width]


def soft_argmin(cost: torch.Tensor, disparities: torch.Tensor) -> torch.Tensor:
    """Disparity regression: (B, D, H, W) scores -> (B, 1, H, W) ``sum_d softmax(cost)_d * d``.

    ``disparities`` is (D,) in the output's pixels. The scores are "higher is more likely"
    (PSMNet's convention: its 3D CNN learns the sign).
    """
    p = F.softmax(cost, dim=1)
    return torch.einsum("bdhw,d->bhw", p, disparities.to(p.dtype)).unsqueeze(1)


def build_model_with_cfg(cls: Callable[[Dict[str, Any]], nn.Module], variant: str,
                         default_cfgs: Mapping[str, Mapping[str, Any]], overrides: Mapping[str, Any],
                         pretrained_cfgs: Optional[Mapping[str, Mapping[str, Any]]] = None,
                         tuples: Sequence[str] = ()) -> nn.Module:
    """timm's pattern: ``cls(cfg)`` of ``variant``, whose ``cfg`` is its architecture ``default_cfgs[variant]``
    with the user's ``overrides`` (``--model-opt``: known keys only, numbers as numbers, one-line errors),
    ``name`` and the values of ``tuples`` as tuples. ``pretrained_cfgs[variant]`` (paper, code, official weight
    files: provenance, never options nor part of a run's id) becomes ``model.pretrained_cfg``."""
    defaults = default_cfgs[variant]
    check_options(overrides, defaults, f"{variant} (--model-opt)", numbers_only=True)
    cfg = dict(defaults, **overrides, name=variant)
    for key in tuples:
        if cfg.get(key) is not None:
            cfg[key] = tuple(cfg[key])
    model = cls(cfg)
    model.pretrained_cfg = dict((pretrained_cfgs or {}).get(variant, {}))
    return model


class StereoNet(nn.Module):
    """Base class of gstereo's networks; subclasses set ``self.cfg`` and implement ``predict_padded``.

    Declared for the pipeline around it: ``bytes_per_voxel`` (memory per pixel x disparity of its 4D
    volume, :mod:`gstereo.memory`; None: no estimate), ``vpp_inputs`` and ``context_from_original`` (under
    VPP: which image each part reads; True: the context encoder reads the original left image)."""

    cfg: Dict[str, Any]
    bytes_per_voxel: Optional[float] = None
    vpp_inputs: Dict[str, str] = {"network": "VPP pair"}
    context_from_original: bool = False

    def predict_padded(
        self,
        left: torch.Tensor,
        right: torch.Tensor,
        hints: Optional[torch.Tensor],
        valid: Optional[torch.Tensor],
        k: float,
        c: float,
    ) -> List[torch.Tensor]:
        """Normalised, padded (B, 3, H', W') images and (B, 1, H', W') hints (or None) ->
        list of (B, 1, H', W') predictions: all of them in train mode, at least the final one in eval."""
        raise NotImplementedError

    def forward(
        self,
        left: torch.Tensor,
        right: torch.Tensor,
        hints: Optional[torch.Tensor] = None,
        valid: Optional[torch.Tensor] = None,
        k: float = 10.0,
        c: float = 1.0,
    ):
        check_inputs(left, right, hints, valid)
        guided = hints is not None and valid is not None
        cfg = self.cfg
        padder = InputPadder(left.shape[-2], left.shape[-1], cfg["multiple"], cfg.get("pad", "top_right"))
        x_l = padder.pad(normalize(left, cfg.get("mean"), cfg.get("std")))
        x_r = padder.pad(normalize(right, cfg.get("mean"), cfg.get("std")))
        g = v = None
        if guided:
            v = padder.pad(valid.to(torch.float32))
            h = padder.pad(hints.to(torch.float32))
            g = torch.where(v > 0, h, torch.zeros_like(h))  # no NaN/garbage under invalid pixels
        outs = [padder.unpad(o) for o in self.predict_padded(x_l, x_r, g, v, k, c)]
        if self.training:
            n = len(cfg["loss_weights"])
            if len(outs) != n:
                raise RuntimeError(f"{type(self).__name__} gave {len(outs)} outputs for {n} loss weights")
            return outs
        return outs[-1]


def count_parameters(model: nn.Module) -> int:
    """Number of trainable parameters."""
    return sum(p.numel() for p in model.parameters() if p.requires_grad)
