"""The experiment matrix: every evaluation run, every training it needs, every table cell and figure
point (what :func:`.expansion.expand` makes of experiments.yaml), and what launchers, the runner and
the report ask of it (which runs a table needs, which trainings come first, what a run reads from disk).

A run's id is :func:`gstereo.evaluate.run_id` of its config, so a run shared by two tables (the k=10,
c=1 cell of the ablation and the ``-gd`` row of KITTI 2015) exists once. A training's id hashes its
config with its ``init`` replaced by the id of the training it starts from; its checkpoint lives at
``<results>/checkpoints/<id>/checkpoint.pt``.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

from ..errors import GStereoError
from ..training.loop import CHECKPOINT
from .claims import Claim
from .config import Key


@dataclass(frozen=True)
class Train:
    """One training job: ``config`` = TrainConfig kwargs (``init`` a checkpoint path or None)."""

    id: str
    model: str
    config: Dict[str, Any]
    needs: Optional[str] = None  # id of the training whose checkpoint is ``config["init"]``

    @property
    def checkpoint(self) -> str:
        return str(Path(self.config["out"]) / CHECKPOINT)


@dataclass(frozen=True)
class Absent:
    """An evaluation set of a table or figure left out because the path its ``requires:`` names is absent."""

    owner: str  # "table kitti15", "figure density"
    variant: str
    label: str
    path: str

    @property
    def name(self) -> str:
        """The table or figure's name (``kitti15``)."""
        return self.owner.split(" ", 1)[1]

    @property
    def why(self) -> str:
        return f"{self.variant} ({self.label}): {self.path} not found"


@dataclass(frozen=True)
class Run:
    """One evaluation run: ``config`` = RunConfig kwargs; ``needs`` = training that makes its weights."""

    id: str
    config: Dict[str, Any]
    needs: Optional[str] = None


@dataclass
class Row:
    name: str
    block: int
    flags: List[int]
    ref: List[Optional[float]]
    runs: Dict[str, str] = field(default_factory=dict)  # variant -> run id
    missing: str = ""  # why the row has no runs here (an input that `requires:` names is absent)


@dataclass
class Block:
    name: str
    bold: bool  # bold the best value per column inside this block (the paper skips some blocks)
    labels: Dict[str, str]  # variant -> label of the evaluation set
    absent: Dict[str, str] = field(default_factory=dict)  # variant -> the missing path that leaves it out


@dataclass
class GridGroup:
    name: str
    ref: List[List[float]]
    baseline_ref: Optional[float]
    runs: Dict[str, List[List[str]]] = field(default_factory=dict)  # variant -> [row][col] run id
    baseline: Dict[str, str] = field(default_factory=dict)  # variant -> run id without guide


@dataclass
class Table:
    name: str
    title: str
    label: str
    kind: str  # "rows" or "grid"
    columns: List[Tuple[str, str]] = field(default_factory=list)  # (metric key, header)
    flags: List[str] = field(default_factory=list)
    blocks: List[Block] = field(default_factory=list)
    rows: List[Row] = field(default_factory=list)
    metric: str = "avg"
    headline: str = ""  # the table's reference metric (the claims' "headline")
    grid_rows: Tuple[str, List[float]] = ("c", [])
    grid_cols: Tuple[str, List[float]] = ("k", [])
    groups: List[GridGroup] = field(default_factory=list)

    @property
    def variants(self) -> List[str]:
        out: List[str] = []
        for b in self.blocks:
            out += [v for v in b.labels if v not in out]
        return out

    def run_ids(self) -> List[str]:
        ids = [r for row in self.rows for r in row.runs.values()]
        for g in self.groups:
            ids += [i for grid in g.runs.values() for line in grid for i in line] + list(g.baseline.values())
        return ids


@dataclass
class Series:
    name: str
    runs: Dict[str, List[str]] = field(default_factory=dict)  # variant -> run id per x value


@dataclass
class Figure:
    name: str
    title: str
    metric: str
    param: str
    values: List[float]
    labels: Dict[str, str]
    series: List[Series] = field(default_factory=list)

    def run_ids(self) -> List[str]:
        return [i for s in self.series for ids in s.runs.values() for i in ids]


@dataclass
class Matrix:
    profile: str
    config_path: Path
    results_dir: Path
    tables: Dict[str, Table]
    figures: Dict[str, Figure]
    runs: Dict[str, Run]
    trains: Dict[str, Train]
    name_paths: Dict[str, Dict[str, Tuple[Key, ...]]] = field(default_factory=dict)  # for check_names
    absent: List[Absent] = field(default_factory=list)  # evaluation sets skipped: data absent here
    claims: List[Claim] = field(default_factory=list)  # the paper's claims on these tables (claims.py)
    shipped: Dict[str, str] = field(default_factory=dict)  # model alias -> shipped weights it may use
    shipped_trains: Dict[str, str] = field(default_factory=dict)  # model alias -> the training they stand for
    notes: List[str] = field(default_factory=list)  # what the plan should say (shipped weights not used, ...)
    retrain: bool = False  # the shipped weights' trainings are run (--retrain)
    expected: Dict[str, Any] = field(default_factory=dict)  # the profile's measured time (`expected:`)
    slurm: Dict[str, Any] = field(default_factory=dict)  # cluster settings (`slurm:`, launch/settings.py)

    def select(self, names: Sequence[str]) -> List[str]:
        """Run ids of the named tables / figures (``all``: everything), in matrix order."""
        if not names or "all" in names:
            names = list(self.tables) + list(self.figures)
        ids: List[str] = []
        for n in names:
            if n in self.tables:
                ids += self.tables[n].run_ids()
            elif n in self.figures:
                ids += self.figures[n].run_ids()
            else:
                raise GStereoError(
                    f"unknown table {n!r}; known: {', '.join(list(self.tables) + list(self.figures))}, all"
                )
        return list(dict.fromkeys(ids))

    def trains_for(self, run_ids: Sequence[str]) -> List[str]:
        """Trainings the runs need, dependencies first."""
        out: List[str] = []
        for rid in run_ids:
            chain, t = [], self.runs[rid].needs
            while t is not None:
                chain.append(t)
                t = self.trains[t].needs
            out += [t for t in reversed(chain) if t not in out]
        return out

    def inputs(self, rid: str) -> List[Tuple[str, str]]:
        """``(what, path)`` of everything a run and the trainings before it read from disk: data roots,
        a hint folder, weights or init checkpoints that no training of the matrix makes."""
        cfg, out = self.runs[rid].config, []
        if cfg.get("data_root"):
            out.append((f"{cfg['dataset']} data", str(cfg["data_root"])))
        if (cfg.get("hint_kwargs") or {}).get("dir"):
            out.append(("hints", str(cfg["hint_kwargs"]["dir"])))
        if cfg.get("weights") and self.runs[rid].needs is None:
            out.append(("weights", str(cfg["weights"])))
        for tid in self.trains_for([rid]):
            t = self.trains[tid]
            if t.config.get("data_root"):
                out.append((f"{t.config['dataset']} training data", str(t.config["data_root"])))
            if t.config.get("init") and t.needs is None:
                out.append(("init weights", str(t.config["init"])))
        return out

    def missing(self, rid: str) -> List[str]:
        """The paths of :meth:`inputs` that do not exist here."""
        return [p for _, p in self.inputs(rid) if not Path(p).exists()]

    def owners(self) -> Dict[str, List[str]]:
        """Run id -> the tables / figures (``"table kitti15"``) it belongs to, in matrix order."""
        out: Dict[str, List[str]] = {}
        for kind, items in (("table", self.tables), ("figure", self.figures)):
            for name, item in items.items():
                for rid in dict.fromkeys(item.run_ids()):
                    out.setdefault(rid, []).append(f"{kind} {name}")
        return out

    def root(self, rid: str) -> str:
        """The first training of a run's dependency chain (the run itself when it needs none)."""
        t = self.runs[rid].needs
        if t is None:
            return rid
        while self.trains[t].needs is not None:
            t = self.trains[t].needs
        return t


def stable_hash(obj: Any) -> str:
    """12-hex sha256 of a JSON-serialisable object (keys sorted)."""
    return hashlib.sha256(json.dumps(obj, sort_keys=True, default=str).encode()).hexdigest()[:12]
