"""The pipeline interface: (left, right, hints) -> dense disparity, and what a pipeline declares about itself."""

from __future__ import annotations

from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np


class Pipeline:
    """Base class of SGM, networks and fusion baselines.

    Subclasses implement :meth:`predict`; ``describe`` feeds the run record (parameters,
    weights file and hash) so a record says everything needed to redo the run. What the runner needs to
    know is declared here, never probed: ``batch_size`` (pairs per :meth:`predict_batch`),
    ``bytes_per_voxel`` and :meth:`volume_disparities` (the memory check of :mod:`gstereo.memory`; None: no
    estimate), ``memory_hint`` (how to need less), :attr:`vpp_inputs`.
    """

    name: str = "pipeline"
    batch_size: int = 1
    bytes_per_voxel: Optional[float] = None  # bytes per pixel x disparity of one pair's volume
    memory_hint: str = "lower --max-disp, or use smaller images (a lower-resolution split, e.g. Middlebury trainingQ)"

    def volume_disparities(self, max_disp: int) -> int:
        """Disparities of the volume a pair with search range ``max_disp`` (px) builds (a network: its own)."""
        return max_disp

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

    def predict_batch(self, pairs: Sequence[Tuple[np.ndarray, np.ndarray, Optional[np.ndarray], Optional[np.ndarray]]],
                      k: float, c: float, max_disps: Sequence[int]) -> List[np.ndarray]:
        """:meth:`predict` of each ``(left, right, hints, mask)`` with its search range; a network batches them."""
        return [self.predict(left, right, g, m, k, c, md) for (left, right, g, m), md in zip(pairs, max_disps)]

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
