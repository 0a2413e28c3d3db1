"""Post-processing: left-right consistency check, the hints that vouch for pixels, and filling of
invalid pixels (dense output)."""

from __future__ import annotations

from typing import Optional

import numpy as np
from numba import njit, prange

from ..errors import GStereoError
from ..hints import hint_pixels


# rows on numba threads: 2-5 ms each on a KITTI frame serially (most pixels of the sky and
# occlusions fail), so the second thread pays for its wake-up
@njit(cache=True, parallel=True)
def _lr(left, right, tol):
    H, W = left.shape
    ok = np.zeros((H, W), np.bool_)
    for y in prange(H):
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
    return _lr(left.astype(np.float32, copy=False), right.astype(np.float32, copy=False), float(tol))


@njit(cache=True, parallel=True)
def _fill(disp, valid):
    H, W = disp.shape
    out = disp.copy()
    for y in prange(H):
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
    return _fill(disp.astype(np.float32, copy=False), valid.astype(np.bool_, copy=False))


@njit(cache=True)
def _agree(disp, ys, xs, g, radius, tol, near, keys, ids, shift, none):
    """``near[y, x]``: min over the hints i within ``radius`` of ``(d2 << shift) | i`` (d2 the
    squared distance), so the nearest hint wins and ties go to the first; ``keys[t, j]`` holds
    ``d2 << shift`` of disk offset (t - radius, j - radius); ``ids``: 0..N-1 in near's dtype;
    ``none``: ``(radius^2 + 1) << shift``, near's start (no hint in reach)."""
    H, W = disp.shape
    R = 2 * radius + 1
    half = np.empty(R, np.int64)  # the disk's half width on each row
    for t in range(R):
        half[t] = int(np.sqrt(radius * radius - (t - radius) ** 2) + 1e-9)
    for i in range(ys.shape[0]):
        y0, x0, ii = ys[i], xs[i], ids[i]
        off = radius - x0
        for t in range(R):
            y = y0 + t - radius
            if y < 0 or y >= H:
                continue
            row, key = near[y], keys[t]
            # unsigned indices: no negative-index wraparound, so the min vectorises
            for x in range(np.uint64(max(x0 - half[t], 0)), np.uint64(min(x0 + half[t] + 1, W))):
                row[x] = min(row[x], key[np.uint64(x + off)] | ii)
    mask = (1 << shift) - 1
    ok = np.zeros((H, W), np.bool_)
    for y in range(H):
        for x in range(W):
            k = near[y, x]
            ok[y, x] = k < none and abs(disp[y, x] - g[k & mask]) <= tol
    return ok


@njit(cache=True)
def _agree_search(disp, hints, mask, where, dy, dx, tol):
    """From each pixel of ``where``, the disk offsets (dy, dx) in order of distance, then raster
    order, up to the first hint: the nearest one, ties to the first in raster order."""
    H, W = disp.shape
    ok = np.zeros((H, W), np.bool_)
    for y in range(H):
        for x in range(W):
            if not where[y, x]:
                continue
            for j in range(dy.shape[0]):
                yy, xx = y + dy[j], x + dx[j]
                if 0 <= yy < H and 0 <= xx < W and mask[yy, xx]:
                    ok[y, x] = abs(disp[y, x] - np.float32(hints[yy, xx])) <= tol
                    break
    return ok


METHODS = ("spread", "search")


def agrees_with_hints(
    disp: np.ndarray, hints: np.ndarray, hint_mask: np.ndarray, radius: int = 0, tol: float = 1.0,
    where: Optional[np.ndarray] = None, method: Optional[str] = None,
) -> np.ndarray:
    """(H, W) bool: True where ``disp`` is within ``tol`` px of the nearest hint, if that hint is
    at most ``radius`` px away (Euclidean; 0 = the hinted pixel itself). Such pixels are kept
    through the LR check: the hint vouches for them where the right view cannot (occlusions,
    weak texture). Only the nearest hint counts (ties: the first in raster order); on the shared
    KITTI and Middlebury frames that beat "any hint in the window" (Middlebury bad-2 5.40 vs 5.67).

    Args: disp (H, W) float32 px (NaN never agrees); hints (H, W) px; hint_mask (H, W) bool;
        where: (H, W) bool, the pixels to test (None: all; False elsewhere); method: ``spread``
        (every hint marks its disk, nearest first), ``search`` (each pixel of ``where`` looks for
        its nearest hint, outwards) or None: the one with fewer expected steps (``search`` when
        few pixels are tested among dense hints). Both give the same result.
    """
    if disp.shape != hints.shape or disp.shape != hint_mask.shape or disp.ndim != 2:
        raise GStereoError(f"disparity {disp.shape}, hints {hints.shape} and mask {hint_mask.shape} must be equal (H, W) maps")
    if where is not None and where.shape != disp.shape:
        raise GStereoError(f"where {where.shape} does not match the disparity {disp.shape}")
    if radius < 0:
        raise GStereoError(f"radius must be >= 0, got {radius}")
    if method not in (None,) + METHODS:
        raise GStereoError(f"method must be one of {', '.join(METHODS)} or None, got {method!r}")
    disp = disp.astype(np.float32, copy=False)
    t = np.arange(-radius, radius + 1)
    d2 = t[:, None] ** 2 + t[None, :] ** 2  # the disk's offsets: dy = t[row], dx = t[column]
    hint_mask = hint_mask.astype(bool, copy=False)
    if method is None:
        n, area = np.count_nonzero(hint_mask), int((d2 <= radius * radius).sum())
        tested = disp.size if where is None else np.count_nonzero(where)
        method = "search" if tested * min(area, disp.size / max(n, 1)) < n * area + disp.size else "spread"
    if method == "search":
        dy, dx = np.nonzero(d2 <= radius * radius)
        order = np.lexsort((dx, dy, d2[dy, dx]))  # distance, then raster order
        everywhere = np.ones(disp.shape, bool) if where is None else where.astype(bool, copy=False)
        return _agree_search(disp, hints, hint_mask, everywhere, dy[order] - radius, dx[order] - radius, float(tol))
    ys, xs = hint_pixels(hint_mask)
    shift = max(int(ys.size).bit_length(), 1)
    none = (radius * radius + 1) << shift  # above every key in reach
    dtype = np.int32 if none < 2**31 else np.int64
    ok = _agree(disp, ys, xs, hints[ys, xs].astype(np.float32), int(radius), float(tol), np.full(disp.shape, none, dtype),
                (d2 << shift).astype(dtype), np.arange(ys.size, dtype=dtype), shift, none)
    return ok if where is None else ok & where
