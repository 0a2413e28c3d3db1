"""``synthetic``: seeded procedural stereo pairs with exact disparity and occlusion (no data root).

A scene is a list of layers. Each layer is a plane in disparity, ``d(x, y) = a*x + b*y + c``
(pixels, left-image coordinates; an affine disparity is exactly a 3D plane seen by a rectified
pinhole pair), a shape (signed distance in px, negative inside) and a texture, both attached to the
surface and parameterised by the surface point's left-image position. The background layer is an
unbounded slanted plane; the others are rectangles, ellipses, polygons, blobs, thin bars, poles and
gratings, fronto-parallel or slanted.

Rendering is exact in both views, by inverse mapping: a right pixel ``(xr, y)`` sees layer ``L`` at
the left position ``xl = (xr + b*y + c) / (1 - a)`` (the solution of ``xr = xl - d(xl, y)``), where
the layer's shape and texture are evaluated. Per pixel, the layers are z-sorted by disparity
(larger = nearer) and composited front to back with anti-aliased coverage. GT disparity is the
nearest covering layer's ``d`` at the left pixel centre (dense); a left pixel is occluded when its
surface point falls outside the right frame or a nearer layer covers its right position.

Two domains share the geometry sampler: ``source`` (clean, saturated palettes, a SceneFlow
stand-in) and ``target`` (muted palettes, other texture statistics, shading, vignetting, left/right
gain/gamma differences, blur and sensor noise) for domain-shift experiments.
"""

from __future__ import annotations

import colorsys
import copy
from collections import OrderedDict
from dataclasses import dataclass
from typing import Callable, Dict, List, Optional, Tuple

import cv2
import numpy as np

from ..errors import GStereoError
from . import DATASETS
from .base import StereoDataset, StereoSample

DOMAINS = ("source", "target")
SPLITS = {"train": 0, "test": 1}
_SPLIT_ALIASES = {"training": "train", "testing": "test"}
FOCAL_PER_WIDTH = 0.8  # invented camera: focal = 0.8 * width px
BASELINE_M = 0.2  # invented baseline, metres: depth = focal * baseline / disparity
CACHE_BYTES = 512 << 20  # rendered pairs kept per process: a reproduction's runs and trainings re-read the same pairs

Field = Callable[[np.ndarray, np.ndarray], np.ndarray]  # (X, Y) float32 HxW -> HxW (or HxWx3)


@dataclass
class Layer:
    """One surface: ``plane`` (a, b, c) with d = a*x + b*y + c px; ``sdf`` signed distance (px,
    negative inside); ``albedo`` colour in [0, 1], (H, W) coordinates -> (H, W, 3); ``bbox``
    (x0, y0, x1, y1) in left px bounding the shape, None for the unbounded background."""

    plane: Tuple[float, float, float]
    sdf: Field
    albedo: Field
    kind: str  # "shape:texture", e.g. "pole:noise"
    bbox: Optional[Tuple[float, float, float, float]] = None

    def disparity(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        a, b, c = self.plane
        return (a * x + b * y + c).astype(np.float32)

    def left_x(self, xr: np.ndarray, y: np.ndarray) -> np.ndarray:
        """Left x of the surface point seen at right position ``xr`` (exact for a plane)."""
        a, b, c = self.plane
        return ((xr + b * y + c) / (1.0 - a)).astype(np.float32)

    def footprint(self, view: str, height: int, width: int) -> Optional[Tuple[slice, slice]]:
        """Pixel window of ``view`` (``left``/``right``) that can see the shape; None if empty."""
        if self.bbox is None:
            return np.s_[0:height, 0:width]
        x0, y0, x1, y1 = self.bbox
        if view == "right":  # xr = (1 - a) * xl - b * y - c is affine: extremes at the corners
            a, b, c = self.plane
            xs = [(1 - a) * x - b * y - c for x in (x0, x1) for y in (y0, y1)]
            x0, x1 = min(xs), max(xs)
        r0, r1 = max(int(np.floor(y0)), 0), min(int(np.ceil(y1)) + 1, height)
        c0, c1 = max(int(np.floor(x0)), 0), min(int(np.ceil(x1)) + 1, width)
        return np.s_[r0:r1, c0:c1] if r0 < r1 and c0 < c1 else None


# ----------------------------------------------------------------------------- shapes (sdf)


def _rotate(x: np.ndarray, y: np.ndarray, cx: float, cy: float, th: float):
    ct, st = np.cos(th), np.sin(th)
    dx, dy = x - cx, y - cy
    return ct * dx + st * dy, -st * dx + ct * dy


def _box_sdf(cx: float, cy: float, hw: float, hh: float, th: float) -> Field:
    def f(x, y):
        u, v = _rotate(x, y, cx, cy, th)
        qx, qy = np.abs(u) - hw, np.abs(v) - hh
        outside = np.hypot(np.maximum(qx, 0), np.maximum(qy, 0))
        return outside + np.minimum(np.maximum(qx, qy), 0)

    return f


def _ellipse_sdf(cx: float, cy: float, rx: float, ry: float, th: float) -> Field:
    def f(x, y):
        u, v = _rotate(x, y, cx, cy, th)
        return (np.sqrt((u / rx) ** 2 + (v / ry) ** 2) - 1.0) * min(rx, ry)

    return f


def _polygon_sdf(cx: float, cy: float, r: float, n: int, th: float) -> Field:
    """Regular convex n-gon of circumradius r (max of half-plane distances)."""
    angles = th + 2 * np.pi * (np.arange(n) + 0.5) / n
    apothem = r * np.cos(np.pi / n)

    def f(x, y):
        dx, dy = x - cx, y - cy
        out = np.full(x.shape, -np.inf, np.float32)
        for t in angles:
            np.maximum(out, np.cos(t) * dx + np.sin(t) * dy - apothem, out=out)
        return out

    return f


def _blob_sdf(cx: float, cy: float, r: float, amps: np.ndarray, phases: np.ndarray) -> Field:
    """Star-shaped blob: radius r * (1 + sum_k amps[k] cos((k+2) phi + phases[k]))."""

    def f(x, y):
        dx, dy = x - cx, y - cy
        phi = np.arctan2(dy, dx)
        rad = np.full(x.shape, r, np.float32)
        for k, (a, p) in enumerate(zip(amps, phases)):
            rad += r * a * np.cos((k + 2) * phi + p)
        return np.hypot(dx, dy) - rad

    return f


def _grating_sdf(box: Field, cx: float, cy: float, th: float, period: float, half: float) -> Field:
    """Parallel thin bars (a fence) inside a box: bars of half-width ``half`` every ``period`` px."""

    def f(x, y):
        u, _ = _rotate(x, y, cx, cy, th)
        bars = np.abs(np.mod(u, period) - period / 2) - half
        return np.maximum(box(x, y), bars)

    return f


# ----------------------------------------------------------------------------- textures


def _noise_raster(rng: np.random.Generator, shape: Tuple[int, int], scales: List[float]) -> np.ndarray:
    """Band-limited noise in about [0, 1]: octaves of bicubically upsampled white noise."""
    h, w = shape
    out = np.zeros(shape, np.float32)
    total = 0.0
    for s in scales:
        gh, gw = max(2, int(np.ceil(h / s)) + 3), max(2, int(np.ceil(w / s)) + 3)
        g = rng.standard_normal((gh, gw)).astype(np.float32)
        up = cv2.resize(g, (int(gw * s), int(gh * s)), interpolation=cv2.INTER_CUBIC)
        out += up[:h, :w] * s**0.5
        total += s**0.5
    out /= total * 1.2
    return np.clip(0.5 + 0.5 * out, 0.0, 1.0)


def _sampler(raster: np.ndarray, x0: float, y0: float) -> Field:
    """Continuous field from a raster whose pixel (0, 0) sits at (x0, y0); bicubic."""

    def f(x, y):
        mx = (x - x0).astype(np.float32)
        my = (y - y0).astype(np.float32)
        return cv2.remap(raster, mx, my, cv2.INTER_CUBIC, borderMode=cv2.BORDER_REFLECT101)

    return f


def _periodic(rng: np.random.Generator, period: float, sharp: float, checker: bool) -> Field:
    th = rng.uniform(0, np.pi)
    ph = rng.uniform(0, 2 * np.pi, 2)
    k = 2 * np.pi / period
    ct, st = np.cos(th), np.sin(th)

    def f(x, y):
        s = np.sin(k * (ct * x + st * y) + ph[0])
        if checker:
            s = s * np.sin(k * (-st * x + ct * y) + ph[1])
        return 0.5 + 0.5 * np.tanh(sharp * s) / np.tanh(sharp)

    return f


def _palette(rng: np.random.Generator, domain: str) -> Tuple[np.ndarray, np.ndarray]:
    """Two RGB colours in [0, 1] of one layer."""
    if domain == "source":
        h = rng.uniform(0, 1)
        c0 = colorsys.hsv_to_rgb(h, rng.uniform(0.3, 1.0), rng.uniform(0.15, 0.6))
        c1 = colorsys.hsv_to_rgb((h + rng.uniform(-0.3, 0.3)) % 1, rng.uniform(0.2, 1.0), rng.uniform(0.6, 1.0))
    else:  # muted earth/foliage/concrete tones
        h = rng.uniform(0.02, 0.4)
        c0 = colorsys.hsv_to_rgb(h, rng.uniform(0.0, 0.35), rng.uniform(0.25, 0.5))
        c1 = colorsys.hsv_to_rgb((h + rng.uniform(-0.05, 0.05)) % 1, rng.uniform(0.0, 0.3), rng.uniform(0.45, 0.8))
    return np.asarray(c0, np.float32), np.asarray(c1, np.float32)


# texture kind -> probability, per domain
_TEXTURES = {
    "source": {"noise": 0.3, "stripes": 0.15, "checker": 0.15, "weak": 0.15, "mixed": 0.25},
    "target": {"noise": 0.25, "grain": 0.2, "blotch": 0.2, "weak": 0.25, "stripes": 0.1},
}


def _texture(rng: np.random.Generator, domain: str, bbox: Tuple[float, float, float, float]) -> Tuple[Field, str]:
    """A surface albedo over ``bbox`` (x0, y0, x1, y1) in left px: (X, Y) -> (H, W, 3) in [0, 1]."""
    kinds = _TEXTURES[domain]
    kind = str(rng.choice(list(kinds), p=list(kinds.values())))
    x0, y0, x1, y1 = bbox
    shape = (int(np.ceil(y1 - y0)) + 1, int(np.ceil(x1 - x0)) + 1)
    c0, c1 = _palette(rng, domain)
    contrast = 1.0
    if kind == "noise":
        t = _sampler(_noise_raster(rng, shape, list(rng.uniform(3, 40, 3))), x0, y0)
    elif kind == "grain":  # fine, high-frequency grain on a smooth base
        base = _sampler(_noise_raster(rng, shape, [rng.uniform(20, 60)]), x0, y0)
        fine = _sampler(_noise_raster(rng, shape, [rng.uniform(2.0, 3.0)]), x0, y0)
        t = lambda x, y: 0.6 * base(x, y) + 0.4 * fine(x, y)  # noqa: E731
    elif kind == "blotch":  # patches: thresholded smooth noise
        raw = _noise_raster(rng, shape, [rng.uniform(8, 25), rng.uniform(25, 60)])
        soft = rng.uniform(0.02, 0.08)
        t = _sampler(0.5 + 0.5 * np.tanh((raw - 0.5) / soft), x0, y0)
    elif kind in ("stripes", "checker"):
        t = _periodic(rng, rng.uniform(5, 30), rng.uniform(0.5, 4), kind == "checker")
    elif kind == "mixed":
        per = _periodic(rng, rng.uniform(6, 24), rng.uniform(0.5, 3), bool(rng.random() < 0.5))
        noi = _sampler(_noise_raster(rng, shape, list(rng.uniform(2, 16, 2))), x0, y0)
        t = lambda x, y: 0.5 * per(x, y) + 0.5 * noi(x, y)  # noqa: E731
    else:  # weak: smooth gradient plus faint noise, where matching is ambiguous and hints matter
        g = rng.normal(size=2) / max(x1 - x0, y1 - y0)
        noi = _sampler(_noise_raster(rng, shape, [rng.uniform(10, 40)]), x0, y0)
        contrast = rng.uniform(0.03, 0.12)
        t = lambda x, y: 0.5 + 0.5 * np.tanh(g[0] * (x - x0) + g[1] * (y - y0)) + (noi(x, y) - 0.5)  # noqa: E731
    # Lambertian-like shading attached to the surface (same in both views)
    shade_amp = 0.1 if domain == "source" else 0.35
    sg = rng.uniform(-shade_amp, shade_amp, 2) / max(x1 - x0, y1 - y0, 1.0)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    mid = 0.5 * (c0 + c1)

    def albedo(x, y):
        tt = (np.clip(t(x, y), 0, 1) - 0.5) * contrast + 0.5
        shade = 1.0 + sg[0] * (x - cx) + sg[1] * (y - cy)
        col = mid + (tt[..., None] - 0.5) * (c1 - c0)
        return col * shade[..., None]

    return albedo, kind


# ----------------------------------------------------------------------------- scene sampling


def _plane_in_range(
    rng: np.random.Generator, bbox: Tuple[float, float, float, float], lo: float, hi: float, slope: float
) -> Tuple[float, float, float]:
    """A plane (a, b, c) whose disparity over ``bbox`` stays inside [lo, hi]."""
    x0, y0, x1, y1 = bbox
    a, b = rng.uniform(-slope, slope, 2)
    span = abs(a) * (x1 - x0) + abs(b) * (y1 - y0)
    if span > 0.8 * (hi - lo):
        f = 0.8 * (hi - lo) / span
        a, b, span = a * f, b * f, span * f
    dmin = rng.uniform(lo, hi - span)
    # the minimum of an affine function over a box is at the corner picked by the slope signs
    xm = x0 if a >= 0 else x1
    ym = y0 if b >= 0 else y1
    return float(a), float(b), float(dmin - a * xm - b * ym)


def _plane_max(plane: Tuple[float, float, float], bbox: Tuple[float, float, float, float]) -> float:
    a, b, c = plane
    x0, y0, x1, y1 = bbox
    return max(a * x + b * y + c for x in (x0, x1) for y in (y0, y1))


# shape kind -> probability
_SHAPES = {"box": 0.2, "ellipse": 0.17, "polygon": 0.15, "blob": 0.15, "bar": 0.15, "pole": 0.08, "grating": 0.1}


def sample_scene(
    rng: np.random.Generator, height: int, width: int, max_disp: int, domain: str = "source"
) -> List[Layer]:
    """Random layers (background first) whose left-view disparities lie in [1, 0.95*max_disp - 1].

    Surfaces are parameterised over the extended domain ``x in [-2, width + max_disp]`` so the
    right view, which sees up to ``max_disp`` px beyond the left frame, is textured too.
    """
    H, W = height, width
    lo, hi = 1.0, 0.95 * max_disp - 1.0
    ext = (-2.0, -2.0, W + max_disp + 2.0, H + 2.0)
    bg_plane = _plane_in_range(rng, ext, lo, lo + 0.45 * (hi - lo), slope=0.08)
    albedo, tex = _texture(rng, domain, ext)
    layers = [Layer(bg_plane, lambda x, y: np.full(x.shape, -1e3, np.float32), albedo, f"background:{tex}")]
    n = int(rng.integers(6, 14) * np.clip(H * W / (192 * 384), 0.5, 3.0))
    size = min(H, W)
    for _ in range(n):
        kind = str(rng.choice(list(_SHAPES), p=list(_SHAPES.values())))
        cx, cy = rng.uniform(-0.05 * W, 1.05 * W), rng.uniform(-0.05 * H, 1.05 * H)
        th = rng.uniform(0, np.pi)
        r = size * np.exp(rng.uniform(np.log(0.05), np.log(0.35)))
        if kind == "box":
            rx, ry = r * rng.uniform(0.4, 1.3, 2)
            sdf = _box_sdf(cx, cy, rx, ry, th)
        elif kind == "ellipse":
            rx, ry = r * rng.uniform(0.4, 1.2, 2)
            sdf = _ellipse_sdf(cx, cy, rx, ry, th)
        elif kind == "polygon":
            rx = ry = r
            sdf = _polygon_sdf(cx, cy, r, int(rng.integers(3, 8)), th)
        elif kind == "blob":
            amps = rng.uniform(0, 0.18, 4) / np.arange(1, 5)
            rx = ry = r * (1 + amps.sum())
            sdf = _blob_sdf(cx, cy, r, amps, rng.uniform(0, 2 * np.pi, 4))
        elif kind == "bar":  # thin structure at any angle
            rx, ry = rng.uniform(0.3, 1.0) * size, rng.uniform(0.7, 3.0)
            sdf = _box_sdf(cx, cy, rx, ry, th)
        elif kind == "pole":  # near-vertical thin pole spanning the frame
            rx, ry = rng.uniform(0.8, 4.0), H
            th = rng.normal(0, 0.05)
            sdf = _box_sdf(cx, cy, rx, ry, th)
        else:  # grating / fence
            rx, ry = r * rng.uniform(0.6, 1.4, 2)
            box = _box_sdf(cx, cy, rx, ry, th)
            period = rng.uniform(5, 16)
            sdf = _grating_sdf(box, cx, cy, th, period, rng.uniform(0.8, 0.35 * period))
        ext_r = float(np.hypot(rx, ry)) + 2
        bbox = (cx - ext_r, cy - ext_r, cx + ext_r, cy + ext_r)
        floor = _plane_max(bg_plane, bbox) + 1.0  # in front of the background over the whole shape
        if floor > hi - 2.0:
            continue
        slanted = rng.random() < 0.5
        plane = _plane_in_range(rng, bbox, floor, hi, slope=0.2 if slanted else 0.0)
        albedo, tex = _texture(rng, domain, bbox)
        layers.append(Layer(plane, sdf, albedo, f"{kind}:{tex}", bbox))
    return layers


# ----------------------------------------------------------------------------- rendering


def _render_view(layers: List[Layer], view: str, height: int, width: int) -> Tuple[np.ndarray, np.ndarray]:
    """One view, exactly: returns (H, W, 3) float32 colour and the (H, W) disparity of the nearest
    layer covering each pixel centre (sdf < 0, i.e. coverage > 0.5).

    Layers are evaluated only inside their footprint windows. Per pixel, the nearest layer with
    any coverage gives the colour where it is opaque (most pixels); the remaining (edge) pixels
    are z-sorted by disparity and composited front to back (over operator).
    """
    H, W = height, width
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float32)
    patches = []  # (layer index, window, disparity, coverage, colour) per visible layer
    zfront = np.full((H, W), -np.inf, np.float32)  # nearest layer with coverage > 0
    front = np.zeros((H, W), np.int32)
    zcover = np.full((H, W), -np.inf, np.float32)  # nearest layer covering the pixel centre
    for i, lay in enumerate(layers):
        win = lay.footprint(view, H, W)
        if win is None:
            continue
        y, x = ys[win], xs[win]
        xl = x if view == "left" else lay.left_x(x, y)
        d, a = lay.disparity(xl, y), np.clip(0.5 - lay.sdf(xl, y), 0.0, 1.0)
        col = np.zeros(d.shape + (3,), np.float32)
        rows, cols = np.flatnonzero(a.any(1)), np.flatnonzero(a.any(0))
        if not rows.size:
            continue
        box = np.s_[rows[0] : rows[-1] + 1, cols[0] : cols[-1] + 1]  # texture only where covered
        col[box] = lay.albedo(xl[box], y[box])
        nearer = (a > 0) & (d > zfront[win])
        zfront[win] = np.where(nearer, d, zfront[win])
        front[win] = np.where(nearer, i, front[win])
        zcover[win] = np.where((a > 0.5) & (d > zcover[win]), d, zcover[win])
        patches.append((i, win, d, a, col))
    out = np.zeros((H, W, 3), np.float32)
    a_front = np.zeros((H, W), np.float32)
    for i, win, d, a, col in patches:
        sel = front[win] == i
        out[win][sel], a_front[win][sel] = col[sel], a[sel]
    mixed = a_front < 1.0
    n = int(mixed.sum())
    if n:
        slot = np.full((H, W), -1, np.int64)
        slot[mixed] = np.arange(n)
        dm = np.full((len(layers), n), -np.inf, np.float32)
        am = np.zeros((len(layers), n), np.float32)
        cm = np.zeros((len(layers), n, 3), np.float32)
        for i, win, d, a, col in patches:
            k = slot[win]
            sel = k >= 0
            dm[i, k[sel]], am[i, k[sel]], cm[i, k[sel]] = d[sel], a[sel], col[sel]
        order = np.argsort(-dm, axis=0, kind="stable")
        am = np.take_along_axis(am, order, 0)
        trans = np.cumprod(1.0 - am, axis=0)
        w = am * np.concatenate([np.ones_like(trans[:1]), trans[:-1]], 0)
        out[mixed] = np.einsum("ln,lnc->nc", w, np.take_along_axis(cm, order[..., None], 0))
    return out, zcover


def render(layers: List[Layer], height: int, width: int) -> Dict[str, np.ndarray]:
    """Render a scene exactly.

    Returns:
        ``left``, ``right``: (H, W, 3) float32 linear RGB in [0, ~1];
        ``disp``: (H, W) float32 left GT disparity (px, dense);
        ``noc``: (H, W) bool, True where the left pixel is visible in the right view.
    """
    left, gt = _render_view(layers, "left", height, width)
    right, _ = _render_view(layers, "right", height, width)
    # occlusion: does a nearer layer cover the right-view position of each left surface point?
    ys, xs = np.mgrid[0:height, 0:width].astype(np.float32)
    xr = xs - gt
    noc = xr >= -0.5
    for lay in layers[1:]:
        win = lay.footprint("right", height, width)
        if win is None:
            continue
        rows, cols = win
        cand = (xr[rows] >= cols.start - 1) & (xr[rows] <= cols.stop)  # right position in the window
        x, y, g = xr[rows][cand], ys[rows][cand], gt[rows][cand]
        xm = lay.left_x(x, y)
        hidden = (lay.sdf(xm, y) < 0) & (lay.disparity(xm, y) > g + 1e-3)
        sub = noc[rows]
        sub[cand] &= ~hidden
    return {"left": left, "right": right, "disp": gt.astype(np.float32), "noc": noc}


# ----------------------------------------------------------------------------- camera / domain


def _camera(rng: np.random.Generator, img: np.ndarray, p: Dict[str, float]) -> np.ndarray:
    """Target-domain sensor: vignetting, gain/gamma, blur, noise; float [0, 1] (H, W, 3)."""
    H, W = img.shape[:2]
    ys, xs = np.mgrid[0:H, 0:W].astype(np.float32)
    r2 = ((xs - W / 2) ** 2 + (ys - H / 2) ** 2) / ((W / 2) ** 2 + (H / 2) ** 2)
    img = img * (1.0 - p["vignette"] * r2)[..., None]
    img = np.clip(img * p["gain"] * p["wb"] + p["bias"], 0, 1) ** p["gamma"]
    img = cv2.GaussianBlur(img.astype(np.float32), (0, 0), p["blur"])
    shot = np.sqrt(np.clip(img, 0, 1)) * p["shot"]
    return img + rng.standard_normal(img.shape).astype(np.float32) * (p["read"] + shot)


def _to_uint8(img: np.ndarray) -> np.ndarray:
    return np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)


def generate(
    seed, height: int = 192, width: int = 384, max_disp: int = 64, domain: str = "source", name: str = ""
) -> StereoSample:
    """One pair from ``seed`` (an int or a sequence of ints for ``np.random.SeedSequence``)."""
    if domain not in DOMAINS:
        raise GStereoError(f"synthetic domain must be one of {DOMAINS}, got {domain!r}")
    if height < 16 or width < 16 or max_disp < 8 or max_disp >= width:
        raise GStereoError(
            f"synthetic needs height, width >= 16 and 8 <= max_disp < width; got {height}x{width}, max_disp {max_disp}"
        )
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    layers = sample_scene(rng, height, width, max_disp, domain)
    out = render(layers, height, width)
    left, right = out["left"], out["right"]
    extra: Dict[str, object] = {"domain": domain, "layers": [lay.kind for lay in layers]}
    if domain == "target":
        base = {
            "vignette": rng.uniform(0.1, 0.4), "gain": rng.uniform(0.8, 1.1), "bias": rng.uniform(-0.03, 0.05),
            "gamma": rng.uniform(0.8, 1.25), "blur": rng.uniform(0.6, 1.3), "read": rng.uniform(0.006, 0.02),
            "shot": rng.uniform(0.01, 0.03), "wb": rng.uniform(0.9, 1.1, 3).astype(np.float32),
        }
        other = dict(base)  # the right camera differs in exposure, gamma and blur
        other.update(gain=base["gain"] * rng.uniform(0.85, 1.15), bias=base["bias"] + rng.uniform(-0.04, 0.04),
                     gamma=base["gamma"] * rng.uniform(0.9, 1.1), blur=base["blur"] * rng.uniform(0.8, 1.25))
        left, right = _camera(rng, left, base), _camera(rng, right, other)
        extra["camera"] = {"left": {k: np.asarray(v).tolist() for k, v in base.items()},
                           "right": {k: np.asarray(v).tolist() for k, v in other.items()}}
    focal = FOCAL_PER_WIDTH * width
    return StereoSample(
        name=name or f"synthetic-{seed}",
        left=_to_uint8(left),
        right=_to_uint8(right),
        disp=out["disp"],
        valid=np.ones((height, width), bool),
        noc=out["noc"],
        calib={"focal": focal, "baseline": BASELINE_M, "doffs": 0.0, "cx": width / 2, "cy": height / 2},
        max_disp=max_disp,
        extra=extra,
    )


@DATASETS.register("synthetic")
class SyntheticDataset(StereoDataset):
    """Procedural layered scenes with exact dense GT and occlusion; needs no data root.

    Args:
        n: number of pairs. height, width: image size (px). max_disp: exclusive bound of every GT
        disparity (px). seed: base seed. domain: ``source`` or ``target``. split: ``train`` or
        ``test``; splits draw from disjoint seed streams. root: ignored (accepted so that
        ``create_dataset(name, root=...)`` works for every dataset).
    """

    name = "synthetic"
    default_max_disp = 64

    def __init__(
        self,
        n: int = 8,
        height: int = 192,
        width: int = 384,
        max_disp: int = 64,
        seed: int = 0,
        domain: str = "source",
        split: str = "train",
        root: object = None,
    ) -> None:
        super().__init__()
        split = _SPLIT_ALIASES.get(split, split)
        if split not in SPLITS:
            raise GStereoError(f"synthetic split must be one of {sorted(SPLITS)}, got {split!r}")
        if domain not in DOMAINS:
            raise GStereoError(f"synthetic domain must be one of {DOMAINS}, got {domain!r}")
        if int(n) < 1:
            raise GStereoError(f"synthetic needs n >= 1 pairs, got {n}")
        self.height, self.width, self.max_disp, self.domain = int(height), int(width), int(max_disp), domain
        self.default_max_disp = self.max_disp
        self.items = [
            {"name": f"{domain}-{split}-s{seed}-{i:04d}", "seed": (int(seed), SPLITS[split], DOMAINS.index(domain), i)}
            for i in range(int(n))
        ]

    def load(self, item: Dict) -> StereoSample:
        """The pair of ``item``, rendered once per process (least recently used first out beyond
        :data:`CACHE_BYTES`); every call returns its own copy."""
        key = (item["seed"], self.height, self.width, self.max_disp, self.domain, item["name"])
        sample = _RENDERED.pop(key, None)
        if sample is None:
            sample = generate(item["seed"], self.height, self.width, self.max_disp, self.domain, item["name"])
            _RENDERED_BYTES[0] += _nbytes(sample)
        _RENDERED[key] = sample
        while _RENDERED_BYTES[0] > CACHE_BYTES and len(_RENDERED) > 1:
            _RENDERED_BYTES[0] -= _nbytes(_RENDERED.popitem(last=False)[1])
        return copy.deepcopy(sample)


_RENDERED: "OrderedDict[tuple, StereoSample]" = OrderedDict()
_RENDERED_BYTES = [0]  # total of _nbytes over _RENDERED


def _nbytes(s: StereoSample) -> int:
    return sum(a.nbytes for a in (s.left, s.right, s.disp, s.valid, s.noc) if a is not None)
