"""Matching cost: Hamming distance between left and right census codes, one (H, W, D) volume."""

from __future__ import annotations

from typing import Optional

import numpy as np
from numba import njit, prange

from ..errors import GStereoError
from .modulate import Modulation, apply_row, rounding_mode
from .simd import hamming_planes

# Numba keys its cache of this file's compiled functions on this file's text alone, and they inline
# kernels from the files below: their digests (sha256, 16 hex digits) make an edit or upgrade there
# recompile them here. tests/test_sgm.py::test_cached_kernels_name_their_sources checks them.
KERNEL_SOURCES = {"modulate.py": "6d9ce72ee1894db0", "simd.py": "cddbd6de330cec10"}

_M1 = np.uint64(0x5555555555555555)
_M2 = np.uint64(0x3333333333333333)
_M4 = np.uint64(0x0F0F0F0F0F0F0F0F)
_H01 = np.uint64(0x0101010101010101)
_S1, _S2, _S4, _S56 = np.uint64(1), np.uint64(2), np.uint64(4), np.uint64(56)


@njit(cache=True, inline="always")
def popcount64(v: np.uint64) -> np.uint64:
    """Number of set bits of a uint64 (SWAR; LLVM lowers it to popcnt)."""
    v = v - ((v >> _S1) & _M1)
    v = (v & _M2) + ((v >> _S2) & _M2)
    v = (v + (v >> _S4)) & _M4
    return (v * _H01) >> _S56


@njit(cache=True, parallel=True)
def _hamming(cl, cr, D, out, index, base, win, k, invalid, edge_rows, mode, imax, mirror):
    H, W = cl.shape
    guided = index.shape[0] > 0
    flat, clf, crf = out.reshape(-1), cl.reshape(-1), cr.reshape(-1)
    nbytes = cl.itemsize
    for y in prange(H):
        # rev[W - 1 - x + d] = R[y, x - d]: contiguous in d, so the popcounts vectorise;
        # unsigned indices skip numba's negative-index wraparound (which forces gathers).
        # Mirrored, R is the flipped ``cl``: rev is ``cl``'s row as it is. ``planes``: rev's
        # codes byte by byte, as many bytes as this row's codes use (both images').
        rev = np.empty(W, cl.dtype)
        used = np.uint64(0)
        for x in range(W):
            if mirror:
                rev[x] = cl[y, x]
            else:
                rev[np.uint64(W - 1 - x)] = cr[y, x]
            used |= np.uint64(cl[y, x] | cr[y, x])
        count = 1
        while count < nbytes and used >> np.uint64(8 * count) != 0:
            count += 1
        planes = np.empty(count * W, np.uint8)
        for j in range(count):
            for x in range(W):
                planes[j * W + x] = np.uint8((rev[x] >> (8 * j)) & 0xFF)
        computed = edge_rows <= y < H - edge_rows
        # pixel x's code is codes[c0 + x * cs] (mirrored: the right image's, read from its row's end)
        codes, c0, cs = (crf, y * W + W - 1, -1) if mirror else (clf, y * W, 1)
        full = min(D - 1, W) if computed else W  # from x = D - 1 on, all D candidates are in the image
        o = y * W * D
        if full < W:  # those pixels in one run
            hamming_planes(codes, c0 + full * cs, cs, planes, W - 1 - full, W, count, flat, o + full * D, D, D // 32,
                           W - full)
            for x in range(full, W):
                for d in range(D // 32 * 32, D):
                    out[y, x, d] = np.uint16(popcount64(np.uint64(codes[c0 + x * cs] ^ rev[np.uint64(W - 1 - x + d)])))
        for x in range(full):  # the pixels nearer the left edge (and rows not computed)
            n = min(D, x + 1) if computed else 0
            b = W - 1 - x
            nv = n // 32
            hamming_planes(codes, c0 + x * cs, cs, planes, b, W, count, flat, o + x * D, D, nv, 1)
            a = codes[c0 + x * cs]
            for d in range(nv * 32, n):
                out[y, x, d] = np.uint16(popcount64(np.uint64(a ^ rev[np.uint64(b + d)])))
            edge = out[y, x, n - 1] if invalid < 0 else np.uint16(invalid)
            for d in range(n, D):
                out[y, x, d] = edge
        if guided:  # the row is still in L2
            for x in range(W):
                i = index[y, x]
                if i >= 0:
                    apply_row(out[y, x], base[i], win[i], k, imax, mode)
    return out


def hamming_cost(
    census_left: np.ndarray, census_right: np.ndarray, max_disp: int, out: Optional[np.ndarray] = None,
    modulation: Optional[Modulation] = None, invalid_cost: Optional[int] = None, edge_rows: int = 0,
    mirror: bool = False,
) -> np.ndarray:
    """Census Hamming cost volume.

    Args:
        census_left, census_right: (H, W) uint32 or uint64 codes from :func:`census_transform`.
        max_disp: number of disparities D (candidates 0..D-1 px).
        out: optional (H, W, D) uint16 or uint8 C-contiguous array to write into (reused buffers
            skip the page faults of a fresh 100 MB volume; uint8 halves the volume where every cost,
            guided ones included, stays below 256: the caller's bound, modulated costs saturate).
        modulation: hint weights (:func:`gstereo.sgm.modulate.modulation_plan`) applied to the
            hinted pixels of each image row right after the row is written (still in cache): the result
            equals ``modulate_cost`` of the plain cost.
        invalid_cost: the cost where ``x - d < 0`` (rSGM: 12, half of the 24 bits); None
            repeats the cost of the largest visible disparity.
        edge_rows: with ``invalid_cost``, that many rows at the top and at the bottom cost
            ``invalid_cost`` everywhere (rSGM: the 2 rows where its 5x5 census is not computed).
        mirror: the volume of the mirrored, swapped pair (the right image as reference, flipped
            left-right) from the codes as they are: ``hamming_cost(flip(census_right), flip(census_left))``
            without the two flips (``modulation`` then on the mirrored grid).

    Returns:
        (H, W, D) uint16 (or ``out``'s dtype) cost ``C[y, x, d] = popcount(L[y, x] ^ R[y, x - d])``. Where ``x - d < 0``
        the right pixel is clamped to column 0 by default (the cost of the largest visible
        disparity is repeated), a neutral value: a large constant there biases the aggregation.
    """
    if census_left.shape != census_right.shape or census_left.ndim != 2:
        raise GStereoError(f"census codes must be two equal (H, W) maps, got {census_left.shape} and {census_right.shape}")
    if census_left.dtype != census_right.dtype or census_left.dtype not in (np.uint32, np.uint64):
        raise GStereoError(f"census codes must be both uint32 or both uint64, got {census_left.dtype} and {census_right.dtype}")
    if int(max_disp) < 2:
        raise GStereoError(f"max_disp must be >= 2, got {max_disp}")
    if invalid_cost is not None and not 0 <= invalid_cost <= 65535:
        raise GStereoError(f"invalid_cost must be in [0, 65535], got {invalid_cost}")
    invalid = -1 if invalid_cost is None else int(invalid_cost)
    edge_rows = 0 if invalid_cost is None else max(0, int(edge_rows))
    shape = census_left.shape + (int(max_disp),)
    if out is None:
        out = np.empty(shape, np.uint16)
    elif out.shape != shape or out.dtype not in (np.uint8, np.uint16) or not out.flags.c_contiguous:
        raise GStereoError(f"out must be a C-contiguous {shape} uint16 or uint8 array, got {out.shape} {out.dtype}")
    imax = np.iinfo(out.dtype).max
    if invalid_cost is not None and invalid_cost > imax:
        raise GStereoError(f"invalid_cost {invalid_cost} does not fit a {out.dtype} cost volume")
    if modulation is None:
        return _hamming(census_left, census_right, int(max_disp), out, _NO_INDEX, _NO_BASE, _NO_WIN, np.float32(1),
                       invalid, edge_rows, 0, np.float32(imax), bool(mirror))
    if modulation.index.shape != census_left.shape:
        raise GStereoError(f"modulation for {modulation.index.shape} does not match the census codes {census_left.shape}")
    return _hamming(census_left, census_right, int(max_disp), out, modulation.index, modulation.base, modulation.win,
                    modulation.k, invalid, edge_rows, rounding_mode(modulation.rounding, True), np.float32(imax),
                    bool(mirror))


_NO_INDEX, _NO_BASE, _NO_WIN = np.empty((0, 0), np.int32), np.empty(0, np.int64), np.empty((0, 1), np.float32)
