"""THE METHOD: Gaussian modulation of stereo volumes by sparse disparity hints.

Poggi et al., "Guided Stereo Matching", CVPR 2019, Eq. 2 (similarity volumes: correlation,
concatenated features) and Eq. 4 (dissimilarity costs: SAD, census/Hamming):

    similarity:     G = (1 - v + v * k * exp(-(d - g)^2 / (2 c^2))) * F
    dissimilarity:  G = (1 - v + v * k * (1 - exp(-(d - g)^2 / (2 c^2)))) * F

``g`` and ``c`` are in disparity pixels of the volume's own resolution, ``k`` is unitless.
Every pipeline (SGM, PSMNet, iResNet, MC-CNN) calls these functions; there is no other copy.
"""

from __future__ import annotations

from typing import Literal, Optional, Tuple

import torch
import torch.nn.functional as F

Kind = Literal["similarity", "dissimilarity"]
ResampleMode = Literal["nearest", "average"]
RESAMPLE_MODES = ("nearest", "average")  # nearest: the paper's (official demo); average: gstereo's

# exp(-x) for x > 80 is below 2e-35: clamping keeps the Gaussian out of float32 denormals
# (which slow CPU kernels by 5-20%) at a cost far below float32 resolution near 1.
_MAX_EXPONENT = 80.0


def _check_hints(hints: torch.Tensor, valid: torch.Tensor) -> None:
    if hints.dim() != 4 or hints.shape[1] != 1:
        raise ValueError(f"hints must be (B, 1, H, W), got {tuple(hints.shape)}")
    if valid.shape != hints.shape:
        raise ValueError(
            f"valid must match hints {tuple(hints.shape)}, got {tuple(valid.shape)}"
        )


def modulation_weight(
    hints: torch.Tensor,
    valid: torch.Tensor,
    disparities: torch.Tensor,
    k: float = 10.0,
    c: float = 1.0,
    kind: Kind = "similarity",
) -> torch.Tensor:
    """Per-pixel, per-disparity multiplicative weight of the guided stereo method.

    Args:
        hints: (B, 1, H, W) hint disparities ``g`` in pixels at the volume's resolution.
        valid: (B, 1, H, W) hint validity ``v`` in [0, 1] (bool or float).
        disparities: (D,) the disparity (pixels, volume resolution) of each volume bin, so that
            sub-sampled or offset disparity axes are described exactly.
        k: peak gain (>= 1 in the paper), unitless.
        c: Gaussian width in pixels at the volume's resolution (> 0).
        kind: ``"similarity"`` (Eq. 2) or ``"dissimilarity"`` (Eq. 4).

    Returns:
        (B, D, H, W) weights; exactly 1 where ``valid`` is 0.

    >>> g = torch.full((1, 1, 1, 1), 2.0); v = torch.ones_like(g)
    >>> w = modulation_weight(g, v, torch.arange(5.0), k=10, c=1)
    >>> [round(x, 3) for x in w.flatten().tolist()]
    [1.353, 6.065, 10.0, 6.065, 1.353]
    """
    _check_hints(hints, valid)
    if disparities.dim() != 1:
        raise ValueError(f"disparities must be (D,), got {tuple(disparities.shape)}")
    if not c > 0:
        raise ValueError(f"c must be > 0, got {c}")
    if kind not in ("similarity", "dissimilarity"):
        raise ValueError(f"kind must be 'similarity' or 'dissimilarity', got {kind!r}")
    dtype = hints.dtype if hints.is_floating_point() else torch.float32
    v = valid.to(dtype)
    d = disparities.to(device=hints.device, dtype=dtype).view(1, -1, 1, 1)
    # (B, D, H, W): the one volume-sized temporary of a (B, D, H, W) volume.
    w = (d - hints.to(dtype)).square_().mul_(1.0 / (2.0 * c * c)).clamp_(max=_MAX_EXPONENT)
    w = w.neg_().exp_()
    if kind == "dissimilarity":
        w = w.neg_().add_(1.0)
    return w.mul_(v * k).add_(1.0 - v)


def modulate(
    volume: torch.Tensor,
    hints: torch.Tensor,
    valid: torch.Tensor,
    disparities: Optional[torch.Tensor] = None,
    k: float = 10.0,
    c: float = 1.0,
    kind: Kind = "similarity",
    inplace: bool = False,
) -> torch.Tensor:
    """Apply the guided stereo modulation to a volume.

    Args:
        volume: (B, D, H, W) correlation / cost volume, or (B, C, D, H, W) feature volume
            (e.g. PSMNet's 4D concatenation volume; all C channels get the same weight).
        hints, valid: (B, 1, H, W) at the volume's resolution (see :func:`resample_hints`).
        disparities: (D,) disparity of each bin in volume pixels; default ``arange(D)``.
        k, c, kind: see :func:`modulation_weight`.
        inplace: multiply ``volume`` in place (no autograd through it; saves one volume).

    Returns:
        Tensor shaped like ``volume``. Differentiable w.r.t. ``volume`` unless ``inplace``.

    Memory: one temporary of (B, D, H, W) elements beyond the output.
    """
    if volume.dim() not in (4, 5):
        raise ValueError(f"volume must be (B,D,H,W) or (B,C,D,H,W), got {tuple(volume.shape)}")
    B, D, H, W = (volume.shape[0],) + tuple(volume.shape[-3:])
    if hints.shape != (B, 1, H, W):
        raise ValueError(
            f"hints {tuple(hints.shape)} do not match volume {tuple(volume.shape)}: "
            f"expected ({B}, 1, {H}, {W}); bring them to the volume's resolution first"
        )
    if disparities is None:
        disparities = torch.arange(D, device=volume.device, dtype=volume.dtype)
    if disparities.numel() != D:
        raise ValueError(f"{disparities.numel()} disparities given for a volume with D={D}")
    w = modulation_weight(hints.to(volume.dtype), valid, disparities, k, c, kind)
    if volume.dim() == 5:
        w = w.unsqueeze(1)  # B x 1 x D x H x W, broadcast over feature channels
    return volume.mul_(w) if inplace else volume * w


def _cells(x: torch.Tensor, stride: int, fill: float) -> torch.Tensor:
    """(B, 1, H, W) -> (B, 1, ceil(H/s), ceil(W/s), s*s): each s x s cell, row-major, ``fill`` beyond H, W."""
    B, _, H, W = x.shape
    ph, pw = (-H) % stride, (-W) % stride
    x = F.pad(x, (0, pw, 0, ph), value=fill)
    Hs, Ws = (H + ph) // stride, (W + pw) // stride
    x = x.view(B, 1, Hs, stride, Ws, stride).permute(0, 1, 2, 4, 3, 5)
    return x.reshape(B, 1, Hs, Ws, stride * stride)


def resample_hints(
    hints: torch.Tensor,
    valid: torch.Tensor,
    stride: int,
    mode: ResampleMode = "nearest",
    spread: float = 1.0,
) -> Tuple[torch.Tensor, torch.Tensor]:
    """Bring full-resolution hints to a volume computed at 1/``stride`` resolution.

    Disparity values are divided by ``stride`` (a disparity of s*g full-res pixels is g pixels
    at 1/s). Remember to divide ``c`` by ``stride`` too (:func:`guide` does both).

    Args:
        hints: (B, 1, H, W) full-resolution hint disparities (pixels).
        valid: (B, 1, H, W) validity (bool or {0, 1}).
        stride: integer downsampling factor s >= 1; H and W need not be multiples of s
            (the last partial cell counts only its own pixels).
        mode: ``"nearest"`` (default, the paper's: the official demo mattpoggi/guided-stereo
            samples pixel (s*i, s*j) only, which drops about (s^2-1)/s^2 of sparse hints);
            ``"average"`` (gstereo's): the valid-weighted mean of the hints of each s x s cell, except
            in a cell whose hints spread (max - min) more than ``spread`` px at 1/s (a depth edge),
            which takes the valid hint nearest to (s*i, s*j) (row-major on ties) instead of a
            disparity that lies on neither side (``benchmarks/bench_resampling.py`` measured it).
        spread: the edge test of ``"average"``, pixels at 1/``stride`` resolution.

    Returns:
        (hints_s, valid_s), each (B, 1, ceil(H/s), ceil(W/s)); ``valid_s`` is float {0, 1}.

    >>> g = torch.zeros(1, 1, 4, 4); v = torch.zeros_like(g); g[0, 0, 1, 1] = 8.0; v[0, 0, 1, 1] = 1
    >>> resample_hints(g, v, 2, "average")[0][0, 0].tolist()
    [[4.0, 0.0], [0.0, 0.0]]
    >>> resample_hints(g, v, 2)[1].sum().item()
    0.0
    """
    _check_hints(hints, valid)
    if stride < 1 or int(stride) != stride:
        raise ValueError(f"stride must be a positive integer, got {stride}")
    if mode not in RESAMPLE_MODES:
        raise ValueError(f"mode must be one of {', '.join(RESAMPLE_MODES)}, got {mode!r}")
    stride = int(stride)
    v = valid.to(hints.dtype if hints.is_floating_point() else torch.float32)
    g = hints.to(v.dtype) * v  # zero out garbage under invalid pixels
    if stride == 1:
        return g, v
    if mode == "nearest":
        return g[..., ::stride, ::stride] / stride, v[..., ::stride, ::stride].clone()
    num = F.avg_pool2d(g, stride, stride, ceil_mode=True, count_include_pad=False)
    den = F.avg_pool2d(v, stride, stride, ceil_mode=True, count_include_pad=False)
    has = den > 0
    mean = torch.where(has, num / den.clamp_min(1e-12), torch.zeros_like(num))
    inf = torch.full_like(g, float("inf"))
    big = F.max_pool2d(torch.where(v > 0, g, -inf), stride, stride, ceil_mode=True)
    small = -F.max_pool2d(torch.where(v > 0, -g, -inf), stride, stride, ceil_mode=True)
    mixed = has & (big - small > spread * stride)
    if mixed.any():
        dy, dx = torch.meshgrid(torch.arange(stride), torch.arange(stride), indexing="ij")
        key = ((dy**2 + dx**2) * stride * stride + dy * stride + dx).flatten().to(v)  # distance, then order
        key = torch.where(_cells(v, stride, 0.0) > 0, key, torch.full_like(key, float("inf")))
        pick = _cells(g, stride, 0.0).gather(-1, key.argmin(-1, keepdim=True))[..., 0]
        mean = torch.where(mixed, pick, mean)
    return mean / stride, has.to(v.dtype)


def guide(
    volume: torch.Tensor,
    hints: torch.Tensor,
    valid: torch.Tensor,
    stride: int = 1,
    disparities: Optional[torch.Tensor] = None,
    k: float = 10.0,
    c: float = 1.0,
    kind: Kind = "similarity",
    mode: ResampleMode = "nearest",
    inplace: bool = False,
) -> torch.Tensor:
    """Modulate a volume at 1/``stride`` resolution with full-resolution hints.

    Resamples hints with :func:`resample_hints` (disparity / stride), uses ``c / stride`` as
    the width, then calls :func:`modulate`. ``volume`` is (B, D, H', W') or (B, C, D, H', W')
    with H' = ceil(H / stride) (or smaller: extra hint rows/cols beyond the volume are cropped).
    ``disparities`` is in volume pixels (default ``arange(D)``).
    """
    g, v = resample_hints(hints, valid, stride, mode)
    Hv, Wv = volume.shape[-2:]
    if g.shape[-2] < Hv or g.shape[-1] < Wv:
        raise ValueError(
            f"hints {tuple(hints.shape)} at stride {stride} give {tuple(g.shape[-2:])}, "
            f"smaller than the volume's {(Hv, Wv)}"
        )
    g, v = g[..., :Hv, :Wv], v[..., :Hv, :Wv]
    return modulate(volume, g, v, disparities, k, c / stride, kind, inplace)
