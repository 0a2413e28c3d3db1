"""The schema of experiments.yaml: pydantic models (``extra="forbid"``) for every section, profiles
included, and the JSON Schema that editors use to complete and check the file.

:func:`validate` checks a merged file (after ``include:``) and raises one
:class:`~gstereo.errors.GStereoError` naming the file, the YAML path and what is allowed (with a
"did you mean" for a misspelt key). Field sets follow :mod:`.matrix` (its ``*_KEYS``), run fields
:class:`gstereo.evaluate.RunConfig` and recipe fields :class:`gstereo.training.loop.TrainConfig`, so
the schema cannot drift from what the expander accepts. ``gstereo schema`` prints the JSON Schema;
the published copy is ``experiments.schema.json`` beside this file.
"""

from __future__ import annotations

import dataclasses
import difflib
import functools
import json
import re
import typing
from pathlib import Path
from typing import Annotated, Any, Dict, List, Optional, Sequence, Tuple, Type, Union

from pydantic import AfterValidator, BaseModel, ConfigDict, ValidationError, create_model

from ..errors import GStereoError

# The keys of each section of an experiments file (the matrix expands them).
SPEC_KEYS = {"dataset", "root", "split", "scenes", "kwargs", "label", "variant", "requires"}
SPEC_RUN_KEYS = {"hints", "density", "thresholds", "max_disp", "noise", "outliers", "hint_kwargs"}
ROW_KEYS = {"name", "model", "guide", "fusion", "flags", "ref", "run"}
MODEL_KEYS = {"net", "weights", "train", "kwargs", "eval_kwargs"}
TRAIN_KEYS = {"dataset", "guide", "init", "recipe", "density", "guidance"}
NETWORK_KEYS = {"pipeline", "kwargs", "eval_kwargs"}

SCHEMA_FILE = Path(__file__).with_name("experiments.schema.json")
_METRIC = re.compile(r"((all|nog|noc|occ)\.)?(bad\d+(\.\d+)?|avg|d1)")
_CONFIG = ConfigDict(extra="forbid", strict=True)


def _metric(key: str) -> str:
    if not _METRIC.fullmatch(key):
        close = difflib.get_close_matches(key, ["avg", "d1", "bad2", "bad3", "nog.avg", "nog.bad2"], n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        raise ValueError(f"unknown metric {key!r}{hint}; metrics are badN (bad2, bad0.5, ...), avg, d1, "
                         "optionally prefixed by a region: all., nog., noc., occ.")
    return key


Metric = Annotated[str, AfterValidator(_metric)]
Number = float  # strict mode accepts int for float, never a string


def _listify(tp: Any) -> Any:
    """Dataclass annotations as YAML can write them: tuples become lists, everything optional."""
    origin = typing.get_origin(tp)
    if origin is tuple:
        return List[Any]
    if origin is Union:
        return Union[tuple(_listify(a) for a in typing.get_args(tp))]  # type: ignore[return-value]
    return tp


def _from_dataclass(name: str, cls: Any, extra: Optional[Dict[str, Any]] = None) -> Type[BaseModel]:
    hints = typing.get_type_hints(cls)
    fields: Dict[str, Any] = {f.name: (Optional[_listify(hints[f.name])], None) for f in dataclasses.fields(cls)}
    fields.update(extra or {})
    return create_model(name, __config__=_CONFIG, **fields)


def _section(name: str, keys: Sequence[str], typed: Dict[str, Any]) -> Type[BaseModel]:
    """A model whose fields are exactly ``keys``; those in ``typed`` get that type, the rest Any."""
    return create_model(name, __config__=_CONFIG, **{k: (Optional[typed.get(k, Any)], None) for k in sorted(keys)})


@functools.lru_cache(maxsize=1)
def build() -> Type[BaseModel]:
    """The model of a whole experiments file."""
    from ..evaluate import RunConfig
    from ..training.loop import TrainConfig
    from .launch.settings import ClusterSettings

    Run = _from_dataclass("RunFields", RunConfig)
    Recipe = _from_dataclass("Recipe", TrainConfig, {"by_net": (Optional[Dict[str, _from_dataclass("RecipeOverride", TrainConfig)]], None)})
    Str, Dict_ = str, Dict[str, Any]
    Spec = _section("DatasetSpec", SPEC_KEYS | SPEC_RUN_KEYS, {
        "dataset": Str, "root": Str, "split": Str, "scenes": List[str], "kwargs": Dict_, "label": Str,
        "variant": Str, "requires": Str, "hints": Str, "density": Number, "thresholds": List[Number],
        "max_disp": int, "noise": Number, "outliers": Number, "hint_kwargs": Dict_})
    Train = _section("Training", TRAIN_KEYS, {"dataset": Str, "guide": Str, "init": Str, "recipe": Str, "density": Number})
    Model = _section("Model", MODEL_KEYS, {"net": Str, "weights": Str, "train": Train, "kwargs": Dict_, "eval_kwargs": Dict_})
    Network = _section("Network", NETWORK_KEYS, {"pipeline": Str, "kwargs": Dict_, "eval_kwargs": Dict_})
    Fusion = create_model("Fusion", __config__=ConfigDict(extra="allow", strict=True), name=(str, ...), requires=(Optional[str], None))
    Row = _section("Row", ROW_KEYS, {"name": Str, "model": Str, "guide": Str, "fusion": Union[str, Fusion],
                                       "flags": List[Union[bool, int]], "ref": List[Optional[Number]], "run": Run})
    Block = _section("Block", ("name", "eval", "bold", "rows"), {"name": Str, "eval": Str, "bold": bool, "rows": List[Row]})
    Column = create_model("Column", __config__=_CONFIG, key=(Metric, ...), header=(Optional[str], None))
    Axis = create_model("GridAxis", __config__=_CONFIG, param=(str, ...), values=(List[Number], ...))
    Group = create_model("GridGroup", __config__=_CONFIG, name=(str, ...), model=(str, ...),
                         ref=(Optional[List[List[Optional[Number]]]], None), baseline_ref=(Optional[Number], None))
    Table = _section("Table", ("title", "label", "paper", "kind", "eval", "flags", "columns", "headline", "blocks", "metric", "rows", "cols", "groups"), {
        "title": Str, "label": Str, "paper": bool, "kind": typing.Literal["rows", "grid"], "eval": Str, "flags": List[str],
        "headline": Metric,
        "columns": List[Union[Metric, Column]], "blocks": List[Block], "metric": Metric, "rows": Axis, "cols": Axis,
        "groups": List[Group]})
    Series = create_model("Series", __config__=_CONFIG, name=(str, ...), model=(str, ...), guide=(Optional[str], None))
    Figure = _section("Figure", ("title", "eval", "metric", "param", "values", "run", "series"), {
        "title": Str, "eval": Str, "metric": Metric, "param": Str, "values": List[Number], "run": Run, "series": List[Series]})
    Claim = create_model(
        "Claim", __config__=_CONFIG, id=(str, ...), table=(str, ...), a=(str, ...), b=(Optional[str], None),
        metrics=(Optional[Union[typing.Literal["*"], List[str]]], None), blocks=(Optional[typing.Literal["*"]], None),
        relation=(typing.Literal["<", "best"], "<"), factor=(Number, 1.0), within=(Number, 0.0), margin=(Number, 0.02),
        source=(str, ...), **{"for": (Optional[Dict[str, List[Union[str, Number]]]], None)})
    Expected = create_model("Expected", __config__=_CONFIG, minutes=(Number, ...),
                            minutes_without_real=(Optional[Number], None), measured=(str, ...))
    sections = {
        "data_root": Str, "mono_dir": Str, "defaults": Run, "learned_nets": List[str], "networks": Dict[str, Network],
        "datasets": Dict[str, Union[Spec, List[Spec]]], "recipes": Dict[str, Recipe], "models": Dict[str, Model],
        "tables": Dict[str, Table], "figures": Dict[str, Figure], "claims": List[Claim],
        "shipped": Dict[str, str], "expected": Expected, "slurm": ClusterSettings,
    }
    Profile = _section("Profile", list(sections), sections)
    top = dict(sections, version=int, default_profile=Str, include=Str, profiles=Dict[str, Profile])
    return _section("ExperimentsFile", list(top), top)


def json_schema() -> Dict[str, Any]:
    """The JSON Schema of experiments.yaml (what ``experiments.schema.json`` holds)."""
    schema = build().model_json_schema()
    schema["$schema"] = "https://json-schema.org/draft/2020-12/schema"
    schema["title"] = "gstereo experiments.yaml"
    return schema


def write_json_schema(path: Path = SCHEMA_FILE) -> Path:
    from ..atomic import atomic_write_text

    return atomic_write_text(path, json.dumps(json_schema(), indent=1, sort_keys=True) + "\n")


# ----------------------------------------------------------------------------- error messages
def _walk(tp: Any, loc: Tuple[Any, ...]) -> Tuple[Tuple[Any, ...], Any]:
    """Follow pydantic's error location ``loc`` through the model ``tp``: (the YAML path without the
    union-member labels pydantic inserts, e.g. ``list[DatasetSpec]``; the type found there)."""
    path: List[Any] = []
    while loc:
        origin, args = typing.get_origin(tp), typing.get_args(tp)
        if origin is Annotated:
            tp = args[0]
            continue
        if origin is Union:
            members = [a for a in args if a is not type(None)]
            if len(members) == 1:
                tp = members[0]
                continue
            label, loc = str(loc[0]), loc[1:]
            named = [a for a in members if getattr(a, "__name__", None) == label]
            lists = [a for a in members if typing.get_origin(a) in (list, dict) and label.startswith(("list[", "dict["))]
            tp = (named or lists or [a for a in members if not (isinstance(a, type) and issubclass(a, BaseModel))] or members)[0]
            continue
        head, loc = loc[0], loc[1:]
        path.append(head)
        if isinstance(tp, type) and issubclass(tp, BaseModel):
            f = tp.model_fields.get(head) if isinstance(head, str) else None
            tp = f.annotation if f is not None else None
        elif origin in (list, dict):
            tp = args[-1]
        else:
            tp = None
    while typing.get_origin(tp) in (Annotated, Union):  # the model that holds a misspelt key
        members = [a for a in typing.get_args(tp) if isinstance(a, type) and issubclass(a, BaseModel)]
        tp = members[0] if members else typing.get_args(tp)[0]
    return tuple(path), tp


_WHAT = {"ExperimentsFile": "the top level", "Profile": "a profile", "RunFields": "run fields (RunConfig)",
         "Recipe": "a recipe (TrainConfig fields, by_net)", "RecipeOverride": "a by_net override (TrainConfig)",
         "DatasetSpec": "a dataset spec", "Training": "a training", "Model": "a model", "Network": "a network",
         "Row": "a row", "Block": "a block", "Table": "a table", "Figure": "a figure", "Series": "a series",
         "Column": "a column", "GridAxis": "a grid axis", "ClusterSettings": "the slurm block", "GridGroup": "a grid group", "Claim": "a claim", "Expected": "the expected time"}


_FLAT = ("RunFields", "Recipe", "RecipeOverride")


def _message(model: Type[BaseModel], err: Dict[str, Any]) -> Tuple[Tuple[Any, ...], str]:
    loc, _ = _walk(model, tuple(err["loc"]))
    if err["type"] == "extra_forbidden":
        key = str(loc[-1])
        _, holder = _walk(model, tuple(err["loc"])[:-1])
        is_model = isinstance(holder, type) and issubclass(holder, BaseModel)
        allowed = sorted(holder.model_fields) if is_model else []
        close = difflib.get_close_matches(key, allowed, n=1)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        what = f" in {_WHAT.get(holder.__name__, holder.__name__)}" if is_model else ""
        # flat field maps (run fields, recipes) name the field itself, entries with structure their own path
        at = loc if is_model and holder.__name__ in _FLAT else loc[:-1]
        return at, f"unknown field {key!r}{what}{hint}; allowed: {', '.join(allowed)}"
    msg = str(err["msg"]).removeprefix("Value error, ")
    got = err.get("input")
    return loc, f"{msg}, got {got!r}" if not isinstance(got, (dict, list)) and err["type"] != "value_error" else msg


def validate(data: Dict[str, Any], where) -> None:
    """Check a merged experiments file; ``where(path)`` turns a YAML path into ``"file: dotted.path"``.

    Raises:
        GStereoError: the first problem, e.g. ``experiments.yaml: profiles.cpu: unknown field
        'defaluts' (did you mean 'defaults'?); allowed: ...``.
    """
    model = build()
    try:
        model.model_validate(data)
    except ValidationError as e:
        errors = e.errors(include_url=False)
        # a value that fits no member of a union gives one error per member: report the most specific
        best = max(errors, key=lambda er: (er["type"] == "extra_forbidden", len(er["loc"])))
        loc, msg = _message(model, best)
        raise GStereoError(f"{where(loc)}: {msg}") from None
