"""Guided semi-global matching: census -> Hamming cost -> (guided modulation) -> 4/8-path
aggregation -> WTA + sub-pixel -> left-right check -> fill -> median. One file per stage:

- :mod:`.census` census transform, :mod:`.cost` Hamming cost volume (uint8 or uint16; guided, the
  hinted pixels of each image row are modulated right after the row is written, still in cache),
- :mod:`.modulate` the paper's dissimilarity modulation on hinted pixels (calls gstereo.guidance),
- :mod:`.aggregate` path aggregation (numba, with a numpy oracle),
- :mod:`.wta` winner-takes-all, sub-pixel parabola or equiangular fit, uniqueness test,
  right-view disparity from the same volume,
- :mod:`.refine` left-right check and background filling,
- :mod:`.workspace` the arrays each thread reuses from one call to the next.

Guidance survives the post-processing: by default the right-view map of the LR check comes from
its own SGM, guided by the hints moved to the right view (:func:`right_view_disparity`), and
pixels that agree with their nearest hint (up to 6 px away) pass the check
(``SGMParams.protect_hints``); both chosen leave-one-dataset-out
(``benchmarks/bench_sgm_guided.py``). ``PRESETS["rsgm"]`` is what rSGM executes in the VPP
reference (``benchmarks/bench_rsgm_reference.py``).

The hot loops are numba ``@njit(cache=True)`` (the first call compiles, then they are cached).
Each thread keeps the arrays of its last call (:mod:`.workspace`: the cost and forward sum
volumes, about 240 MB at 375x1242 with D=128, the P2 maps and the sweeps' scratch, 10 MB) for the
next call of the same size: fresh arrays of that size would cost page faults on every call
(``benchmarks/bench_sgm.py``). :func:`clear_workspace` frees them.
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass
from typing import Dict, Optional, Tuple

import cv2
import numpy as np

from ..errors import GStereoError
from ..hints import check_hints
from ..warp import hints_to_right
from .aggregate import (
    _fits_uint16, aggregate, aggregate_halves, aggregate_numpy, aggregate_wta, p2_maps, sum_dtype,
)
from .census import BORDERS, census_transform
from .cost import hamming_cost
from .modulate import ROUNDINGS, Modulation, modulate_cost, modulation_plan, right_view_plan
from .refine import agrees_with_hints, fill_invalid, lr_check
from .wta import FITS, winner_takes_all
from .workspace import buffer
from .workspace import clear as clear_workspace


RIGHT_VIEWS = ("own", "shared")
REFINE_ORDERS = ("check_first", "median_first")


@dataclass(frozen=True)
class SGMParams:
    """SGM settings. Penalties are in the cost's units (census: Hamming bits).

    census: (height, width) census window, odd x odd, <= 64 neighbours (rSGM: 5x5).
    census_border: ``replicate`` or ``wrap`` (rSGM's SSE census, see :func:`census_transform`;
    with invalid_cost, its top and bottom rows of half a window then cost invalid_cost).
    P1: penalty of a 1 px disparity step. P2: penalty of a larger jump.
    adaptive_p2: P2 -> max(p2_min, P2 - p2_gamma * |I(p) - I(p - r)|) (rSGM's form, where P2 is
    its gamma and p2_gamma its alpha), needs the gray image. p2_min: that floor (None = P1).
    p2_rounding: ``nearest`` or ``trunc`` (rSGM) to integer penalties. cost_rounding: the same
    for the guided (modulated) integer costs (the VPP reference's rSGM: ``trunc``).
    invalid_cost: the cost of candidates whose right pixel is outside the image (rSGM: 12);
    None repeats the largest visible disparity's cost.
    paths: 4 or 8 scanline directions. subpixel: sub-pixel refinement of the WTA minimum with
    subpixel_fit ``parabola`` or ``equiangular`` (rSGM). uniqueness: keep a winner only if its
    cost is <= uniqueness x the runner-up's, unless the runner-up is its neighbour (rSGM: 0.95;
    1 = off).
    wta_visible: the left WTA of pixel x chooses among d <= x only (rSGM). wta_drop_zero: a
    winner at d = 0 is invalid (rSGM's sub-pixel step marks it).
    lr_check / lr_tol: left-right consistency (px). right_view: the map it checks against:
    ``own`` = SGM run on the right image with the hints moved to the right view (guided as the
    left one is); ``shared`` = read from the left volume (``S_R(x, d) = S_L(x + d, d)``, rSGM's
    and OpenCV's way, half the work).
    protect_hints: pixels within lr_tol px of the nearest hint, when that hint is at most
    protect_radius px away (0: the hinted pixels only), pass the check.
    speckle_size / speckle_diff: connected regions (4-neighbours differing by <= speckle_diff px)
    of at most speckle_size valid pixels become invalid (``cv2.filterSpeckles``; 0 = off).
    fill: fill LR-invalid pixels along the row with the background (smaller) neighbour so every
    pixel has a value. median: median filter size (0 or 1 = off; 3 or 5), on the output
    (refine_order ``check_first``) or on both views' maps before the LR check (``median_first``, rSGM).
    """

    census: Tuple[int, int] = (5, 5)
    census_border: str = "replicate"
    P1: float = 7.0
    P2: float = 100.0
    adaptive_p2: bool = True
    p2_gamma: float = 1.0
    p2_min: Optional[float] = None
    p2_rounding: str = "nearest"
    cost_rounding: str = "nearest"
    invalid_cost: Optional[int] = None
    paths: int = 8
    subpixel: bool = True
    subpixel_fit: str = "parabola"
    uniqueness: float = 1.0
    wta_visible: bool = False
    wta_drop_zero: bool = False
    lr_check: bool = True
    lr_tol: float = 1.0
    right_view: str = "own"
    protect_hints: bool = True
    protect_radius: int = 6
    speckle_size: int = 0
    speckle_diff: float = 10.0
    fill: bool = True
    median: int = 3
    refine_order: str = "check_first"

    def __post_init__(self):
        if self.paths not in (4, 8):
            raise GStereoError(f"SGM paths must be 4 or 8, got {self.paths}")
        if not (self.P1 >= 0 and self.P2 >= self.P1):
            raise GStereoError(f"SGM penalties need 0 <= P1 <= P2, got P1={self.P1}, P2={self.P2}")
        if self.p2_min is not None and (not isinstance(self.p2_min, (int, float)) or not 0 <= self.p2_min <= self.P2):
            raise GStereoError(f"SGM p2_min must be in [0, P2={self.P2}], got {self.p2_min}")
        if self.median not in (0, 1, 3, 5):
            raise GStereoError(f"SGM median must be 0, 1, 3 or 5, got {self.median}")
        if self.protect_radius < 0:
            raise GStereoError(f"SGM protect_radius must be >= 0, got {self.protect_radius}")
        if self.lr_tol < 0 or self.p2_gamma < 0:
            raise GStereoError(f"SGM lr_tol and p2_gamma must be >= 0, got {self.lr_tol}, {self.p2_gamma}")
        if self.subpixel_fit not in FITS:
            raise GStereoError(f"SGM subpixel_fit must be one of {', '.join(FITS)}, got {self.subpixel_fit!r}")
        if not 0 < self.uniqueness <= 1:
            raise GStereoError(f"SGM uniqueness must be in (0, 1], got {self.uniqueness}")
        if self.census_border not in BORDERS:
            raise GStereoError(f"SGM census_border must be one of {', '.join(BORDERS)}, got {self.census_border!r}")
        for key in ("p2_rounding", "cost_rounding"):
            if getattr(self, key) not in ROUNDINGS:
                raise GStereoError(f"SGM {key} must be one of {', '.join(ROUNDINGS)}, got {getattr(self, key)!r}")
        if self.refine_order not in REFINE_ORDERS:
            raise GStereoError(f"SGM refine_order must be one of {', '.join(REFINE_ORDERS)}, got {self.refine_order!r}")
        if self.invalid_cost is not None and not (isinstance(self.invalid_cost, int) and 0 <= self.invalid_cost <= 65535):
            raise GStereoError(f"SGM invalid_cost must be an integer in [0, 65535] or null, got {self.invalid_cost!r}")
        if self.speckle_size < 0 or self.speckle_diff < 0:
            raise GStereoError(f"SGM speckle_size and speckle_diff must be >= 0, got {self.speckle_size}, {self.speckle_diff}")
        if self.right_view not in RIGHT_VIEWS:
            raise GStereoError(f"SGM right_view must be one of {', '.join(RIGHT_VIEWS)}, got {self.right_view!r}")

    def to_dict(self) -> Dict:
        d = dataclasses.asdict(self)
        d["census"] = list(self.census)
        return d


#: Named settings (``--model-opt preset=NAME``); explicit options override them.
#: ``rsgm``: what rSGM (Spangenberg et al. 2014, the code the paper ran) executes as the VPP
#: reference calls it (bartn8/stereo-vision's ``pyrSGM`` under bartn8/vppstereo's
#: ``compute_rsgm``): its wrapper builds the SGM object from ``StereoSGMParams_t``'s defaults and
#: never applies the penalties passed to it, so P1 = 7, P2 = max(17, trunc(50 - 0.25 |dI|)),
#: invalid disparities cost 12, the uniqueness result is overwritten (no effect), equiangular
#: sub-pixel, the right view from the same volume, the median on both maps before the LR check,
#: speckles (200 px, 10 px apart) removed. Aggregated costs equal the reference's on interior
#: cells (``benchmarks/bench_rsgm_reference.py``). ``banz-noiseless``: the same with the
#: penalties the callers pass (Banz et al.'s noiseless set: P1 = 11, P2 = max(17, 35 - 0.5 |dI|)).
#: gstereo's hint protection (not part of rSGM) stays on; ``protect_hints=false`` turns it off.
_RSGM = dict(census=(5, 5), census_border="wrap", invalid_cost=12, P1=7.0, P2=50.0, p2_gamma=0.25, p2_min=17.0,
             adaptive_p2=True, p2_rounding="trunc", cost_rounding="trunc", paths=8, uniqueness=1.0, wta_visible=True,
             wta_drop_zero=True, subpixel_fit="equiangular", right_view="shared", refine_order="median_first", median=3,
             speckle_size=200, speckle_diff=10.0)
PRESETS: Dict[str, Dict] = {
    "default": {},
    "rsgm": _RSGM,
    "banz-noiseless": {**_RSGM, "P1": 11.0, "P2": 35.0, "p2_gamma": 0.5},
}


def preset_params(name: Optional[str] = None, **overrides) -> SGMParams:
    """:class:`SGMParams` of preset ``name`` (None = the defaults) with ``overrides`` on top."""
    if name is not None and name not in PRESETS:
        raise GStereoError(f"unknown SGM preset {name!r}; known: {', '.join(PRESETS)}")
    return SGMParams(**{**PRESETS.get(name or "default", {}), **overrides})


def to_gray(img: np.ndarray) -> np.ndarray:
    """(H, W, 3) uint8 RGB or (H, W) gray -> (H, W) uint8 gray."""
    if img.ndim == 3 and img.shape[2] == 3:
        return cv2.cvtColor(np.ascontiguousarray(img, dtype=np.uint8), cv2.COLOR_RGB2GRAY)
    if img.ndim == 2:
        return np.ascontiguousarray(img, dtype=np.uint8) if img.dtype != np.uint8 else np.ascontiguousarray(img)
    raise GStereoError(f"SGM needs (H, W, 3) RGB or (H, W) gray images, got shape {img.shape}")


def _volume(cost: np.ndarray, params: SGMParams, cost_max: Optional[float]) -> Tuple[np.ndarray, Optional[float]]:
    """(volume, its max): uint8 or uint16 (uint8 kept as it is, other integers as uint16) when
    integer costs and penalties cannot overflow a uint16 sum of paths (integer penalties), else
    float32 (max None)."""
    if np.issubdtype(cost.dtype, np.integer):
        if np.issubdtype(cost.dtype, np.signedinteger) and int(cost.min()) < 0:
            raise GStereoError(f"integer costs must be >= 0, got min {int(cost.min())}")
        hi = float(cost.max()) if cost_max is None else float(cost_max)
        ints = float(params.P1).is_integer() and float(params.P2).is_integer()
        if ints and _fits_uint16(hi, params.P1, params.P2, params.paths):
            return cost.astype(np.uint8 if cost.dtype == np.uint8 else np.uint16, copy=False), hi
    return cost.astype(np.float32, copy=False), None


def _disparities(
    cost: np.ndarray, params: SGMParams, gray: Optional[np.ndarray], cost_max: Optional[float], right: bool = True,
) -> Tuple[np.ndarray, Optional[np.ndarray]]:
    """Aggregation + WTA of one volume: (left, right) (H, W) float32 px (see :func:`winner_takes_all`);
    ``right=False``: the caller needs no right-view map from this volume (the fused WTA skips it)."""
    vol, vmax = _volume(cost, params, cost_max)
    vol = np.ascontiguousarray(vol)
    floor = params.P1 if params.p2_min is None else params.p2_min
    sums = sum_dtype(vol.dtype)
    p2 = p2_maps(gray if params.adaptive_p2 else None, vol.shape[:2], floor, params.P2, params.p2_gamma, sums,
                 params.p2_rounding, buffer("p2", (8,) + vol.shape[:2], sums))
    A = buffer("sum_a", vol.shape, sums)
    if params.subpixel_fit == "parabola" and params.uniqueness >= 1 and not (params.wta_visible or params.wta_drop_zero):
        # The WTA fused into the path sweeps (the two path chains run on two threads; one volume
        # less to write and read back); the general WTA below serves the other sub-pixel fits.
        return aggregate_wta(vol, params.P1, p2, params.paths, params.subpixel, vmax, A, right)
    A, B = aggregate_halves(vol, params.P1, p2, params.paths, vmax, (A, buffer("sum_b", vol.shape, sums)))
    return winner_takes_all(A, params.subpixel, B, params.subpixel_fit, params.uniqueness, params.wta_visible,
                            params.wta_drop_zero)


def sgm_from_cost(
    cost: np.ndarray, params: Optional[SGMParams] = None, gray: Optional[np.ndarray] = None,
    timings: Optional[Dict[str, float]] = None, cost_max: Optional[float] = None,
    right: Optional[np.ndarray] = None, hints: Optional[np.ndarray] = None, hint_mask: Optional[np.ndarray] = None,
) -> np.ndarray:
    """Aggregation + WTA + sub-pixel + LR check + fill + median on any dissimilarity volume.

    Args:
        cost: (H, W, D) float32 or non-negative integer cost; bin d = disparity d px.
        params: P1/P2 in this cost's units. gray: (H, W) image for the adaptive P2 (required
            when ``params.adaptive_p2``).
        timings: optional dict that receives seconds per stage.
        cost_max: an upper bound of ``cost`` when the caller knows one (saves a pass).
        right: (H, W) right-view disparity (px) to check against; None reads it from this
            volume (``params.right_view`` is applied by :func:`sgm`, which has the images).
        hints, hint_mask: (H, W) px and bool, the hints already applied to ``cost``; with
            ``params.protect_hints`` those the result agrees with pass the LR check.

    Returns:
        (H, W) float32 disparity in px, dense when ``params.fill`` (0 in a row with no valid
        pixel); pixels failing the LR or uniqueness test are NaN when not ``fill``.
    """
    params = params or SGMParams()
    if cost.ndim != 3 or cost.shape[2] < 2:
        raise GStereoError(f"cost must be (H, W, D) with D >= 2, got {cost.shape}")
    if params.adaptive_p2 and gray is None:
        raise GStereoError("adaptive_p2 needs the gray image: pass gray= or set adaptive_p2=False")
    if gray is not None and gray.shape != cost.shape[:2]:
        raise GStereoError(f"gray {gray.shape} does not match the cost {cost.shape}")
    if right is not None and right.shape != cost.shape[:2]:
        raise GStereoError(f"right-view disparity {right.shape} does not match the cost {cost.shape}")
    t = time.perf_counter()
    left, shared = _disparities(cost, params, gray, cost_max, right=right is None)
    t2 = time.perf_counter()
    check = shared if right is None else right
    first = params.refine_order == "median_first" and params.median > 1
    if first:  # rSGM: both views' maps filtered, then checked
        left, check = _median(left, params.median), _median(check, params.median)
    ok = np.isfinite(left)
    if params.lr_check:
        ok = lr_check(left, check, params.lr_tol)
        if params.protect_hints and hint_mask is not None:
            ok |= agrees_with_hints(left, hints, hint_mask, params.protect_radius, params.lr_tol, where=~ok)
    if params.speckle_size > 0:
        ok &= ~speckles(left, ok, params.speckle_size, params.speckle_diff)
    if not ok.all():
        left = fill_invalid(left, ok) if params.fill else np.where(ok, left, np.float32(np.nan))
        if params.fill:
            left = np.nan_to_num(left, nan=0.0)
    if params.median > 1 and not first:
        left = cv2.medianBlur(left, params.median)
    t3 = time.perf_counter()
    if timings is not None:
        timings.update(aggregate_wta=t2 - t, refine=t3 - t2)
    return left.astype(np.float32, copy=False)


def _median(disp: np.ndarray, size: int) -> np.ndarray:
    """(H, W) float32 px median-filtered; NaN (invalid) pixels take part as -1 and stay NaN."""
    bad = ~np.isfinite(disp)
    out = cv2.medianBlur(np.where(bad, np.float32(-1), disp).astype(np.float32), size)
    return np.where(out < 0, np.float32(np.nan), out)


def speckles(disp: np.ndarray, valid: np.ndarray, max_size: int, max_diff: float) -> np.ndarray:
    """(H, W) bool: valid pixels in 4-connected regions (neighbours <= ``max_diff`` px apart, on
    the integer part of the disparity) of at most ``max_size`` pixels (``cv2.filterSpeckles``)."""
    d = np.where(valid & np.isfinite(disp), np.floor(np.nan_to_num(disp, nan=-1.0)), -1).astype(np.int16)
    kept = d.copy()
    cv2.filterSpeckles(kept, -1, int(max_size), int(max_diff))
    return (kept == -1) & (d != -1)


def census_cost(
    left: np.ndarray, right: np.ndarray, max_disp: int, window: Tuple[int, int] = (5, 5),
    out: Optional[np.ndarray] = None, modulation: Optional[Modulation] = None, invalid_cost: Optional[int] = None,
    border: str = "replicate",
) -> Tuple[np.ndarray, np.ndarray]:
    """Gray left image and (H, W, max_disp) uint16 census Hamming cost of a stereo pair
    (written into ``out`` when given, uint16 or uint8; guided by ``modulation`` when given, as it
    is written; ``invalid_cost`` as :func:`hamming_cost`, ``border`` as :func:`census_transform`)."""
    gl, _, cl, cr = _census(left, right, max_disp, window, border)
    return gl, _hamming(cl, cr, max_disp, out, modulation, invalid_cost, window, border)


def _census(left, right, max_disp: int, window: Tuple[int, int], border: str):
    """(gray left, gray right, census left, census right) of a checked pair."""
    gl, gr = to_gray(left), to_gray(right)
    if gl.shape != gr.shape:
        raise GStereoError(f"left {left.shape} and right {right.shape} images differ in size")
    if not 2 <= int(max_disp) <= gl.shape[1]:
        raise GStereoError(f"max_disp must be in [2, image width {gl.shape[1]}], got {max_disp}")
    return gl, gr, census_transform(gl, window, border), census_transform(gr, window, border)


def _hamming(cl, cr, max_disp: int, out, modulation, invalid_cost, window: Tuple[int, int], border: str,
             mirror: bool = False) -> np.ndarray:
    edge_rows = window[0] // 2 if border == "wrap" else 0  # rSGM computes no census there
    return hamming_cost(cl, cr, int(max_disp), out, modulation, invalid_cost, edge_rows, mirror)


def _cost_bound(params: SGMParams) -> float:
    """The largest unguided census cost: the window's bits, or the invalid candidates' cost."""
    return float(max(params.census[0] * params.census[1] - 1, params.invalid_cost or 0))


def _guided_bound(params: SGMParams, k: Optional[float]) -> float:
    """The largest census cost guided with gain ``k`` (None: unguided): times at most k."""
    return float(np.ceil(_cost_bound(params) * (max(1.0, float(k)) if k is not None else 1.0)))


def cost_volume_dtype(params: SGMParams, k: Optional[float] = None) -> np.dtype:
    """The dtype of the census cost volume :func:`sgm` builds for both views: uint8 where every
    cost fits, guided with gain ``k`` included (None: unguided; the default 5x5 census and k = 10:
    24 x 10 = 240), else uint16. One byte a cost halves the volume the sweeps stream."""
    return np.dtype(np.uint8 if _guided_bound(params, k) <= 255 else np.uint16)


def _flip(a: np.ndarray) -> np.ndarray:
    """(H, W[, C]) mirrored left-right, C-contiguous: ``cv2.flip`` for images and maps (vectorised, unlike
    numpy's copy of a reversed view of a colour image), numpy for what OpenCV does not take."""
    if a.dtype in (np.uint8, np.uint16, np.float32) and (a.ndim == 2 or (a.ndim == 3 and a.shape[2] in (3, 4))):
        return cv2.flip(np.ascontiguousarray(a), 1)
    return np.ascontiguousarray(a[:, ::-1])


def right_view_disparity(
    left: np.ndarray, right: np.ndarray, max_disp: int, hints: Optional[np.ndarray] = None,
    hint_mask: Optional[np.ndarray] = None, k: float = 10.0, c: float = 1.0, params: Optional[SGMParams] = None,
    out: Optional[np.ndarray] = None, penalty_image: Optional[np.ndarray] = None,
) -> np.ndarray:
    """Right-view disparity from SGM with the right image as reference, guided by the hints
    moved to the right view (:func:`hints_to_right`): the map the left one is checked against
    sees the hints as the left one does. Runs as left SGM on the mirrored, swapped pair.

    Args as :func:`sgm` (hints on the left grid); ``out``: an (H, W, D) uint16 cost buffer;
    ``penalty_image``: the right image the adaptive P2 reads (default ``right``).
    Returns: (H, W) float32 px on the right image's grid (before any median), NaN where not unique.
    """
    params = params or SGMParams()
    guided = hints is not None and hint_mask is not None and bool(hint_mask.any())
    plan = (modulation_plan(hints, hint_mask, k, c)._replace(rounding=params.cost_rounding)
            if guided else None)
    return _right_view(left, right, max_disp, plan, params, out, penalty_image)


def _right_view(left, right, max_disp: int, plan: Optional[Modulation], params: SGMParams,
                out: Optional[np.ndarray], penalty_image: Optional[np.ndarray], census=None) -> np.ndarray:
    """:func:`right_view_disparity` from the left view's :class:`Modulation` plan (or None).
    ``census``: the pair's :func:`_census`, whose mirrored codes are the mirrored pair's with the
    bits of each window row reversed (replicated borders), which no Hamming distance sees."""
    plan = right_view_plan(plan) if plan is not None else None
    bound = _guided_bound(params, plan.k if plan is not None else None)
    mirror = census is not None and params.census_border == "replicate"
    if mirror:  # the Hamming kernel reads the codes mirrored
        gray, cl, cr = _flip(census[1]), census[2], census[3]
    else:
        gray, _, cl, cr = _census(_flip(right), _flip(left), max_disp, params.census, params.census_border)
    cost = _hamming(cl, cr, max_disp, out, plan, params.invalid_cost, params.census, params.census_border, mirror)
    if penalty_image is not None:
        gray = _flip(to_gray(penalty_image))
    return _flip(_disparities(cost, params, gray, bound, right=False)[0])


def sgm(
    left: np.ndarray,
    right: np.ndarray,
    max_disp: int,
    hints: Optional[np.ndarray] = None,
    hint_mask: Optional[np.ndarray] = None,
    k: float = 10.0,
    c: float = 1.0,
    params: Optional[SGMParams] = None,
    timings: Optional[Dict[str, float]] = None,
    penalty_images: Optional[Tuple[np.ndarray, np.ndarray]] = None,
) -> np.ndarray:
    """(Guided) census SGM, the paper's SGM-gd when hints are given.

    Args:
        left, right: (H, W, 3) uint8 RGB or (H, W) gray, rectified.
        max_disp: number of disparities D (candidates 0..D-1 px).
        hints: (H, W) hint disparities (px) and hint_mask (H, W) bool; None or an empty mask
            gives plain SGM (bit for bit).
        k, c: modulation gain and width (px), paper: k=10, c=1.
        params: :class:`SGMParams`. timings: optional dict receiving seconds per stage.
        penalty_images: (left, right) images the adaptive P2 reads instead of the matched pair
            (VPP: census on the painted pair, penalties on the original one, as rSGM in VPP).

    Returns:
        (H, W) float32 dense disparity in px.
    """
    params = params or SGMParams()
    t0 = time.perf_counter()
    H, W = left.shape[:2]
    guided = hints is not None and hint_mask is not None and bool(hint_mask.any())
    bound = _guided_bound(params, k if guided else None)
    dtype = cost_volume_dtype(params, k if guided else None)  # both views' volume
    buf = buffer("cost", (H, W, int(max_disp)), dtype) if 2 <= int(max_disp) <= W else None
    if guided:
        check_hints(hints, hint_mask, (H, W))
        hint_mask = hint_mask.astype(bool, copy=False)
    g, m = (hints, hint_mask) if guided else (None, None)
    plan = (modulation_plan(hints, hint_mask, k, c)._replace(rounding=params.cost_rounding)
            if guided else None)  # the weights of both views
    tp = time.perf_counter()
    disp_r = None
    census = _census(left, right, max_disp, params.census, params.census_border)  # both views' (replicated borders)
    tc = time.perf_counter()
    if params.lr_check and params.right_view == "own":  # first: it reuses the cost buffer
        disp_r = _right_view(left, right, max_disp, plan, params, buf,
                             penalty_images[1] if penalty_images is not None else None, census)
    t1 = time.perf_counter()
    gray = census[0]
    cost = _hamming(census[2], census[3], max_disp, buf, plan, params.invalid_cost, params.census,  # modulated as written
                    params.census_border)
    if penalty_images is not None:
        gray = to_gray(penalty_images[0])
    t2 = time.perf_counter()
    out = sgm_from_cost(cost, params, gray, timings, bound, disp_r, g, m)
    if timings is not None:
        timings.update(modulate=tp - t0, right_view=t1 - tc, census_cost=(tc - tp) + (t2 - t1))
    return out


__all__ = [
    "SGMParams", "PRESETS", "cost_volume_dtype", "RIGHT_VIEWS", "preset_params", "sgm", "right_view_disparity", "hints_to_right",
    "sgm_from_cost", "modulate_cost", "modulation_plan", "Modulation", "census_transform", "hamming_cost", "census_cost", "aggregate", "aggregate_halves", "aggregate_numpy", "aggregate_wta", "p2_maps", "winner_takes_all", "lr_check",
    "fill_invalid", "agrees_with_hints", "speckles", "to_gray", "clear_workspace",
]
