"""MC-CNN fast (Zbontar and LeCun, JMLR 2016): a 5-layer patch feature network and its
cosine-similarity volume, with the pretrained weights of CNES's Apache-2.0 ``mccnn`` package.

The module layout (``conv_blocks`` = 5 unpadded 3x3 convolutions with 64 maps and ReLU between
them, 11x11 receptive field, L2-normalised output) matches the ``mccnn`` package's ``FastMcCnn``,
so its checkpoints (``mc_cnn_fast_mb_weights.pt`` trained on Middlebury,
``mc_cnn_fast_data_fusion_contest.pt`` on the IEEE GRSS Data Fusion Contest) load strictly.
Input as in that package: one grey channel standardised per image ((I - mean) / std).
Differences: the image is reflect-padded by 5 px so features are full resolution, and the
volume is built for left-to-right positive disparities (the package uses negative ones).
"""

from __future__ import annotations

import importlib
import os
from pathlib import Path
from typing import Dict, Optional

import torch
import torch.nn as nn
import torch.nn.functional as F

from ..errors import GStereoError
from .correlation import band_correlation

WEIGHT_FILES: Dict[str, str] = {
    "middlebury": "mc_cnn_fast_mb_weights.pt",
    "dfc": "mc_cnn_fast_data_fusion_contest.pt",
}
WEIGHTS_ENV = "GSTEREO_MCCNN_WEIGHTS"
_SOURCE = (
    "MC-CNN fast weights come with the Apache-2.0 PyPI package `mccnn` (CNES Pandora_MCCNN, "
    "mc_cnn/weights/); pass --weights FILE_OR_DIR, `pip install mccnn`, or set " + WEIGHTS_ENV
)

default_cfgs: Dict[str, Dict] = {
    "mccnn-fast.middlebury": dict(
        file=WEIGHT_FILES["middlebury"], source="PyPI mccnn 1.4.1 (CNES Pandora_MCCNN)",
        license="Apache-2.0", paper="Zbontar and LeCun, JMLR 2016", input="grey, (I-mean)/std",
        receptive_field=11, features=64,
    ),
    "mccnn-fast.dfc": dict(
        file=WEIGHT_FILES["dfc"], source="PyPI mccnn 1.4.1 (CNES Pandora_MCCNN)",
        license="Apache-2.0", paper="Zbontar and LeCun, JMLR 2016", input="grey, (I-mean)/std",
        receptive_field=11, features=64,
    ),
}


class McCnnFast(nn.Module):
    """MC-CNN fast feature tower: (B, 1, H, W) standardised grey -> (B, 64, H, W) unit features."""

    def __init__(self, features: int = 64, layers: int = 5):
        super().__init__()
        blocks = []
        for i in range(layers):
            blocks.append(nn.Conv2d(1 if i == 0 else features, features, 3))
            if i < layers - 1:
                blocks.append(nn.ReLU())
        self.conv_blocks = nn.Sequential(*blocks)
        self.pad = layers  # one pixel per unpadded 3x3 conv
        self.cfg: Dict = dict(default_cfgs["mccnn-fast.middlebury"])

    def forward(self, gray: torch.Tensor) -> torch.Tensor:
        if gray.dim() != 4 or gray.shape[1] != 1:
            raise ValueError(f"gray must be (B, 1, H, W), got {tuple(gray.shape)}")
        x = F.pad(gray, (self.pad,) * 4, mode="reflect")
        return F.normalize(self.conv_blocks(x), p=2, dim=1)


def standardize(gray: torch.Tensor) -> torch.Tensor:
    """Per-image ``(I - mean) / std`` of (B, 1, H, W) grey images (std 0 -> 1), as ``mccnn`` does."""
    mean = gray.mean(dim=(1, 2, 3), keepdim=True)
    std = gray.std(dim=(1, 2, 3), unbiased=False, keepdim=True)
    return (gray - mean) / torch.where(std > 0, std, torch.ones_like(std))


def rgb_to_gray(rgb: torch.Tensor) -> torch.Tensor:
    """(B, 3, H, W) RGB -> (B, 1, H, W) luma (ITU-R BT.601 weights, as OpenCV)."""
    if rgb.dim() != 4 or rgb.shape[1] != 3:
        raise ValueError(f"rgb must be (B, 3, H, W), got {tuple(rgb.shape)}")
    w = rgb.new_tensor([0.299, 0.587, 0.114]).view(1, 3, 1, 1)
    return (rgb * w).sum(dim=1, keepdim=True)


def cosine_volume(left: torch.Tensor, right: torch.Tensor, max_disp: int) -> torch.Tensor:
    """Cosine similarity ``s(x, d) = <f_L(x), f_R(x - d)>`` of unit features.

    Args:
        left, right: (B, C, H, W) L2-normalised features.
        max_disp: number of disparities D (bins 0..D-1, pixels).

    Returns:
        (B, D, H, W) similarity in [-1, 1]. Where ``x - d < 0`` (no right pixel) the value of
        the largest visible disparity ``d = x`` is repeated, a neutral value for aggregation
        (as :func:`gstereo.sgm.cost.hamming_cost` does).
    """
    if left.shape != right.shape or left.dim() != 4:
        raise ValueError(f"features must be equal (B,C,H,W), got {tuple(left.shape)}, {tuple(right.shape)}")
    B, C, H, W = left.shape
    if max_disp < 1:
        raise ValueError(f"max_disp must be >= 1, got {max_disp}")
    out = band_correlation(left, right, 1 - max_disp, 0).flip(1)  # channel d: <f_L(x), f_R(x - d)>
    idx = torch.arange(min(max_disp, W), device=left.device)
    diag = out[:, idx, :, idx].permute(1, 2, 0)  # B x H x x: s(x, d = x), never overwritten below
    for d in range(1, max_disp):
        out[:, d, :, : min(d, W)] = diag[..., : min(d, W)]
    return out


def resolve_weights(weights: Optional[str] = None, dataset: str = "middlebury") -> Path:
    """Find an MC-CNN fast checkpoint.

    Order: ``weights`` (a file, or a folder holding the standard file name), the installed
    ``mccnn`` package's resources (``mc_cnn.weights``), then ``$GSTEREO_MCCNN_WEIGHTS``
    (file or folder). Raises :class:`GStereoError` naming where weights come from.
    """
    if dataset not in WEIGHT_FILES:
        raise GStereoError(f"unknown MC-CNN training set {dataset!r}; known: {', '.join(WEIGHT_FILES)}")
    fname = WEIGHT_FILES[dataset]

    def pick(p: Path) -> Optional[Path]:
        p = p.expanduser()
        if p.is_dir():
            p = p / fname
        return p if p.is_file() else None

    if weights:
        found = pick(Path(weights))
        if found is None:
            raise GStereoError(f"MC-CNN weights not found at {weights} (looked for {fname}). {_SOURCE}")
        return found
    try:
        res = importlib.import_module("mc_cnn.weights")
        from importlib.resources import files

        cand = Path(str(files(res).joinpath(fname)))
        if cand.is_file():
            return cand
    except ImportError:
        pass
    env = os.environ.get(WEIGHTS_ENV)
    if env and pick(Path(env)) is not None:
        return pick(Path(env))
    raise GStereoError(f"MC-CNN weights {fname} not found. {_SOURCE}")


def load_mccnn(path: Path, map_location: str = "cpu") -> McCnnFast:
    """Build :class:`McCnnFast` and load a checkpoint strictly (``model`` wrapping and
    ``module.`` prefixes accepted). Raises :class:`GStereoError` on unreadable or foreign files."""
    try:
        state = torch.load(str(path), map_location=map_location, weights_only=True)
    except Exception as e:  # torch raises many types for corrupt files
        raise GStereoError(f"cannot read MC-CNN weights {path}: {type(e).__name__}: {e}".splitlines()[0])
    sd = state.get("model", state.get("state_dict", state)) if isinstance(state, dict) else None
    if not isinstance(sd, dict):
        raise GStereoError(f"{path} holds no state dict")
    sd = {k[7:] if k.startswith("module.") else k: v for k, v in sd.items()}
    net = McCnnFast()
    try:
        net.load_state_dict(sd, strict=True)
    except RuntimeError as e:
        raise GStereoError(f"{path} is not an MC-CNN fast checkpoint: {str(e).splitlines()[0]}")
    tag = next((t for t, f in WEIGHT_FILES.items() if f == Path(path).name), "middlebury")
    net.cfg = dict(default_cfgs[f"mccnn-fast.{tag}"], path=str(path))
    return net.eval()
