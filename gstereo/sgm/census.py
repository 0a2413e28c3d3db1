"""Census transform (Zabih and Woodfill 1994): one bit per window neighbour, set when darker than the centre."""

from __future__ import annotations

from typing import Tuple

import numpy as np
from numba import njit, prange

from ..errors import GStereoError


@njit(cache=True, parallel=True)
def _census(gray: np.ndarray, wh: int, ww: int) -> np.ndarray:
    H, W = gray.shape
    ry, rx = wh // 2, ww // 2
    out = np.empty((H, W), np.uint64)
    one = np.uint64(1)
    for y in prange(H):
        code = np.zeros(W, np.uint64)
        centre = gray[y]
        pad = np.empty(W + 2 * rx, gray.dtype)  # one window row, the border replicated
        for dy in range(-ry, ry + 1):
            src = gray[min(max(y + dy, 0), H - 1)]
            for x in range(W + 2 * rx):
                pad[x] = src[min(max(x - rx, 0), W - 1)]
            for dx in range(-rx, rx + 1):
                if dy == 0 and dx == 0:
                    continue
                # one neighbour for the whole row: contiguous, and unsigned indices (no negative
                # wraparound), so it vectorises
                nb = pad[np.uint64(dx + rx):]
                for x in range(np.uint64(W)):
                    code[x] = (code[x] << one) | np.uint64(nb[x] < centre[x])
        out[y] = code
    return out


def census_transform(gray: np.ndarray, window: Tuple[int, int] = (5, 5)) -> np.ndarray:
    """Census codes of a gray image.

    Args:
        gray: (H, W) uint8 (or any real) intensities.
        window: (height, width), both odd, with at most 64 neighbours (e.g. 5x5, 9x7).

    Returns:
        (H, W) uint64; bit ``i`` (row-major order over the window without its centre, the first
        neighbour in the highest bit) is 1 where that neighbour is darker than the centre.
        Pixels outside the image replicate the border.
    """
    if gray.ndim != 2:
        raise GStereoError(f"census needs an (H, W) gray image, got shape {gray.shape}")
    wh, ww = int(window[0]), int(window[1])
    if wh < 1 or ww < 1 or wh % 2 == 0 or ww % 2 == 0 or wh * ww - 1 > 64 or wh * ww < 2:
        raise GStereoError(f"census window must be odd x odd with 1..64 neighbours, got {tuple(window)}")
    return _census(np.ascontiguousarray(gray), wh, ww)
