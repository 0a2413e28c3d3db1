"""Run records as pandas DataFrames: one row per run and region, or per run, image and region.

>>> import gstereo.results as R
>>> df = R.load("results")                                    # doctest: +SKIP
>>> df[df.region == "all"].groupby(["dataset", "model", "guide"])["bad3"].mean()  # doctest: +SKIP

Metrics are the record's per-image means (``bad<tau>`` and ``d1`` in %, ``avg`` in px, ``n`` GT
pixels); ``pooled_<metric>`` are the pooled (devkit) numbers of the same region. ``table`` / ``row`` /
``variant`` name the first cell of an experiment matrix that uses the run (``cells`` lists all of
them) when a matrix is given. Damaged files found while loading are in ``df.attrs["damaged"]`` as
``[(path, why)]``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Dict, Iterable, List, Mapping, Optional, Tuple, Union

import pandas as pd

from .errors import GStereoError
from .metrics import split_key
from .records import load_records

PathLike = Union[str, Path]
CONFIG_COLUMNS = ("dataset", "split", "model", "weights", "guide", "k", "c", "hints", "density", "noise",
                  "outliers", "seed", "max_disp", "tag")
RUN_COLUMNS = ("run_id", "table", "row", "variant", "cells") + CONFIG_COLUMNS + ("region",)
COST_COLUMNS = ("pairs", "hint_density", "hint_density_gt", "seconds_per_pair", "peak_rss_mb", "code_version",
                "created")
Cell = Tuple[str, str, str]  # (table or figure, row name, variant)


def _metric_order(key: str) -> Tuple[int, float, str]:
    if key.startswith("bad"):
        try:
            return (0, float(key[3:]), key)
        except ValueError:
            pass
    return ({"avg": 1, "d1": 2, "n": 3, "images": 4}.get(key, 5), 0.0, key)


def _regions(record: Mapping[str, Any], key: str = "regions") -> Dict[str, Mapping[str, Any]]:
    """Region -> metrics; the All region comes from ``metrics`` (the tables' source)."""
    out = dict(record.get(key) or {})
    if key == "regions" and record.get("metrics"):
        out["all"] = dict(out.get("all") or {}, **record["metrics"])
    return out


def cells(matrix: Any) -> Dict[str, List[Cell]]:
    """Run id -> every cell of ``matrix`` (tables, grids, figures) that uses it, in matrix order."""
    out: Dict[str, List[Cell]] = {}
    for t in matrix.tables.values():
        for row in t.rows:
            for v, rid in row.runs.items():
                out.setdefault(rid, []).append((t.name, row.name, v))
        (rp, rvals), (cp, cvals) = t.grid_rows, t.grid_cols
        for g in t.groups:
            for v, grid in g.runs.items():
                out.setdefault(g.baseline[v], []).append((t.name, f"{g.name} no modulation", v))
                for rv, line in zip(rvals, grid):
                    for cv, rid in zip(cvals, line):
                        out.setdefault(rid, []).append((t.name, f"{g.name} {rp}={rv:g} {cp}={cv:g}", v))
    for f in matrix.figures.values():
        for s in f.series:
            for v, ids in s.runs.items():
                for x, rid in zip(f.values, ids):
                    out.setdefault(rid, []).append((f.name, f"{s.name} {f.param}={x:g}", v))
    return out


def _run_fields(record: Mapping[str, Any], where: Mapping[str, List[Cell]]) -> Dict[str, Any]:
    cfg = record.get("config") or {}
    mine = where.get(record["id"], [])
    row: Dict[str, Any] = {"run_id": record["id"], "table": mine[0][0] if mine else None,
                           "row": mine[0][1] if mine else None, "variant": mine[0][2] if mine else None,
                           "cells": "; ".join(f"{t}/{r} ({v})" for t, r, v in mine) or None}
    row.update({c: cfg.get(c) for c in CONFIG_COLUMNS})
    return row


def frame(records: Iterable[Mapping[str, Any]], matrix: Any = None) -> pd.DataFrame:
    """One row per run and region (``all``, ``nog``, ``noc``, ``occ`` as the record has them).

    Columns: :data:`RUN_COLUMNS`, every metric, ``pooled_<metric>``, then :data:`COST_COLUMNS`
    (``seconds_per_pair`` in s, ``peak_rss_mb`` in MiB, ``hint_density`` as a fraction of the image).
    """
    where = cells(matrix) if matrix is not None else {}
    rows: List[Dict[str, Any]] = []
    metrics: Dict[str, None] = {}
    pooled_metrics: Dict[str, None] = {}
    for rec in records:
        base = _run_fields(rec, where)
        hd = rec.get("hint_density") or {}
        cost = {"pairs": (rec.get("dataset") or {}).get("pairs"), "hint_density": hd.get("image"),
                "hint_density_gt": hd.get("gt"), "seconds_per_pair": rec.get("seconds_per_image"),
                "peak_rss_mb": rec.get("peak_rss_mb"), "code_version": rec.get("code_version"),
                "created": rec.get("created")}
        pooled = _regions(rec, "pooled")
        for region, m in _regions(rec).items():
            metrics.update(dict.fromkeys(m))
            row = dict(base, region=region, **m)
            pooled_metrics.update(dict.fromkeys(pooled.get(region) or {}))
            row.update({f"pooled_{k}": v for k, v in (pooled.get(region) or {}).items()})
            rows.append(dict(row, **cost))
    order = sorted(metrics, key=_metric_order)
    cols = list(RUN_COLUMNS) + order + [f"pooled_{m}" for m in sorted(pooled_metrics, key=_metric_order)] \
        + list(COST_COLUMNS)
    df = pd.DataFrame(rows, columns=cols)
    df[order] = df[order].astype("float64")
    return df


def per_image_frame(records: Iterable[Mapping[str, Any]], matrix: Any = None) -> pd.DataFrame:
    """One row per run, image and region: :data:`RUN_COLUMNS`, ``image``, metrics, ``hints``
    (count), ``hint_density`` (fraction of the image), ``seconds`` (prediction time of the pair)."""
    where = cells(matrix) if matrix is not None else {}
    rows: List[Dict[str, Any]] = []
    metrics: Dict[str, None] = {}
    for rec in records:
        base = _run_fields(rec, where)
        for img in rec.get("per_image") or []:
            extra = {"hints": img.get("hints"), "hint_density": img.get("hint_density"), "seconds": img.get("seconds")}
            for region, m in (img.get("regions") or {}).items():
                metrics.update(dict.fromkeys(m))
                rows.append(dict(base, image=img.get("name"), region=region, **m, **extra))
    order = sorted(metrics, key=_metric_order)
    cols = list(RUN_COLUMNS[:-1]) + ["image", "region"] + order + ["hints", "hint_density", "seconds"]
    return pd.DataFrame(rows, columns=cols)


def read(results_dir: PathLike) -> Tuple[List[Dict[str, Any]], List[Tuple[str, str]]]:
    """The records under ``results_dir`` and the damaged files ``[(path, why)]``; a folder that does
    not exist is an error."""
    root = Path(results_dir)
    if not root.is_dir():
        raise GStereoError(f"results folder not found: {root} (run `gstereo run` or `gstereo reproduce` first, "
                           "or pass --results)")
    damaged: List[Tuple[str, str]] = []
    return load_records(root, damaged), damaged


def load(results_dir: PathLike = "results", matrix: Any = None) -> pd.DataFrame:
    """:func:`frame` of every record under ``results_dir`` (``attrs["damaged"]``: unreadable files)."""
    recs, damaged = read(results_dir)
    df = frame(recs, matrix)
    df.attrs["damaged"] = damaged
    return df


def load_per_image(results_dir: PathLike = "results", matrix: Any = None) -> pd.DataFrame:
    """:func:`per_image_frame` of every record under ``results_dir``."""
    recs, damaged = read(results_dir)
    df = per_image_frame(recs, matrix)
    df.attrs["damaged"] = damaged
    return df


Records = Union[Mapping[str, Mapping[str, Any]], pd.DataFrame]  # id -> record, or a results frame
Lookup = Callable[[Optional[str], str], Optional[float]]


def lookup(records: Records) -> Lookup:
    """``value(run_id, key)`` over the results frame of ``records``: ``bad2`` -> the All region,
    ``nog.bad2`` -> region ``nog``; None when the run, region or metric is absent or NaN."""
    df = records if isinstance(records, pd.DataFrame) else frame(records.values())
    table = df.set_index(["run_id", "region"])
    table = table[~table.index.duplicated()]

    def value(rid: Optional[str], key: str) -> Optional[float]:
        region, m = split_key(key)
        if rid is None or m not in table.columns or (rid, region or "all") not in table.index:
            return None
        v = table.at[(rid, region or "all"), m]
        return None if v is None or pd.isna(v) else float(v)

    return value
