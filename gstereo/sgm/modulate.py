"""Guided SGM: the paper's dissimilarity modulation (Eq. 4) on the hinted pixels of a cost volume.

The Gaussian lives in :func:`gstereo.guidance.modulate`; this module only gathers the N hinted
cost rows into a (1, D, 1, N) tensor, calls it with ``kind="dissimilarity"`` and scatters back,
so unhinted pixels are never touched (modulating the dense volume costs 50x more).
:func:`hints_to_right` moves hints to the right view, to guide its SGM the same way.
"""

from __future__ import annotations

import numpy as np
import torch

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
    idx = np.flatnonzero(hint_mask)
    if idx.size == 0:
        return out
    H, W, D = cost.shape
    flat = out.reshape(H * W, D)  # a view: out is C-contiguous
    rows = flat[idx].astype(np.float32)  # N x D
    vol = torch.from_numpy(rows).t().reshape(1, D, 1, -1)  # 1 x D x 1 x N, a view of rows
    g = torch.from_numpy(hints.reshape(-1)[idx].astype(np.float32)).view(1, 1, 1, -1)
    v = torch.ones_like(g)
    # a few MB of work: torch's thread pool costs more than it saves (0.14 s vs 0.01 s for
    # 13k hints on a busy 2-core machine), so run it on this thread only
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        guidance.modulate(vol, g, v, k=k, c=c, kind="dissimilarity", inplace=True)  # writes rows
    finally:
        torch.set_num_threads(threads)
    if np.issubdtype(cost.dtype, np.integer):
        np.clip(np.rint(rows, out=rows), 0, np.iinfo(cost.dtype).max, out=rows)
    flat[idx] = rows.astype(cost.dtype)
    return out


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
    ys, xs = np.nonzero(hint_mask)
    g = hints[ys, xs].astype(np.float32)
    xr = np.rint(xs - g).astype(np.int64)
    keep = xr >= 0
    ys, xr, g = ys[keep], xr[keep], g[keep]
    best = np.full(hints.shape, -1.0, np.float32)  # hints are >= 0 (check_hints)
    np.maximum.at(best, (ys, xr), g)  # the largest disparity wins
    mask = best >= 0
    return np.where(mask, best, np.float32(0)), mask
