"""Winner-takes-all on an aggregated volume: left disparity with sub-pixel refinement, and the
right-view disparity read from the same volume (``S_R(x, d) = S_L(x + d, d)``); optionally
rSGM's uniqueness test and equiangular sub-pixel fit."""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np
from numba import njit, prange

from ..errors import GStereoError


@njit(cache=True, fastmath=True)
def wta_pixel(s, x, W, best_q, arg_q, subpixel, descending, right=True):
    """WTA of one pixel's aggregated costs ``s`` (D,): returns its left disparity (float32 px)
    and, with ``right``, updates the row's right-view minima. The right view is kept in mirrored
    coordinates ``q = W - 1 - x_r``, so the right pixels ``x - d`` seen by left pixel ``x`` are
    contiguous in d (branch-free SIMD min/select). Visiting the row in ascending x, the d = 0 candidate
    opens each right pixel; in descending x (``descending``) the caller fills ``best_q`` with
    a value above every cost first. Ties go to the smaller d either way."""
    D = s.shape[0]
    b = s[0]
    for d in range(1, D):
        b = min(b, s[d])
    bd = 0
    while s[bd] != b:
        bd += 1
    base = W - 1 - x
    n = min(D, x + 1)
    if right and descending:
        for d in range(n):
            q = np.uint64(base + d)  # unsigned: no wraparound code, contiguous SIMD access
            better = s[d] <= best_q[q]
            best_q[q] = s[d] if better else best_q[q]
            arg_q[q] = d if better else arg_q[q]
    elif right:
        best_q[base] = s[0]
        arg_q[base] = 0
        for d in range(1, n):
            q = np.uint64(base + d)
            better = s[d] < best_q[q]
            best_q[q] = s[d] if better else best_q[q]
            arg_q[q] = d if better else arg_q[q]
    f = np.float32(bd)
    if subpixel and 0 < bd < D - 1:
        a, c = np.float32(s[bd - 1]), np.float32(s[bd + 1])
        den = a - 2 * np.float32(b) + c
        if den > 0:
            f += (a - c) / (2 * den)
    return f


@njit(cache=True, fastmath=True, inline="always")
def wta_winner(b, a, c, D, subpixel):
    """:func:`wta_pixel`'s left disparity (float32 px) for uint16 sums whose winner the caller found
    as it wrote them: ``b = s[bd] << 16 | bd`` (uint32), the lowest of the D sums and its smallest d;
    ``a``, ``c`` the sums at ``bd - 1`` and ``bd + 1`` (any value where that d does not exist).
    Scalars only: an array passed in the pixel loop costs two atomic reference count updates a
    pixel, each a full memory barrier (it waits for the sweep's pending stores). Same result."""
    bd = np.int64(b & np.uint32(0xFFFF))
    if subpixel and 0 < bd < D - 1:
        return _vertex(bd, np.float32(a), np.float32(b >> np.uint32(16)), np.float32(c))
    return np.float32(bd)


@njit(cache=True, fastmath=True, inline="always")
def _vertex(bd, a, m, c):
    """Disparity ``bd`` moved to the vertex of the parabola through the costs ``a, m, c`` (float32)
    at ``bd - 1, bd, bd + 1`` when it opens upwards (float32 px)."""
    f = np.float32(bd)
    den = a - 2 * m + c
    if den > 0:
        f += (a - c) / (2 * den)
    return f


@njit(cache=True, fastmath=True, parallel=True)
def _wta(S, S2, two, subpixel):
    H, W, D = S.shape
    left = np.empty((H, W), np.float32)
    right = np.empty((H, W), np.float32)
    for y in prange(H):
        s = np.empty(D, S.dtype)
        best_q = np.empty(W, S.dtype)
        arg_q = np.empty(W, np.int32)
        for x in range(W):
            # direct indexing, no per-pixel views (a view's refcount is an atomic shared by threads)
            if two:
                for d in range(D):
                    s[d] = S[y, x, d] + S2[y, x, d]
            else:
                for d in range(D):
                    s[d] = S[y, x, d]
            left[y, x] = wta_pixel(s, x, W, best_q, arg_q, subpixel, False)
        for x in range(W):
            right[y, x] = arg_q[W - 1 - x]
    return left, right


@njit(cache=True, inline="always")
def _offset(a, b, c, equiangular):
    """Sub-pixel offset (px, within [-0.5, 0.5]) of a minimum ``b`` between neighbours ``a``
    (d - 1) and ``c`` (d + 1): parabola, or equiangular lines (rSGM's default fit)."""
    if equiangular:
        den = max(a - b, c - b)
        return (a - c) / (2 * den) if den > 0 else np.float32(0)
    den = a - 2 * b + c
    return (a - c) / (2 * den) if den > 0 else np.float32(0)


@njit(cache=True, fastmath=True, parallel=True)
def _wta_unique(S, S2, two, subpixel, equiangular, uniqueness, visible, drop_zero):
    H, W, D = S.shape
    left = np.empty((H, W), np.float32)
    right = np.empty((H, W), np.float32)
    nan = np.float32(np.nan)
    for y in prange(H):
        s = np.empty((W, D), np.float32)
        for x in range(W):
            for d in range(D):
                s[x, d] = np.float32(S[y, x, d] + S2[y, x, d]) if two else np.float32(S[y, x, d])
        for x in range(W):
            b, bd, sb, sd = np.float32(np.inf), 0, np.float32(np.inf), 0
            for d in range(min(D, x + 1) if visible else D):
                v = s[x, d]
                if v < b:
                    sb, sd, b, bd = b, bd, v, d
                elif v < sb:
                    sb, sd = v, d
            if (b > uniqueness * sb and abs(bd - sd) >= 2) or (drop_zero and bd == 0):
                left[y, x] = nan
                continue
            f = np.float32(bd)
            if subpixel and 0 < bd < D - 1:
                f += _offset(s[x, bd - 1], b, s[x, bd + 1], equiangular)
            left[y, x] = f
        for xr in range(W):  # right view: S_R(xr, d) = S_L(xr + d, d)
            b, bd, sb, sd = np.float32(np.inf), 0, np.float32(np.inf), 0
            for d in range(min(D, W - xr)):
                v = s[xr + d, d]
                if v < b:
                    sb, sd, b, bd = b, bd, v, d
                elif v < sb:
                    sb, sd = v, d
            right[y, xr] = nan if b > uniqueness * sb and abs(bd - sd) >= 2 else np.float32(bd)
    return left, right


FITS = ("parabola", "equiangular")


def winner_takes_all(
    S: np.ndarray, subpixel: bool = True, S2: Optional[np.ndarray] = None,
    fit: str = "parabola", uniqueness: float = 1.0, visible_only: bool = False, drop_zero: bool = False,
) -> Tuple[np.ndarray, np.ndarray]:
    """Disparities of minimum aggregated cost.

    Args:
        S: (H, W, D) aggregated cost (uint16 or float32).
        subpixel: refine the left disparity through the minimum and its two neighbours
            (offset within [-0.5, 0.5] px; none at d = 0 or D - 1).
        S2: optional second partial sum of the same shape (:func:`aggregate_halves`); the
            volume used is ``S + S2``, summed on the fly.
        fit: ``"parabola"`` or ``"equiangular"`` (rSGM's: two lines of equal opposite slope).
        uniqueness: a winner is kept only if its cost is <= ``uniqueness`` x the second
            lowest cost, or that second one is its neighbour (|d - d2| < 2); rSGM uses 0.95.
            1.0 keeps every pixel.
        visible_only: the left pixel x chooses among d <= x only, the candidates whose match is
            inside the right image (rSGM).
        drop_zero: a left winner at d = 0 is invalid (rSGM's sub-pixel step marks it so).

    Returns:
        (left, right): (H, W) float32 px, NaN where not unique. ``right`` is integer-valued,
        the argmin over d of ``S[y, x + d, d]`` (d < W - x), used by the left-right check.
    """
    if S.ndim != 3 or S.shape[2] < 2:
        raise GStereoError(f"aggregated cost must be (H, W, D) with D >= 2, got {S.shape}")
    if S2 is not None and (S2.shape != S.shape or S2.dtype != S.dtype):
        raise GStereoError(f"partial sums differ: {S.shape} {S.dtype} vs {S2.shape} {S2.dtype}")
    if fit not in FITS:
        raise GStereoError(f"sub-pixel fit must be one of {', '.join(FITS)}, got {fit!r}")
    if not 0.0 < uniqueness <= 1.0:
        raise GStereoError(f"uniqueness must be in (0, 1], got {uniqueness}")
    two = S2 is not None
    S = np.ascontiguousarray(S)
    S2 = np.ascontiguousarray(S2) if two else S
    if fit == "parabola" and uniqueness >= 1.0 and not (visible_only or drop_zero):
        return _wta(S, S2, two, bool(subpixel))
    return _wta_unique(S, S2, two, bool(subpixel), fit == "equiangular", np.float32(uniqueness), bool(visible_only),
                       bool(drop_zero))
