"""Hint sources: sparse disparity ``g`` with validity mask ``v`` for the guided stereo method.

All functions are numpy, seeded and pure. Hints are full-resolution disparities in pixels;
``hints[~mask]`` is 0. LiDAR projection lives in :mod:`gstereo.lidar`.
"""

from __future__ import annotations

import hashlib
from typing import Optional, Tuple

import numpy as np

from .errors import GStereoError

Hints = Tuple[np.ndarray, np.ndarray]  # (hints float32 HxW, mask bool HxW)

# The paper's hint protocol (Sec. 4.1): 5% of the image (SceneFlow) or of the GT pixels (Middlebury,
# ETH3D); KITTI 15% of the image, then the pixels without GT dropped (about 5% of its GT area).
DENSITY = 0.05
KITTI_DENSITY = 0.15
PROTOCOLS = ("gt", "image", "kitti", "lidar", "lidar-sim", "file")
DEFAULT_DENSITY = {"gt": DENSITY, "image": DENSITY, "kitti": KITTI_DENSITY, "lidar": None, "lidar-sim": None,
                   "file": None}


def paper_protocol(dataset: str) -> str:
    """The paper's hint protocol of a dataset: KITTI 15% then GT-only; SceneFlow 5% of the image; else 5% of GT."""
    if dataset in ("kitti12", "kitti15"):
        return "kitti"
    if dataset == "kitti-raw":
        return "lidar"
    if dataset in ("sceneflow", "synthetic"):
        return "image"
    return "gt"


def pair_seed(seed: int, dataset: str, name: str) -> int:
    """Seed of one pair's hints: a stable hash of ``f"{seed}:{dataset}:{name}"`` (64-bit int).

    It depends on the pair's name, not on its position, so a pair draws the same hints in the full
    split, in ``--scenes`` subsets, shards and any order, on every machine and Python version.
    """
    digest = hashlib.blake2b(f"{int(seed)}:{dataset}:{name}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little")


def sample_from_gt(
    disp: np.ndarray,
    valid: np.ndarray,
    density: float,
    seed: int = 0,
    of: str = "gt",
) -> Hints:
    """Sample hints at random from GT disparity.

    Args:
        disp: (H, W) GT disparity (px). valid: (H, W) bool GT validity.
        density: fraction in [0, 1].
        of: ``"gt"``: ``density`` of the GT pixels (Middlebury, ETH3D protocol);
            ``"image"``: each pixel of the whole image is drawn with probability ``density``,
            then pixels without GT are dropped (SceneFlow 5%; KITTI 15% -> about 5% of the
            lower 220x1240 part, the paper's KITTI protocol, :func:`paper_protocol`).
        seed: RNG seed (same seed, same hints).

    Returns:
        (hints, mask).
    """
    if not 0.0 <= density <= 1.0 or not np.isfinite(density):
        raise GStereoError(f"hint density must be in [0, 1], got {density}")
    valid = valid.astype(bool) & np.isfinite(disp)
    rng = np.random.default_rng(seed)
    if of == "image":
        mask = (rng.random(disp.shape) < density) & valid
    elif of == "gt":
        idx = np.flatnonzero(valid)
        n = int(round(density * idx.size))
        mask = np.zeros(disp.size, bool)
        mask[rng.choice(idx, size=n, replace=False)] = True
        mask = mask.reshape(disp.shape)
    else:
        raise GStereoError(f"hint sampling must be of 'gt' or 'image', got {of!r}")
    hints = np.where(mask, disp, 0.0).astype(np.float32)
    return hints, mask


def depth_to_disparity(depth: np.ndarray, focal: float, baseline: float) -> np.ndarray:
    """``d = f * b / z``; depth <= 0 or non-finite (no measurement) gives disparity 0.

    ``focal`` in pixels, ``baseline`` and ``depth`` in the same length unit.
    """
    depth = np.asarray(depth, dtype=np.float64)
    ok = np.isfinite(depth) & (depth > 0)
    out = np.zeros(depth.shape, np.float32)
    out[ok] = focal * baseline / depth[ok]
    return out


def perturb(
    hints: np.ndarray,
    mask: np.ndarray,
    noise_std: float = 0.0,
    outlier_frac: float = 0.0,
    max_disp: float = 192.0,
    seed: int = 0,
) -> Hints:
    """Gaussian noise (std in px) on every hint, and a fraction replaced by uniform outliers.

    Outliers are drawn in [0, max_disp); noisy values are clipped at 0.
    """
    if noise_std < 0 or not 0.0 <= outlier_frac <= 1.0:
        raise GStereoError(f"noise std must be >= 0 and outlier fraction in [0, 1], got {noise_std}, {outlier_frac}")
    rng = np.random.default_rng(seed + 7919)
    out = hints.astype(np.float32).copy()
    idx = np.flatnonzero(mask)
    if noise_std > 0:
        out.flat[idx] += rng.normal(0.0, noise_std, idx.size).astype(np.float32)
    if outlier_frac > 0 and idx.size:
        sel = rng.choice(idx, size=int(round(outlier_frac * idx.size)), replace=False)
        out.flat[sel] = rng.uniform(0.0, max_disp, sel.size).astype(np.float32)
    np.maximum(out, 0.0, out=out)
    out[~mask] = 0.0
    return out, mask


def check_hints(hints: np.ndarray, mask: np.ndarray, shape: Optional[Tuple[int, int]] = None) -> None:
    """Reject hints a user supplied that cannot be right: wrong size, NaN/inf or negative values."""
    if hints.shape != mask.shape:
        raise GStereoError(f"hints {hints.shape} and their mask {mask.shape} differ in size")
    if shape is not None and hints.shape != tuple(shape):
        raise GStereoError(f"hints {hints.shape} do not match the image size {tuple(shape)}")
    m = mask.astype(bool, copy=False)
    bad = np.count_nonzero(m & ~np.isfinite(hints))  # whole-map passes: faster than gathering the hints
    if bad:
        raise GStereoError(f"hints contain {bad} NaN/inf values")
    if np.count_nonzero(m & (hints < 0)):
        raise GStereoError(f"hints contain negative disparities (min {hints[m].min():.3g})")


def hint_pixels(mask: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Rows and columns (int64) of the True pixels of an (H, W) mask, in raster order: what
    ``np.nonzero`` gives, about 3x faster."""
    return np.divmod(np.flatnonzero(mask), mask.shape[1])


def density(mask: np.ndarray, valid: Optional[np.ndarray] = None) -> float:
    """Fraction of hinted pixels over the image (or over ``valid`` pixels when given)."""
    if valid is not None:
        n = int(valid.sum())
        return float((mask & valid).sum()) / n if n else 0.0
    return float(mask.mean())
