"""experiments.yaml -> the experiment matrix: every evaluation run, every training it needs, every cell.

``expand(cfg)`` resolves networks, datasets, recipes and model aliases into ``RunConfig`` /
``TrainConfig`` keyword dicts. A run's id is :func:`gstereo.evaluate.run_id` of its config, so a run
shared by two tables (the k=10, c=1 cell of the ablation and the ``-gd`` row of KITTI 2015) exists
once. A training's id hashes its config with its ``init`` replaced by the id of the training it
starts from; its checkpoint lives at ``<results>/checkpoints/<id>/checkpoint.pt``.
"""

from __future__ import annotations

import copy
import dataclasses
import hashlib
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional, Sequence, Tuple

from ..errors import GStereoError
from ..evaluate import RunConfig, run_id
from ..training.loop import CHECKPOINT, TrainConfig
from ..networks import shipped
from ..metrics import split_key
from .claims import Claim, parse as parse_claims
from .config import Config, Key, data_root
from .schema import SPEC_RUN_KEYS

# network options that act only on hints (how they reach the volume, which channels, c's units):
# a training without hints gives the same weights whatever they are, so its id leaves them out
HINT_ONLY_OPTIONS = ("guide_mode", "guide_channels", "c_units")
# TrainConfig fields that do not change the trained weights (left out of the training id).
_TRAIN_NOT_HASHED = ("out", "device", "resume", "num_workers", "save_every", "threads", "progress", "log_every")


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


def _subst(obj: Any, mapping: Dict[str, str]) -> Any:
    if isinstance(obj, str):
        for k, v in mapping.items():
            obj = obj.replace("{" + k + "}", v)
        return obj
    if isinstance(obj, dict):
        return {_subst(k, mapping): _subst(v, mapping) for k, v in obj.items()}
    if isinstance(obj, list):
        return [_subst(v, mapping) for v in obj]
    return obj


class _Expander:
    def __init__(self, cfg: Config, profile: str, results_dir: Path, root: str, retrain: bool = False):
        self.cfg, self.profile, self.results_dir, self.root = cfg, profile, Path(results_dir), root
        self.retrain = retrain
        self.shipped: Dict[str, str] = dict(cfg.data.get("shipped") or {})
        self.shipped_trains: Dict[str, str] = {}
        self.weight_ids: Dict[str, str] = {}  # model alias -> weights id of its shipped weights
        self.notes: List[str] = []
        self.spec_paths: Dict[str, Tuple[Key, ...]] = {}  # dataset name -> first YAML entry using it
        self.pipeline_paths: Dict[str, Tuple[Key, ...]] = {}  # pipeline name -> first YAML entry
        d = cfg.data
        self.defaults = self._mapping(("defaults",), d.get("defaults") or {})
        self.run_fields = {f.name for f in dataclasses.fields(RunConfig)}
        self.train_fields = {f.name for f in dataclasses.fields(TrainConfig)}
        if self.run_fields is not None:
            for k in self.defaults:
                if k not in self.run_fields:
                    raise cfg.error(("defaults", k), f"unknown field {k!r} (not a RunConfig field)")
        self.networks = self._mapping(("networks",), d.get("networks") or {})
        self.datasets = self._mapping(("datasets",), d.get("datasets") or {})
        self.recipes = self._mapping(("recipes",), d.get("recipes") or {})
        self.models, self.model_src = self._expand_models()
        self.runs: Dict[str, Run] = {}
        self.trains: Dict[str, Train] = {}
        self.absent: Dict[Absent, None] = {}  # ordered set
        self._model_cache: Dict[str, Tuple[str, Dict[str, Any], Optional[str], Optional[str]]] = {}
        self._resolving: List[str] = []  # model aliases being resolved (init chains): a cycle is an error

    # ------------------------------------------------------------------ helpers
    def _mapping(self, path: Tuple[Key, ...], v: Any) -> Dict[str, Any]:
        if not isinstance(v, dict):
            raise self.cfg.error(path, f"must be a mapping, got {type(v).__name__}")
        return v

    def _need(self, path, entry: Dict[str, Any], key: str) -> Any:
        if not isinstance(entry, dict):
            raise self.cfg.error(path, f"must be a mapping, got {type(entry).__name__}")
        if key not in entry or entry[key] is None:
            raise self.cfg.error(path, f"missing field {key!r}")
        return entry[key]

    def _lookup(self, path, section: Dict[str, Any], name: Any, what: str) -> Any:
        import difflib

        if not isinstance(name, str) or name not in section:
            close = difflib.get_close_matches(str(name), list(section), n=1)
            hint = f" (did you mean {close[0]!r}?)" if close else ""
            raise self.cfg.error(path, f"unknown {what} {name!r}{hint}; known: {', '.join(section)}")
        return section[name]

    def _expand_models(self):
        raw = self._mapping(("models",), self.cfg.data.get("models") or {})
        nets = self.cfg.data.get("learned_nets") or []
        models, src = {}, {}
        for name, spec in raw.items():
            if "{net}" in name:
                for net in nets:
                    n = name.replace("{net}", net)
                    models[n], src[n] = _subst(spec, {"net": net}), ("models", name)
            else:
                models[name], src[name] = spec, ("models", name)
        return models, src

    # ------------------------------------------------------------------ datasets
    def eval_specs(self, path, alias: Any, missing: Optional[Dict[str, str]] = None) -> List[Dict[str, Any]]:
        """Specs of an evaluation alias that exist on this machine, each with a ``variant``
        (``missing`` collects variant -> the absent path of those left out)."""
        raw = self._lookup(path, self.datasets, alias, "dataset")
        specs = raw if isinstance(raw, list) else [raw]
        out = []
        for i, s in enumerate(specs):
            sp = ("datasets", alias, i) if isinstance(raw, list) else ("datasets", alias)
            s = self._spec(sp, s)
            s.setdefault("variant", "main")
            s.setdefault("label", s["dataset"])
            req = s.get("requires")
            if req is not None and not Path(req).exists():
                owner = f"{str(path[0]).rstrip('s')} {path[1]}" if len(path) > 1 else str(alias)
                self.absent[Absent(owner, s["variant"], s["label"], str(req))] = None
                if missing is not None:
                    missing.setdefault(s["variant"], str(req))
                continue
            out.append(s)
        return out

    def _spec(self, path, s: Any) -> Dict[str, Any]:
        self._need(path, s, "dataset")
        if "kwargs" in s and not isinstance(s["kwargs"], dict):
            raise self.cfg.error(path + ("kwargs",), "must be a mapping of constructor arguments")
        self.spec_paths.setdefault(s["dataset"], path + ("dataset",))
        return self.subst(copy.deepcopy(s))

    def subst(self, obj: Any) -> Any:
        """``{data_root}`` and ``{mono_dir}`` replaced in every string of ``obj``."""
        mono = _subst(str(self.cfg.data.get("mono_dir", "{data_root}/mono")), {"data_root": self.root})
        return _subst(obj, {"data_root": self.root, "mono_dir": mono})

    def train_spec(self, path, alias: Any) -> Dict[str, Any]:
        raw = self._lookup(path, self.datasets, alias, "dataset")
        if isinstance(raw, list):
            raise self.cfg.error(path, f"training dataset {alias!r} must be one spec, not a list")
        return self._spec(("datasets", alias), raw)

    # ------------------------------------------------------------------ models
    def model(self, path, alias: Any) -> Tuple[str, Dict[str, Any], Optional[str], Optional[str]]:
        """(pipeline, evaluation kwargs, weights path or None, training id or None) of a model alias."""
        spec = self._lookup(path, self.models, alias, "model")
        if alias in self._model_cache:
            return self._model_cache[alias]
        if alias in self._resolving:  # a training that starts (init) from itself, directly or not
            chain = self._resolving[self._resolving.index(alias):] + [alias]
            raise self.cfg.error(self.model_src[alias] + ("train", "init"), f"trainings start from each other in a "
                                 f"cycle: {' -> '.join(chain)}")
        self._resolving.append(alias)
        try:
            return self._resolve_model(path, alias, spec)
        finally:
            self._resolving.pop()

    def _resolve_model(self, path, alias: str, spec: Any) -> Tuple[str, Dict[str, Any], Optional[str], Optional[str]]:
        mp = self.model_src[alias]
        self._mapping(mp, spec)
        net = self._need(mp, spec, "net")
        nspec = self._lookup(mp + ("net",), self.networks, net, "network")
        pipeline = self._need(("networks", net), nspec, "pipeline")
        self.pipeline_paths.setdefault(pipeline, ("networks", net, "pipeline"))
        # a model's own kwargs / eval_kwargs go over its network's (e.g. another guide_mode)
        kwargs = {**(nspec.get("kwargs") or {}), **(spec.get("kwargs") or {})}
        ekw = {**kwargs, **(nspec.get("eval_kwargs") or {}), **(spec.get("eval_kwargs") or {})}
        if spec.get("weights"):
            out = (pipeline, ekw, self.subst(str(spec["weights"])), None)
        elif spec.get("train"):
            t = self._train(mp + ("train",), alias, net, pipeline, kwargs, spec["train"], register=False)
            name = self._shipped(alias, t)
            if name is not None:
                self.weight_ids[alias] = shipped.weights_id(name)
                out = (pipeline, ekw, str(shipped.path(name)), None)
            else:
                self.trains.setdefault(t.id, t)
                out = (pipeline, ekw, t.checkpoint, t.id)
        else:
            out = (pipeline, ekw, None, None)
        self._model_cache[alias] = out
        return out

    def _shipped(self, alias: str, t: Train) -> Optional[str]:
        """The shipped weights that stand for training ``t`` of ``alias`` (None: train it)."""
        name = self.shipped.get(alias)
        if name is None:  # another alias of a shipped training (an -avg baseline: its guide mode acts at evaluation only)
            return None if self.retrain else next(
                (n for n in self.shipped.values() if shipped.manifest().get(n, {}).get("train_id") == t.id), None)
        self.shipped_trains[alias] = t.id
        if self.retrain:
            return None
        made = shipped.manifest().get(name, {}).get("train_id")
        if made != t.id:
            why = "none are installed" if made is None else f"they were made by another training ({made}; the recipe changed?)"
            self.notes.append(f"{alias}: trained here, not taken from shipped weights {name}: {why}")
            return None
        return name

    def _train(self, path, alias, net, pipeline, kwargs, t: Any, register: bool = True) -> Train:
        self._mapping(path, t)
        ds = self.train_spec(path + ("dataset",), self._need(path, t, "dataset"))
        rname = self._need(path, t, "recipe")
        recipe = copy.deepcopy(self._lookup(path + ("recipe",), self.recipes, rname, "recipe"))
        recipe = self._mapping(("recipes", rname), recipe)
        recipe.update((recipe.pop("by_net", None) or {}).get(net, {}))
        recipe = _subst(recipe, {"net": net})
        guide = t.get("guide", "none")
        init, needs = None, None
        if t.get("init") is not None:
            _, _, init, needs = self.model(path + ("init",), t["init"])
            if init is None:
                raise self.cfg.error(path + ("init",), f"model {t['init']!r} has neither weights nor a training")
        dkw = dict(ds.get("kwargs") or {})
        if ds.get("scenes"):
            dkw["scenes"] = list(ds["scenes"])
        conf: Dict[str, Any] = {
            "model": pipeline, "model_kwargs": kwargs, "dataset": ds["dataset"], "data_root": ds.get("root"),
            "split": ds.get("split"), "dataset_kwargs": dkw, "guide": guide,
            "density": t.get("density"), **({"guidance": t["guidance"]} if "guidance" in t else {}),
            "k": float(self.defaults.get("k", 10.0)),
            "c": float(self.defaults.get("c", 1.0)), "seed": int(self.defaults.get("seed", 0)),
        }
        for k, v in recipe.items():
            if self.train_fields is not None and k not in self.train_fields:
                raise self.cfg.error(("recipes", rname, k), f"unknown field {k!r} (not a TrainConfig field)")
            conf[k] = v
        if "device" in self.defaults:
            conf.setdefault("device", self.defaults["device"])
        hashed = {k: v for k, v in conf.items() if k not in _TRAIN_NOT_HASHED}
        if guide == "none":  # the same weights whatever the network would do with hints
            hashed["model_kwargs"] = {k: v for k, v in kwargs.items() if k not in HINT_ONLY_OPTIONS}
        hashed["init"] = f"train:{needs}" if needs else (self.weight_ids.get(t["init"]) if init else None) or init
        tid = stable_hash(hashed)
        conf["out"] = str(self.results_dir / "checkpoints" / tid)
        conf["init"] = init
        conf["resume"] = True
        for where, fields in ((("recipes", rname), recipe), (path, conf)):  # the recipe's own values first
            try:
                TrainConfig(**fields)  # every rule of a training, the same as for `gstereo train`
            except GStereoError as e:
                raise self.cfg.error(where, f"{e} (recipe {rname!r})") from None
        job = Train(tid, alias, conf, needs)
        if register:
            self.trains.setdefault(tid, job)
        return job

    # ------------------------------------------------------------------ runs
    def run(self, path, spec: Dict[str, Any], alias: Any, guide: str, fusion: Optional[Dict[str, Any]],
            overrides: Optional[Dict[str, Any]] = None) -> str:
        pipeline, kwargs, weights, needs = self.model(path + ("model",), alias)
        conf: Dict[str, Any] = copy.deepcopy(self.defaults)
        conf.update({"dataset": spec["dataset"], "data_root": spec.get("root"), "split": spec.get("split"),
                     "scenes": spec.get("scenes"), "dataset_kwargs": dict(spec.get("kwargs") or {})})
        conf.update({k: spec[k] for k in SPEC_RUN_KEYS if k in spec})
        conf.update({"model": pipeline, "model_kwargs": kwargs, "weights": weights, "guide": guide,
                     "weights_id": f"train:{needs}" if needs else self.weight_ids.get(alias)})
        if fusion is not None:
            # the fusion baseline wraps the (unguided) network and takes the hints itself
            fkw = {k: v for k, v in fusion.items() if k not in ("name", "requires")}
            base = dict(kwargs, weights=weights) if weights else dict(kwargs)
            conf.update({"model": fusion["name"], "weights": None, "guide": "test",
                         "model_kwargs": dict(fkw, base=pipeline, **base)})
        for k, v in (overrides or {}).items():
            conf[k] = v
        if self.run_fields is not None:
            for k in conf:
                if k not in self.run_fields:
                    raise self.cfg.error(path, f"unknown run field {k!r} (not a RunConfig field)")
        try:
            rid = run_id(RunConfig(**conf))
        except GStereoError as e:
            raise self.cfg.error(path, str(e)) from None
        self.runs.setdefault(rid, Run(rid, conf, needs))
        return rid

    def table(self, name: str, t: Any) -> Table:
        p: Tuple[Key, ...] = ("tables", name)
        t = self._mapping(p, t)
        kind = t.get("kind", "rows")
        tab = Table(name, str(t.get("title", name)), str(t.get("label", "")), kind, headline=str(t.get("headline", "")))
        if kind == "grid":
            return self._grid(p, t, tab)
        if kind != "rows":
            raise self.cfg.error(p + ("kind",), f"kind must be 'rows' or 'grid', got {kind!r}")
        for i, c in enumerate(self._need(p, t, "columns")):
            if isinstance(c, dict):
                tab.columns.append((str(self._need(p + ("columns", i), c, "key")), str(c.get("header", c["key"]))))
            else:
                tab.columns.append((str(c), _header(str(c))))
        tab.flags = [str(f) for f in t.get("flags") or []]
        for b, blk in enumerate(self._need(p, t, "blocks")):
            bp = p + ("blocks", b)
            self._mapping(bp, blk)
            ev = blk.get("eval", t.get("eval"))
            if ev is None:
                raise self.cfg.error(bp, "missing field 'eval' (on the block or its table)")
            missing: Dict[str, str] = {}
            specs = self.eval_specs(bp + ("eval",) if "eval" in blk else p + ("eval",), ev, missing)
            block = Block(str(blk.get("name", "")), bool(blk.get("bold", True)),
                          {s["variant"]: s["label"] for s in specs}, missing)
            tab.blocks.append(block)
            for r, row in enumerate(self._need(bp, blk, "rows")):
                rp = bp + ("rows", r)
                self._mapping(rp, row)
                alias = self._need(rp, row, "model")
                ref = list(row.get("ref") or [])
                if ref and len(ref) != len(tab.columns):
                    raise self.cfg.error(rp + ("ref",), f"has {len(ref)} values for {len(tab.columns)} columns")
                flags = [int(bool(f)) for f in row.get("flags") or []]
                if flags and len(flags) != len(tab.flags):
                    raise self.cfg.error(rp + ("flags",), f"has {len(flags)} values for {len(tab.flags)} flag columns")
                guide = row.get("guide", self.defaults.get("guide", "none"))
                if guide not in ("none", "test"):
                    raise self.cfg.error(rp + ("guide",), f"guide must be 'none' or 'test', got {guide!r}")
                item = Row(str(self._need(rp, row, "name")), b, flags, ref)
                fusion = self._fusion(rp + ("fusion",), row.get("fusion"))
                if fusion is None or fusion.get("requires") is None or Path(fusion["requires"]).exists():
                    for s in specs:
                        item.runs[s["variant"]] = self.run(rp, s, alias, guide, fusion, row.get("run"))
                else:
                    # the YAML's own words (stable across machines), a {placeholder} named as the setting it is
                    raw = str(row["fusion"]["requires"])
                    named = re.sub(r"\{(\w+)\}", r"\1", raw)
                    item.missing = f"needs {named}{' (a path set in experiments.yaml)' if named != raw else ''}, absent here"
                tab.rows.append(item)
        return tab

    def _fusion(self, path, f: Any) -> Optional[Dict[str, Any]]:
        """A row's fusion baseline as ``{name, requires?, ...pipeline kwargs}`` (or None)."""
        if f is None:
            return None
        f = {"name": f} if isinstance(f, str) else self._mapping(path, f)
        self._need(path, f, "name")
        return self.subst(dict(f))

    def _grid(self, p, t: Dict[str, Any], tab: Table) -> Table:
        tab.metric = str(t.get("metric", "avg"))
        rows, cols = self._need(p, t, "rows"), self._need(p, t, "cols")
        tab.grid_rows = (str(self._need(p + ("rows",), rows, "param")), list(self._need(p + ("rows",), rows, "values")))
        tab.grid_cols = (str(self._need(p + ("cols",), cols, "param")), list(self._need(p + ("cols",), cols, "values")))
        specs = self.eval_specs(p + ("eval",), self._need(p, t, "eval"))
        tab.blocks.append(Block("", True, {s["variant"]: s["label"] for s in specs}))
        rparam, rvals = tab.grid_rows
        cparam, cvals = tab.grid_cols
        for g, grp in enumerate(self._need(p, t, "groups")):
            gp = p + ("groups", g)
            alias = self._need(gp, grp, "model")
            ref = grp.get("ref") or []
            if ref and (len(ref) != len(rvals) or any(len(line) != len(cvals) for line in ref)):
                raise self.cfg.error(gp + ("ref",), f"must be {len(rvals)} rows of {len(cvals)} values")
            gg = GridGroup(str(self._need(gp, grp, "name")), ref, grp.get("baseline_ref"))
            for s in specs:
                v = s["variant"]
                gg.baseline[v] = self.run(gp, s, alias, "none", None)
                gg.runs[v] = [[self.run(gp, s, alias, "test", None, {rparam: rv, cparam: cv}) for cv in cvals]
                              for rv in rvals]
            tab.groups.append(gg)
        return tab

    def figure(self, name: str, f: Any) -> Figure:
        p: Tuple[Key, ...] = ("figures", name)
        f = self._mapping(p, f)
        specs = self.eval_specs(p + ("eval",), self._need(p, f, "eval"))
        fig = Figure(name, str(f.get("title", name)), str(f.get("metric", "avg")), str(self._need(p, f, "param")),
                     [float(v) for v in self._need(p, f, "values")], {s["variant"]: s["label"] for s in specs})
        for i, s in enumerate(self._need(p, f, "series")):
            sp = p + ("series", i)
            ser = Series(str(self._need(sp, s, "name")))
            for spec in specs:
                ser.runs[spec["variant"]] = [
                    self.run(sp, spec, self._need(sp, s, "model"), s.get("guide", "test"), None,
                             dict(f.get("run") or {}, **{fig.param: v}))
                    for v in fig.values
                ]
            fig.series.append(ser)
        return fig


def _header(key: str) -> str:
    """Column header of a metric key: ``bad2`` -> ``>2``, ``avg`` -> ``avg.``, ``nog.bad2`` -> ``>2 NoG``."""
    region, m = split_key(key)
    h = f">{m[3:]}" if m.startswith("bad") else ("avg." if m == "avg" else m)
    return f"{h} {region.upper() if region != 'nog' else 'NoG'}" if region else h


def expand(
    cfg: Config,
    profile: str = "base",
    results_dir: Path = Path("results"),
    data_root_override: Optional[str] = None,
    retrain: bool = False,
) -> Matrix:
    """Every table and figure of ``cfg`` (already merged with its profile) as runs and trainings;
    ``retrain``: train the models that ``shipped:`` would take from the package's weights."""
    ex = _Expander(cfg, profile, results_dir, data_root(cfg, data_root_override), retrain)
    tables_raw = ex._mapping(("tables",), cfg.data.get("tables") or {})
    tables = {n: ex.table(n, t) for n, t in tables_raw.items()}
    figs_raw = ex._mapping(("figures",), cfg.data.get("figures") or {})
    figures = {n: ex.figure(n, f) for n, f in figs_raw.items()}
    return Matrix(profile, cfg.path, Path(results_dir), tables, figures, ex.runs, ex.trains,
                  {"dataset": ex.spec_paths, "model": ex.pipeline_paths}, list(ex.absent), parse_claims(cfg, tables),
                  ex.shipped, ex.shipped_trains, ex.notes, retrain, dict(cfg.data.get("expected") or {}),
                  dict(cfg.data.get("slurm") or {}))


def check_names(cfg: Config, matrix: Matrix) -> None:
    """Raise (naming the YAML entry) when a dataset or pipeline name is not registered."""
    import difflib

    from ..datasets import list_datasets
    from ..pipelines import list_pipelines

    known = {"dataset": list_datasets(), "model": list_pipelines()}
    used = {kind: dict(paths) for kind, paths in matrix.name_paths.items()}
    for run in matrix.runs.values():  # fusion baselines are pipelines too
        used["model"].setdefault(run.config["model"], ("models",))
    for kind, names in used.items():
        for name, path in names.items():
            if name not in known[kind]:
                close = difflib.get_close_matches(name, known[kind], n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise cfg.error(path, f"unknown {kind} {name!r}{hint}; registered: {', '.join(known[kind])}")


def load_matrix(
    config: Optional[str] = None,
    profile: Optional[str] = None,
    results_dir: Path = Path("results"),
    data_root_override: Optional[str] = None,
    check: bool = False,
    retrain: bool = False,
) -> Matrix:
    """Load experiments.yaml (``config`` or the default), apply ``profile``, expand; ``check`` also
    verifies that every dataset and pipeline name is registered. A ``data_root_override`` (``--data-root``)
    that is not a folder is an error, not a matrix whose real-data runs all drop out."""
    from .config import load_config, with_profile

    if data_root_override is not None and not Path(data_root_override).expanduser().is_dir():
        raise GStereoError(f"--data-root {data_root_override}: no such folder (it should hold the datasets, "
                           "e.g. kitti2015/, middlebury2014/, as the profile's paths expect)")

    raw = load_config(config)
    cfg, name = with_profile(raw, profile)
    m = expand(cfg, name, Path(results_dir), data_root_override, retrain)
    if check:
        check_names(cfg, m)
    return m
