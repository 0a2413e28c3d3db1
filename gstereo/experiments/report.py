"""Render run records as the paper's tables: the paper's value, ours and the difference, side by side.

The report only reads records (``results/<run id>.json``), collated through the DataFrame of
:func:`gstereo.results.frame` (one row per run and region); the matrix says which run fills which
cell (:func:`table_frame`). Formats: ``markdown`` and ``latex`` (booktabs, best per column in bold
within each group of rows, as the paper bolds them) print the paper's tables; ``csv`` and ``json``
write the frame itself. All metrics here are errors: lower is better (↓).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Any, Dict, Iterable, List, Optional, Sequence, Tuple

import pandas as pd

from ..errors import GStereoError
from ..results import Records, frame, lookup  # noqa: F401  (lookup: also report.lookup)
from . import claims as C
from .matrix import Matrix, Table

MISSING = "—"
FORMATS = ("csv", "json", "markdown", "latex")
TABLE_FORMATS = ("markdown", "latex")


def check_format(fmt: str, allowed: Sequence[str] = FORMATS, option: str = "--format") -> str:
    """``fmt`` when it is one of ``allowed``, else a GStereoError naming them."""
    if fmt not in allowed:
        raise GStereoError(f"{option} must be one of {', '.join(allowed)}; got {fmt!r}")
    return fmt


def _decimals(values: Iterable[Optional[float]]) -> int:
    """Decimals the paper uses in a table (2 or 3), read from its reference numbers."""
    best = 0
    for v in values:
        if v is not None:
            s = repr(float(v))
            best = max(best, len(s.split(".")[1]) if "." in s else 0)
    return min(max(best, 2), 3)


def _fmt(v: Optional[float], dec: int) -> str:
    return MISSING if v is None else f"{v:.{dec}f}"


def _delta(ours: Optional[float], paper: Optional[float], dec: int) -> str:
    return MISSING if ours is None or paper is None else f"{ours - paper:+.{dec}f}"


def _best(values: Sequence[Optional[float]]) -> Optional[float]:
    vals = [v for v in values if v is not None]
    return min(vals) if vals else None


def _escape(s: str) -> str:
    for a, b in (("\\", r"\textbackslash{}"), ("&", r"\&"), ("%", r"\%"), ("_", r"\_"), ("#", r"\#")):
        s = s.replace(a, b)
    return s.replace(">", "$>$").replace("<", "$<$")


def table_frame(table: Table, records: Records, variant: str) -> pd.DataFrame:
    """The cells of a ``rows`` table for one variant: index (``block``, ``row``), columns
    (metric key, ``paper`` | ``ours`` | ``delta`` | ``best_paper`` | ``best_ours``); ``best_*`` is the
    column minimum within the row's block where the paper bolds that block, else NaN."""
    value = lookup(records)
    index = pd.MultiIndex.from_arrays([[r.block for r in table.rows], [r.name for r in table.rows]],
                                      names=["block", "row"])
    data: Dict[Tuple[str, str], List[Optional[float]]] = {}
    for j, (key, _) in enumerate(table.columns):
        data[(key, "paper")] = [r.ref[j] if r.ref else None for r in table.rows]
        data[(key, "ours")] = [value(r.runs.get(variant), key) for r in table.rows]
    df = pd.DataFrame(data, index=index, columns=pd.MultiIndex.from_tuples(list(data)), dtype="float64")
    bold = pd.Series([table.blocks[b].bold for b in index.get_level_values("block")], index=index)
    for key, _ in table.columns:
        df[(key, "delta")] = df[(key, "ours")] - df[(key, "paper")]
        for part in ("paper", "ours"):
            df[(key, f"best_{part}")] = df[(key, part)].groupby(level="block").transform("min").where(bold)
    return df


def _rows_table(table: Table, records: Records, variant: str) -> Dict[str, Any]:
    """Per row of a ``rows`` table: the row, and (paper, ours, best paper, best ours) per column."""
    dec = _decimals(v for r in table.rows for v in r.ref)
    df = table_frame(table, records, variant)
    lines = []
    for i, row in enumerate(table.rows):
        cells = []
        for key, _ in table.columns:
            cells.append(tuple(_none(df[(key, part)].iloc[i]) for part in ("paper", "ours", "best_paper", "best_ours")))
        lines.append({"row": row, "cells": cells})
    return {"dec": dec, "lines": lines}


def _none(v: Any) -> Optional[float]:
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else float(v)


def _is_best(v: Optional[float], b: Optional[float], dec: int) -> bool:
    return v is not None and b is not None and round(v, dec) == round(b, dec)


def markdown_table(table: Table, records: Records, variant: str, profile: str = "") -> str:
    """One table for one evaluation variant as GitHub Markdown."""
    out = [_title(table, records, variant, profile, md=True)]
    if table.kind == "grid":
        return "\n".join(out + _md_grid(table, records, variant)) + "\n"
    t = _rows_table(table, records, variant)
    dec = t["dec"]
    head = ["Model"] + table.flags
    for _, h in table.columns:
        head += [f"{h} paper", f"{h} ours ↓", "Δ"]
    out += ["| " + " | ".join(head) + " |", "|" + "|".join(["---"] + [":-:"] * len(table.flags)
                                                     + ["--:"] * (3 * len(table.columns))) + "|"]
    last_block = None
    for ln in t["lines"]:
        row = ln["row"]
        blk = table.blocks[row.block]
        if row.block != last_block and blk.name:
            out.append("| " + " | ".join([f"*{blk.name}*"] + [""] * (len(head) - 1)) + " |")
        last_block = row.block
        cells = [row.name] + ["✓" if f else "" for f in (row.flags or [0] * len(table.flags))]
        for p, o, bp, bo in ln["cells"]:
            ps, os_ = _fmt(p, dec), _fmt(o, dec)
            cells += [f"**{ps}**" if _is_best(p, bp, dec) else ps, f"**{os_}**" if _is_best(o, bo, dec) else os_,
                      _delta(o, p, dec)]
        out.append("| " + " | ".join(cells) + " |")
    out += _labels_note(table, variant)
    return "\n".join(out) + "\n"


def _title(table: Table, records: Records, variant: str, profile: str, md: bool) -> str:
    bits = [f"profile {profile}"] if profile else []
    if variant != "main":
        bits.append(f"evaluation: {variant}")
    labels = {b.labels.get(variant) for b in table.blocks if b.labels.get(variant)}
    if len(labels) == 1:
        bits.append(labels.pop())
    counted = _pairs(table, records, variant)
    if counted:
        bits.append(counted)
    suffix = f" ({'; '.join(bits)})" if bits else ""
    ref = f" [{table.label}]" if table.label else ""
    return f"### {table.title}{ref}{suffix}\n" if md else f"{table.title}{ref}{suffix}"


def _pairs(table: Table, records: Records, variant: str) -> str:
    """How many pairs the table's records of ``variant`` evaluated (``2 pairs per run``, ``1-200 pairs per
    run``), counted from the records, not from the labels; "" when none is there."""
    value = lookup(records)
    ids = [r.runs.get(variant) for r in table.rows]
    for g in table.groups:
        ids += [i for line in g.runs.get(variant, []) for i in line] + [g.baseline.get(variant)]
    n = sorted({int(v) for v in (value(i, "pairs") for i in ids if i) if v is not None})
    if not n:
        return ""
    return f"{n[0] if len(n) == 1 else f'{n[0]}-{n[-1]}'} pair{'s' if n[-1] > 1 else ''} per run"


def _labels_note(table: Table, variant: str) -> List[str]:
    out = []
    labels = [(b.name, b.labels.get(variant)) for b in table.blocks]
    if len({lab for _, lab in labels}) > 1:
        out += ["", "; ".join(f"{n or 'block'}: {lab or 'not available'}" for n, lab in labels)]
    missing = {}
    for r in table.rows:
        if r.missing:
            missing.setdefault(r.missing, []).append(r.name)
    out += ["", *(f"Not run ({why}): {'; '.join(names)}" for why, names in missing.items())] if missing else []
    return out


def _grid_cells(table: Table, records: Records, variant: str):
    dec = _decimals(v for g in table.groups for line in g.ref for v in line)
    value = lookup(records)
    out = []
    for g in table.groups:
        ids = g.runs.get(variant)
        ours = [[value(i, table.metric) for i in line] for line in ids] if ids else \
            [[None] * len(table.grid_cols[1]) for _ in table.grid_rows[1]]
        paper = g.ref or [[None] * len(table.grid_cols[1]) for _ in table.grid_rows[1]]
        base = value(g.baseline.get(variant), table.metric)
        out.append({"group": g, "ours": ours, "paper": paper, "base": base,
                    "best_ours": _best([v for line in ours for v in line]),
                    "best_paper": _best([v for line in paper for v in line])})
    return dec, out


def _md_grid(table: Table, records: Records, variant: str) -> List[str]:
    dec, groups = _grid_cells(table, records, variant)
    rp, rvals = table.grid_rows
    cp, cvals = table.grid_cols
    head = [rp]
    for g in groups:
        for cv in cvals:
            head += [f"{g['group'].name} {cp}={cv:g} paper", "ours ↓", "Δ"]
    out = ["| " + " | ".join(head) + " |", "|" + "|".join(["--:"] * len(head)) + "|"]
    for i, rv in enumerate(rvals):
        cells = [f"{rv:g}"]
        for g in groups:
            for j in range(len(cvals)):
                p, o = g["paper"][i][j], g["ours"][i][j]
                ps = f"**{_fmt(p, dec)}**" if _is_best(p, g["best_paper"], dec) else _fmt(p, dec)
                os_ = f"**{_fmt(o, dec)}**" if _is_best(o, g["best_ours"], dec) else _fmt(o, dec)
                cells += [ps, os_, _delta(o, p, dec)]
        out.append("| " + " | ".join(cells) + " |")
    out.append("")
    out.append("Without modulation: " + "; ".join(
        f"{g['group'].name} paper {_fmt(g['group'].baseline_ref, dec)}, ours {_fmt(g['base'], dec)}"
        for g in groups) + ". Best cell per network in bold.")
    return out


@dataclass(frozen=True)
class LatexLayout:
    """How a LaTeX table is laid out: ``columns`` per metric (``full``: paper, ours, difference; ``compact``:
    paper, ours; ``ours``), ``fit`` (``none``; ``resize``: scaled to the line width, ``\\usepackage{graphicx}``;
    ``wide``: a ``table*`` over both columns of a two-column paper)."""

    columns: str = "full"
    fit: str = "none"

    def __post_init__(self) -> None:
        check_format(self.columns, tuple(LATEX_COLUMNS), "--latex-columns")
        check_format(self.fit, LATEX_FITS, "--latex-fit")

    @property
    def cells(self) -> Tuple[str, ...]:
        return LATEX_COLUMNS[self.columns]


LATEX_COLUMNS = {"full": ("paper", "ours", "delta"), "compact": ("paper", "ours"), "ours": ("ours",)}
LATEX_FITS = ("none", "resize", "wide")
_HEAD = {"paper": "paper", "ours": "ours", "delta": "$\\Delta$"}


def latex_table(table: Table, records: Records, variant: str, profile: str = "",
                layout: LatexLayout = LatexLayout()) -> str:
    """One table for one evaluation variant as a LaTeX ``table`` with booktabs rules, laid out by ``layout``."""
    cap = _escape(_title(table, records, variant, profile, md=False))
    lab = f"\\label{{{table.label}:{variant}}}" if table.label else ""
    body = (_latex_grid if table.kind == "grid" else _latex_rows)(table, records, variant, layout.cells)
    if layout.fit == "resize":
        body = ["\\resizebox{\\linewidth}{!}{%", *body, "}"]
    env = "table*" if layout.fit == "wide" else "table"
    return "\n".join([f"\\begin{{{env}}}[t]", "\\centering", "\\small", *body,
                      f"\\caption{{{cap}}}{lab}", f"\\end{{{env}}}"]) + "\n"


def _latex_cells(p: Any, o: Any, bp: Any, bo: Any, dec: int, cells: Sequence[str]) -> List[str]:
    """The cells of one metric: paper / ours (best in bold) / difference, as ``cells`` selects."""
    out = {"paper": _b(_fmt(p, dec), _is_best(p, bp, dec)), "ours": _b(_fmt(o, dec), _is_best(o, bo, dec)),
           "delta": _delta(o, p, dec)}
    return [out[c] for c in cells]


def _b(s: str, bold: bool) -> str:
    return f"\\textbf{{{s}}}" if bold else s


def _latex_rows(table: Table, records: Records, variant: str, cells_of: Sequence[str]) -> List[str]:
    t = _rows_table(table, records, variant)
    dec = t["dec"]
    nf, nc, w = len(table.flags), len(table.columns), len(cells_of)
    spec = "l" + "c" * nf + "".join(" " + "r" * w for _ in range(nc))
    out = [f"\\begin{{tabular}}{{{spec}}}", "\\toprule"]
    h1 = ["Model"] + [_escape(f) for f in table.flags]
    h1 += [f"\\multicolumn{{{w}}}{{c}}{{{_escape(h)} $\\downarrow$}}" for _, h in table.columns]
    out.append(" & ".join(h1) + " \\\\")
    first = 2 + nf
    out.append(" ".join(f"\\cmidrule(lr){{{first + w * j}-{first + w * j + w - 1}}}" for j in range(nc)))
    out.append(" & ".join([""] * (1 + nf) + [_HEAD[c] for c in cells_of] * nc) + " \\\\")
    out.append("\\midrule")
    last_block = None
    for ln in t["lines"]:
        row = ln["row"]
        blk = table.blocks[row.block]
        if last_block is not None and row.block != last_block:
            out.append("\\midrule")
        if row.block != last_block and blk.name:
            out.append(f"\\multicolumn{{{1 + nf + w * nc}}}{{l}}{{\\emph{{{_escape(blk.name)}}}}} \\\\")
        last_block = row.block
        cells = [_escape(row.name)] + ["\\checkmark" if f else "" for f in (row.flags or [0] * nf)]
        for p, o, bp, bo in ln["cells"]:
            cells += _latex_cells(p, o, bp, bo, dec, cells_of)
        out.append(" & ".join(c.replace(MISSING, "--") for c in cells) + " \\\\")
    out += ["\\bottomrule", "\\end{tabular}"]
    return out


def _latex_grid(table: Table, records: Records, variant: str, cells_of: Sequence[str]) -> List[str]:
    dec, groups = _grid_cells(table, records, variant)
    rp, rvals = table.grid_rows
    cp, cvals = table.grid_cols
    w = len(cells_of)
    ncol = w * len(cvals)
    out = ["\\begin{tabular}{r" + "".join((" " + "r" * w) * len(cvals) for _ in groups) + "}", "\\toprule"]
    out.append(" & ".join([""] + [f"\\multicolumn{{{ncol}}}{{c}}{{{_escape(g['group'].name)}}}" for g in groups]) + " \\\\")
    out.append(" ".join(f"\\cmidrule(lr){{{2 + ncol * i}-{1 + ncol * (i + 1)}}}" for i in range(len(groups))))
    out.append(" & ".join([f"${rp}$"] + [f"\\multicolumn{{{w}}}{{c}}{{${cp}={cv:g}$}}" for _ in groups for cv in cvals]) + " \\\\")
    out.append(" & ".join([""] + [_HEAD[c] for c in cells_of] * (len(cvals) * len(groups))) + " \\\\")
    out.append("\\midrule")
    for i, rv in enumerate(rvals):
        cells = [f"{rv:g}"]
        for g in groups:
            for j in range(len(cvals)):
                cells += _latex_cells(g["paper"][i][j], g["ours"][i][j], g["best_paper"], g["best_ours"], dec, cells_of)
        out.append(" & ".join(c.replace(MISSING, "--") for c in cells) + " \\\\")
    out.append("\\midrule")
    base = ["no mod."]
    for g in groups:
        base += [f"\\multicolumn{{{ncol}}}{{c}}{{paper {_fmt(g['group'].baseline_ref, dec)}, "
                 f"ours {_fmt(g['base'], dec)}}}".replace(MISSING, "--")]
    out += [" & ".join(base) + " \\\\", "\\bottomrule", "\\end{tabular}"]
    return out


def render(matrix: Matrix, records: Records, fmt: str = "markdown", tables: Optional[Sequence[str]] = None,
           layout: LatexLayout = LatexLayout()) -> str:
    """Every selected table (``None``/``all``: all of them), one per evaluation variant (LaTeX: laid out by
    ``layout``)."""
    names = list(matrix.tables) if not tables or "all" in tables else list(tables)
    known = list(matrix.tables) + list(matrix.figures)
    for n in names:
        if n not in known:
            raise GStereoError(f"unknown table {n!r}; known: {', '.join(known)}, all")
    names = [n for n in names if n in matrix.tables]  # figures are PNGs (plots.save_plots)
    check_format(fmt, TABLE_FORMATS, "format")
    records = records if isinstance(records, pd.DataFrame) else frame(records.values())
    one = markdown_table if fmt == "markdown" else functools.partial(latex_table, layout=layout)
    needs = "booktabs,amssymb" + (",graphicx" if layout.fit == "resize" else "")
    parts = [] if fmt == "markdown" else [f"% gstereo report: needs \\usepackage{{{needs}}}\n"]
    for n in names:
        table = matrix.tables[n]
        for v in table.variants or ["main"]:
            parts.append(one(table, records, v, matrix.profile))
        gone = [a for a in matrix.absent if a.owner == f"table {n}"]
        if gone:
            parts.append(absent_note(gone, fmt))
    return "\n".join(parts)


def absent_note(gone: Sequence[Any], fmt: str = "markdown") -> str:
    """What a table leaves out here and why (its evaluation sets whose data is absent), under the table."""
    text = "; ".join(a.why for a in gone)
    text = f"Left out here, data absent (`--data-root DIR` points at the datasets): {text}"
    return f"{text}\n" if fmt == "markdown" else f"% {text}\n"


GENERIC_COLUMNS = ("bad0.5", "bad1", "bad2", "bad3", "bad4", "bad5", "avg", "d1")
GENERIC_RUN = ("run_id", "dataset", "split", "model", "guide", "k", "c", "density", "hints", "pairs")


def records_frame(records: Records) -> pd.DataFrame:
    """The All region of every run, one row each: :data:`GENERIC_RUN` then the metrics any run has
    (of :data:`GENERIC_COLUMNS`), sorted by dataset, model and id."""
    df = records if isinstance(records, pd.DataFrame) else frame(records)
    df = df[df["region"] == "all"]
    metrics = [m for m in GENERIC_COLUMNS if m in df.columns and df[m].notna().any()]
    return df[list(GENERIC_RUN) + metrics].sort_values(["dataset", "model", "run_id"], key=lambda c: c.fillna("").astype(str))


def _text(v: Any, metric: bool) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return MISSING if metric else ""
    if metric:
        return f"{v:.3f}"
    return f"{v:g}" if isinstance(v, (int, float)) and not isinstance(v, bool) else str(v)


def generic_table(records: Records, fmt: str = "markdown") -> str:
    """Every record as one row: id, dataset, split, model, guide, k, c, density, hints, pairs, metrics."""
    df = records_frame(records)
    metrics = [c for c in df.columns if c not in GENERIC_RUN]
    shown = pd.DataFrame({("id" if c == "run_id" else c): [_text(v, c in metrics) for v in df[c]] for c in df.columns})
    if fmt == "markdown":
        out = ["### All run records", "", "| " + " | ".join(shown.columns) + " |", "|" + "|".join(["---"] * shown.shape[1]) + "|"]
        out += ["| " + " | ".join(row) + " |" for row in shown.itertuples(index=False)]
        return "\n".join(out) + "\n"
    shown = shown.replace(MISSING, "--")
    body = shown.style.hide(axis="index").format_index(_escape, axis=1).format(_escape).to_latex(
        column_format="l" * len(GENERIC_RUN) + "r" * len(metrics), hrules=True)
    return "\n".join(["\\begin{table}[t]", "\\centering", "\\small", body.rstrip("\n"),
                      "\\caption{All run records}", "\\end{table}"]) + "\n"


def report(matrix: Matrix, records: pd.DataFrame, fmt: str = "markdown", tables: Optional[Sequence[str]] = None,
           layout: LatexLayout = LatexLayout()) -> str:
    """What ``gstereo report`` prints: ``csv`` / ``json`` the results frame (one row per run and
    region; only the runs of ``tables`` when given), ``markdown`` / ``latex`` the paper's tables
    (:func:`render`) and, without ``tables``, every record (:func:`generic_table`)."""
    check_format(fmt)
    if fmt in ("csv", "json"):
        if tables:
            records = records[records["run_id"].isin(matrix.select(list(tables)))]
        return records.to_csv(index=False) if fmt == "csv" else records.to_json(orient="records", indent=1) + "\n"
    text = render(matrix, records, fmt, tables, layout)
    return text if tables else text + "\n" + generic_table(records, fmt)


def documents(matrix: Matrix, records: pd.DataFrame, fmt: str = "markdown", tables: Optional[Sequence[str]] = None,
              layout: LatexLayout = LatexLayout(), claims_only: bool = False) -> Tuple[str, str]:
    """What ``gstereo report`` writes: (the report with the claims section after it, "") for Markdown /
    LaTeX; (the results table, the claims table that goes beside it) for CSV / JSON; ``claims_only``:
    (the claims, "")."""
    section = claims_section(matrix, records, fmt, tables=tables)
    if claims_only:
        return section, ""
    text = report(matrix, records, fmt, tables, layout)
    if fmt in ("csv", "json"):
        return text, section
    return (text + "\n" + section if section else text), ""


def kc_grid_text(table: Table, records: Records, variant: str) -> str:
    """Our k/c grid per network as plain text, the best cell marked ``*`` (``gstereo sweep-kc``)."""
    dec, groups = _grid_cells(table, records, variant)
    (rp, rvals), (cp, cvals) = table.grid_rows, table.grid_cols
    out = [f"{table.metric} on {table.blocks[0].labels.get(variant, variant)} (ours; * = best; paper's best in brackets)"]
    for g in groups:
        pb = [(i, j) for i in range(len(rvals)) for j in range(len(cvals))
              if _is_best(g["paper"][i][j], g["best_paper"], dec)]
        paper_best = f"[{cp}={cvals[pb[0][1]]:g}, {rp}={rvals[pb[0][0]]:g}]" if pb else ""
        out.append(f"{g['group'].name} {paper_best}  (no modulation: {_fmt(g['base'], dec)})")
        out.append(f"{rp + ' / ' + cp:>10}" + "".join(f"{f'{cp}={cv:g}':>12}" for cv in cvals))
        for i, rv in enumerate(rvals):
            cells = []
            for j in range(len(cvals)):
                o = g["ours"][i][j]
                mark = "*" if _is_best(o, g["best_ours"], dec) else " "
                cells.append(f"{_fmt(o, dec) + mark:>12}")
            out.append(f"{rv:>10g}" + "".join(cells))
    return "\n".join(out) + "\n"


# ----------------------------------------------------------------------------- the claims section


def _pct(v: Optional[float]) -> str:
    return MISSING if _none(v) is None else f"{v:+.1%}"


def _summary(df: pd.DataFrame, labels: Dict[str, str]) -> List[str]:
    """``synthetic (label): 97 of 109 held, 9 not held, 3 not measured`` per variant."""
    out = []
    for v, n in C.counts(df).items():
        lab = f" ({labels[v]})" if labels.get(v) else ""
        out.append(f"{v}{lab}: {n[C.HELD]} of {n['total']} held, {n[C.NOT_HELD]} not held, "
                   f"{n[C.NOT_MEASURED]} not measured")
    return out


def claims_markdown(df: pd.DataFrame, labels: Dict[str, str]) -> str:
    """The claims section: counts per variant, one table per variant, the paper's sentences."""
    out = ["## The paper's claims, checked", "",
           "Each claim compares two cells (errors: lower is better). margin = (t - a) / t with t = factor x b, "
           "or (1 + within) x the grid's best; held = margin >= needed (the paper's own margin beside ours).", ""]
    out += [f"- {line}" for line in _summary(df, labels)]
    for v, part in df.groupby("variant", sort=False):
        out += ["", f"### Claims, evaluation: {v}", "",
                "| claim | a | relation | b | metric | a ours | b ours | margin | needed | status | a paper | b paper | margin paper |",
                "|---|---|---|---|---|--:|--:|--:|--:|---|--:|--:|--:|"]
        for r in part.itertuples(index=False):
            status = f"{r.status} ({r.why})" if r.why else r.status
            out.append(f"| {r.claim} | {r.a} | {r.relation} | {r.b} | {r.metric} | {_fmt(_none(r.ours_a), 3)} | "
                       f"{_fmt(_none(r.ours_b), 3)} | {_pct(r.margin)} | {r.needed:.0%} | {status} | "
                       f"{_fmt(_none(r.paper_a), 3)} | {_fmt(_none(r.paper_b), 3)} | {_pct(r.paper_margin)} |")
    out += ["", "Where the claims come from:", ""]
    for source, ids in df.groupby("source", sort=False)["claim"]:
        names = list(dict.fromkeys(ids))
        shown = ", ".join(names[:2]) + (f" and {len(names) - 2} more" if len(names) > 2 else "")
        out.append(f"- {shown}: {source}")
    return "\n".join(out) + "\n"


def claims_latex(df: pd.DataFrame, labels: Dict[str, str]) -> str:
    """The claims section as LaTeX, one ``longtable`` per variant (needs booktabs, longtable)."""
    out = ["% the paper's claims, checked by gstereo: needs \\usepackage{booktabs,longtable}",
           "\\section*{The paper's claims, checked}", "\\begin{itemize}"]
    out += [f"\\item {_escape(line)}" for line in _summary(df, labels)] + ["\\end{itemize}"]
    for v, part in df.groupby("variant", sort=False):
        out += ["{\\small", "\\begin{longtable}{lllrrrrl}",
                f"\\caption{{The paper's claims, evaluation: {_escape(str(v))}}}\\\\", "\\toprule",
                "claim & a & relation, b & metric & ours: a & b & margin & status (paper margin) \\\\",
                "\\midrule", "\\endhead"]
        for r in part.itertuples(index=False):
            cells = [r.claim, r.a, f"{r.relation} {r.b}", r.metric, _fmt(_none(r.ours_a), 3), _fmt(_none(r.ours_b), 3),
                     _pct(r.margin), f"{r.status} ({_pct(r.paper_margin)})"]
            out.append(" & ".join(_escape(str(c)).replace(MISSING, "--") for c in cells) + " \\\\")
        out += ["\\bottomrule", "\\end{longtable}", "}"]
    return "\n".join(out) + "\n"


def claims_section(matrix: Matrix, records: Records, fmt: str = "markdown", failed: Optional[Dict[str, str]] = None,
                   tables: Optional[Sequence[str]] = None) -> str:
    """The claims of ``tables`` (None: all) in ``fmt``: markdown / latex text, or the claims frame as
    csv / json (one row per claim and variant); empty when no claim applies."""
    check_format(fmt)
    df = C.claims_frame(matrix, records, failed, tables)
    if df.empty:
        return ""
    if fmt == "csv":
        return df.to_csv(index=False)
    if fmt == "json":
        return df.to_json(orient="records", indent=1) + "\n"
    labels = C.variant_labels(matrix)
    return claims_markdown(df, labels) if fmt == "markdown" else claims_latex(df, labels)
