"""Robustness sweeps beyond the paper: one guided run per parameter value, then a curve.

Sweeps (``SWEEPS``): ``density`` (hint density 0.5% .. 20%, in the config's hint protocol),
``noise`` (Gaussian noise on hints, 0 .. 3 px std), ``outliers`` (fraction of hints replaced by
uniform outliers, 0 .. 20%) and ``lidar-sim`` (the 64-beam LiDAR-like pattern drawn from GT,
:func:`gstereo.lidar.lidar_like_sampling`, at its default 4% density, over the number of beams:
the same budget spread over fewer or more rows). Every point is a normal run record written by
:func:`gstereo.evaluate.run_split` under ``results_dir`` (tagged ``sweep``), and a point whose
record is already there is read back, not rerun (resumable; sweeps share identical points, e.g.
noise 0 and outliers 0). One unguided run of the same config gives the baseline line of the
curve; its NoG region excludes the hints of the base config's protocol and density.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence

from .errors import GStereoError
from .evaluate import RunConfig, run_id, run_split
from .metrics import bad_key
from .records import atomic_write_text, read_record

SWEEPS: Dict[str, Dict[str, Any]] = {
    "density": dict(param="density", values=(0.005, 0.01, 0.02, 0.05, 0.1, 0.2), xlabel="hint density (fraction)"),
    "noise": dict(param="noise", values=(0.0, 0.5, 1.0, 2.0, 3.0), xlabel="hint noise std (px)"),
    "outliers": dict(param="outliers", values=(0.0, 0.05, 0.1, 0.2), xlabel="hint outlier fraction"),
    "lidar-sim": dict(param="beams", values=(16, 32, 64, 128), xlabel="LiDAR beams (4% density)"),
}


def point_config(kind: str, base: RunConfig, value: float) -> RunConfig:
    """The guided config of one sweep point: ``base`` with the swept parameter set to ``value``.

    ``density`` with the ``lidar-sim`` protocol sets the beam pattern's target density;
    ``lidar-sim`` sets the number of beams (and the protocol to ``lidar-sim``).
    """
    if kind not in SWEEPS:
        raise GStereoError(f"unknown sweep {kind!r}; known: {', '.join(SWEEPS)}")
    cfg = dataclasses.replace(base, guide="test", tag="sweep", hint_kwargs=dict(base.hint_kwargs))
    if kind == "lidar-sim":
        cfg.hints = "lidar-sim"
        cfg.hint_kwargs["beams"] = int(value)
    elif kind == "density" and cfg.hints == "lidar-sim":
        cfg.hint_kwargs["density"] = float(value)
    else:
        setattr(cfg, SWEEPS[kind]["param"], float(value))
    return cfg


def baseline_config(kind: str, base: RunConfig) -> RunConfig:
    """The unguided reference run of a sweep (hint settings do not change its prediction)."""
    return dataclasses.replace(base, guide="none", tag="sweep", noise=0.0, outliers=0.0)


def _run_or_load(cfg: RunConfig, results_dir: Optional[Path], progress: bool) -> Dict[str, Any]:
    if results_dir is not None:
        path = Path(results_dir) / f"{run_id(cfg)}.json"
        if path.is_file():
            return read_record(path)
    return run_split(cfg, results_dir=results_dir, progress=progress)


def _row(value: Optional[float], rec: Dict[str, Any], metric: str) -> Dict[str, Any]:
    regions = rec.get("regions", {})
    row: Dict[str, Any] = {"value": value, "id": rec["id"], "hint_density": rec["hint_density"]["image"]}
    for r in ("all", "nog"):
        m = regions.get(r) or {}
        row[f"{r}_{metric}"] = m.get(metric)
        row[f"{r}_avg"] = m.get("avg")
    return row


def run_sweep(
    kind: str,
    base: RunConfig,
    values: Optional[Sequence[float]] = None,
    results_dir: Optional[Path] = Path("results"),
    progress: bool = True,
) -> Dict[str, Any]:
    """Run (or read back) every point of sweep ``kind`` and the unguided baseline.

    Returns:
        ``{"kind", "param", "xlabel", "metric", "config" (base, resolved), "baseline": row,
        "rows": [row per value]}`` with ``row = {value, id, hint_density, all_<metric>, all_avg,
        nog_<metric>, nog_avg}``; ``metric`` is ``bad2`` when 2 px is among the thresholds,
        else the first threshold's key.
    """
    spec = SWEEPS.get(kind)
    if spec is None:
        raise GStereoError(f"unknown sweep {kind!r}; known: {', '.join(SWEEPS)}")
    values = list(spec["values"] if values is None else values)
    if not values:
        raise GStereoError(f"sweep {kind}: no values")
    resolved = base.resolved()
    thresholds = resolved.thresholds
    metric = bad_key(2.0) if 2.0 in thresholds else bad_key(thresholds[0])
    rows = [_row(v, _run_or_load(point_config(kind, base, v), results_dir, progress), metric) for v in values]
    baseline = _row(None, _run_or_load(baseline_config(kind, base), results_dir, progress), metric)
    return {"kind": kind, "param": spec["param"], "xlabel": spec["xlabel"], "metric": metric,
            "config": resolved.to_dict(), "baseline": baseline, "rows": rows}


def plot_sweep(sweep: Dict[str, Any], out: Path, fmt: Optional[str] = None) -> Path:
    """Write the sweep's figure (png | pdf | svg, default the suffix of ``out``): two panels
    (``metric`` in %, avg in px) vs the swept value, with All and NoG of the guided runs and of
    the unguided baseline (dashed)."""
    from . import viz

    metric, cfg = sweep["metric"], sweep["config"]
    xs = [float(r["value"]) for r in sweep["rows"]]
    nan = lambda v: float("nan") if v is None else float(v)  # noqa: E731
    fig, axes = viz.new_figure(1, 2, size=(11.0, 4.2))
    for ax, (key, unit) in zip(axes[0], ((metric, "%"), ("avg", "px"))):
        series: Dict[str, List[float]] = {}
        for region, label in (("all", "All"), ("nog", "NoG")):
            series[f"{label} guided"] = [nan(r[f"{region}_{key}"]) for r in sweep["rows"]]
            series[f"{label} no guide"] = [nan(sweep["baseline"][f"{region}_{key}"])] * len(xs)
        viz.line_plot(ax, xs, series, xlabel=f"{sweep['xlabel']} [hints: {cfg['hints']}]", ylabel=f"{key} ({unit})",
                      title=f"{cfg['model']}-gd, {cfg['dataset']}: {key} vs {sweep['param']}",
                      logx=sweep["kind"] == "density" and min(xs) > 0, flat=[s for s in series if "no guide" in s])
    return viz.save_figure(fig, out, fmt)


def save_sweep(sweep: Dict[str, Any], path: Path) -> Path:
    """Write the sweep summary (values, record ids, metrics) as JSON for the report, atomically."""
    import json

    return atomic_write_text(path, json.dumps(sweep, indent=1, default=str) + "\n")
