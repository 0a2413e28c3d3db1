"""THE SECOND GUIDANCE FAMILY: Virtual Pattern Projection (VPP) paints the hints into the images.

Bartolomei, Poggi, Tosi, Conti, Mattoccia, "Active Stereo Without Pattern Projector", ICCV 2023
(public code: github bartn8/vppstereo; facts in ``shared/reference/VPP_AND_RAFT_STEREO.md`` §A).
Where :mod:`gstereo.guidance` changes a matcher's cost volume, VPP changes its *inputs*, so it
guides any matcher, even a black box (``opencv-sgbm``). For a hint ``d`` at left pixel (x, y):

    left   at (x, y):            L <- a p + (1 - a) L
    right  at (x - floor(d), y): R <- R + (1 - w) a (p - R)      w = d - floor(d)
    right  at (x - ceil(d), y):  R <- R + w a (p - R)            (sub-pixel splatting)

for every pixel of a ``wsize`` x ``wsize`` patch centred on the hint (all with the centre's d,
a fronto-parallel patch), ``a`` = alpha = 0.4 and ``p`` the pattern colour of that patch pixel and
channel. Hints are painted one at a time, rows top to bottom, left to right within a row, so
overlapping patches compound as in the reference. Hints the occlusion heuristic flags
(:func:`occlusion_mask`) leave the right image as it is (``occluded_blending`` 0) and copy into
the left what the right shows at the correspondence. A patch pixel whose right match falls off
the image paints the left only.

Patterns: ``random`` (default: an independent uniform integer in [0, 255] per patch pixel and
channel), ``uniform`` (one random colour per hint and channel) and ``histogram`` (the colour
farthest from the intensities of a 64 x 3 window around the pixel in both views: the
"distinctive" pattern). The random draws come from ``numpy.random.default_rng(seed)``, seeded from
the run's seed, so a run repeats bit for bit; the reference code draws from Numba's own RNG, which
its ``np.random.seed(1)`` does not seed, so its patterns differ from run to run.

Every write is truncated to an integer as the reference's uint8 images truncate it (the same
blend formulas, so the histogram pattern sees the same values). Differences from the reference
code: the histogram pattern falls back to the least-used intensity when its interval has no
interior value left (the reference triggers that fallback with a counter of zero intensities);
an occluded hint whose ceil match is off the image reads the floor match alone (the reference
wraps around the row). The journal-only bilateral and distance-adaptive patches are not
implemented.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Dict, Mapping, Sequence, Tuple, Union

import numpy as np
from numba import njit

from .errors import GStereoError
from .warp import hints_to_right

PATTERNS = ("random", "uniform", "histogram")
GUIDANCE = ("modulation", "vpp")
Seed = Union[int, Sequence[int]]


@dataclass(frozen=True)
class VPPParams:
    """VPP options (reference defaults: the ICCV command; the journal's uses ``wsize=7``).

    wsize: patch side, odd >= 1 (px). alpha: blending of the pattern, in [0, 1].
    pattern: ``random`` | ``uniform`` | ``histogram``. interpolate: sub-pixel splatting between
    floor and ceil of x - d (else one write at x - round(d)). occlusion: run
    :func:`occlusion_mask` (reference ``--maskocc``). discard_occluded: do not paint occluded hints.
    occluded_blending: how much an occluded hint paints the right image (reference ``cblending``, 0).
    left_to_right: scan order within a row. hist_window: (width, height) px of the histogram window.
    occ_window, occ_slope, occ_x_weight, occ_threshold: the occlusion heuristic's rx x ry window,
    l, g and th_conf (9 x 7, 2, 0.4375, 1).
    """

    wsize: int = 3
    alpha: float = 0.4
    pattern: str = "random"
    interpolate: bool = True
    occlusion: bool = True
    discard_occluded: bool = False
    occluded_blending: float = 0.0
    left_to_right: bool = True
    hist_window: Tuple[int, int] = (64, 3)
    occ_window: Tuple[int, int] = (9, 7)
    occ_slope: float = 2.0
    occ_x_weight: float = 0.4375
    occ_threshold: float = 1.0

    def __post_init__(self) -> None:
        w = self.wsize
        if isinstance(w, bool) or not isinstance(w, (int, np.integer)) or w < 1 or w % 2 == 0:
            raise GStereoError(f"VPP wsize must be an odd integer >= 1, got {w!r}")
        for name in ("alpha", "occluded_blending"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not 0.0 <= float(v) <= 1.0:
                raise GStereoError(f"VPP {name} must be in [0, 1], got {v!r}")
        if self.pattern not in PATTERNS:
            raise GStereoError(f"VPP pattern must be one of {', '.join(PATTERNS)}, got {self.pattern!r}")
        for name in ("hist_window", "occ_window"):
            v = tuple(getattr(self, name))
            if len(v) != 2 or min(v) < 1:
                raise GStereoError(f"VPP {name} must be (width, height) >= 1, got {v!r}")
            object.__setattr__(self, name, (int(v[0]), int(v[1])))

    @classmethod
    def from_dict(cls, opts: Mapping[str, Any]) -> "VPPParams":
        """Build from ``--vpp-opt`` style keys; unknown keys are one-line errors."""
        fields = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(opts) - fields)
        if unknown:
            raise GStereoError(f"unknown VPP option(s) {', '.join(unknown)}; known: {', '.join(sorted(fields))}")
        return cls(**dict(opts))

    def to_dict(self) -> Dict[str, Any]:
        d = dataclasses.asdict(self)
        return {k: list(v) if isinstance(v, tuple) else v for k, v in d.items()}


def check_guidance(name: str) -> str:
    """``name`` if it is a guidance family (``modulation`` | ``vpp``), else a one-line error."""
    if name not in GUIDANCE:
        raise GStereoError(f"--guidance must be one of {', '.join(GUIDANCE)}, got {name!r}")
    return name


# ------------------------------------------------------------------------------ occlusion heuristic

@njit(cache=True)
def _flag_background(warped, rx, ry, slope, gx, th):
    """(H, W) uint8, 1 at right-view hints that lie behind a nearby foreground hint."""
    H, W = warped.shape
    flag = np.zeros((H, W), np.uint8)
    hx, hy = rx // 2, ry // 2
    for y in range(H):
        for x in range(W):
            dc = warped[y, x]
            if dc <= 0:
                continue
            for dy in range(-hy - 1, hy + 1):  # asymmetric rows, as the reference codes it
                for dx in range(-hx, hx + 1):
                    yy, xx = y + dy, x + dx
                    if 0 <= yy < H and 0 <= xx < W:
                        dn = warped[yy, xx]
                        if 0 < dn < dc and (dc - dn) - slope * (gx * abs(dx) + (1.0 - gx) * abs(dy)) > th:
                            flag[yy, xx] = 1
    return flag


@njit(cache=True)
def _unwarp(warped, flag):
    """Left-view (H, W) bool: False only at hints that won their right pixel and were not flagged."""
    H, W = warped.shape
    occ = np.ones((H, W), np.bool_)
    for y in range(H):
        for xr in range(W):
            d = warped[y, xr]
            if d > 0 and flag[y, xr] == 0:
                x = xr + int(np.rint(d))
                if 0 <= x < W:
                    occ[y, x] = False
    return occ


def occlusion_mask(hints: np.ndarray, mask: np.ndarray, params: VPPParams = VPPParams()) -> np.ndarray:
    """Hints that VPP treats as occluded in the right view (reference ``occlusion_heuristic``).

    1. Warp the hints to the right view (:func:`gstereo.warp.hints_to_right`: (x, y, d) ->
       (x - round(d), y), half to even as the reference's Python ``round``; a collision keeps the
       larger disparity). 2. Around every warped hint c, a hint n in the rx x ry window (dx in
       [-4, 4], dy in [-4, 3] at the defaults) with d_n < d_c is occluded when
       ``(d_c - d_n) - l (g |dx| + (1 - g) |dy|) > th``. 3. Survivors are warped back.

    Args:
        hints: (H, W) float disparities (px); mask: (H, W) bool, True where a hint is.
        params: the ``occ_*`` fields (defaults rx=9, ry=7, l=2, g=0.4375, th=1).

    Returns:
        (H, W) bool, True at hints that are occluded (collision losers and off-image ones too);
        False elsewhere (pixels without a hint are never occluded here).
    """
    g = np.where(mask, hints, 0.0).astype(np.float64)
    moved, seen = hints_to_right(g, g > 0, round_disparity=True)  # as the reference: d = 0 is no hint
    warped = np.where(seen, moved, 0.0)
    rx, ry = params.occ_window
    flag = _flag_background(warped, rx, ry, float(params.occ_slope), float(params.occ_x_weight),
                            float(params.occ_threshold))
    return _unwarp(warped, flag) & mask.astype(bool)


# ------------------------------------------------------------------------------ painting

@njit(cache=True)
def _histogram_colour(L, R, y, x, xr, ch, occluded, ax, ay):
    """The colour far from the intensities of an ax x ay window at (x, y) in L and (xr, y) in R.

    Starting from [0, 255], each intensity strictly inside the interval moves the nearer end onto
    itself; the result is the final midpoint, or the least-used intensity when no interior value
    is left. For an ``occluded`` hint a left pixel counts only where its right partner is off the
    image (as the reference; window positions whose left pixel is off the image are skipped).
    """
    H, W = L.shape[0], L.shape[1]
    lo, hi = 0.0, 255.0
    used = np.zeros(256, np.int64)
    hx, hy = (ax - 1) // 2, (ay - 1) // 2  # 64 x 3 -> 63 x 3 pixels, as the reference sizes it
    for dy in range(-hy, hy + 1):
        yy = y + dy
        if yy < 0 or yy >= H:
            continue
        for dx in range(-hx, hx + 1):
            xl, xrr = x + dx, xr + dx
            if xl < 0 or xl >= W:
                continue
            right_in = 0 <= xrr < W
            for side in range(2):
                if side == 0:
                    if occluded and right_in:
                        continue
                    v = L[yy, xl, ch]
                else:
                    if not right_in:
                        continue
                    v = R[yy, xrr, ch]
                used[int(v)] += 1
                if lo < v < hi:
                    if v - lo > hi - v:
                        hi = v
                    elif v - lo < hi - v:
                        lo = v
    if hi - lo <= 1.0:
        return float(np.argmin(used))
    return 0.5 * (lo + hi)


@njit(cache=True)
def _blend(v, p, a):
    """a p + (1 - a) v, stored as uint8 would store it (truncated)."""
    return np.floor(p * a + v * (1.0 - a))


@njit(cache=True)
def _splat(v, p, a, share):
    """``share`` of the blend a p + (1 - a) v over v (sub-pixel splatting), truncated."""
    return np.floor((p * a + v * (1.0 - a)) * share + v * (1.0 - share))


@njit(cache=True)
def _paint(L, R, ys, xs, ds, occ, colours, uniform, histogram, alpha, c_occ, interpolate, discard_occ, ax, ay, n):
    """Paint hints i = 0..N-1 (in order) into float64 (H, W, C) ``L`` and ``R`` in place."""
    H, W, C = L.shape
    for i in range(ys.shape[0]):
        y, x, d, is_occ = ys[i], xs[i], ds[i], occ[i]
        d0 = int(np.floor(d))
        d1 = int(np.ceil(d))
        w = d - d0
        dr = int(np.rint(d))
        for ch in range(C):
            for py in range(-n, n + 1):
                yy = y + py
                if yy < 0 or yy >= H:
                    continue
                for px in range(-n, n + 1):
                    xx = x + px
                    if xx < 0 or xx >= W:
                        continue
                    x0, x1, xr = xx - d0, xx - d1, xx - dr
                    if histogram:
                        p = _histogram_colour(L, R, yy, xx, xr, ch, is_occ, ax, ay)
                    elif uniform:
                        p = colours[i, 0, 0, ch]
                    else:
                        p = colours[i, py + n, px + n, ch]
                    if not 0 <= x0 < W:  # right match off the image: paint the left only
                        L[yy, xx, ch] = _blend(L[yy, xx, ch], p, alpha)
                        continue
                    if not is_occ:
                        L[yy, xx, ch] = _blend(L[yy, xx, ch], p, alpha)
                        if interpolate:
                            R[yy, x0, ch] = _splat(R[yy, x0, ch], p, alpha, 1.0 - w)
                            if 0 <= x1 < W:
                                R[yy, x1, ch] = _splat(R[yy, x1, ch], p, alpha, w)
                        elif 0 <= xr < W:
                            R[yy, xr, ch] = _blend(R[yy, xr, ch], p, alpha)
                    elif not discard_occ:
                        if interpolate:
                            R[yy, x0, ch] = _splat(R[yy, x0, ch], p, c_occ, 1.0 - w)
                            seen = R[yy, x0, ch]
                            if 0 <= x1 < W:
                                R[yy, x1, ch] = _splat(R[yy, x1, ch], p, c_occ, w)
                                seen = (1.0 - w) * R[yy, x0, ch] + w * R[yy, x1, ch]
                        elif 0 <= xr < W:
                            R[yy, xr, ch] = _blend(R[yy, xr, ch], p, c_occ)
                            seen = R[yy, xr, ch]
                        else:
                            continue
                        L[yy, xx, ch] = _blend(L[yy, xx, ch], seen, alpha)


def paint(
    left: np.ndarray,
    right: np.ndarray,
    hints: np.ndarray,
    mask: np.ndarray,
    params: VPPParams = VPPParams(),
    seed: Seed = 0,
) -> Tuple[np.ndarray, np.ndarray]:
    """Project the hints as a virtual pattern onto copies of the pair (module docstring).

    Args:
        left, right: (H, W, C) or (H, W) uint8 rectified images.
        hints: (H, W) float hint disparities (px, > 0 where ``mask``); mask: (H, W) bool.
        params: :class:`VPPParams`. seed: seed (or seed sequence) of the random pattern.

    Returns:
        (painted_left, painted_right): uint8, shaped like the inputs. Without hints, equal copies.
    """
    if left.shape != right.shape or left.ndim not in (2, 3):
        raise GStereoError(f"VPP needs two equal (H, W[, C]) images, got {left.shape} and {right.shape}")
    if left.dtype != np.uint8 or right.dtype != np.uint8:
        raise GStereoError(f"VPP paints uint8 images, got {left.dtype} and {right.dtype}")
    if hints.shape != left.shape[:2] or mask.shape != left.shape[:2]:
        raise GStereoError(f"hints {hints.shape} / mask {mask.shape} must be (H, W) = {left.shape[:2]}")
    m = np.asarray(mask, bool) & (np.asarray(hints) > 0)
    if not m.any():
        return left.copy(), right.copy()
    L = (left[..., None] if left.ndim == 2 else left).astype(np.float64)
    R = (right[..., None] if right.ndim == 2 else right).astype(np.float64)
    ys, xs = np.nonzero(m)  # row-major: rows top to bottom, x increasing
    if not params.left_to_right:
        order = np.lexsort((-xs, ys))
        ys, xs = ys[order], xs[order]
    ds = np.asarray(hints, np.float64)[ys, xs]
    occ = occlusion_mask(hints, m, params)[ys, xs] if params.occlusion else np.zeros(len(ys), bool)
    n = (params.wsize - 1) // 2
    rng = np.random.default_rng(seed)
    C = L.shape[2]
    if params.pattern == "random":
        colours = rng.integers(0, 256, size=(len(ys), params.wsize, params.wsize, C)).astype(np.float64)
    elif params.pattern == "uniform":
        colours = rng.integers(0, 256, size=(len(ys), 1, 1, C)).astype(np.float64)
    else:
        colours = np.zeros((1, 1, 1, C))
    ax, ay = params.hist_window
    _paint(L, R, ys.astype(np.int64), xs.astype(np.int64), ds, occ.astype(np.bool_), colours,
           params.pattern == "uniform", params.pattern == "histogram", float(params.alpha),
           float(params.occluded_blending), bool(params.interpolate), bool(params.discard_occluded),
           int(ax), int(ay), int(n))
    out_l = np.clip(np.floor(L), 0, 255).astype(np.uint8).reshape(left.shape)
    out_r = np.clip(np.floor(R), 0, 255).astype(np.uint8).reshape(right.shape)
    return out_l, out_r
