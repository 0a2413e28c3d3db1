"""Census transform (Zabih and Woodfill 1994): one bit per window neighbour, set when darker than the centre."""

from __future__ import annotations

from typing import Tuple

import numpy as np
from numba import njit, prange

from ..errors import GStereoError


def _kernel(code_t):
    """The census kernel with ``code_t`` (uint32 or uint64) codes. A window neighbour at a
    time over a whole row: contiguous, with unsigned indices (no negative-index wraparound), so it
    vectorises; 32-bit codes and 32-bit intensities fill twice the SIMD lanes of 64-bit ones."""
    one = code_t(1)

    def census(gray: np.ndarray, wh: int, ww: int, wrap: bool) -> np.ndarray:
        H, W = gray.shape
        ry, rx = wh // 2, ww // 2
        out = np.empty((H, W), code_t)
        for y in prange(H):
            code = np.zeros(W, code_t)
            centre = gray[y]
            pad = np.empty(W + 2 * rx, gray.dtype)  # one window row, the border replicated
            for dy in range(-ry, ry + 1):
                yy = min(max(y + dy, 0), H - 1)
                src = gray[yy]
                for x in range(W + 2 * rx):
                    pad[x] = src[min(max(x - rx, 0), W - 1)]
                if wrap:  # the rows as one stream: the row above's end, the row below's start
                    for x in range(rx):
                        pad[x] = gray[max(yy - 1, 0), W - rx + x]
                        pad[W + rx + x] = gray[min(yy + 1, H - 1), x]
                for dx in range(-rx, rx + 1):
                    if dy == 0 and dx == 0:
                        continue
                    nb = pad[np.uint64(dx + rx):]
                    for x in range(np.uint64(W)):
                        code[x] = (code[x] << one) | code_t(nb[x] < centre[x])
            for x in range(W):
                out[y, x] = code[x]
        return out

    return njit(cache=True, parallel=True)(census)


_census32, _census64 = _kernel(np.uint32), _kernel(np.uint64)


BORDERS = ("replicate", "wrap")


def census_transform(gray: np.ndarray, window: Tuple[int, int] = (5, 5), border: str = "replicate") -> np.ndarray:
    """Census codes of a gray image.

    Args:
        gray: (H, W) uint8 (or any real) intensities.
        window: (height, width), both odd, with at most 64 neighbours (e.g. 5x5, 9x7).
        border: where the window leaves a row: ``replicate`` its end pixels, or ``wrap`` into the
            neighbouring row as rSGM's SSE census does (it walks the image as one stream).

    Returns:
        (H, W) uint32 for windows of at most 32 neighbours (5x5: 24), else uint64 (half the
        lanes and memory of 64-bit codes); bit ``i`` (row-major order over the window
        without its centre, the first neighbour in the highest bit) is 1 where that neighbour is
        darker than the centre.
        Rows above and below the image replicate the border.
    """
    if gray.ndim != 2:
        raise GStereoError(f"census needs an (H, W) gray image, got shape {gray.shape}")
    wh, ww = int(window[0]), int(window[1])
    if wh < 1 or ww < 1 or wh % 2 == 0 or ww % 2 == 0 or wh * ww - 1 > 64 or wh * ww < 2:
        raise GStereoError(f"census window must be odd x odd with 1..64 neighbours, got {tuple(window)}")
    if border not in BORDERS:
        raise GStereoError(f"census border must be one of {', '.join(BORDERS)}, got {border!r}")
    wrap = border == "wrap"
    if wh * ww - 1 > 32:
        return _census64(np.ascontiguousarray(gray), wh, ww, wrap)
    small = np.issubdtype(gray.dtype, np.integer) and gray.dtype.itemsize <= 2
    return _census32(np.ascontiguousarray(gray, dtype=np.int32 if small else None), wh, ww, wrap)  # exact: int32 holds them
