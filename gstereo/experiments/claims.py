"""The paper's directional claims as data, checked on the records: held / not held / not measured.

The packaged experiments file lists them under ``claims:`` (its header says how to write one); each
entry expands over its ``for:`` values, its blocks and its metrics into :class:`Claim` objects, checked
against the tables when the file is loaded (:func:`parse`: an unknown table, row, cell or metric is a
one-line error naming the YAML path). :func:`check` evaluates every claim on a value function, so the
same code checks the records (:func:`claims_frame`) and the paper's own numbers (:func:`paper_values`).

A claim compares two cells of a table on one metric (all metrics are errors: lower is better):

- ``<``: ``a < factor * b``; its relative margin is ``(factor * b - a) / (factor * b)``;
- ``best``: ``a`` is the best cell of its grid or within ``within`` of it: the margin is
  ``((1 + within) * best - a) / ((1 + within) * best)``.

It holds when the margin is at least the claim's ``margin`` (the paper's numbers are checked at any
margin, > 0 for ``<``). It is not measured when the table has no evaluation set of that variant here,
or a cell has no record (with why, when the runner says).
"""

from __future__ import annotations

import itertools
import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Callable, Dict, List, Mapping, Optional, Sequence, Tuple

import pandas as pd

from ..errors import did_you_mean
from ..results import Records, frame, lookup

if TYPE_CHECKING:  # pragma: no cover
    from .config import Config
    from .matrix import Matrix, Table

RELATIONS = ("<", "best")
HELD, NOT_HELD, NOT_MEASURED = "held", "not held", "not measured"
DEFAULT_MARGIN = 0.02
CLAIM_COLUMNS = ("claim", "variant", "table", "a", "b", "metric", "relation", "ours_a", "ours_b", "margin", "needed",
                 "status", "why", "paper_a", "paper_b", "paper_margin", "paper_status", "source")
_CELL = re.compile(r"^(?P<group>.+)\[(?P<spec>[^\]]*)\]$")


@dataclass(frozen=True)
class Cell:
    """A cell of a table: ``row`` (index into ``Table.rows``) or, in a grid, ``group`` with
    ``at`` = (row, column) of the grid or None for the group's run without modulation."""

    label: str
    row: Optional[int] = None
    group: Optional[int] = None
    at: Optional[Tuple[int, int]] = None


@dataclass(frozen=True)
class Claim:
    """One checked statement: ``a`` (relation) ``b`` on ``metric`` of ``table``."""

    id: str
    entry: str  # the YAML entry's id after `for:` substitution (claims of one sentence share it)
    table: str
    a: Cell
    b: Optional[Cell]  # None for "best"
    metric: str
    relation: str
    factor: float
    within: float
    margin: float
    source: str

    def describe(self) -> str:
        """The relation in words: ``a < b``, ``a < 0.5 b``, ``a best within 5%``."""
        if self.relation == "best":
            return f"best of the grid, within {self.within:.0%}"
        return "<" if self.factor == 1 else f"< {self.factor:g} x"


# ----------------------------------------------------------------------------- parsing


def _subst(obj: Any, values: Mapping[str, str]) -> Any:
    if isinstance(obj, str):
        for k, v in values.items():
            obj = obj.replace("{" + k + "}", str(v))
        return obj
    if isinstance(obj, list):
        return [_subst(v, values) for v in obj]
    return obj


def _unknown(what: str, name: str, known: Sequence[str]) -> str:
    return f"unknown {what} {name!r}{did_you_mean(name, known)}; known: {', '.join(known)}"


def _grid_cell(table: "Table", label: str) -> Optional[Cell]:
    """``group[k=10,c=1]`` / ``group[none]`` -> a grid Cell; ValueError naming what is wrong."""
    m = _CELL.match(label)
    if m is None:
        raise ValueError(f"a cell of grid table {table.name!r} is 'group[k=..,c=..]' or 'group[none]', got {label!r}")
    names = [g.name for g in table.groups]
    if m["group"] not in names:
        raise ValueError(_unknown(f"group of table {table.name!r}", m["group"], names))
    gi = names.index(m["group"])
    if m["spec"].strip() == "none":
        return Cell(label, group=gi)
    (rp, rvals), (cp, cvals) = table.grid_rows, table.grid_cols
    spec: Dict[str, float] = {}
    for part in m["spec"].split(","):
        key, _, val = part.partition("=")
        try:
            spec[key.strip()] = float(val)
        except ValueError:
            raise ValueError(f"cell {label!r}: {part.strip()!r} is not param=value") from None
    if set(spec) != {rp, cp}:
        raise ValueError(f"cell {label!r} must give exactly {rp} and {cp}")
    for param, vals in ((rp, rvals), (cp, cvals)):
        if spec[param] not in [float(v) for v in vals]:
            raise ValueError(f"cell {label!r}: {param}={spec[param]:g} is not in the grid ({', '.join(f'{v:g}' for v in vals)})")
    return Cell(label, group=gi, at=([float(v) for v in rvals].index(spec[rp]), [float(v) for v in cvals].index(spec[cp])))


def _row_cell(table: "Table", name: str, block: Optional[int]) -> Cell:
    """A row named ``name`` (in ``block`` when given); ValueError when absent or ambiguous."""
    rows = [i for i, r in enumerate(table.rows) if r.name == name and (block is None or r.block == block)]
    if not rows:
        pool = [r.name for r in table.rows if block is None or r.block == block]
        where = f"block {table.blocks[block].name or block!r} of " if block is not None else ""
        raise ValueError(_unknown(f"row of {where}table {table.name!r}", name, list(dict.fromkeys(pool))))
    if len(rows) > 1:
        raise ValueError(f"row {name!r} is in several blocks of table {table.name!r}: give blocks: \"*\"")
    label = name if block is None or not table.blocks[block].name else f"{table.blocks[block].name} / {name}"
    return Cell(label, row=rows[0])


def _metrics(table: "Table", spec: Any) -> List[str]:
    if table.kind == "grid":
        if spec not in (None, [table.metric], "*"):
            raise ValueError(f"grid table {table.name!r} compares its metric {table.metric!r}; leave out metrics")
        return [table.metric]
    keys = [k for k, _ in table.columns]
    if spec in (None, "*"):
        return keys
    out = []
    for m in spec:
        if m == "headline":
            if not table.headline:
                raise ValueError(f"table {table.name!r} has no headline metric (give `headline:` on the table)")
            m = table.headline
        if m not in keys:
            raise ValueError(_unknown(f"metric of table {table.name!r}", m, keys))
        out.append(m)
    return out


def parse(cfg: "Config", tables: Mapping[str, "Table"]) -> List[Claim]:
    """The ``claims:`` entries of ``cfg`` as Claim objects, checked against ``tables``.

    Raises:
        GStereoError: ``file: claims[i].field: what is wrong`` for an unknown table, row, cell,
        metric or relation, a duplicate id or a ``for:`` value that is not a list.
    """
    out: List[Claim] = []
    seen: Dict[str, int] = {}
    for i, entry in enumerate(cfg.data.get("claims") or []):
        path = ("claims", i)
        axes = entry.get("for") or {}
        names = list(axes)
        for combo in itertools.product(*(axes[n] for n in names)):
            values = dict(zip(names, (str(v) for v in combo)))
            e = {k: _subst(v, values) for k, v in entry.items() if k != "for"}
            out += _expand(cfg, tables, path, e, seen, i)
    return out


def _expand(cfg: "Config", tables: Mapping[str, "Table"], path: Tuple[Any, ...], e: Dict[str, Any],
            seen: Dict[str, int], index: int) -> List[Claim]:
    def err(field: str, msg: str):
        return cfg.error(path + ((field,) if field else ()), msg)

    name = str(e["table"])
    if name not in tables:
        raise err("table", _unknown("table", name, list(tables)))
    table = tables[name]
    relation = e.get("relation", "<")
    if relation == "best" and (table.kind != "grid" or e.get("b") is not None):
        raise err("relation", "'best' compares a cell with the rest of its grid: a grid table, and no b")
    if relation == "<" and e.get("b") is None:
        raise err("b", "missing field 'b' (the cell that a is compared with)")
    try:
        metrics = _metrics(table, e.get("metrics"))
    except ValueError as ex:
        raise err("metrics", str(ex)) from None
    blocks: List[Optional[int]] = [None]
    if e.get("blocks") is not None:
        if e["blocks"] != "*" or table.kind == "grid":
            raise err("blocks", "'*' (the claim in every block of a rows table) is the only value")
        blocks = list(range(len(table.blocks)))
    out = []
    for blk in blocks:
        cells = []
        for side in ("a", "b"):
            label = e.get(side)
            if label is None:
                cells.append(None)
                continue
            try:
                cells.append(_grid_cell(table, str(label)) if table.kind == "grid" else _row_cell(table, str(label), blk))
            except ValueError as ex:
                raise err(side, str(ex)) from None
        for m in metrics:
            bits = [str(e["id"])] + ([re.sub(r"\s+", "-", table.blocks[blk].name) or str(blk)] if blk is not None else []) + [m]
            cid = ".".join(bits) if table.kind != "grid" else str(e["id"])
            if cid in seen:
                raise err("id", f"claim {cid!r} is also made by claims[{seen[cid]}]")
            seen[cid] = index
            out.append(Claim(cid, str(e["id"]), name, cells[0], cells[1], m, relation, float(e.get("factor", 1.0)),
                             float(e.get("within", 0.0)), float(e.get("margin", DEFAULT_MARGIN)), str(e.get("source", ""))))
    return out


# ----------------------------------------------------------------------------- evaluation

# value(table, cell, metric, variant) -> the number, or (None, why it is missing)
Value = Callable[["Table", Cell, str, str], Tuple[Optional[float], str]]


def run_of(table: "Table", cell: Cell, variant: str) -> Optional[str]:
    """The run id that fills ``cell`` for ``variant`` (None when the table has none there)."""
    if cell.row is not None:
        return table.rows[cell.row].runs.get(variant)
    g = table.groups[cell.group]
    if cell.at is None:
        return g.baseline.get(variant)
    grid = g.runs.get(variant)
    return grid[cell.at[0]][cell.at[1]] if grid else None


def record_values(records: Records, failed: Optional[Mapping[str, str]] = None) -> Value:
    """Values from run records (why a value is missing: no evaluation set here, no record, failed)."""
    value = lookup(records)
    failed = failed or {}

    def get(table: "Table", cell: Cell, metric: str, variant: str) -> Tuple[Optional[float], str]:
        if cell.row is not None and table.rows[cell.row].missing:
            return None, table.rows[cell.row].missing
        rid = run_of(table, cell, variant)
        if rid is None:
            return None, f"table {table.name} has no {variant} evaluation set here"
        v = value(rid, metric)
        if v is None:
            why = failed.get(rid)
            return None, f"run {rid} failed: {why}" if why else f"no record of run {rid} (not run yet)"
        return v, ""

    return get


def paper_values(table: "Table", cell: Cell, metric: str, variant: str) -> Tuple[Optional[float], str]:
    """The paper's number of a cell (the table's ``ref``), whatever the variant."""
    if cell.row is not None:
        keys = [k for k, _ in table.columns]
        ref = table.rows[cell.row].ref
        v = ref[keys.index(metric)] if ref else None
    else:
        g = table.groups[cell.group]
        v = g.baseline_ref if cell.at is None else (g.ref[cell.at[0]][cell.at[1]] if g.ref else None)
    return (None, "the paper gives no number") if v is None else (float(v), "")


@dataclass(frozen=True)
class Outcome:
    a: Optional[float]
    b: Optional[float]  # for "best": the best cell of the grid
    rel: Optional[float]  # relative margin (positive: the claim's direction)
    status: str
    why: str


def outcome(claim: Claim, table: "Table", value: Value, variant: str, margin: Optional[float] = None) -> Outcome:
    """Evaluate one claim for one variant; ``margin`` overrides the claim's (0: any margin)."""
    need = claim.margin if margin is None else margin
    a, why = value(table, claim.a, claim.metric, variant)
    if claim.relation == "best":
        g = table.groups[claim.a.group]
        cells = [Cell("", group=claim.a.group, at=(i, j)) for i in range(len(table.grid_rows[1]))
                 for j in range(len(table.grid_cols[1]))]
        got = [value(table, c, claim.metric, variant) for c in cells]
        missing = [w for v, w in got if v is None]
        if a is None or missing:
            return Outcome(a, None, None, NOT_MEASURED, why or f"{len(missing)} cell(s) of {g.name}: {missing[0]}")
        b = min(v for v, _ in got)
        threshold = (1.0 + claim.within) * b
    else:
        b, why_b = value(table, claim.b, claim.metric, variant)
        if a is None or b is None:
            return Outcome(a, b, None, NOT_MEASURED, why or why_b)
        threshold = claim.factor * b
    rel = (threshold - a) / threshold if threshold > 0 else (0.0 if a == 0 else -math.inf)
    ok = rel > 0 if need == 0 and claim.relation == "<" else rel >= need
    if ok:
        return Outcome(a, b, rel, HELD, "")
    return Outcome(a, b, rel, NOT_HELD, "reversed" if rel < 0 else f"below the {need:.0%} margin")


def variants(matrix: "Matrix") -> List[str]:
    """Evaluation variants of the claimed tables, present here or absent, in matrix order."""
    claimed = [t for t in matrix.tables if any(c.table == t for c in matrix.claims)]
    out = [v for t in claimed for v in matrix.tables[t].variants]
    out += [a.variant for a in matrix.absent if a.owner in [f"table {t}" for t in claimed]]
    return list(dict.fromkeys(out)) or ["main"]


def claims_frame(matrix: "Matrix", records: Records, failed: Optional[Mapping[str, str]] = None,
                 tables: Optional[Sequence[str]] = None) -> pd.DataFrame:
    """One row per claim and variant: id, variant, table, a, b, metric, relation, the two values,
    the relative margin, the margin needed, status, why, the paper's two values and margin, source.

    ``tables`` keeps the claims on those tables (None or ``all``: every claim)."""
    records = records if isinstance(records, pd.DataFrame) else frame(records.values())
    ours = record_values(records, failed)
    absent = {(a.name, a.variant): a for a in matrix.absent if a.owner.startswith("table ")}
    keep = None if not tables or "all" in tables else set(tables)
    rows = []
    for variant in variants(matrix):
        for c in matrix.claims:
            if keep is not None and c.table not in keep:
                continue
            t = matrix.tables[c.table]
            got = outcome(c, t, ours, variant)
            why = got.why
            if got.status == NOT_MEASURED:
                paths = [t.blocks[t.rows[x.row].block].absent.get(variant) for x in (c.a, c.b) if x and x.row is not None]
                paths = [q for q in dict.fromkeys(paths) if q] or ([absent[(c.table, variant)].path]
                                                                   if (c.table, variant) in absent else [])
                if paths:
                    why = f"data absent: {' and '.join(paths)} not found"
            paper = outcome(c, t, paper_values, variant, margin=0.0)
            rows.append({
                "claim": c.id, "variant": variant, "table": c.table, "a": c.a.label,
                "b": c.b.label if c.b else "best cell", "metric": c.metric, "relation": c.describe(),
                "ours_a": got.a, "ours_b": got.b, "margin": got.rel, "needed": c.margin, "status": got.status,
                "why": why, "paper_a": paper.a, "paper_b": paper.b, "paper_margin": paper.rel,
                "paper_status": paper.status, "source": c.source,
            })
    return pd.DataFrame(rows, columns=CLAIM_COLUMNS)



def counts(df: pd.DataFrame) -> Dict[str, Dict[str, int]]:
    """variant -> {held, not held, not measured, total}."""
    out: Dict[str, Dict[str, int]] = {}
    for v, part in df.groupby("variant", sort=False):
        n = part["status"].value_counts()
        out[str(v)] = {s: int(n.get(s, 0)) for s in (HELD, NOT_HELD, NOT_MEASURED)} | {"total": len(part)}
    return out


def variant_labels(matrix: "Matrix") -> Dict[str, str]:
    """variant -> the label of its evaluation set when every claimed table uses one label."""
    seen: Dict[str, set] = {}
    for c in matrix.claims:
        for b in matrix.tables[c.table].blocks:
            for v, lab in b.labels.items():
                seen.setdefault(v, set()).add(lab)
    return {v: labs.pop() for v, labs in seen.items() if len(labs) == 1}
