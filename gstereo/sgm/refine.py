"""Post-processing: left-right consistency check, the hints that vouch for pixels, and filling of
invalid pixels (dense output)."""

from __future__ import annotations

import numpy as np
from numba import njit

from ..errors import GStereoError


# serial: these take about 1 ms, less than waking threads on a busy CPU
@njit(cache=True)
def _lr(left, right, tol):
    H, W = left.shape
    ok = np.zeros((H, W), np.bool_)
    for y in range(H):
        for x in range(W):
            if not np.isfinite(left[y, x]):  # e.g. not unique
                continue
            xr = x - int(left[y, x] + 0.5)
            if xr >= 0 and abs(left[y, x] - right[y, xr]) <= tol:
                ok[y, x] = True
    return ok


def lr_check(left: np.ndarray, right: np.ndarray, tol: float = 1.0) -> np.ndarray:
    """Left-right consistency: (H, W) bool, True where ``|D_L(x) - D_R(x - round(D_L(x)))| <= tol``.

    ``left``, ``right``: (H, W) float32 disparities (px) of the two views, same grid.
    Pixels whose match falls outside the right image, or with a NaN on either side, are invalid.
    """
    if left.shape != right.shape or left.ndim != 2:
        raise GStereoError(f"left/right disparities must be equal (H, W) maps, got {left.shape} and {right.shape}")
    return _lr(left.astype(np.float32), right.astype(np.float32), float(tol))


@njit(cache=True)
def _fill(disp, valid):
    H, W = disp.shape
    out = disp.copy()
    for y in range(H):
        last = np.full(W, np.nan, np.float32)  # nearest valid value to the left
        v = np.float32(np.nan)
        for x in range(W):
            if valid[y, x]:
                v = disp[y, x]
            last[x] = v
        v = np.float32(np.nan)
        for x in range(W - 1, -1, -1):
            if valid[y, x]:
                v = disp[y, x]
                continue
            a = last[x]
            if np.isnan(a):
                a = v
            elif not np.isnan(v):
                a = min(a, v)
            if not np.isnan(a):
                out[y, x] = a
    return out


def fill_invalid(disp: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Fill invalid pixels along their row with the smaller (background) of the nearest valid
    disparities to the left and right, as the KITTI devkit's background interpolation does.

    Args: disp (H, W) float32 px; valid (H, W) bool.
    Returns: (H, W) float32; rows without any valid pixel keep ``disp`` unchanged.
    """
    if disp.shape != valid.shape or disp.ndim != 2:
        raise GStereoError(f"disparity and validity must be equal (H, W) maps, got {disp.shape} and {valid.shape}")
    return _fill(disp.astype(np.float32), valid.astype(np.bool_))


@njit(cache=True)
def _agree(disp, ys, xs, g, radius, tol):
    H, W = disp.shape
    big = radius * radius + 1
    near = np.full((H, W), big, np.int32)  # squared distance to the nearest hint (big: none in reach)
    val = np.zeros((H, W), np.float32)  # that hint's disparity
    half = np.empty(2 * radius + 1, np.int64)  # the disk's half width on each row
    for t in range(2 * radius + 1):
        half[t] = int(np.sqrt(radius * radius - (t - radius) ** 2) + 1e-9)
    for i in range(ys.shape[0]):  # raster order, strict <: ties go to the first hint
        for t in range(2 * radius + 1):
            y = ys[i] + t - radius
            if y < 0 or y >= H:
                continue
            dy2 = (t - radius) * (t - radius)
            near_y, val_y = near[y], val[y]
            for x in range(max(xs[i] - half[t], 0), min(xs[i] + half[t] + 1, W)):
                d2 = dy2 + (x - xs[i]) * (x - xs[i])
                if d2 < near_y[x]:
                    near_y[x] = d2
                    val_y[x] = g[i]
    ok = np.zeros((H, W), np.bool_)
    for y in range(H):
        for x in range(W):
            ok[y, x] = near[y, x] < big and abs(disp[y, x] - val[y, x]) <= tol
    return ok


def agrees_with_hints(
    disp: np.ndarray, hints: np.ndarray, hint_mask: np.ndarray, radius: int = 0, tol: float = 1.0
) -> np.ndarray:
    """(H, W) bool: True where ``disp`` is within ``tol`` px of the nearest hint, if that hint is
    at most ``radius`` px away (Euclidean; 0 = the hinted pixel itself). Such pixels are kept
    through the LR check: the hint vouches for them where the right view cannot (occlusions,
    weak texture). Only the nearest hint counts (ties: the first in raster order); on the shared
    KITTI and Middlebury frames that beat "any hint in the window" (Middlebury bad-2 5.40 vs 5.67).

    Args: disp (H, W) float32 px (NaN never agrees); hints (H, W) px; hint_mask (H, W) bool.
    """
    if disp.shape != hints.shape or disp.shape != hint_mask.shape or disp.ndim != 2:
        raise GStereoError(f"disparity {disp.shape}, hints {hints.shape} and mask {hint_mask.shape} must be equal (H, W) maps")
    if radius < 0:
        raise GStereoError(f"radius must be >= 0, got {radius}")
    ys, xs = np.nonzero(hint_mask)
    return _agree(disp.astype(np.float32), ys.astype(np.int64), xs.astype(np.int64),
                  hints[ys, xs].astype(np.float32), int(radius), float(tol))
