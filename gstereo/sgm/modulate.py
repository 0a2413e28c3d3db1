"""Guided SGM: the paper's dissimilarity modulation (Eq. 4) on the hinted pixels of a cost volume.

The Gaussian lives in :func:`gstereo.guidance.modulation_weight`; this module asks it for the
weights of the bins within :data:`WINDOW` c of each hint only (beyond, the weight is exactly k in
float32: 1 - exp(-18) rounds to 1) and multiplies the N hinted cost rows in place, so unhinted
pixels are never touched (modulating the dense volume costs 50x more, every bin of the hinted
rows through torch 3x more). :func:`hints_to_right` moves hints to the right view, to guide its
SGM the same way.
"""

from __future__ import annotations

import numpy as np
import torch
from numba import njit

from .. import guidance
from ..errors import GStereoError


def modulate_cost(
    cost: np.ndarray, hints: np.ndarray, hint_mask: np.ndarray, k: float = 10.0, c: float = 1.0,
    inplace: bool = False,
) -> np.ndarray:
    """Apply ``G = [1 - v + v k (1 - exp(-(d - g)^2 / 2c^2))] * C`` at the hinted pixels.

    Args:
        cost: (H, W, D) dissimilarity (float32 or unsigned integer), bin d = disparity d px.
        hints: (H, W) hint disparities (px); hint_mask: (H, W) bool.
        k: gain (unitless); c: Gaussian width (px).
        inplace: write into ``cost`` instead of a copy.

    Returns:
        A new (with ``inplace``, the same) (H, W, D) volume of the cost's dtype; integer costs
        are rounded and saturate at the dtype's maximum (keep ``k * max C`` in range: census
        Hamming costs in uint16 do).
    """
    if cost.ndim != 3 or not cost.flags.c_contiguous:
        raise GStereoError(f"cost must be a C-contiguous (H, W, D) array, got {cost.shape}")
    if hints.shape != cost.shape[:2] or hint_mask.shape != cost.shape[:2]:
        raise GStereoError(f"hints {hints.shape} / mask {hint_mask.shape} do not match the cost {cost.shape}")
    out = cost if inplace else cost.copy()
    ys, xs = np.nonzero(hint_mask)
    if ys.size == 0:
        return out
    g = hints[ys, xs].astype(np.float32)
    # bins base + j, j < n, of each hint: |d - g| <= WINDOW c; the rest get weight k (exactly, float32)
    reach = int(np.ceil(WINDOW * c))
    base = np.maximum(np.floor(g).astype(np.int64) - reach, 0)
    frac = torch.from_numpy(g - base.astype(np.float32)).view(1, 1, 1, -1)  # exact: 0 <= base <= g
    threads = torch.get_num_threads()  # a few kB of work: the thread pool would cost more
    torch.set_num_threads(1)
    try:
        w = guidance.modulation_weight(frac, torch.ones_like(frac), torch.arange(2 * reach + 2, dtype=torch.float32),
                                       k=k, c=c, kind="dissimilarity")  # 1 x n x 1 x N, bin j: d - g = j - frac
    finally:
        torch.set_num_threads(threads)
    imax = np.float32(np.iinfo(cost.dtype).max if np.issubdtype(cost.dtype, np.integer) else np.inf)
    _apply(out, ys, xs, base, np.ascontiguousarray(w[0, :, 0].t().numpy()), np.float32(k), imax,
           np.issubdtype(cost.dtype, np.integer))
    return out


WINDOW = 7.0  # c: beyond 5.9 c the dissimilarity weight rounds to k in float32


@njit(cache=True)
def _apply(cost, ys, xs, base, win, k, imax, integer):
    """cost[y, x, d] *= weight (float32; rounded and saturated for integer costs), the weight of
    bin d being win[i, d - base[i]] inside the window, k outside."""
    D = cost.shape[2]
    n = win.shape[1]
    for i in range(ys.shape[0]):
        row = cost[ys[i], xs[i]]
        lo, hi = min(base[i], D), min(base[i] + n, D)
        for d in range(lo):
            row[d] = _scaled(row[d], k, imax, integer)
        for d in range(lo, hi):
            row[d] = _scaled(row[d], win[i, d - lo], imax, integer)
        for d in range(hi, D):
            row[d] = _scaled(row[d], k, imax, integer)


@njit(cache=True, inline="always")
def _scaled(c, w, imax, integer):
    v = np.float32(c) * w
    return min(np.rint(v), imax) if integer else v


def hints_to_right(hints: np.ndarray, hint_mask: np.ndarray):
    """The same hints seen from the right view: left pixel (y, x) with disparity g becomes right
    pixel (y, round(x - g)) with disparity g, so the right-view SGM is guided consistently.

    Where several hints land on one right pixel the largest disparity (the nearer surface, which
    occludes the others) wins; hints that land left of the image are dropped.

    Args: hints (H, W) float32 px; hint_mask (H, W) bool.
    Returns: (hints_right, mask_right), (H, W) float32 px and bool, on the right image's grid.
    """
    if hints.shape != hint_mask.shape or hints.ndim != 2:
        raise GStereoError(f"hints {hints.shape} and mask {hint_mask.shape} must be equal (H, W) maps")
    return _to_right(hints.astype(np.float32, copy=False), hint_mask.astype(np.bool_, copy=False))


@njit(cache=True)
def _to_right(hints, mask):
    H, W = hints.shape
    out = np.zeros((H, W), np.float32)
    seen = np.zeros((H, W), np.bool_)
    for y in range(H):
        for x in range(W):
            if mask[y, x]:
                g = hints[y, x]
                xr = int(np.rint(np.float64(x) - np.float64(g)))
                if xr >= 0 and (not seen[y, xr] or g > out[y, xr]):  # the largest disparity wins
                    out[y, xr] = g
                    seen[y, xr] = True
    return out, seen
