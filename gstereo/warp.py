"""Hints seen from the right view: where each left-view hint lands on the right image (numba).

SGM guides its own right-view map with them (:func:`gstereo.sgm.modulate.right_view_plan`) and VPP's
occlusion test warps hints the same way (:func:`gstereo.vpp.occlusion_mask`). Kept apart from
:mod:`gstereo.hints` so that reading or sampling hints does not import numba.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from .errors import GStereoError
from .hints import hint_pixels


def hints_to_right(hints: np.ndarray, hint_mask: np.ndarray, round_disparity: bool = False):
    """The same hints seen from the right view: left pixel (y, x) with disparity g becomes right
    pixel (y, round(x - g)) with disparity g, so the right-view SGM is guided consistently;
    ``round_disparity``: (y, x - round(g)) instead, VPP's reference (the two differ where g is
    half-integer: rounding is half to even).

    Where several hints land on one right pixel the largest disparity (the nearer surface, which
    occludes the others) wins; hints that land left of the image are dropped.

    Args: hints (H, W) float px; hint_mask (H, W) bool.
    Returns: (hints_right, mask_right), (H, W) px of the hints' dtype and bool, on the right image's grid.
    """
    if hints.shape != hint_mask.shape or hints.ndim != 2:
        raise GStereoError(f"hints {hints.shape} and mask {hint_mask.shape} must be equal (H, W) maps")
    ys, xs = hint_pixels(hint_mask)
    g = hints[ys, xs]
    index = right_view_index(ys, xs, g, hints.shape[1], np.full(hints.shape, -1, np.int32), False, round_disparity)
    seen = index >= 0
    return np.where(seen, g[index] if g.size else 0, 0).astype(hints.dtype), seen


@njit(cache=True)
def right_view_index(ys, xs, g, W, out, mirror, round_disparity=False):
    """out[y, xr] = i of the hint (ys[i], xs[i]) with disparity g[i] that lands on right pixel
    xr = round(x - g) (x - round(g) when ``round_disparity``; column W - 1 - xr when ``mirror``),
    the largest disparity where several do."""
    for i in range(ys.shape[0]):
        if round_disparity:
            xr = int(xs[i]) - int(np.rint(np.float64(g[i])))
        else:
            xr = int(np.rint(np.float64(xs[i]) - np.float64(g[i])))
        if 0 <= xr < W:
            col = W - 1 - xr if mirror else xr
            j = out[ys[i], col]
            if j < 0 or g[i] > g[j]:  # the largest disparity wins; ties: the first in raster order
                out[ys[i], col] = i
    return out
