"""Disparity error metrics: bad-tau, average error, KITTI D1, on All / NoG / noc / occ masks.

Conventions (named in every run record, see :data:`CONVENTION`):
- bad-tau: percentage of evaluated pixels with ``|pred - gt| > tau`` (strictly greater), as the
  KITTI 2012 devkit and the Middlebury SDK count; non-finite predictions count as bad and are
  excluded from ``avg`` (Middlebury SDK).
- D1 (KITTI 2015 devkit): ``|err| > 3`` AND ``|err| > 0.05 * gt``.
- avg: mean absolute error in pixels.
- aggregation: ``"mean"`` computes each image's metrics then averages them (the paper's tables
  and the official guided-stereo demo); ``"pooled"`` sums errors and counts over all images
  first (the KITTI 2015 devkit). Records carry both.
- masks: ``all`` = GT valid; ``nog`` = GT valid and no hint; ``noc`` = GT valid and
  non-occluded; ``occ`` = GT valid and occluded (only where the dataset gives a noc mask).
"""

from __future__ import annotations

from typing import Dict, Iterable, List, Mapping, Optional, Sequence, Tuple

import numpy as np

KITTI_THRESHOLDS = (2.0, 3.0, 4.0, 5.0)
REGIONS = ("all", "nog", "noc", "occ")
MIDDLEBURY_THRESHOLDS = (0.5, 1.0, 2.0, 4.0)

CONVENTION = {
    "bad": "percentage of pixels with |err| > tau (strict); non-finite predictions count as bad",
    "avg": "mean |err| in px over finite predictions",
    "d1": "KITTI 2015: |err| > 3 px and |err| > 5% of GT",
    "aggregation": "'metrics'/'regions' = per-image metrics averaged over images; 'pooled' = errors summed over all pixels of all images",
    "masks": "all = GT valid; nog = GT valid without hint; noc/occ from the dataset's non-occlusion mask",
}


def split_key(key: str) -> Tuple[str, str]:
    """``"nog.bad2"`` -> ``("nog", "bad2")``; ``"bad0.5"`` -> ``("", "bad0.5")`` (All region)."""
    head, _, rest = key.partition(".")
    return (head, rest) if head in REGIONS and rest else ("", key)


def bad_key(tau: float) -> str:
    """Metric key of a threshold: 2 -> ``"bad2"``, 0.5 -> ``"bad0.5"``."""
    return f"bad{float(tau):g}"


def error_counts(
    pred: np.ndarray, gt: np.ndarray, mask: np.ndarray, thresholds: Sequence[float]
) -> Dict[str, float]:
    """Sufficient statistics of one image on one mask (summable across images).

    Args:
        pred, gt: (H, W) disparities in pixels.
        mask: (H, W) bool, pixels to evaluate.
        thresholds: bad-tau thresholds in pixels.

    Returns:
        ``{"n", "n_finite", "abs_sum", "d1", "bad<tau>"...}`` as counts / sums.
    """
    if pred.shape != gt.shape or mask.shape != gt.shape:
        raise ValueError(
            f"shape mismatch: pred {pred.shape}, gt {gt.shape}, mask {mask.shape}"
        )
    return _counts(*_errors(pred[mask], gt[mask]), thresholds)


def _errors(p: np.ndarray, g: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(|p - g| (inf where p is not finite), g, finite) as float64, of the evaluated pixels."""
    p, g = p.astype(np.float64), g.astype(np.float64)
    finite = np.isfinite(p)
    return np.where(finite, np.abs(p - g), np.inf), g, finite


def _counts(err: np.ndarray, g: np.ndarray, finite: np.ndarray, thresholds: Sequence[float]) -> Dict[str, float]:
    out = {
        "n": float(err.size),
        "n_finite": float(np.count_nonzero(finite)),
        "abs_sum": float(err[finite].sum()),
        "d1": float(np.count_nonzero((err > 3.0) & (err > 0.05 * g))),
    }
    for t in thresholds:
        out[bad_key(t)] = float(np.count_nonzero(err > t))
    return out


def counts_to_metrics(counts: Mapping[str, float], thresholds: Sequence[float]) -> Dict[str, float]:
    """Turn :func:`error_counts` statistics into percentages and px. Empty masks give NaN."""
    n, nf = counts["n"], counts["n_finite"]
    m: Dict[str, float] = {}
    for t in thresholds:
        m[bad_key(t)] = 100.0 * counts[bad_key(t)] / n if n else float("nan")
    m["avg"] = counts["abs_sum"] / nf if nf else float("nan")
    m["d1"] = 100.0 * counts["d1"] / n if n else float("nan")
    m["n"] = n
    return m


def region_masks(
    valid: np.ndarray, noc: Optional[np.ndarray] = None, hint_mask: Optional[np.ndarray] = None
) -> Dict[str, np.ndarray]:
    """Evaluation masks of one image: all, nog (and noc, occ when ``noc`` is given)."""
    valid = valid.astype(bool)
    masks = {"all": valid}
    masks["nog"] = valid & ~hint_mask.astype(bool) if hint_mask is not None else valid
    if noc is not None:
        masks["noc"] = valid & noc.astype(bool)
        masks["occ"] = valid & ~noc.astype(bool)
    return masks


def evaluate_image(
    pred: np.ndarray,
    gt: np.ndarray,
    valid: np.ndarray,
    thresholds: Sequence[float] = KITTI_THRESHOLDS,
    noc: Optional[np.ndarray] = None,
    hint_mask: Optional[np.ndarray] = None,
) -> Dict[str, Dict[str, float]]:
    """Counts of one image for every region: ``{region: error_counts(...)}``. The errors are taken
    once, on the GT-valid pixels, which every region is a part of, and the regions drawn there (the
    same numbers, in the same order, as :func:`error_counts` on each region's mask)."""
    if pred.shape != gt.shape or valid.shape != gt.shape:
        raise ValueError(f"shape mismatch: pred {pred.shape}, gt {gt.shape}, mask {valid.shape}")
    at = np.flatnonzero(valid)

    def take(a):
        return None if a is None else np.ravel(a)[at]

    err, g, finite = _errors(take(pred), take(gt))
    masks = region_masks(np.ones(at.size, bool), take(noc), take(hint_mask))
    return {r: _counts(err, g, finite, thresholds) if r == "all" else _counts(err[m], g[m], finite[m], thresholds)
            for r, m in masks.items()}


def aggregate(
    per_image: Iterable[Mapping[str, Mapping[str, float]]],
    thresholds: Sequence[float],
    how: str = "mean",
) -> Dict[str, Dict[str, float]]:
    """Aggregate per-image counts (``{region: counts}``) into ``{region: metrics}``.

    ``how="mean"``: average of per-image metrics (images with an empty region are skipped for
    that region); ``how="pooled"``: metrics of the summed counts.
    """
    per_image = list(per_image)
    regions: List[str] = []
    for img in per_image:
        regions += [r for r in img if r not in regions]
    out: Dict[str, Dict[str, float]] = {}
    for r in regions:
        items = [img[r] for img in per_image if r in img and img[r]["n"] > 0]
        if not items:
            continue
        if how == "pooled":
            total = {key: sum(c[key] for c in items) for key in items[0]}
            out[r] = counts_to_metrics(total, thresholds)
        elif how == "mean":
            ms = [counts_to_metrics(c, thresholds) for c in items]
            out[r] = {key: float(np.nanmean([m[key] for m in ms])) for key in ms[0] if key != "n"}
            out[r]["n"] = float(sum(m["n"] for m in ms))
            out[r]["images"] = float(len(ms))
        else:
            raise ValueError(f"aggregation must be 'mean' or 'pooled', got {how!r}")
    return out
