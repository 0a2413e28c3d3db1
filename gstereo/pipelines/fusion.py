"""Fusion baselines of the paper's LiDAR table: a stereo pipeline's output fused with other depth.

Both wrap any registered pipeline (``base``, built with ``base_kwargs``); by default the base runs
unguided (``guide_base=False``), as in the table where "SGM+Marin et al." is SGM fused afterwards.

- ``marin`` -- Marin et al., ECCV 2016 (confidence-driven ToF + stereo fusion), reported as the
  ideal ("opt.") fusion: what any fusion of the two sources can at best do at the pixels where the
  LiDAR measures. Implemented as: the stereo disparity with every hinted pixel replaced by its
  hint; pixels without a hint keep the stereo value, so NoG metrics equal the base's exactly.
- ``martins`` -- Martins et al., ICRA 2018 (stereo + monocular fusion): per pixel
  ``d = w * d_stereo + (1 - w) * d_mono``, with the stereo confidence
  ``w = exp(-e^2 / (2 sigma^2))`` from the left-right consistency error ``e`` (the base run again
  on the mirrored, swapped pair gives the right disparity, never guided since hints are
  left-view; ``w = 0`` where the match leaves the image). The monocular map is read from ``mono_dir`` (no monocular network ships here): the file
  ``<mono_dir>/<sample name>.{npy,pfm,png}`` (``/`` in the name may also be ``_``), PNG as KITTI
  uint16 / 256, holding disparity or depth (``mono_kind``; depth is used as inverse depth) and
  resized to the image. Its scale is aligned by least squares ``d_mono = a * m + b``, fitted on
  the hinted pixels (``align="hints"``, needs ``min_fit`` hints, else falls back to confident stereo
  pixels), on stereo pixels with ``w > 0.9`` (``align="stereo"``), or not at all (``"none"``:
  disparity files as they are; depth files become ``f b / z`` with the sample's calibration).
  The runner calls :meth:`MartinsFusion.prepare` with each sample before ``predict``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Optional

import cv2
import numpy as np

from ..errors import GStereoError
from ..io import read_pair_map
from . import PIPELINES, create_pipeline
from .base import Pipeline

_LABELS = {"sgm": "SGM", "psmnet": "PSMNet", "iresnet": "iResNet"}


def _label(base: str) -> str:
    return _LABELS.get(base, base)


_OFFERED = ("device", "search_range")  # what the runner gives a pipeline whose factory names it


def _for_base(base: str, kw: Dict[str, Any]) -> Dict[str, Any]:
    """``kw`` without the runner's offers (:data:`_OFFERED`: the run's device and search range) that
    the base's factory does not name, or that are None: a fused PSMNet searches the run's range, as
    PSMNet alone does."""
    from . import takes

    return {k: v for k, v in kw.items() if k not in _OFFERED or (takes(base, k) and v is not None)}


class _Fusion(Pipeline):
    """A base pipeline run (guided or not), then fused with the hints or another map."""

    def __init__(self, base: str = "sgm", guide_base: bool = False, base_kwargs: Optional[Dict[str, Any]] = None) -> None:
        if base in ("marin", "martins"):
            raise GStereoError(f"fusion base must be a stereo pipeline, got {base!r}")
        self.base_name = base
        self.base = create_pipeline(base, **_for_base(base, dict(base_kwargs or {})))
        self.guide_base = bool(guide_base)

    @property
    def bytes_per_voxel(self) -> Optional[float]:
        return self.base.bytes_per_voxel

    def volume_disparities(self, max_disp: int) -> int:
        return self.base.volume_disparities(max_disp)

    @property
    def memory_hint(self) -> str:
        return self.base.memory_hint

    def _stereo(self, left, right, hints, hint_mask, k, c, max_disp) -> np.ndarray:
        if self.guide_base and hints is not None and hint_mask is not None:
            return self.base.predict(left, right, hints, hint_mask, k, c, max_disp)
        return self.base.predict(left, right, None, None, k, c, max_disp)

    def describe(self) -> Dict[str, Any]:
        return {"name": self.name, "label": self.label(), "base": self.base.describe(), "guide_base": self.guide_base}

    def label(self) -> str:  # pragma: no cover - overridden
        raise NotImplementedError


class MarinFusion(_Fusion):
    """Ideal fusion at hint pixels (see module docstring): stereo, with hinted pixels set to the hint."""

    name = "marin"

    def label(self) -> str:
        return f"{_label(self.base_name)}{'-gd' if self.guide_base else ''}+Marin et al. (opt.)"

    def predict(self, left, right, hints=None, hint_mask=None, k=10.0, c=1.0, max_disp=192) -> np.ndarray:
        pred = self._stereo(left, right, hints, hint_mask, k, c, max_disp).astype(np.float32, copy=True)
        if hints is not None and hint_mask is not None:
            if hints.shape != pred.shape or hint_mask.shape != pred.shape:
                raise GStereoError(f"hints {hints.shape} / mask {hint_mask.shape} do not match the prediction {pred.shape}")
            m = hint_mask.astype(bool)
            pred[m] = hints[m]
        return pred


def lr_confidence(disp_left: np.ndarray, disp_right: np.ndarray, sigma: float = 1.0) -> np.ndarray:
    """Left-right consistency confidence in [0, 1]: ``exp(-e^2 / (2 sigma^2))``.

    ``e = |d_L(x) - d_R(x - d_L(x))|`` (px, nearest pixel); 0 where ``x - d_L`` leaves the image.
    Both maps (H, W) px; returns (H, W) float32.
    """
    if disp_left.shape != disp_right.shape or disp_left.ndim != 2:
        raise GStereoError(f"left {disp_left.shape} and right {disp_right.shape} disparities must be the same (H, W)")
    H, W = disp_left.shape
    xr = np.arange(W)[None, :] - np.rint(disp_left).astype(np.int64)
    inside = (xr >= 0) & (xr < W)
    rows = np.broadcast_to(np.arange(H)[:, None], (H, W))
    e = np.abs(disp_left - disp_right[rows, np.clip(xr, 0, W - 1)])
    conf = np.exp(-(e.astype(np.float64) ** 2) / (2.0 * sigma**2))
    return np.where(inside, conf, 0.0).astype(np.float32)


class MartinsFusion(_Fusion):
    """Confidence-weighted fusion of stereo with a monocular map from a folder (module docstring)."""

    name = "martins"

    def __init__(self, mono_dir: Optional[str] = None, base: str = "sgm", mono_kind: str = "disparity",
                 align: str = "hints", sigma: float = 1.0, min_fit: int = 20, guide_base: bool = False,
                 base_kwargs: Optional[Dict[str, Any]] = None) -> None:
        if mono_dir is None or not Path(mono_dir).is_dir():
            raise GStereoError(f"martins needs mono_dir, a folder of monocular predictions; got {mono_dir}")
        if mono_kind not in ("disparity", "depth") or align not in ("hints", "stereo", "none") or not sigma > 0:
            raise GStereoError(
                f"martins: mono_kind 'disparity'|'depth', align 'hints'|'stereo'|'none', sigma > 0; got {mono_kind!r}, {align!r}, {sigma}"
            )
        super().__init__(base, guide_base, base_kwargs)
        self.mono_dir, self.mono_kind, self.align = Path(mono_dir), mono_kind, align
        self.sigma, self.min_fit = float(sigma), int(min_fit)
        self._sample: Optional[Any] = None

    def label(self) -> str:
        return f"{_label(self.base_name)}{'-gd' if self.guide_base else ''}+Martins et al."

    def prepare(self, sample: Any) -> None:
        """Remember the sample (its name picks the monocular file; its calib converts depth)."""
        self._sample = sample

    def _mono(self, shape) -> np.ndarray:
        if self._sample is None:
            raise GStereoError("martins: the runner must call prepare(sample) before predict (the sample name picks the monocular file)")
        m = read_pair_map(self.mono_dir, self._sample.name, "monocular prediction")
        if m.shape != tuple(shape):
            scale = shape[1] / m.shape[1] if self.mono_kind == "disparity" else 1.0
            m = cv2.resize(m, (shape[1], shape[0]), interpolation=cv2.INTER_LINEAR) * np.float32(scale)
        if self.mono_kind == "depth":
            ok = np.isfinite(m) & (m > 0)
            inv = np.zeros_like(m)
            inv[ok] = 1.0 / m[ok]
            if self.align == "none":
                cal = self._sample.calib
                if "focal" not in cal or "baseline" not in cal:
                    raise GStereoError(f"martins: align='none' with depth needs focal and baseline in {self._sample.name}'s calib")
                inv *= np.float32(cal["focal"] * cal["baseline"])
            m = inv
        return m

    @staticmethod
    def _fit(x: np.ndarray, y: np.ndarray) -> np.ndarray:
        A = np.stack([x, np.ones_like(x)], 1).astype(np.float64)
        return np.linalg.lstsq(A, y.astype(np.float64), rcond=None)[0]

    def predict(self, left, right, hints=None, hint_mask=None, k=10.0, c=1.0, max_disp=192) -> np.ndarray:
        d_left = self._stereo(left, right, hints, hint_mask, k, c, max_disp)
        d_right = np.fliplr(self._stereo(np.fliplr(right).copy(), np.fliplr(left).copy(), None, None, k, c, max_disp))
        w = lr_confidence(d_left, d_right, self.sigma)
        mono = self._mono(d_left.shape)
        if self.align != "none":
            fit = None
            if self.align == "hints" and hint_mask is not None and hint_mask.sum() >= self.min_fit:
                fit = hint_mask.astype(bool) & np.isfinite(mono)
                target = hints
            if fit is None:
                fit, target = (w > 0.9) & np.isfinite(mono), d_left
            if fit.sum() < 2:
                raise GStereoError(f"martins: {int(fit.sum())} pixels to align the monocular map of {self._sample.name}")
            a, b = self._fit(mono[fit], target[fit])
            mono = (a * mono + b).astype(np.float32)
        mono = np.where(np.isfinite(mono), mono, d_left)
        return (w * d_left + (1.0 - w) * mono).astype(np.float32)

    def describe(self) -> Dict[str, Any]:
        return dict(super().describe(), mono_dir=str(self.mono_dir), mono_kind=self.mono_kind,
                    align=self.align, sigma=self.sigma, confidence="left-right consistency")


@PIPELINES.register("marin")
def marin(base: str = "sgm", guide_base: bool = False, device: Optional[str] = None, search_range: Optional[int] = None,
          **base_kwargs: Any) -> MarinFusion:
    """Marin et al. ECCV 2016 as ideal fusion: base stereo with hinted pixels set to the hints."""
    return MarinFusion(base, guide_base, dict(base_kwargs, device=device, search_range=search_range))


@PIPELINES.register("martins")
def martins(mono_dir: Optional[str] = None, base: str = "sgm", mono_kind: str = "disparity", align: str = "hints",
            sigma: float = 1.0, min_fit: int = 20, guide_base: bool = False, device: Optional[str] = None,
            search_range: Optional[int] = None, **base_kwargs: Any) -> MartinsFusion:
    """Martins et al. ICRA 2018: LR-confidence-weighted fusion of base stereo and a monocular map (mono_dir)."""
    return MartinsFusion(mono_dir, base, mono_kind, align, sigma, min_fit, guide_base,
                         dict(base_kwargs, device=device, search_range=search_range))
