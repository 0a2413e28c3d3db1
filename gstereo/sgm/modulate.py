"""Guided SGM: the paper's dissimilarity modulation (Eq. 4) on the hinted pixels of a cost volume.

The Gaussian lives in :func:`gstereo.guidance.modulation_weight`; this module asks it for the
weights of the bins within :data:`WINDOW` c of each hint only (beyond, the weight is exactly k in
float32: 1 - exp(-18) rounds to 1) as a :class:`Modulation` plan, and multiplies the N hinted
cost rows by them, so unhinted pixels are never touched (modulating the dense volume costs 50x
more, every bin of the hinted rows through torch 3x more): in place (:func:`modulate_cost`), or
as the census cost kernel writes each row (``hamming_cost(modulation=)``, no second pass over
the hinted rows). :func:`right_view_plan` moves the plan to the right view
(:func:`gstereo.warp.hints_to_right`), to guide its SGM the same way.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
import torch
from numba import njit

from .. import guidance
from ..errors import GStereoError
from ..hints import hint_pixels
from ..warp import right_view_index

WINDOW = 7.0  # c: beyond 5.9 c the dissimilarity weight rounds to k in float32
ROUNDINGS = ("nearest", "trunc")  # how float products become integer costs or penalties


def rounding_mode(name: str, integer: bool) -> int:
    """The kernels' code for rounding ``name``: 0 keeps floats (``integer`` False), 1 rounds half
    to even, 2 truncates."""
    if name not in ROUNDINGS:
        raise GStereoError(f"rounding must be one of {', '.join(ROUNDINGS)}, got {name!r}")
    return ROUNDINGS.index(name) + 1 if integer else 0


class Modulation(NamedTuple):
    """The weights of N hints, ready for a cost kernel (:func:`modulation_plan`).

    index: (H, W) int32, the number i of the hint each pixel takes (-1: none); ys, xs: int64, the
    pixels with a hint, in raster order; per hint i: g (N,) float32 its disparity (px), base (N,)
    int64 the first bin of its window, win (N, n) float32 the weights of bins base .. base + n - 1;
    k: float32 the weight of every other bin; rounding: of integer costs, a :data:`ROUNDINGS`
    name (the VPP reference's rSGM truncates).
    """

    index: np.ndarray
    ys: np.ndarray
    xs: np.ndarray
    g: np.ndarray
    base: np.ndarray
    win: np.ndarray
    k: np.float32
    rounding: str = "nearest"


def modulation_plan(hints: np.ndarray, hint_mask: np.ndarray, k: float = 10.0, c: float = 1.0) -> Modulation:
    """The dissimilarity weights (Eq. 4) of the hinted pixels, from
    :func:`gstereo.guidance.modulation_weight` on the bins within :data:`WINDOW` c of each hint.

    Args: hints (H, W) px; hint_mask (H, W) bool; k gain (unitless); c Gaussian width (px).
    """
    if hints.shape != hint_mask.shape or hints.ndim != 2:
        raise GStereoError(f"hints {hints.shape} and mask {hint_mask.shape} must be equal (H, W) maps")
    ys, xs = hint_pixels(hint_mask)
    index = np.full(hints.shape, -1, np.int32)
    index[ys, xs] = np.arange(ys.size, dtype=np.int32)
    g = hints[ys, xs].astype(np.float32)
    # bins base + j, j < n, of each hint: |d - g| <= WINDOW c; the rest get weight k (exactly, float32)
    reach = int(np.ceil(WINDOW * c))
    base = np.maximum(np.floor(g).astype(np.int64) - reach, 0)
    frac = torch.from_numpy(g - base.astype(np.float32)).view(-1, 1, 1, 1)  # exact: 0 <= base <= g
    threads = torch.get_num_threads()  # a few kB of work: the thread pool would cost more
    torch.set_num_threads(1)
    try:
        w = guidance.modulation_weight(frac, torch.ones_like(frac), torch.arange(2 * reach + 2, dtype=torch.float32),
                                       k=k, c=c, kind="dissimilarity")  # N x n x 1 x 1, bin j: d - g = j - frac
    finally:
        torch.set_num_threads(threads)
    return Modulation(index, ys, xs, g, base, w.view(ys.size, 2 * reach + 2).numpy(), np.float32(k))


def right_view_plan(plan: Modulation) -> Modulation:
    """``plan``'s hints seen from the right view (:func:`gstereo.warp.hints_to_right`), on the mirrored right
    image's grid, where the right-view SGM runs as left SGM on the mirrored, swapped pair. The
    weights are the left hints' own (they depend on g only)."""
    index = right_view_index(plan.ys, plan.xs, plan.g, plan.index.shape[1], np.full_like(plan.index, -1), True)
    ys, xs = hint_pixels(index >= 0)
    return plan._replace(index=index, ys=ys, xs=xs)


def modulate_cost(
    cost: np.ndarray, hints: np.ndarray, hint_mask: np.ndarray, k: float = 10.0, c: float = 1.0,
    inplace: bool = False, rounding: str = "nearest",
) -> np.ndarray:
    """Apply ``G = [1 - v + v k (1 - exp(-(d - g)^2 / 2c^2))] * C`` at the hinted pixels.

    Args:
        cost: (H, W, D) dissimilarity (float32 or unsigned integer), bin d = disparity d px.
        hints: (H, W) hint disparities (px); hint_mask: (H, W) bool.
        k: gain (unitless); c: Gaussian width (px).
        inplace: write into ``cost`` instead of a copy. rounding: of integer costs
            (:data:`ROUNDINGS`).

    Returns:
        A new (with ``inplace``, the same) (H, W, D) volume of the cost's dtype; integer costs
        are rounded and saturate at the dtype's maximum (keep ``k * max C`` in range: census
        Hamming costs in uint16 do). :func:`gstereo.sgm.cost.hamming_cost` applies the same
        weights as it writes the volume (``modulation=``).
    """
    if cost.ndim != 3 or not cost.flags.c_contiguous:
        raise GStereoError(f"cost must be a C-contiguous (H, W, D) array, got {cost.shape}")
    if hints.shape != cost.shape[:2] or hint_mask.shape != cost.shape[:2]:
        raise GStereoError(f"hints {hints.shape} / mask {hint_mask.shape} do not match the cost {cost.shape}")
    out = cost if inplace else cost.copy()
    plan = modulation_plan(hints, hint_mask, k, c)._replace(rounding=rounding)
    integer = bool(np.issubdtype(cost.dtype, np.integer))
    imax = np.float32(np.iinfo(cost.dtype).max if integer else np.inf)
    _apply(out, plan.index, plan.ys, plan.xs, plan.base, plan.win, plan.k, imax, rounding_mode(rounding, integer))
    return out


@njit(cache=True)
def _apply(cost, index, ys, xs, base, win, k, imax, mode):
    for j in range(ys.shape[0]):
        i = index[ys[j], xs[j]]
        apply_row(cost[ys[j], xs[j]], base[i], win[i], k, imax, mode)


@njit(cache=True, inline="always")
def apply_row(row, base, win, k, imax, mode):
    """row[d] *= weight (float32; integer costs rounded by ``mode``, see :func:`rounding_mode`, and
    saturated), the weight of bin d being win[d - base] inside the window, k outside. One loop per
    mode, with no test inside: they vectorise."""
    if mode == 1:
        _apply_row(row, base, win, k, imax, 1)
    elif mode == 2:
        _apply_row(row, base, win, k, imax, 2)
    else:
        _apply_row(row, base, win, k, imax, 0)


@njit(cache=True, inline="always")
def _apply_row(row, base, win, k, imax, mode):
    D = np.uint64(row.shape[0])
    lo, hi = min(np.uint64(base), D), min(np.uint64(base + win.shape[0]), D)
    for d in range(lo):
        row[d] = _scaled(row[d], k, imax, mode)
    w = win[:hi - lo]
    at = row[lo:hi]
    for d in range(hi - lo):
        at[d] = _scaled(at[d], w[d], imax, mode)
    for d in range(hi, D):
        row[d] = _scaled(row[d], k, imax, mode)


@njit(cache=True, inline="always")
def _scaled(c, w, imax, mode):
    v = np.float32(c) * w
    if mode == 0:
        return v
    return min(np.rint(v) if mode == 1 else np.trunc(v), imax)
