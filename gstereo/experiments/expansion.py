"""experiments.yaml, merged with its profile and parsed into the schema's typed models -> the :class:`.Matrix`.

:func:`expand` resolves networks, datasets, recipes and model aliases into ``RunConfig`` / ``TrainConfig``
keyword dicts. The schema has checked every field by then (types, required keys, metric names); what is
checked here spans entries: a name that points into another section, an ``eval`` on the block or its
table, a ``ref`` as long as the columns, trainings that start from each other in a cycle, and the
RunConfig / TrainConfig rules, each error naming the YAML entry.
"""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

from pydantic import BaseModel

from ..errors import GStereoError, did_you_mean
from ..evaluate import RunConfig, run_id
from ..metrics import split_key
from ..networks import shipped
from ..training.loop import TrainConfig
from .claims import parse as parse_claims
from .config import Config, Key, data_root
from .matrix import Absent, Block, Figure, GridGroup, Matrix, Row, Run, Series, Table, Train, stable_hash
from .schema import SPEC_RUN_KEYS, validate

# network options that act only on hints (how they reach the volume, which channels, c's units):
# a training without hints gives the same weights whatever they are, so its id leaves them out
HINT_ONLY_OPTIONS = ("guide_mode", "guide_channels", "c_units")
# TrainConfig fields that do not change the trained weights (left out of the training id).
_TRAIN_NOT_HASHED = ("out", "device", "resume", "num_workers", "save_every", "threads", "progress", "log_every")

Path_ = Tuple[Key, ...]
Model = Tuple[str, Dict[str, Any], Optional[str], Optional[str]]  # pipeline, eval kwargs, weights, training id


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


def _given(entry: Optional[BaseModel]) -> Dict[str, Any]:
    """The fields an entry's YAML gives, as written."""
    return entry.model_dump(exclude_unset=True) if entry is not None else {}


def _lookup(cfg: Config, path: Path_, section: Dict[str, Any], name: str, what: str) -> Any:
    if name not in section:
        raise cfg.error(path, f"unknown {what} {name!r}{did_you_mean(name, section)}; known: {', '.join(section)}")
    return section[name]


def _header(key: str) -> str:
    """Column header of a metric key: ``bad2`` -> ``>2``, ``avg`` -> ``avg.``, ``nog.bad2`` -> ``>2 NoG``."""
    region, m = split_key(key)
    h = f">{m[3:]}" if m.startswith("bad") else ("avg." if m == "avg" else m)
    return f"{h} {region.upper() if region != 'nog' else 'NoG'}" if region else h


class _Expander:
    def __init__(self, cfg: Config, results_dir: Path, root: str, retrain: bool = False):
        self.cfg, self.results_dir, self.root, self.retrain = cfg, Path(results_dir), root, retrain
        self.file = f = validate(cfg.data, cfg.where, complete=True)
        self.defaults: Dict[str, Any] = _given(f.defaults)
        self.shipped: Dict[str, str] = dict(f.shipped)
        self.shipped_trains: Dict[str, str] = {}
        self.weight_ids: Dict[str, str] = {}  # model alias -> weights id of its shipped weights
        self.notes: List[str] = []
        self.spec_paths: Dict[str, Path_] = {}  # dataset name -> first YAML entry using it
        self.pipeline_paths: Dict[str, Path_] = {}  # pipeline name -> first YAML entry
        self.models: Dict[str, BaseModel] = {}
        self.model_src: Dict[str, Path_] = {}  # model alias -> its YAML entry (a {net} template's)
        for name, spec in f.models.items():
            for net in f.learned_nets if "{net}" in name else [None]:
                alias = name if net is None else name.replace("{net}", net)
                self.models[alias] = spec if net is None else type(spec).model_validate(
                    _subst(_given(spec), {"net": net}))
                self.model_src[alias] = ("models", name)
        self.runs: Dict[str, Run] = {}
        self.trains: Dict[str, Train] = {}
        self.absent: Dict[Absent, None] = {}  # ordered set
        self._model_cache: Dict[str, Model] = {}
        self._resolving: List[str] = []  # model aliases being resolved (init chains): a cycle is an error

    def subst(self, obj: Any) -> Any:
        """``{data_root}`` and ``{mono_dir}`` replaced in every string of ``obj``."""
        mono = _subst(self.file.mono_dir or "{data_root}/mono", {"data_root": self.root})
        return _subst(obj, {"data_root": self.root, "mono_dir": mono})

    # ------------------------------------------------------------------ datasets
    def _spec(self, path: Path_, spec: BaseModel) -> Dict[str, Any]:
        self.spec_paths.setdefault(spec.dataset, path + ("dataset",))
        s = self.subst({"variant": spec.variant, **_given(spec)})  # a given null stays (lidar: density null)
        s.setdefault("label", s["dataset"])
        return s

    def eval_specs(self, path: Path_, alias: str, missing: Optional[Dict[str, str]] = None) -> List[Dict[str, Any]]:
        """Specs of an evaluation alias that exist on this machine, each with its ``variant`` and
        ``label`` (``missing`` collects variant -> the absent path of those left out)."""
        raw = _lookup(self.cfg, path, self.file.datasets, alias, "dataset")
        out = []
        for i, spec in enumerate(raw if isinstance(raw, list) else [raw]):
            s = self._spec(("datasets", alias) + ((i,) if isinstance(raw, list) else ()), spec)
            req = s.get("requires")
            if req is not None and not Path(req).exists():
                owner = f"{str(path[0]).rstrip('s')} {path[1]}" if len(path) > 1 else alias
                self.absent[Absent(owner, s["variant"], s["label"], req)] = None
                if missing is not None:
                    missing.setdefault(s["variant"], req)
                continue
            out.append(s)
        return out

    def train_spec(self, path: Path_, alias: str) -> Dict[str, Any]:
        raw = _lookup(self.cfg, path, self.file.datasets, alias, "dataset")
        if isinstance(raw, list):
            raise self.cfg.error(path, f"training dataset {alias!r} must be one spec, not a list")
        return self._spec(("datasets", alias), raw)

    # ------------------------------------------------------------------ models
    def model(self, path: Path_, alias: str) -> Model:
        """(pipeline, evaluation kwargs, weights path or None, training id or None) of a model alias."""
        spec = _lookup(self.cfg, path, self.models, alias, "model")
        if alias in self._model_cache:
            return self._model_cache[alias]
        if alias in self._resolving:  # a training that starts (init) from itself, directly or not
            chain = self._resolving[self._resolving.index(alias):] + [alias]
            raise self.cfg.error(self.model_src[alias] + ("train", "init"), f"trainings start from each other in a "
                                 f"cycle: {' -> '.join(chain)}")
        self._resolving.append(alias)
        try:
            self._model_cache[alias] = out = self._resolve_model(alias, spec)
            return out
        finally:
            self._resolving.pop()

    def _resolve_model(self, alias: str, spec: BaseModel) -> Model:
        mp = self.model_src[alias]
        net = _lookup(self.cfg, mp + ("net",), self.file.networks, spec.net, "network")
        self.pipeline_paths.setdefault(net.pipeline, ("networks", spec.net, "pipeline"))
        # a model's own kwargs / eval_kwargs go over its network's (e.g. another guide_mode)
        kwargs = {**(net.kwargs or {}), **(spec.kwargs or {})}
        ekw = {**kwargs, **(net.eval_kwargs or {}), **(spec.eval_kwargs or {})}
        if spec.weights:
            return net.pipeline, ekw, self.subst(spec.weights), None
        if spec.train is None:
            return net.pipeline, ekw, None, None
        t = self._train(mp + ("train",), alias, spec.net, net.pipeline, kwargs, spec.train)
        name = self._shipped(alias, t)
        if name is not None:
            self.weight_ids[alias] = shipped.weights_id(name)
            return net.pipeline, ekw, str(shipped.path(name)), None
        self.trains.setdefault(t.id, t)
        return net.pipeline, ekw, t.checkpoint, t.id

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

    def _train(self, path: Path_, alias: str, net: str, pipeline: str, kwargs: Dict[str, Any], t: BaseModel) -> Train:
        ds = self.train_spec(path + ("dataset",), t.dataset)
        recipe = _given(_lookup(self.cfg, path + ("recipe",), self.file.recipes, t.recipe, "recipe"))
        by_net = (recipe.pop("by_net", None) or {}).get(net, {})
        recipe = _subst({**recipe, **by_net}, {"net": net})
        init, needs = None, None
        if t.init is not None:
            _, _, init, needs = self.model(path + ("init",), t.init)
            if init is None:
                raise self.cfg.error(path + ("init",), f"model {t.init!r} has neither weights nor a training")
        dkw = dict(ds.get("kwargs") or {}, **({"scenes": list(ds["scenes"])} if ds.get("scenes") else {}))
        conf: Dict[str, Any] = {
            "model": pipeline, "model_kwargs": kwargs, "dataset": ds["dataset"], "data_root": ds.get("root"),
            "split": ds.get("split"), "dataset_kwargs": dkw, "guide": t.guide, "density": t.density,
            **({"guidance": t.guidance} if t.guidance is not None else {}),
            "k": float(self.defaults.get("k", 10.0)), "c": float(self.defaults.get("c", 1.0)),
            "seed": int(self.defaults.get("seed", 0)), **recipe,
        }
        if "device" in self.defaults:
            conf.setdefault("device", self.defaults["device"])
        hashed = {k: v for k, v in conf.items() if k not in _TRAIN_NOT_HASHED}
        if t.guide == "none":  # the same weights whatever the network would do with hints
            hashed["model_kwargs"] = {k: v for k, v in kwargs.items() if k not in HINT_ONLY_OPTIONS}
        hashed["init"] = f"train:{needs}" if needs else (self.weight_ids.get(t.init) if init else None) or init
        tid = stable_hash(hashed)
        conf.update(out=str(self.results_dir / "checkpoints" / tid), init=init, resume=True)
        for where, fields in ((("recipes", t.recipe), recipe), (path, conf)):  # the recipe's own values first
            try:
                TrainConfig(**fields)  # every rule of a training, the same as for `gstereo train`
            except GStereoError as e:
                raise self.cfg.error(where, f"{e} (recipe {t.recipe!r})") from None
        return Train(tid, alias, conf, needs)

    # ------------------------------------------------------------------ runs
    def run(self, path: Path_, spec: Dict[str, Any], alias: str, guide: str, fusion: Optional[Dict[str, Any]] = None,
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
        conf.update(overrides or {})
        try:
            rid = run_id(RunConfig(**conf))
        except GStereoError as e:
            raise self.cfg.error(path, str(e)) from None
        self.runs.setdefault(rid, Run(rid, conf, needs))
        return rid

    def table(self, name: str, t: BaseModel) -> Table:
        p: Path_ = ("tables", name)
        tab = Table(name, t.title or name, t.label, t.kind, headline=t.headline)
        if t.kind == "grid":
            return self._grid(p, t, tab)
        tab.columns = [(c, _header(c)) if isinstance(c, str) else (c.key, c.header or c.key) for c in t.columns]
        tab.flags = list(t.flags)
        for b, blk in enumerate(t.blocks):
            bp = p + ("blocks", b)
            if (blk.eval or t.eval) is None:
                raise self.cfg.error(bp, "missing field 'eval' (on the block or its table)")
            missing: Dict[str, str] = {}
            specs = self.eval_specs(bp + ("eval",) if blk.eval else p + ("eval",), blk.eval or t.eval, missing)
            tab.blocks.append(Block(blk.name, blk.bold, {s["variant"]: s["label"] for s in specs}, missing))
            for r, row in enumerate(blk.rows):
                tab.rows.append(self._row(bp + ("rows", r), row, b, tab, specs))
        return tab

    def _row(self, rp: Path_, row: BaseModel, block: int, tab: Table, specs: List[Dict[str, Any]]) -> Row:
        ref, flags = list(row.ref or []), [int(bool(f)) for f in row.flags or []]
        if ref and len(ref) != len(tab.columns):
            raise self.cfg.error(rp + ("ref",), f"has {len(ref)} values for {len(tab.columns)} columns")
        if flags and len(flags) != len(tab.flags):
            raise self.cfg.error(rp + ("flags",), f"has {len(flags)} values for {len(tab.flags)} flag columns")
        item = Row(row.name, block, flags, ref)
        fusion = row.fusion if row.fusion is None or isinstance(row.fusion, str) else _given(row.fusion)
        fusion = self.subst({"name": fusion} if isinstance(fusion, str) else fusion)
        if fusion is None or fusion.get("requires") is None or Path(fusion["requires"]).exists():
            guide = row.guide or self.defaults.get("guide", "none")
            for s in specs:
                item.runs[s["variant"]] = self.run(rp, s, row.model, guide, fusion, _given(row.run))
        else:
            # the YAML's own words (stable across machines), a {placeholder} named as the setting it is
            raw = str(row.fusion.requires)
            named = re.sub(r"\{(\w+)\}", r"\1", raw)
            item.missing = f"needs {named}{' (a path set in experiments.yaml)' if named != raw else ''}, absent here"
        return item

    def _grid(self, p: Path_, t: BaseModel, tab: Table) -> Table:
        tab.metric = t.metric
        tab.grid_rows, tab.grid_cols = (t.rows.param, list(t.rows.values)), (t.cols.param, list(t.cols.values))
        specs = self.eval_specs(p + ("eval",), t.eval)
        tab.blocks.append(Block("", True, {s["variant"]: s["label"] for s in specs}))
        (rparam, rvals), (cparam, cvals) = tab.grid_rows, tab.grid_cols
        for g, grp in enumerate(t.groups):
            gp = p + ("groups", g)
            ref = grp.ref or []
            if ref and (len(ref) != len(rvals) or any(len(line) != len(cvals) for line in ref)):
                raise self.cfg.error(gp + ("ref",), f"must be {len(rvals)} rows of {len(cvals)} values")
            gg = GridGroup(grp.name, ref, grp.baseline_ref)
            for s in specs:
                v = s["variant"]
                gg.baseline[v] = self.run(gp, s, grp.model, "none")
                gg.runs[v] = [[self.run(gp, s, grp.model, "test", None, {rparam: rv, cparam: cv}) for cv in cvals]
                              for rv in rvals]
            tab.groups.append(gg)
        return tab

    def figure(self, name: str, f: BaseModel) -> Figure:
        p: Path_ = ("figures", name)
        specs = self.eval_specs(p + ("eval",), f.eval)
        fig = Figure(name, f.title or name, f.metric, f.param, [float(v) for v in f.values],
                     {s["variant"]: s["label"] for s in specs})
        for i, s in enumerate(f.series):
            ser = Series(s.name)
            for spec in specs:
                ser.runs[spec["variant"]] = [self.run(p + ("series", i), spec, s.model, s.guide or "test", None,
                                                      dict(_given(f.run), **{fig.param: v})) for v in fig.values]
            fig.series.append(ser)
        return fig


def expand(
    cfg: Config,
    profile: str = "base",
    results_dir: Path = Path("results"),
    data_root_override: Optional[str] = None,
    retrain: bool = False,
) -> Matrix:
    """Every table and figure of ``cfg`` (already merged with its profile) as runs and trainings;
    ``retrain``: train the models that ``shipped:`` would take from the package's weights."""
    ex = _Expander(cfg, results_dir, data_root(cfg, data_root_override), retrain)
    tables = {n: ex.table(n, t) for n, t in ex.file.tables.items()}
    figures = {n: ex.figure(n, f) for n, f in ex.file.figures.items()}
    return Matrix(profile, cfg.path, Path(results_dir), tables, figures, ex.runs, ex.trains,
                  {"dataset": ex.spec_paths, "model": ex.pipeline_paths}, list(ex.absent), parse_claims(cfg, tables),
                  ex.shipped, ex.shipped_trains, ex.notes, retrain, _given(ex.file.expected), _given(ex.file.slurm))


def check_names(cfg: Config, matrix: Matrix) -> None:
    """Raise (naming the YAML entry) when a dataset or pipeline name is not registered."""
    from ..datasets import list_datasets
    from ..pipelines import list_pipelines

    known = {"dataset": list_datasets(), "model": list_pipelines()}
    used = {kind: dict(paths) for kind, paths in matrix.name_paths.items()}
    for run in matrix.runs.values():  # fusion baselines are pipelines too
        used["model"].setdefault(run.config["model"], ("models",))
    for kind, names in used.items():
        for name, path in names.items():
            if name not in known[kind]:
                raise cfg.error(path, f"unknown {kind} {name!r}{did_you_mean(name, known[kind])}; "
                                      f"registered: {', '.join(known[kind])}")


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

    cfg, name = with_profile(load_config(config), profile)
    m = expand(cfg, name, Path(results_dir), data_root_override, retrain)
    if check:
        check_names(cfg, m)
    return m
