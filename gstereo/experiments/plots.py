"""Figures of a reproduction (matplotlib): the k/c ablation as annotated heat maps and the figures'
sweeps (hint density) as curves with the paper's points, as PNG, PDF or SVG."""

from __future__ import annotations

from pathlib import Path
from typing import Dict, List, Optional, Tuple

import numpy as np

from .matrix import Figure, Matrix
from .report import Records, lookup


def _nan(v: Optional[float]) -> float:
    return np.nan if v is None else v


def _unit(metric: str) -> str:
    return f"{metric} (px)" if metric.endswith("avg") else f"{metric} (%)"


def paper_points(matrix: Matrix, fig: Figure, variant: str) -> Dict[str, Tuple[List[float], List[float]]]:
    """The paper's number for each series of ``fig``: the ``ref`` of the row of the same name in a
    rows table evaluated on the same set (same label) with the figure's metric as a column, placed
    at the paper's 5% hint density. Series without such a row have no point."""
    label = fig.labels.get(variant)
    out: Dict[str, Tuple[List[float], List[float]]] = {}
    if fig.param != "density":
        return out
    for t in matrix.tables.values():
        keys = [k for k, _ in t.columns]
        if fig.metric not in keys:
            continue
        for row in t.rows:
            if row.ref and t.blocks[row.block].labels.get(variant) == label and row.name not in out:
                out[row.name] = ([5.0], [float(row.ref[keys.index(fig.metric)])])
    return {s.name: out[s.name] for s in fig.series if s.name in out}


def save_plots(matrix: Matrix, records: Records, out_dir: Path, fmt: str = "png") -> List[Path]:
    """Write ``kc_<table>_<variant>_<group>.<fmt>`` for every grid table and ``<figure>_<variant>.<fmt>``
    for every figure that has at least one record; returns the paths written."""
    from .. import viz

    value = lookup(records)
    out_dir = Path(out_dir)
    written: List[Path] = []
    for table in matrix.tables.values():
        if table.kind != "grid":
            continue
        (rp, rvals), (cp, cvals) = table.grid_rows, table.grid_cols
        for g in table.groups:
            ref = np.array(g.ref, np.float64) if g.ref else None
            paper_best = tuple(int(i) for i in np.unravel_index(np.nanargmin(ref), ref.shape)) if ref is not None else None
            for variant, ids in g.runs.items():
                grid = np.array([[_nan(value(i, table.metric)) for i in line] for line in ids], np.float64)
                if np.isnan(grid).all():
                    continue
                fig = viz.heatmap(grid, [f"{v:g}" for v in rvals], [f"{v:g}" for v in cvals],
                                  title=f"{g.name}: {table.metric} ({variant})", best="min", xlabel=cp, ylabel=rp,
                                  unit=_unit(table.metric), reference_best=paper_best)
                written.append(viz.save_figure(fig, out_dir / f"kc_{table.name}_{variant}_{_slug(g.name)}", fmt))
    for f in matrix.figures.values():
        for variant, label in f.labels.items():
            series = {s.name: [_nan(value(i, f.metric)) for i in s.runs[variant]] for s in f.series}
            series = {k: v for k, v in series.items() if not np.isnan(np.asarray(v, np.float64)).all()}
            if not series:
                continue
            density = f.param == "density"
            fig, axes = viz.new_figure()
            viz.line_plot(axes[0, 0], [100.0 * v if density else v for v in f.values], series,
                          xlabel="hint density (% of GT pixels)" if density else f.param, ylabel=_unit(f.metric),
                          title=f"{f.title}: {label}", logx=density,
                          points={k: p for k, p in paper_points(matrix, f, variant).items() if k in series})
            written.append(viz.save_figure(fig, out_dir / f"{f.name}_{variant}", fmt))
    return written


def _slug(s: str) -> str:
    return "".join(ch if ch.isalnum() else "-" for ch in s).strip("-").lower()
