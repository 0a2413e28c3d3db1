"""The pipeline interface: (left, right, hints) -> dense disparity."""

from __future__ import annotations

from typing import Any, Dict, Optional

import numpy as np


class Pipeline:
    """Base class of SGM, networks and fusion baselines.

    Subclasses implement :meth:`predict`; ``describe`` feeds the run record (parameters,
    weights file and hash) so a record says everything needed to redo the run.
    """

    name: str = "pipeline"

    def prepare(self, sample: Any) -> None:
        """Called by the runner with each :class:`~gstereo.datasets.StereoSample` before
        :meth:`predict`, for pipelines that read per-pair side data (e.g. a monocular map)."""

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
        """Predict the left disparity.

        Args:
            left, right: (H, W, 3) uint8 RGB.
            hints: (H, W) float32 hint disparities in full-resolution pixels, or None (no guide).
            hint_mask: (H, W) bool, True where ``hints`` is valid; None means no guide.
            k, c: modulation gain and width (full-resolution pixels).
            max_disp: disparity search range (exclusive upper bound, pixels).

        Returns:
            (H, W) float32 disparity, dense (every pixel has a value).
        """
        raise NotImplementedError

    #: Which image each part of the matcher sees under ``--guidance vpp`` (recorded in the run record).
    vpp_inputs: Dict[str, str] = {"matcher": "VPP pair"}

    def predict_vpp(
        self,
        left: np.ndarray,
        right: np.ndarray,
        vpp_left: np.ndarray,
        vpp_right: np.ndarray,
        max_disp: int = 192,
    ) -> np.ndarray:
        """Predict from a pair painted by :func:`gstereo.vpp.paint` (no modulation).

        ``left``/``right`` are the original (H, W, 3) uint8 images, for the parts of a matcher
        that keep them (:attr:`vpp_inputs`); by default the whole matcher sees the painted pair.
        """
        return self.predict(vpp_left, vpp_right, None, None, max_disp=max_disp)

    def describe(self) -> Dict[str, Any]:
        return {"name": self.name}
