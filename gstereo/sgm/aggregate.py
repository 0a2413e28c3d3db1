"""Semi-global aggregation (Hirschmuller 2005/2008) along 4 or 8 scanline paths.

For a path direction r, ``L_r(p, d) = C(p, d) + min(L_r(p-r, d), L_r(p-r, d+-1) + P1,
min_i L_r(p-r, i) + P2(p, r)) - min_i L_r(p-r, i)`` and ``S = sum_r L_r``. A path starts with
``L_r = C`` at its first pixel inside the image.

Directions ``(dy, dx)`` (the predecessor of ``(y, x)`` is ``(y - dy, x - dx)``), in the order
of the P2 maps: see :data:`DIRECTIONS`. ``aggregate`` (numba) and ``aggregate_numpy`` (the slow
oracle) share one signature and give the same result.

Threads: the 8 (or 4) paths form two chains, forward (left->right and the three from above)
and backward (the other four), run on two numba threads (:func:`_chains`); each chain does its
first half of the rows, then, after one join, the second half, where the other chain's sum
waits, so no second volume is needed (:func:`_run`). Memory: the cost volume, one sum volume
and about 3 MB of scratch per chain (W = 1242, D = 128). Results do not depend on the thread
count (``numba.set_num_threads``, ``NUMBA_NUM_THREADS``): one thread runs the same steps in
turn; a third thread has nothing to do here.
"""

from __future__ import annotations

from typing import Optional, Tuple

import numpy as np
from numba import njit, prange
from numba.extending import overload
from numba.np.numpy_support import as_dtype

from ..errors import GStereoError
from .modulate import rounding_mode
from .simd import ADD, KEYS, MINS, STORE, SUMS, VECTOR_BYTES, chain_pixel, chain_row, lanes
from .workspace import aligned_empty, buffer
from .wta import wta_pixel, wta_winner

# Numba keys its cache of this file's compiled functions on this file's text alone, and they inline
# kernels from the files below: their digests (sha256, 16 hex digits) make an edit or upgrade there
# recompile them here. tests/test_sgm.py::test_cached_kernels_name_their_sources checks them.
KERNEL_SOURCES = {"simd.py": "cddbd6de330cec10", "wta.py": "e4c2c3eb787ff5a7"}

# left->right, right->left, top->bottom, top-left->, top-right->, bottom->top, bottom-left->, bottom-right->
DIRECTIONS = ((0, 1), (0, -1), (1, 0), (1, 1), (1, -1), (-1, 0), (-1, 1), (-1, -1))


def p2_maps(
    gray: Optional[np.ndarray], shape, P1: float, P2: float, gamma: float, dtype, rounding: str = "nearest",
    out: Optional[np.ndarray] = None,
) -> np.ndarray:
    """Per-pixel, per-direction P2: ``max(P1, P2 - gamma * |I(p) - I(p - r)|)`` (rSGM's
    gradient-adaptive form), or the constant ``P2`` when ``gray`` is None.

    ``rounding`` (integer dtypes): ``nearest`` (half to even) or ``trunc``, rSGM's executed
    ``(sint32)(gamma - alpha * |dI|)`` in float32, truncated before the floor ``P1`` applies.
    Returns: (8, H, W) of ``dtype``, ordered as :data:`DIRECTIONS` (``out`` when given: a C-contiguous
    array of that shape and dtype to write into).
    """
    H, W = shape
    if out is None:
        out = np.empty((8, H, W), dtype)
    elif out.shape != (8, H, W) or out.dtype != np.dtype(dtype) or not out.flags.c_contiguous:
        raise GStereoError(f"out must be C-contiguous {(8, H, W)} {np.dtype(dtype)}, got {out.shape} {out.dtype}")
    if gray is None:
        out[...] = P2
        return out
    if gray.shape != (H, W):
        raise GStereoError(f"gray {gray.shape} does not match {(H, W)}")
    mode = rounding_mode(rounding, bool(np.issubdtype(dtype, np.integer)))
    _p2_adaptive(np.ascontiguousarray(gray), np.array(DIRECTIONS), float(P1), float(P2), float(gamma), mode, out)
    return out


def _cast(v, like):
    """``v`` converted to the scalar type of ``like`` (inside numba: keeps uint16 maths in
    16-bit SIMD lanes instead of numba's default promotion to int64)."""
    return type(like)(v)


@overload(_cast, inline="always")
def _cast_impl(v, like):
    to = as_dtype(like).type
    return lambda v, like: to(v)


@njit(cache=True, inline="always")
def _p2_pixel(i, ip, P1, P2, gamma, mode, ref):
    """P2 at a pixel of intensity ``i`` whose predecessor has ``ip`` (``mode`` as :func:`_p2_adaptive`)."""
    if mode == 2:
        t = np.trunc(np.float32(P2) - np.float32(gamma) * np.float32(abs(np.int32(i) - np.int32(ip))))
        return _cast(max(np.float32(P1), t), ref)
    v = max(P1, P2 - gamma * abs(float(i) - float(ip)))
    return _cast(np.rint(v) if mode == 1 else v, ref)


@njit(cache=True, parallel=True)
def _p2_adaptive(gray, dirs, P1, P2, gamma, mode, out):
    """``mode`` as :func:`rounding_mode`; 2 computes in float32 and truncates before the floor.
    The columns whose predecessor is inside the row run as one contiguous (vectorised) loop."""
    H, W = gray.shape
    ref = out[0, 0, 0]
    for r in prange(8):  # one direction per thread at a time
        dy, dx = dirs[r, 0], dirs[r, 1]
        x0, x1 = min(max(dx, 0), W), max(W + min(dx, 0), 0)  # x - dx in [0, W) for x in [x0, x1)
        for y in range(H):
            yp = min(max(y - dy, 0), H - 1)  # the border replicates (its P2 is never used)
            row, prev, o = gray[y], gray[yp], out[r, y]
            if x1 > x0:
                cur, pre, dst = row[x0:x1], prev[x0 - dx:x1 - dx], o[x0:x1]
                for x in range(np.uint64(x1 - x0)):
                    dst[x] = _p2_pixel(cur[x], pre[x], P1, P2, gamma, mode, ref)
            for x in range(x0):  # the border columns: the predecessor clamped to the row's ends
                o[x] = _p2_pixel(row[x], prev[0], P1, P2, gamma, mode, ref)
            for x in range(max(x1, x0), W):
                o[x] = _p2_pixel(row[x], prev[W - 1], P1, P2, gamma, mode, ref)


WTA = -1  # a sweep writes its partial sum (STORE), adds it (ADD), or adds it and picks (WTA)
AHEAD = 12  # the pixels on a chain's way between a pixel and the one whose cost and sum it prefetches


@njit(cache=True, inline="always")
def _what(mode, packed, want_right):
    """What a sweep's :func:`.simd.chain_pixel` does with the chain's sum in ``mode``: STORE, ADD, or (WTA)
    SUMS (float32), KEYS (uint16 with the right view), MINS (uint16 without it)."""
    return mode if mode != WTA else (SUMS if not packed else KEYS if want_right else MINS)


@njit(cache=True, inline="always")
def _by_rows(what):
    """Whether rows of whole vectors go through :func:`.simd.chain_row` (no per-pixel WTA work)."""
    return what == STORE or what == ADD or what == MINS


@njit(cache=True, inline="always")
def _path_tail(B, src, dst, cost, co, d0, D, P1, pm, jump, m):
    """One path at one pixel for ``d0 <= d < D`` (:func:`.simd.chain_pixel` did the ones
    before): ``B[dst + 1 + d] = C(d) + min(L(d), L(d -+ 1) + P1, jump) - pm`` with ``L = B[src + 1 + d]``,
    ``C = cost[co + d]``; returns ``min(m, those values)``."""
    one, two = np.uint64(1), np.uint64(2)
    for i in range(d0, D):
        d = np.uint64(i)
        a = _cast(min(B[src + d], B[src + d + two]) + P1, P1)
        v = min(min(B[src + d + one], a), jump)
        o = _cast(cost[co + d] + v - pm, P1)
        B[dst + d + one] = o
        m = min(m, o)
    return m


@njit(cache=True, inline="always")
def _chain_sum(B, rows, ndir, d, P1):
    """A chain's sum at disparity slot ``d`` of its path rows: v + diagonals + h (4 paths: v + h)."""
    if ndir == 1:
        return _cast(B[rows[0] + d] + B[rows[1] + d], P1)
    return _cast(B[rows[0] + d] + B[rows[1] + d] + B[rows[2] + d] + B[rows[3] + d], P1)


@njit(cache=True, fastmath={"nnan", "ninf", "nsz", "arcp", "afn"})  # no reassociation: fixed float sums
def _sweep(cost, P1, p2, ndir, forward, big, i0, i1, mode, S, left, right, subpixel, top, packed, B, M, idx, want_right,
           inplace):
    """Sweep rows ``i0 <= i < i1`` of one chain (row ``i`` from the top when ``forward``, else
    from the bottom) through its ``ndir + 1`` paths: forward = left->right plus the paths from
    the row above, backward = right->left plus those from below. At each pixel their sum is
    written to ``S`` (STORE), added to it (ADD: the other chain stored its own there), or added
    and handed to the winner-takes-all (WTA), which writes ``left``/``right`` (H, W) on the spot
    (``right`` only when ``want_right``): the full sum is never stored. ``top``: a value above every summed cost.

    Scratch of the chain (kept between calls, so a chain can stop at a row and go on later):
    ``B`` (columns, >= D + 2): columns of a path's costs at one image column, values at 1..D between
    two sentinels ``big`` that never win a minimum; ``M`` (columns,): their minima. Two layouts (K =
    ndir + 1), the same from the first call to the second:
    - rows by parity: columns ``(parity * K + j) * (W + 2) + x + 1`` hold image column x of path j
      (j < ndir the paths from the previous row: vertical, then the predecessors at x - 1 and x + 1)
      in the current or the previous image row; the horizontal path (j = ndir) writes its columns
      1 and 2 in turn (a pixel's predecessor is the one just written: faster than a row of them,
      which went out to L3), its first pixel reading column 0.
    - in place (``inplace``: every row of both calls in :func:`.simd.chain_row`, which reads each
      vector of a predecessor before writing the one before it): a pixel's new costs overwrite the
      predecessor it read, which no other pixel reads. The vertical path at columns ``x + 1``, the
      diagonals from x -+ 1 at ``W + 2 + H - i + x + 1`` and ``2 (W + 2) + H + i + x + 1`` (chain row i:
      they move one column a row), the horizontal path's three columns after them: half the scratch
      streams through the caches, and no line is fetched only to be overwritten (faster than the layout by
      parity: issue 21's note has the measurements).
    The image borders' columns, and every column before the first row, hold zeros and minimum 0: a
    path's first pixel then gets ``L = C`` from the recurrence, with no test in the pixel loop (the
    horizontal path's minimum is carried along the row from 0). WTA:
    uint16 sums (``packed``) have their winner found as they are written (no right view: the lowest
    sum and its smallest d; with it: keys ``sum << 16 | d``, ``idx`` = arange(D) uint32, whose
    minima the right view's pixels take here), the left disparities from :func:`wta_winner` after
    the row (in the pixel loop its float64 division was slower); float32 ones go through
    :func:`wta_pixel`. Its arrays are allocated here, not views of one shared array: a call passing
    an array updates its refcount atomically (a full memory barrier, which waits for the sweep's
    pending stores), and two threads updating the same count serialise on its cache line
    (``benchmarks/bench_kernels.py`` on two threads shows it).
    Elsewhere arrays are indexed directly, with no helper calls or views in the pixel loop. A
    pixel's paths and their sum are one pass of :func:`.simd.chain_pixel` over the whole vectors
    of disparities (the cost loaded once for all paths, the new costs summed in registers), the
    rest :func:`_path_tail` and the scalar sum after it; a row of whole vectors without a per-pixel
    WTA is one call of :func:`.simd.chain_row`.
    """
    H, W, D = cost.shape
    K = ndir + 1
    Wp, Dp = W + 2, B.shape[-1]
    C, Sf, Bf, Mf = cost.reshape(-1), S.reshape(-1), B.reshape(-1), M
    base, hdir = (2, 0) if forward else (5, 1)
    zero, one, two = np.uint64(0), np.uint64(1), np.uint64(2)
    uD, uDp, uH, uW, uWp = np.uint64(D), np.uint64(Dp), np.uint64(H), np.uint64(W), np.uint64(Wp)
    s, keys = np.empty(D, S.dtype), np.empty(D, np.uint32)
    best_q, arg_q, key_q = np.empty(W, S.dtype), np.zeros(W, np.int32), np.empty(W, np.uint32)
    pr = np.empty(K * W, p2.dtype)  # the row's P2 of the chain's paths, path j at j * W
    # packed WTA: per pixel of the row its winner key and the sums beside the winner, for the WTA after the row
    kb_r, below_r, above_r = np.empty(W, np.uint32), np.empty(W, S.dtype), np.empty(W, S.dtype)
    nv = D // lanes(Bf)
    d0 = nv * lanes(Bf)
    what = _what(mode, packed, want_right)
    whole = d0 == D and _by_rows(what)  # each row in one kernel
    for i in range(i0, i1):
        y = i if forward else H - 1 - i
        cur, prv = i % 2, (i + 1) % 2
        if mode == WTA:
            best_q[:] = top
            key_q[:] = 0xFFFFFFFF
        ph = _cast(0, P1)  # the horizontal predecessor's minimum, carried along the row (before it: 0)
        # The P2 of this row, copied at once: read pixel by pixel, four planes of the maps are slow
        # streams (2 bytes a pixel) beside the sweep's fast ones, which the hardware prefetcher
        # leaves alone; each new cache line of them then waited on memory.
        for j in range(K):
            plane = hdir if j == ndir else base + j
            for x in range(W):
                pr[j * W + x] = p2[plane, y, x]
        # unsigned offsets from the row's bases (no negative-index code in the pixel loop): column c of
        # path j is column cb_j + c of B (of Dp values each) and M flattened in this row, pb_j + c in
        # the previous one (pb_1, pb_2: the diagonal predecessors at x - 1 and x + 1); hb: the horizontal
        # path's two slots (and its predecessor's column 0) in this row
        cb0, pb0 = np.uint64(cur * K * Wp), np.uint64(prv * K * Wp)
        cb1, cb2, pb1, pb2 = cb0 + uWp, cb0 + two * uWp, pb0 + uWp - one, pb0 + two * uWp + one
        hb = cb0 + np.uint64(ndir) * uWp
        row = np.uint64(y) * uW
        if whole:
            ui, at = np.uint64(i), np.uint64(AHEAD * D)
            if inplace:  # the vertical path's columns stay; the diagonals' move one column a row, against x
                d1, d2 = uWp + uH - ui, two * uWp + uH + ui
                geometry = (uW, uD, uDp, np.uint64(forward), row, at, np.uint64(3 * Wp + 2 * H if ndir == 3 else Wp),
                            zero, d1, d2, zero, d1, d2)
            else:
                geometry = (uW, uD, uDp, np.uint64(forward), row, at, hb, cb0, cb1, cb2, pb0, pb1, pb2)
            chain_row(Bf, C, Sf, s, Mf, pr, kb_r, below_r, above_r, P1, big, geometry, ph, ndir + 1, what)
        for t in range(0 if whole else W):  # the pixel loop of the other cases
            x = t if forward else W - 1 - t
            ux = np.uint64(x)
            c = ux + one
            co = (row + ux) * uD
            # AHEAD pixels on (past the row's end: the next row's, or none; a prefetch never faults)
            ahead = co + np.uint64(AHEAD * D) if forward else co - np.uint64(AHEAD * D)
            # the paths from the previous row, then the horizontal one (its predecessor: this row),
            # and their sum in the order v + diagonals + h (with 4 paths: v + h)
            r0, s0 = (cb0 + c) * uDp, (pb0 + c) * uDp
            rh = (hb + one + np.uint64(t % 2)) * uDp
            sh = (hb + (np.uint64(0) if t == 0 else one + np.uint64((t - 1) % 2))) * uDp
            p0 = Mf[pb0 + c]
            j0, jh = _cast(p0 + pr[ux], P1), _cast(ph + pr[np.uint64(ndir) * uW + ux], P1)
            if ndir == 3:
                r1, r2 = (cb1 + c) * uDp, (cb2 + c) * uDp
                s1, s2 = (pb1 + c) * uDp, (pb2 + c) * uDp
                p1, p2_ = Mf[pb1 + c], Mf[pb2 + c]
                j1, j2 = _cast(p1 + pr[uW + ux], P1), _cast(p2_ + pr[two * uW + ux], P1)
                srcs, dsts, pms, jumps = (s0, s1, s2, sh), (r0, r1, r2, rh), (p0, p1, p2_, ph), (j0, j1, j2, jh)
            else:
                srcs, dsts, pms, jumps = (s0, sh, s0, s0), (r0, rh, r0, r0), (p0, ph, p0, p0), (j0, jh, j0, j0)
            m0, m1, m2, m3, kb = chain_pixel(Bf, srcs, dsts, C, co, pms, jumps, P1, big, Sf, keys, s, idx, ndir + 1,
                                             what, nv, ahead)
            if d0 < D:  # the disparities past the last whole vector
                m0 = _path_tail(Bf, srcs[0], dsts[0], C, co, d0, D, P1, pms[0], jumps[0], m0)
                m1 = _path_tail(Bf, srcs[1], dsts[1], C, co, d0, D, P1, pms[1], jumps[1], m1)
                if ndir == 3:
                    m2 = _path_tail(Bf, srcs[2], dsts[2], C, co, d0, D, P1, pms[2], jumps[2], m2)
                    m3 = _path_tail(Bf, srcs[3], dsts[3], C, co, d0, D, P1, pms[3], jumps[3], m3)
            Mf[cb0 + c] = m0
            if ndir == 3:
                Mf[cb1 + c], Mf[cb2 + c] = m1, m2
            ph = m3 if ndir == 3 else m1
            for k in range(d0, D):
                d = np.uint64(k) + one
                v = _chain_sum(Bf, dsts, ndir, d, P1)
                if mode == STORE:
                    Sf[co + d - one] = v
                    continue
                v = _cast(Sf[co + d - one] + v, P1)
                if mode == ADD:
                    Sf[co + d - one] = v
                elif packed and want_right:
                    key = np.uint32((np.uint32(v) << np.uint32(16)) | idx[k])
                    keys[k] = key
                    kb = min(kb, key)
                else:
                    s[k] = v
                    if packed and np.uint32(v) < kb >> np.uint32(16):  # MINS: a lower sum, so a larger d
                        kb = np.uint32((np.uint32(v) << np.uint32(16)) | np.uint32(k))
            if mode == WTA:
                if packed:
                    bd = np.int64(kb & np.uint32(0xFFFF))
                    lo, hi = max(bd - 1, 0), min(bd + 1, D - 1)
                    if want_right:  # each right pixel's lowest key (cost, then d) over the left pixels that see it
                        for d in range(min(D, x + 1)):
                            q = np.uint64(W - 1 - x + d)  # unsigned: no wraparound code, contiguous SIMD access
                            key_q[q] = min(key_q[q], keys[d])
                        below, above = keys[lo] >> np.uint32(16), keys[hi] >> np.uint32(16)
                    else:
                        below, above = s[lo], s[hi]
                    kb_r[ux], below_r[ux], above_r[ux] = kb, below, above
                else:
                    left[y, x] = wta_pixel(s, x, W, best_q, arg_q, subpixel, not forward, want_right)
        if mode == WTA and packed:
            for x in range(W):  # after the row: the float64 division and conversions no longer wait in the sweep
                left[y, x] = wta_winner(kb_r[x], below_r[x], above_r[x], D, subpixel)
        if mode == WTA and want_right:
            for xr in range(W):
                right[y, xr] = (key_q[W - 1 - xr] & 0xFFFF) if packed else arg_q[W - 1 - xr]


@njit(cache=True, parallel=True)
def _chains(cost, P1, p2, ndir, big, rows, mode, S_fw, S_bw, left, right, subpixel, top, packed, B, M, idx, want_right,
            inplace):
    """Rows ``rows[g, 0] <= i < rows[g, 1]`` of the forward chain (g = 0) and of the backward
    chain (g = 1), on two threads (one thread: one after the other, same result), into
    ``S_fw`` and ``S_bw``. The scratch arrays are :func:`_sweep`'s, one per chain along their
    first axis. One call site: the parallel wrapper compiles the sweep once."""
    for g in prange(2):
        _sweep(cost, P1, p2, ndir, g == 0, big, rows[g, 0], rows[g, 1], mode, S_fw if g == 0 else S_bw,
               left, right, subpixel, top, packed, B[g], M[g], idx, want_right, inplace)


def sum_dtype(cost_dtype) -> np.dtype:
    """The dtype of the path costs and sums of a cost volume: uint16 for uint8 and uint16
    costs, float32 for float32 ones (P1 and the P2 maps are given in it)."""
    return np.dtype(np.uint16 if np.dtype(cost_dtype) == np.uint8 else cost_dtype)


def _check(cost: np.ndarray, P1, p2: np.ndarray, paths: int) -> None:
    if cost.ndim != 3 or cost.shape[2] < 2:
        raise GStereoError(f"cost must be (H, W, D) with D >= 2, got {cost.shape}")
    if cost.dtype not in (np.uint8, np.uint16, np.float32):
        raise GStereoError(f"cost must be uint8, uint16 or float32, got {cost.dtype}")
    if p2.shape != (8,) + cost.shape[:2] or p2.dtype != sum_dtype(cost.dtype):
        raise GStereoError(f"P2 maps must be (8, H, W) {sum_dtype(cost.dtype)}, got {p2.shape} {p2.dtype}")
    if paths not in (4, 8):
        raise GStereoError(f"paths must be 4 or 8, got {paths}")


def _prepare(cost: np.ndarray, P1, p2: np.ndarray, paths: int, cost_max: Optional[float]):
    """Checks the inputs (and that uint16 sums cannot overflow); returns the sentinel ``big``."""
    _check(cost, P1, p2, paths)
    if cost.dtype != np.float32:
        cmax = float(cost.max()) if cost_max is None else float(cost_max)
        if not _fits_uint16(cmax, float(P1), float(p2.max()), paths):
            raise GStereoError(
                f"uint16 path sums could overflow (max cost {cmax:g}, P1 {P1}, max P2 {p2.max()}, "
                f"{paths} paths): pass a float32 cost"
            )
        return np.uint16(0x7FFF)  # above every path cost (< 65536 / paths), and big + P1 fits
    return np.float32(1e30)


def _out(buf: Optional[np.ndarray], cost: np.ndarray) -> np.ndarray:
    dt = sum_dtype(cost.dtype)
    if buf is None:
        return aligned_empty(cost.shape, dt)
    if buf.shape != cost.shape or buf.dtype != dt or not buf.flags.c_contiguous:
        raise GStereoError(f"out arrays must be C-contiguous {cost.shape} {dt}, got {buf.shape} {buf.dtype}")
    return buf


def _fits_uint16(cost_max: float, P1: float, p2_max: float, paths: int) -> bool:
    """Whether the uint16 sum of ``paths`` path costs (each <= max C + max P2) cannot overflow."""
    return paths * (cost_max + p2_max + P1) < 65536


def _run(cost, P1, p2, paths, big, split, mode, S1, S2, subpixel, want_right=True):
    """The two path chains on checked inputs. ``split``: each chain first stores its sum over
    half of the rows into ``S1`` (forward: the top ``ceil(H / 2)``, backward: the others), then,
    after the join between the two :func:`_chains` calls, goes on over the other half, where
    the other chain's sum waits, with ``mode`` (ADD or WTA). Without ``split`` each chain
    stores its sum over all rows, into ``S1`` and ``S2``. Scratch (this thread's, reused from call
    to call: :func:`.workspace.buffer`; kept by the chains between their two calls): per chain
    2 x (ndir + 1) x (W + 2) columns of D + 2 values (rounded up to 16), of the sums' dtype (2.9 MB at
    W = 1242, D = 128, uint16), or 3 (W + 2) + 2 H + 4 in place (1.3 MB at H = 375), plus a few rows.
    Returns (left, right), (H, W) float32 when ``mode`` is WTA (right None unless ``want_right``)."""
    H, W, D = cost.shape
    ndir = 3 if paths == 8 else 1
    K, dt = ndir + 1, sum_dtype(cost.dtype)
    packed = dt == np.uint16
    # in place where both calls sweep whole rows (.simd.chain_row): whole vectors, and no per-pixel WTA
    last = _what(mode if split else STORE, packed, want_right)
    inplace = D % (VECTOR_BYTES // dt.itemsize) == 0 and _by_rows(last)
    # per chain: columns (see _sweep) of sentinel + D + sentinel values, padded so that every column's
    # values start a 32-byte boundary, and one more column (chain_row reads a vector past the last)
    cols = (3 * (W + 2) + 2 * H + 3 if ndir == 3 else W + 5) if inplace else 2 * K * (W + 2)
    B = buffer("sweep_paths", (2, cols + 1, (D + 2 + 15) // 16 * 16), dt, 32, lead=1)
    B[...] = big
    B[..., 1 : D + 1] = 0
    M = buffer("sweep_minima", (2, cols + 1), dt)
    M[...] = 0
    shape = (H, W) if mode == WTA else (1, 1)
    left, right = np.empty(shape, np.float32), np.empty(shape if want_right else (1, 1), np.float32)
    top = np.uint16(0xFFFF) if packed else np.float32(3e38)
    scratch = (B, M, np.arange(D, dtype=np.uint32))
    m = (H + 1) // 2 if split else H  # rows of the first call, forward and backward chain
    n = H - m if split else H
    p1 = dt.type(P1)
    _chains(cost, p1, p2, ndir, big, np.array([[0, m], [0, n]]), STORE, S1, S1 if split else S2,
            left, right, False, top, packed, *scratch, want_right, inplace)
    if split:
        _chains(cost, p1, p2, ndir, big, np.array([[m, H], [n, H]]), mode, S1, S1,
                left, right, bool(subpixel), top, packed, *scratch, want_right, inplace)
    return left, (right if want_right or mode != WTA else None)


def aggregate_halves(
    cost: np.ndarray, P1, p2: np.ndarray, paths: int = 8, cost_max: Optional[float] = None,
    out: Optional[Tuple[np.ndarray, np.ndarray]] = None,
) -> Tuple[np.ndarray, np.ndarray]:
    """The path costs as two partial sums (the forward and backward chains, on two threads);
    ``aggregate`` is their sum. Same arguments as :func:`aggregate`; ``cost_max`` (the
    volume's maximum, if the caller knows it) saves a pass for the uint16 overflow check;
    ``out``: two arrays shaped like ``cost``, of :func:`sum_dtype`, to write into."""
    big = _prepare(cost, P1, p2, paths, cost_max)
    cost = np.ascontiguousarray(cost)
    A, B = (None, None) if out is None else out
    A, B = _out(A, cost), _out(B, cost)
    _run(cost, P1, p2, paths, big, False, STORE, A, B, False)
    return A, B


def aggregate_wta(
    cost: np.ndarray, P1, p2: np.ndarray, paths: int = 8, subpixel: bool = True,
    cost_max: Optional[float] = None, out: Optional[np.ndarray] = None, right: bool = True,
) -> Tuple[np.ndarray, Optional[np.ndarray]]:
    """Aggregation fused with the winner-takes-all: each chain stores its sum over half of
    the rows, then adds its own to the other's pixel by pixel over the other half and picks the
    disparities there, so the full sum and a second partial sum are never stored (one volume
    less to write and read back). Memory: ``cost`` and ``out``, plus 3 MB of scratch per chain.

    Same arguments as :func:`aggregate` (``out``: one array shaped like ``cost``, of
    :func:`sum_dtype`, for the forward sum). Equal to ``winner_takes_all(aggregate(...), subpixel)``. ``right=False``:
    no right-view map (its per-pixel minima are work the sweeps skip then), for a caller that has its own.

    Returns:
        (left, right) as :func:`gstereo.sgm.wta.winner_takes_all`: (H, W) float32 px (right None
        without ``right``).
    """
    big = _prepare(cost, P1, p2, paths, cost_max)
    cost = np.ascontiguousarray(cost)
    A = _out(out, cost)
    return _run(cost, P1, p2, paths, big, True, WTA, A, A, subpixel, right)


def aggregate(cost: np.ndarray, P1, p2: np.ndarray, paths: int = 8) -> np.ndarray:
    """Sum of the path costs ``S = sum_r L_r`` (numba; two chains on two threads, one output volume).

    Args:
        cost: (H, W, D) uint8, uint16 or float32 matching cost, C-contiguous (uint8: half the
            memory traffic of uint16 for costs that fit, the same result).
        P1: penalty for a 1 px disparity change, in cost units.
        p2: (8, H, W) penalty for larger changes per direction (:func:`p2_maps`), of
            :func:`sum_dtype` (uint16 for uint8 and uint16 costs).
        paths: 4 (horizontal and vertical) or 8 (plus diagonals).

    Returns:
        (H, W, D) of :func:`sum_dtype`. Integer costs need ``paths * (max C + max P2 + P1) < 65536``
        (else GStereoError; ``gstereo.sgm.sgm_from_cost`` switches to float32 by itself).
    """
    big = _prepare(cost, P1, p2, paths, None)
    cost = np.ascontiguousarray(cost)
    S = aligned_empty(cost.shape, sum_dtype(cost.dtype))
    _run(cost, P1, p2, paths, big, True, ADD, S, S, False)
    return S


def aggregate_numpy(cost: np.ndarray, P1, p2: np.ndarray, paths: int = 8) -> np.ndarray:
    """Pure numpy reference of :func:`aggregate` (slow; the test oracle)."""
    _check(cost, P1, p2, paths)
    H, W, D = cost.shape
    C = cost.astype(np.float64)
    total = np.zeros_like(C)
    dirs = DIRECTIONS if paths == 8 else tuple(DIRECTIONS[i] for i in (0, 1, 2, 5))
    for dy, dx in dirs:
        r = DIRECTIONS.index((dy, dx))
        L = np.zeros_like(C)
        P2 = p2[r].astype(np.float64)
        # walk along the axis the path moves on; the other axis is vectorised
        if dy != 0:
            order = range(H) if dy > 0 else range(H - 1, -1, -1)
        else:
            order = range(W) if dx > 0 else range(W - 1, -1, -1)
        for t in order:
            if dy != 0:
                y = t
                cur = C[y]  # W x D
                ys, xs = y - dy, np.arange(W) - dx
                ok = (0 <= ys < H) & (xs >= 0) & (xs < W)
                prev = np.where(ok[:, None], L[ys % H, np.clip(xs, 0, W - 1)], 0.0)
                pen = P2[y]
                sl = (y, slice(None))
            else:
                x = t
                cur = C[:, x]  # H x D
                xs = x - dx
                ok = np.full(H, 0 <= xs < W)
                prev = np.where(ok[:, None], L[:, min(max(xs, 0), W - 1)], 0.0)
                pen = P2[:, x]
                sl = (slice(None), x)
            pmin = prev.min(axis=1, keepdims=True)
            up = np.concatenate([prev[:, 1:], np.full((prev.shape[0], 1), np.inf)], axis=1)
            dn = np.concatenate([np.full((prev.shape[0], 1), np.inf), prev[:, :-1]], axis=1)
            best = np.minimum(np.minimum(prev, np.minimum(up, dn) + P1), pmin + pen[:, None])
            L[sl] = np.where(ok[:, None], cur + best - pmin, cur)
        total += L
    return total.astype(sum_dtype(cost.dtype))
