"""The "opencv-sgbm" pipeline: OpenCV's StereoSGBM as a black box that only VPP can guide.

Its cost volume is out of reach, so the paper's modulation cannot act on it (hints through
:meth:`OpenCVSGBM.predict` are an error); ``--guidance vpp`` paints them into both images and
the whole matcher sees the painted pair. Invalid pixels (uniqueness, left-right check, speckle
filter) are filled along their row with the background disparity (:func:`gstereo.sgm.fill_invalid`),
so the output is dense like every pipeline's.
"""

from __future__ import annotations

from typing import Any, Dict, Optional

import numpy as np

from ..errors import GStereoError
from ..sgm import fill_invalid
from . import PIPELINES
from .base import Pipeline

MODES = {"sgbm": "STEREO_SGBM_MODE_SGBM", "hh": "STEREO_SGBM_MODE_HH",
         "sgbm3way": "STEREO_SGBM_MODE_SGBM_3WAY", "hh4": "STEREO_SGBM_MODE_HH4"}


class OpenCVSGBM(Pipeline):
    """``cv2.StereoSGBM`` on the RGB pair (OpenCV's own colour handling).

    Args:
        mode: ``sgbm`` (5 paths) | ``hh`` (8 paths, full-size buffers) | ``sgbm3way`` | ``hh4``.
        block_size: matched block side, odd (px). P1, P2: smoothness penalties; None = the OpenCV
            docs' suggestion 8 * 3 * block_size^2 and 32 * 3 * block_size^2.
        disp12_max_diff: left-right check tolerance (px, < 0 disables). uniqueness: ratio (%).
        speckle_window, speckle_range: speckle filter (0 disables). pre_filter_cap: x-derivative clip.
        threads: OpenCV threads (None: OpenCV's default).
    """

    name = "opencv-sgbm"

    def __init__(self, mode: str = "sgbm", block_size: int = 5, P1: Optional[int] = None,
                 P2: Optional[int] = None, disp12_max_diff: int = 1, uniqueness: int = 10,
                 speckle_window: int = 100, speckle_range: int = 2, pre_filter_cap: int = 63,
                 threads: Optional[int] = None):
        import cv2

        if mode not in MODES:
            raise GStereoError(f"opencv-sgbm mode must be one of {', '.join(MODES)}, got {mode!r}")
        if block_size < 1 or block_size % 2 == 0:
            raise GStereoError(f"opencv-sgbm block_size must be odd and >= 1, got {block_size}")
        self.cv2 = cv2
        self.params = dict(mode=mode, block_size=int(block_size),
                           P1=int(P1 if P1 is not None else 24 * block_size ** 2),
                           P2=int(P2 if P2 is not None else 96 * block_size ** 2),
                           disp12_max_diff=int(disp12_max_diff), uniqueness=int(uniqueness),
                           speckle_window=int(speckle_window), speckle_range=int(speckle_range),
                           pre_filter_cap=int(pre_filter_cap))
        if not self.params["P2"] > self.params["P1"] >= 0:
            raise GStereoError(f"opencv-sgbm needs P2 > P1 >= 0, got P1={self.params['P1']}, P2={self.params['P2']}")
        self.threads = threads

    def predict(self, left, right, hints=None, hint_mask=None, k=10.0, c=1.0, max_disp=192) -> np.ndarray:
        if hints is not None and hint_mask is not None and np.any(hint_mask):
            raise GStereoError("opencv-sgbm is a black box: its cost volume cannot be modulated; "
                               "guide it with --guidance vpp")
        if left.shape != right.shape or left.ndim != 3 or left.shape[2] != 3:
            raise GStereoError(f"opencv-sgbm needs two equal (H, W, 3) images, got {left.shape}, {right.shape}")
        cv2, p = self.cv2, self.params
        if self.threads is not None:
            cv2.setNumThreads(int(self.threads))
        num = int(np.ceil(max_disp / 16.0)) * 16  # OpenCV wants a multiple of 16
        sgbm = cv2.StereoSGBM_create(
            minDisparity=0, numDisparities=num, blockSize=p["block_size"], P1=p["P1"], P2=p["P2"],
            disp12MaxDiff=p["disp12_max_diff"], preFilterCap=p["pre_filter_cap"],
            uniquenessRatio=p["uniqueness"], speckleWindowSize=p["speckle_window"],
            speckleRange=p["speckle_range"], mode=getattr(cv2, MODES[p["mode"]]))
        bgr = lambda im: np.ascontiguousarray(im[..., ::-1])  # noqa: E731
        raw = sgbm.compute(bgr(left), bgr(right)).astype(np.float32) / 16.0  # fixed point, 4 bits
        valid = (raw >= 0) & (raw < max_disp)
        if not valid.any():
            return np.zeros(raw.shape, np.float32)
        return fill_invalid(np.where(valid, raw, 0).astype(np.float32), valid)

    def describe(self) -> Dict[str, Any]:
        return {"name": self.name, "params": dict(self.params), "opencv": self.cv2.__version__,
                "guidance": "vpp only (black box)"}


@PIPELINES.register("opencv-sgbm")
def opencv_sgbm(**kw: Any) -> OpenCVSGBM:
    """OpenCV StereoSGBM (mode=sgbm|hh|sgbm3way|hh4), a black box guided only by VPP."""
    return OpenCVSGBM(**kw)
