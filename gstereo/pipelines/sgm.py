"""The "sgm" pipeline: census SGM, guided (SGM-gd) when hints are given."""

from __future__ import annotations

from typing import Any, Dict, Optional

import numpy as np

from ..memory import SGM_BYTES
from ..sgm import SGMParams, preset_params, sgm
from . import PIPELINES
from .base import Pipeline


class SGMPipeline(Pipeline):
    """Census + 8-path SGM; hints modulate the cost with the paper's dissimilarity form."""

    name = "sgm"
    bytes_per_voxel = SGM_BYTES

    def __init__(self, params: SGMParams, preset: Optional[str] = None):
        self.params, self.preset = params, preset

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
        return sgm(left, right, max_disp, hints, hint_mask, k, c, self.params)

    # as rSGM in the VPP reference: census on the painted pair, adaptive P2 on the original left
    vpp_inputs = {"census": "VPP pair", "adaptive P2": "original left (and right for the LR check's right view)"}

    def predict_vpp(self, left, right, vpp_left, vpp_right, max_disp: int = 192) -> np.ndarray:
        return sgm(vpp_left, vpp_right, max_disp, params=self.params, penalty_images=(left, right))

    def describe(self) -> Dict[str, Any]:
        return {"name": self.name, "preset": self.preset or "default", "params": self.params.to_dict(),
                "guidance": "dissimilarity, before aggregation"}


@PIPELINES.register("sgm")
def make_sgm(preset: Optional[str] = None, **overrides: Any) -> SGMPipeline:
    """Census SGM; ``preset`` names a :data:`gstereo.sgm.PRESETS` entry (``rsgm``: what rSGM
    executes; ``banz-noiseless``: the penalties its callers pass), keyword arguments override
    :class:`gstereo.sgm.SGMParams` fields."""
    if isinstance(overrides.get("census"), list):
        overrides["census"] = tuple(overrides["census"])
    return SGMPipeline(_params(preset, overrides), preset)


def _params(preset: Optional[str], overrides: Dict[str, Any]) -> SGMParams:
    import dataclasses

    from ..registry import check_options

    check_options(overrides, {f.name: f.default for f in dataclasses.fields(SGMParams)}, "SGM (--model-opt)")
    return preset_params(preset, **overrides)
