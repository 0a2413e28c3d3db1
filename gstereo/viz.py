"""Figures: OpenCV colour maps for images (disparity, hint dots) and matplotlib (Agg) figures for
papers: the disparity / error panel with colour bars in px, annotated heat maps and curves.

Images here are (H, W, 3) uint8 RGB. Figures are :class:`matplotlib.figure.Figure` objects made
without pyplot (no global state, no display); :func:`save_figure` writes PNG, PDF or SVG atomically.
"""

from __future__ import annotations

import io
import math
from pathlib import Path
from typing import Dict, Mapping, Optional, Sequence, Tuple

import cv2
import numpy as np

from .atomic import atomic_write_bytes
from .errors import GStereoError

CMAPS = {"magma": cv2.COLORMAP_MAGMA, "jet": cv2.COLORMAP_JET, "turbo": cv2.COLORMAP_TURBO,
         "viridis": cv2.COLORMAP_VIRIDIS, "inferno": cv2.COLORMAP_INFERNO}
FIGURE_FORMATS = ("png", "pdf", "svg")

# KITTI devkit error colours: (upper bound of the error in units of 3 px, RGB), log-spaced bins
KITTI_ERROR_BINS = (
    (0.0625, (49, 54, 149)), (0.125, (69, 117, 180)), (0.25, (116, 173, 209)), (0.5, (171, 217, 233)),
    (1.0, (224, 243, 248)), (2.0, (254, 224, 144)), (4.0, (253, 174, 97)), (8.0, (244, 109, 67)),
    (16.0, (215, 48, 39)), (math.inf, (165, 0, 38)),
)


def _check_map(name: str, a: np.ndarray) -> np.ndarray:
    a = np.asarray(a)
    if a.ndim != 2:
        raise GStereoError(f"{name} must be a 2D (H, W) map, got shape {a.shape}")
    return a


def _check_image(img: np.ndarray) -> np.ndarray:
    img = np.asarray(img)
    if img.ndim == 2:
        img = np.repeat(img[..., None], 3, 2)
    if img.ndim != 3 or img.shape[2] != 3:
        raise GStereoError(f"image must be (H, W) or (H, W, 3), got shape {img.shape}")
    if img.dtype != np.uint8:
        raise GStereoError(f"image must be uint8, got {img.dtype}")
    return img


def colorize_disparity(
    disp: np.ndarray, max_disp: float, valid: Optional[np.ndarray] = None, cmap: str = "magma"
) -> np.ndarray:
    """(H, W) disparity in px -> (H, W, 3) uint8 RGB, fixed range ``0..max_disp`` (so figures of
    one scene share a scale); non-finite pixels and those outside ``valid`` are black."""
    disp = _check_map("disparity", disp).astype(np.float32)
    if cmap not in CMAPS:
        raise GStereoError(f"unknown colormap {cmap!r}; known: {', '.join(CMAPS)}")
    if not max_disp > 0:
        raise GStereoError(f"max_disp must be > 0, got {max_disp}")
    ok = np.isfinite(disp) if valid is None else np.isfinite(disp) & valid.astype(bool)
    u8 = np.clip(np.nan_to_num(disp, nan=0.0, posinf=0.0, neginf=0.0) / max_disp * 255.0, 0, 255).astype(np.uint8)
    rgb = cv2.applyColorMap(u8, CMAPS[cmap])[..., ::-1]
    return np.where(ok[..., None], rgb, 0).astype(np.uint8)


def overlay_hints(
    image: np.ndarray, hints: np.ndarray, hint_mask: np.ndarray, max_disp: float, radius: int = 1, cmap: str = "magma"
) -> np.ndarray:
    """Hints as dots (dilated by ``radius`` px so sparse points show) coloured like the disparity
    map, on the darkened image. (H, W, 3) uint8 + (H, W) hints/mask -> (H, W, 3) uint8 RGB."""
    image = _check_image(image)
    hints, hint_mask = _check_map("hints", hints), _check_map("hint mask", hint_mask).astype(bool)
    if hints.shape != image.shape[:2] or hint_mask.shape != image.shape[:2]:
        raise GStereoError(f"hints {hints.shape} / mask {hint_mask.shape} do not match image {image.shape[:2]}")
    kernel = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * radius + 1, 2 * radius + 1))
    vals = cv2.dilate(np.where(hint_mask, hints, -1.0).astype(np.float32), kernel)  # nearest hint wins
    dots = cv2.dilate(hint_mask.astype(np.uint8), kernel) > 0
    out = (image.astype(np.float32) * 0.45).astype(np.uint8)
    rgb = colorize_disparity(np.maximum(vals, 0), max_disp, cmap=cmap)
    out[dots] = rgb[dots]
    return out


def metric_lines(metrics: Mapping[str, float]) -> list:
    """Paper-style captions: ``"avg = 2.82"``, ``">3 = 27.6%"`` for each ``bad<tau>`` key."""
    out = []
    for k, v in metrics.items():
        if k.startswith("bad") and v is not None:
            out.append(f">{k[3:]} = {v:.1f}%")
        elif k == "avg" and v is not None:
            out.append(f"avg = {v:.2f}")
    return out


# ----------------------------------------------------------------------------- matplotlib figures
def new_figure(rows: int = 1, cols: int = 1, size: Tuple[float, float] = (6.4, 4.2)):
    """A pyplot-free Agg figure with a ``rows x cols`` grid of axes: ``(fig, axes)`` (axes a 2D array)."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=size, layout="constrained")
    return fig, fig.subplots(rows, cols, squeeze=False)


def save_figure(fig, path, fmt: Optional[str] = None, dpi: int = 120) -> Path:
    """Write ``fig`` as ``fmt`` (default: the path's suffix; png | pdf | svg) atomically; the
    path's suffix becomes ``.<fmt>``. Dates are left out so the same figure gives the same file."""
    path = Path(path)
    fmt = (fmt or path.suffix.lstrip(".") or "png").lower()
    if fmt not in FIGURE_FORMATS:
        raise GStereoError(f"figure format must be one of {', '.join(FIGURE_FORMATS)}; got {fmt!r}")
    path = path.with_suffix(f".{fmt}")
    meta = {"png": {"Software": None}, "pdf": {"CreationDate": None}, "svg": {"Date": None}}[fmt]
    import matplotlib

    buf = io.BytesIO()
    with matplotlib.rc_context({"svg.hashsalt": "gstereo"}):  # stable SVG ids
        fig.savefig(buf, format=fmt, dpi=dpi, metadata=meta)
    try:
        atomic_write_bytes(path, buf.getvalue())
    except OSError as e:
        raise GStereoError(f"cannot write {path}: {e.strerror or e}") from None
    return path


def heatmap(
    grid: np.ndarray,
    row_labels: Sequence,
    col_labels: Sequence,
    title: str = "",
    best: str = "min",
    xlabel: str = "",
    ylabel: str = "",
    fmt: str = "{:.3f}",
    unit: str = "",
    reference_best: Optional[Tuple[int, int]] = None,
):
    """An annotated heat map of an (R, C) grid (e.g. avg error over c x k): every value printed,
    the best cell (``best`` = 'min' or 'max') outlined in red, ``reference_best`` (row, col), e.g.
    the paper's best cell, dashed. Better values are brighter (viridis). Returns a Figure."""
    grid = _check_map("heat map grid", np.asarray(grid, np.float64))
    R, C = grid.shape
    if len(row_labels) != R or len(col_labels) != C:
        raise GStereoError(f"grid {grid.shape} needs {R} row and {C} column labels, got {len(row_labels)} and {len(col_labels)}")
    if best not in ("min", "max"):
        raise GStereoError(f"best must be 'min' or 'max', got {best!r}")
    from matplotlib import colormaps
    from matplotlib.lines import Line2D
    from matplotlib.patches import Rectangle

    fig, axes = new_figure(size=(1.2 * C + 2.6, 0.9 * R + 1.6))
    ax = axes[0, 0]
    cmap = colormaps["viridis_r" if best == "min" else "viridis"].with_extremes(bad="0.85")
    fin = np.isfinite(grid)
    im = ax.imshow(np.ma.masked_invalid(grid), cmap=cmap, aspect="auto")
    fig.colorbar(im, ax=ax, label=unit or None)
    lo, hi = (grid[fin].min(), grid[fin].max()) if fin.any() else (0.0, 1.0)
    for i in range(R):
        for j in range(C):
            v = grid[i, j]
            t = (v - lo) / (hi - lo) if fin[i, j] and hi > lo else 0.5
            bright = (1 - t) if best == "min" else t  # viridis is bright at the good end
            ax.text(j, i, fmt.format(v) if fin[i, j] else "—", ha="center", va="center", fontsize=9,
                    color="black" if bright > 0.55 or not fin[i, j] else "white")
    handles = []
    if fin.any():
        flat = np.where(fin, grid, np.inf if best == "min" else -np.inf)
        bi, bj = np.unravel_index(np.argmin(flat) if best == "min" else np.argmax(flat), grid.shape)
        ax.add_patch(Rectangle((bj - 0.47, bi - 0.47), 0.94, 0.94, fill=False, edgecolor="red", linewidth=2.5))
        handles.append(Line2D([], [], color="red", linewidth=2.5, label="best"))
    if reference_best is not None:
        ri, rj = reference_best
        ax.add_patch(Rectangle((rj - 0.38, ri - 0.38), 0.76, 0.76, fill=False, edgecolor="black", linestyle="--",
                               linewidth=1.5))
        handles.append(Line2D([], [], color="black", linestyle="--", label="paper's best"))
    ax.set_xticks(range(C), [str(c) for c in col_labels])
    ax.set_yticks(range(R), [str(r) for r in row_labels])
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    if handles:
        ax.legend(handles=handles, loc="upper center", bbox_to_anchor=(0.5, -0.18 if xlabel else -0.1),
                  ncol=len(handles), frameon=False, fontsize=8)
    return fig


def line_plot(
    ax,
    xs: Sequence[float],
    series: Dict[str, Sequence[float]],
    xlabel: str = "",
    ylabel: str = "",
    title: str = "",
    logx: bool = False,
    points: Optional[Dict[str, Tuple[Sequence[float], Sequence[float]]]] = None,
    flat: Sequence[str] = (),
):
    """Curves on ``ax``: one line with markers per series (NaNs break it); the series in ``flat``
    dashed, without markers, in the colour of the series before them (e.g. its unguided baseline);
    ``points`` name -> (xs, ys) as hollow markers in the series' colour (e.g. the paper's numbers).
    Labelled axes, grid, legend. Returns ``ax``."""
    xs = np.asarray(xs, np.float64)
    if xs.ndim != 1 or xs.size == 0:
        raise GStereoError(f"xs must be a non-empty 1D sequence, got shape {xs.shape}")
    if not series:
        raise GStereoError("line_plot needs at least one series")
    if logx and np.any(xs <= 0):
        raise GStereoError("logx needs positive xs")
    colours: Dict[str, str] = {}
    last = None
    for name, ys in series.items():
        ys = np.asarray(ys, np.float64)
        if ys.shape != xs.shape:
            raise GStereoError(f"series {name!r} has shape {ys.shape}, xs has {xs.shape}")
        if name in flat:
            style = dict(linestyle="--", linewidth=1.4, color=last)
        else:
            style = dict(marker="o", markersize=4, linewidth=1.8)
        colours[name] = last = ax.plot(xs, ys, label=name, **style)[0].get_color()
    for name, (px, py) in (points or {}).items():
        ax.plot(px, py, linestyle="none", marker="D", markersize=7, markerfacecolor="none", markeredgewidth=1.6,
                color=colours.get(name), label=f"{name} (paper)")
    if logx:
        ax.set_xscale("log")
        ax.set_xticks(xs, [f"{x:g}" for x in xs])
        ax.minorticks_off()
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return ax


def _error_cmap():
    """KITTI devkit colours on absolute errors in px: bins at 3 px x 2^k (the devkit's 3 px scale)."""
    from matplotlib.colors import BoundaryNorm, ListedColormap

    bounds = [0.0] + [3.0 * b for b, _ in KITTI_ERROR_BINS[:-1]] + [96.0]
    cmap = ListedColormap([np.array(rgb) / 255.0 for _, rgb in KITTI_ERROR_BINS]).with_extremes(bad="black")
    return cmap, BoundaryNorm(bounds, cmap.N), bounds


def panel(
    left: np.ndarray,
    disp: np.ndarray,
    gt: Optional[np.ndarray] = None,
    valid: Optional[np.ndarray] = None,
    hints: Optional[np.ndarray] = None,
    hint_mask: Optional[np.ndarray] = None,
    metrics: Optional[Mapping[str, float]] = None,
    title: str = "",
    max_disp: Optional[float] = None,
):
    """A paper-style figure column, top to bottom: the left image; the disparity (magma, colour
    bar in px) with its metrics printed on it ("avg = 2.82", ">3 = 27.6%"); the error
    ``|disp - gt|`` in px in the KITTI devkit's colours (when ``gt`` is given; black = no GT);
    the hints on the darkened image (when given). (H, W, 3) uint8 + (H, W) maps -> Figure.

    ``max_disp`` fixes the disparity colour range (default: the largest finite GT or predicted value)."""
    left = _check_image(left)
    disp = _check_map("disparity", disp)
    if disp.shape != left.shape[:2]:
        raise GStereoError(f"disparity {disp.shape} does not match image {left.shape[:2]}")
    if gt is not None and _check_map("GT", gt).shape != disp.shape:
        raise GStereoError(f"GT {gt.shape} does not match disparity {disp.shape}")
    if max_disp is None:
        ref = gt[valid.astype(bool)] if gt is not None and valid is not None else disp[np.isfinite(disp)]
        max_disp = max(float(np.max(ref)) if ref.size else 1.0, 1.0)
    show_hints = hints is not None and hint_mask is not None
    n = 2 + (gt is not None) + show_hints
    H, W = disp.shape
    cols = 1 if W >= 2 * H or n == 2 else 2  # wide frames (KITTI) stacked, others in a 2 x 2 grid
    rows = -(-n // cols)
    tile_w = 8.0 / cols
    fig, grid = new_figure(rows, cols, size=(8.0, rows * (tile_w * H / W * 0.86 + 0.35) + (0.3 if title else 0)))
    axes = grid.ravel()
    for ax in axes[n:]:
        fig.delaxes(ax)
    axes = axes[:n]
    axes[0].imshow(left)
    axes[0].set_title("left image", fontsize=9)
    im = axes[1].imshow(np.ma.masked_invalid(disp), cmap="magma", vmin=0, vmax=max_disp)
    fig.colorbar(im, ax=axes[1], label="disparity (px)", fraction=0.03)
    axes[1].set_title("disparity", fontsize=9)
    lines = metric_lines(metrics or {})
    if lines:
        axes[1].text(0.01, 0.97, "\n".join(lines), transform=axes[1].transAxes, va="top", ha="left", fontsize=9,
                     color="white", bbox=dict(facecolor="black", alpha=0.6, edgecolor="none"))
    k = 2
    if gt is not None:
        v = np.isfinite(gt) & (gt > 0) if valid is None else valid.astype(bool)
        err = np.abs(disp.astype(np.float64) - gt)
        err = np.where(np.isfinite(err), err, np.inf)
        cmap, norm, bounds = _error_cmap()
        im = axes[k].imshow(np.ma.masked_array(np.minimum(err, bounds[-1] - 1e-6), ~v), cmap=cmap, norm=norm,
                            interpolation="nearest")
        cb = fig.colorbar(im, ax=axes[k], label="|d - GT| (px)", fraction=0.03, ticks=bounds[1:-1])
        cb.ax.set_yticklabels([f"{b:g}" for b in bounds[1:-1]], fontsize=7)
        axes[k].set_title("error", fontsize=9)
        k += 1
    if show_hints:
        im = axes[k].imshow(overlay_hints(left, hints, hint_mask, max_disp))
        from matplotlib.cm import ScalarMappable
        from matplotlib.colors import Normalize

        fig.colorbar(ScalarMappable(Normalize(0, max_disp), "magma"), ax=axes[k], label="hint (px)", fraction=0.03)
        m = np.asarray(hint_mask).astype(bool)
        axes[k].set_title(f"hints ({100.0 * m.sum() / m.size:.1f}% of the image)", fontsize=9)
    for ax in axes:
        ax.set_axis_off()
    if title:
        fig.suptitle(title, fontsize=10)
    return fig
