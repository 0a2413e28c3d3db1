"""MC-CNN fast + SGM: pretrained patch features, cosine similarity, guided, aggregated by SGM.

The pipeline has a similarity stage and a cost stage, so the guided stereo modulation can act
at either (``guide_at``):

- ``"similarity"``: s01 = (1 + cos) / 2 in [0, 1] is modulated with the similarity form (Eq. 2),
  then turned into the cost ``2 * cost_scale * (1 - s01)``;
- ``"cost"``: the cost ``cost_scale * (1 - cos)`` in [0, 2 * cost_scale] is modulated with the
  dissimilarity form (Eq. 4).

Unguided, both give the same cost. SGM penalties ``P1``/``P2`` are in the same units as the cost
(``cost_scale`` = 50 gives costs in [0, 100]); they decide how far a hint's effect propagates.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any, Dict, Optional

import numpy as np
import torch

from ..errors import GStereoError
from ..guidance import modulate
from ..memory import MCCNN_SGM_BYTES
from ..sgm import SGMParams, modulate_cost, sgm_from_cost, to_gray
from ..networks.mccnn import cosine_volume, load_mccnn, resolve_weights, rgb_to_gray, standardize
from . import PIPELINES
from .base import Pipeline

GUIDE_AT = ("similarity", "cost")


def _sha256(path: Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


class McCnnSgm(Pipeline):
    """MC-CNN fast features -> cosine volume -> (guide) -> cost -> SGM (8 paths, LR check, fill).

    Args:
        weights: checkpoint file or folder; default: installed ``mccnn`` package, then
            ``$GSTEREO_MCCNN_WEIGHTS`` (see :func:`gstereo.networks.mccnn.resolve_weights`).
        training: ``"middlebury"`` or ``"dfc"`` (which file to pick from a folder or package).
        guide_at: ``"similarity"`` or ``"cost"`` (see module docstring).
        P1, P2, adaptive_p2, p2_gamma, median: :class:`gstereo.sgm.SGMParams` (8 paths, LR check
            and fill on), penalties in cost units. cost_scale: cost = cost_scale * (1 - cos).
        max_disp: disparity range; overrides the ``max_disp`` passed to :meth:`predict`.
        threads: torch threads for the feature network (None: torch's default).
    """

    name = "mccnn-sgm"
    bytes_per_voxel = MCCNN_SGM_BYTES

    def volume_disparities(self, max_disp: int) -> int:
        return int(self.max_disp or max_disp)

    def __init__(
        self,
        weights: Optional[str] = None,
        training: str = "middlebury",
        guide_at: str = "cost",
        P1: float = 3.0,
        P2: float = 60.0,
        adaptive_p2: bool = False,
        p2_gamma: float = 1.0,
        median: int = 3,
        cost_scale: float = 50.0,
        max_disp: Optional[int] = None,
        threads: Optional[int] = None,
    ):
        if guide_at not in GUIDE_AT:
            raise GStereoError(f"guide_at must be one of {GUIDE_AT}, got {guide_at!r}")
        if max_disp is not None and max_disp < 1:
            raise GStereoError(f"max_disp must be >= 1, got {max_disp}")
        self.weights = resolve_weights(weights, training)
        self.net = load_mccnn(self.weights)
        self.params = SGMParams(P1=float(P1), P2=float(P2), adaptive_p2=adaptive_p2, p2_gamma=p2_gamma,
                                median=median, paths=8)
        self.guide_at = guide_at
        self.cost_scale, self.max_disp, self.threads = float(cost_scale), max_disp, threads

    def cost_volume(
        self,
        left: np.ndarray,
        right: np.ndarray,
        hints: Optional[np.ndarray],
        hint_mask: Optional[np.ndarray],
        k: float,
        c: float,
        max_disp: int,
    ) -> np.ndarray:
        """(H, W, D) float32 matching cost, guided at ``self.guide_at`` when hints are given."""
        if left.shape != right.shape or left.ndim != 3 or left.shape[2] != 3:
            raise GStereoError(f"left/right must be equal (H, W, 3) images, got {left.shape}, {right.shape}")
        guided = hints is not None and hint_mask is not None
        if guided and (hints.shape != left.shape[:2] or hint_mask.shape != left.shape[:2]):
            raise GStereoError(f"hints {hints.shape} / mask {hint_mask.shape} must match the image {left.shape[:2]}")
        guided = guided and bool(np.any(hint_mask))
        to_t = lambda im: torch.from_numpy(np.ascontiguousarray(im)).permute(2, 0, 1)[None].float() / 255.0
        threads = torch.get_num_threads()
        torch.set_num_threads(self.threads or threads)
        try:
            with torch.no_grad():
                fl = self.net(standardize(rgb_to_gray(to_t(left))))
                fr = self.net(standardize(rgb_to_gray(to_t(right))))
                cos = cosine_volume(fl, fr, max_disp)  # 1 x D x H x W
        finally:
            torch.set_num_threads(threads)
        del fl, fr
        cost = cos.neg_().add_(1.0).mul_(self.cost_scale)[0].permute(1, 2, 0).contiguous().numpy()  # H x W x D
        if not guided:
            return cost
        g, m = np.asarray(hints, np.float32), np.asarray(hint_mask, bool)
        if self.guide_at == "cost":
            return modulate_cost(cost, g, m, k, c)
        return _modulate_similarity(cost, g, m, k, c, self.cost_scale)

    def predict(
        self,
        left: np.ndarray,
        right: np.ndarray,
        hints: Optional[np.ndarray] = None,
        hint_mask: Optional[np.ndarray] = None,
        k: float = 10.0,
        c: float = 1.0,
        max_disp: int = 192,
    ) -> np.ndarray:
        D = int(self.max_disp or max_disp)
        cost = self.cost_volume(left, right, hints, hint_mask, k, c, D)
        disp = sgm_from_cost(cost, self.params, gray=to_gray(left))
        return np.asarray(disp, np.float32)

    vpp_inputs = {"features": "VPP pair", "adaptive P2 (when on)": "original left"}

    def predict_vpp(self, left, right, vpp_left, vpp_right, max_disp: int = 192) -> np.ndarray:
        cost = self.cost_volume(vpp_left, vpp_right, None, None, 10.0, 1.0, int(self.max_disp or max_disp))
        return np.asarray(sgm_from_cost(cost, self.params, gray=to_gray(left)), np.float32)

    def describe(self) -> Dict[str, Any]:
        return {
            "name": self.name,
            "weights": str(self.weights),
            "weights_sha256": _sha256(self.weights),
            "guide_at": self.guide_at,
            "sgm": self.params.to_dict(),
            "cost_scale": self.cost_scale,
            "max_disp": self.max_disp,
        }


def _modulate_similarity(
    cost: np.ndarray, hints: np.ndarray, mask: np.ndarray, k: float, c: float, cost_scale: float
) -> np.ndarray:
    """Similarity-form guidance at the hinted pixels of ``cost = cost_scale * (1 - cos)``.

    Recovers s01 = (1 + cos) / 2 = 1 - cost / (2 cost_scale) at the N hinted pixels, applies
    Eq. 2 there (:func:`gstereo.guidance.modulate`), converts back; other pixels are untouched.
    """
    ys, xs = np.nonzero(mask)
    out = cost.copy()
    D = cost.shape[2]
    s01 = 1.0 - torch.from_numpy(cost[ys, xs].T.copy()).view(1, D, 1, -1) / (2.0 * cost_scale)  # 1 x D x 1 x N
    g = torch.from_numpy(hints[ys, xs]).view(1, 1, 1, -1)
    s01 = modulate(s01, g, torch.ones_like(g), k=k, c=c, kind="similarity", inplace=True)
    out[ys, xs] = ((1.0 - s01) * (2.0 * cost_scale)).view(D, -1).T.numpy()
    return out


@PIPELINES.register("mccnn-sgm")
def mccnn_sgm(**kw: Any) -> McCnnSgm:
    """MC-CNN fast (pretrained) + cosine volume + SGM; guide_at='similarity'|'cost'."""
    return McCnnSgm(**kw)
