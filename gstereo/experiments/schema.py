"""The schema of experiments.yaml: pydantic models (``extra="forbid"``) for every section, profiles
included, and the JSON Schema that editors use to complete and check the file.

:func:`validate` checks a file as written (a profile may give part of an entry) and, with
``complete=True``, parses a merged one (profile applied) into typed models whose required fields are
there and whose defaults are filled, which :mod:`.expansion` expands without checking them again. It
raises one
:class:`~gstereo.errors.GStereoError` naming the file, the YAML path and what is allowed (with a
"did you mean" for a misspelt key). Run fields follow :class:`gstereo.evaluate.RunConfig` and recipe
fields :class:`gstereo.training.loop.TrainConfig`, so the schema cannot drift from what runs accept.
``gstereo schema`` prints the JSON Schema; the published copy is ``experiments.schema.json`` beside
this file.
"""

from __future__ import annotations

import dataclasses
import functools
import json
import re
import typing
from pathlib import Path
from typing import Annotated, Any, Dict, List, Optional, Sequence, Tuple, Type, Union

from pydantic import (AfterValidator, BaseModel, ConfigDict, PlainValidator, ValidationError, WithJsonSchema, create_model,
                      model_validator)
from pydantic_core import PydanticCustomError

from ..errors import GStereoError, did_you_mean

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
        hint = did_you_mean(key, ["avg", "d1", "bad2", "bad3", "nog.avg", "nog.bad2"])
        raise ValueError(f"unknown metric {key!r}{hint}; metrics are badN (bad2, bad0.5, ...), avg, d1, "
                         "optionally prefixed by a region: all., nog., noc., occ.")
    return key


Metric = Annotated[str, AfterValidator(_metric)]


def _number(x: Any) -> Any:
    if isinstance(x, bool) or not isinstance(x, (int, float)):
        raise PydanticCustomError("float_type", "Input should be a valid number")
    return x


# a number, never a string or a bool, kept as written (10 stays 10: run ids hash it as given)
Number = Annotated[Any, PlainValidator(_number), WithJsonSchema({"type": "number"})]


def _listify(tp: Any) -> Any:
    """Dataclass annotations as YAML can write them: tuples become lists, floats numbers as written."""
    origin = typing.get_origin(tp)
    if tp is float:
        return Number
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


def _section(name: str, keys: Sequence[str], typed: Dict[str, Any], required: Sequence[str] = (),
             defaults: Optional[Dict[str, Any]] = None, check: Any = None) -> Type[BaseModel]:
    """A model whose fields are exactly ``keys``; those in ``typed`` get that type, the rest Any; those in
    ``required`` must be given, the rest default to ``defaults`` (else None); ``check`` validates the whole."""
    fields = {k: (typed.get(k, Any), ...) if k in required else (Optional[typed.get(k, Any)], (defaults or {}).get(k))
              for k in sorted(keys)}
    validators = {"check": model_validator(mode="after")(check)} if check is not None else None
    return create_model(name, __config__=_CONFIG, __validators__=validators, **fields)


def _table_kind_fields(table: BaseModel) -> BaseModel:
    """A rows table needs its columns and blocks, a grid table its axes, evaluation set and groups."""
    need = ("columns", "blocks") if table.kind == "rows" else ("eval", "rows", "cols", "groups")
    missing = [k for k in need if getattr(table, k) is None]
    if missing:
        raise ValueError(f"missing field {missing[0]!r}")
    return table


@functools.lru_cache(maxsize=2)
def build(complete: bool = False) -> Type[BaseModel]:
    """The model of a whole experiments file: as written (``complete=False``: a profile may give part of
    an entry) or merged with its profile (``complete``: every required field given, defaults filled)."""
    from ..evaluate import RunConfig
    from ..training.loop import TrainConfig
    from .launch.settings import ClusterSettings

    def need(*keys: str) -> Sequence[str]:
        return keys if complete else ()

    def fill(**values: Any) -> Optional[Dict[str, Any]]:
        return values if complete else None

    run_fields = [f.name for f in dataclasses.fields(RunConfig)]

    def run_field(key: str) -> str:  # a grid axis or figure parameter
        if key not in run_fields:
            raise ValueError(f"unknown run field {key!r}{did_you_mean(key, run_fields)}; "
                             f"run fields (RunConfig): {', '.join(run_fields)}")
        return key

    RunField = Annotated[str, AfterValidator(run_field)]

    Run = _from_dataclass("RunFields", RunConfig)
    Recipe = _from_dataclass("Recipe", TrainConfig, {"by_net": (Optional[Dict[str, _from_dataclass("RecipeOverride", TrainConfig)]], None)})
    Str, Dict_ = str, Dict[str, Any]
    Spec = _section("DatasetSpec", SPEC_KEYS | SPEC_RUN_KEYS, {
        "dataset": Str, "root": Str, "split": Str, "scenes": List[str], "kwargs": Dict_, "label": Str,
        "variant": Str, "requires": Str, "hints": Str, "density": Number, "thresholds": List[Number],
        "max_disp": int, "noise": Number, "outliers": Number, "hint_kwargs": Dict_}, need("dataset"), fill(variant="main"))
    Train = _section("Training", TRAIN_KEYS, {"dataset": Str, "guide": Str, "init": Str, "recipe": Str, "density": Number},
                     need("dataset", "recipe"), fill(guide="none"))
    Model = _section("Model", MODEL_KEYS, {"net": Str, "weights": Str, "train": Train, "kwargs": Dict_, "eval_kwargs": Dict_},
                     need("net"))
    Network = _section("Network", NETWORK_KEYS, {"pipeline": Str, "kwargs": Dict_, "eval_kwargs": Dict_}, need("pipeline"))
    Fusion = create_model("Fusion", __config__=ConfigDict(extra="allow", strict=True), name=(str, ...), requires=(Optional[str], None))
    Row = _section("Row", ROW_KEYS, {"name": Str, "model": Str, "guide": typing.Literal["none", "test"],
                                     "fusion": Union[str, Fusion], "flags": List[Union[bool, int]],
                                     "ref": List[Optional[Number]], "run": Run}, need("name", "model"))
    Block = _section("Block", ("name", "eval", "bold", "rows"), {"name": Str, "eval": Str, "bold": bool, "rows": List[Row]},
                     need("rows"), fill(name="", bold=True))
    Column = create_model("Column", __config__=_CONFIG, key=(Metric, ...), header=(Optional[str], None))
    Axis = create_model("GridAxis", __config__=_CONFIG, param=(RunField, ...), values=(List[Number], ...))
    Group = create_model("GridGroup", __config__=_CONFIG, name=(str, ...), model=(str, ...),
                         ref=(Optional[List[List[Optional[Number]]]], None), baseline_ref=(Optional[Number], None))
    Table = _section("Table", ("title", "label", "paper", "kind", "eval", "flags", "columns", "headline", "blocks", "metric", "rows", "cols", "groups"), {
        "title": Str, "label": Str, "paper": bool, "kind": typing.Literal["rows", "grid"], "eval": Str, "flags": List[str],
        "headline": Metric,
        "columns": List[Union[Metric, Column]], "blocks": List[Block], "metric": Metric, "rows": Axis, "cols": Axis,
        "groups": List[Group]}, (), fill(kind="rows", label="", headline="", metric="avg", flags=[]),
        _table_kind_fields if complete else None)
    Series = create_model("Series", __config__=_CONFIG, name=(str, ...), model=(str, ...), guide=(Optional[str], None))
    Figure = _section("Figure", ("title", "eval", "metric", "param", "values", "run", "series"), {
        "title": Str, "eval": Str, "metric": Metric, "param": RunField, "values": List[Number], "run": Run, "series": List[Series]},
        need("eval", "param", "values", "series"), fill(metric="avg"))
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
    return _section("ExperimentsFile", list(top), top, (), fill(defaults={}, learned_nets=[], networks={}, datasets={},
                    recipes={}, models={}, tables={}, figures={}, claims=[], shipped={}))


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
        hint = did_you_mean(key, allowed)
        what = f" in {_WHAT.get(holder.__name__, holder.__name__)}" if is_model else ""
        # flat field maps (run fields, recipes) name the field itself, entries with structure their own path
        at = loc if is_model and holder.__name__ in _FLAT else loc[:-1]
        return at, f"unknown field {key!r}{what}{hint}; allowed: {', '.join(allowed)}"
    if err["type"] == "missing":
        return loc[:-1], f"missing field {loc[-1]!r}"
    msg = str(err["msg"]).removeprefix("Value error, ")
    got = err.get("input")
    return loc, f"{msg}, got {got!r}" if not isinstance(got, (dict, list)) and err["type"] != "value_error" else msg


def validate(data: Dict[str, Any], where, complete: bool = False) -> BaseModel:
    """Check an experiments file (``complete``: merged with its profile) and return its typed model;
    ``where(path)`` turns a YAML path into ``"file: dotted.path"``.

    Raises:
        GStereoError: the first problem, e.g. ``experiments.yaml: profiles.cpu: unknown field
        'defaluts' (did you mean 'defaults'?); allowed: ...``.
    """
    model = build(complete)
    try:
        return model.model_validate(data)
    except ValidationError as e:
        errors = e.errors(include_url=False)
        # a value that fits no member of a union gives one error per member: report the most specific
        best = max(errors, key=lambda er: (er["type"] in ("extra_forbidden", "missing"), len(er["loc"])))
        loc, msg = _message(model, best)
        raise GStereoError(f"{where(loc)}: {msg}") from None
