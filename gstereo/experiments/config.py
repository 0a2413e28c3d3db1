"""Read experiments.yaml: ``include:`` chains, profiles, and where every value came from.

Errors name the file, the entry and the field (``experiments.yaml: tables.kitti15.blocks[0].rows[2]:
missing field 'model'``), so a typo is found without reading code. Every loaded file is checked
against the schema of :mod:`.schema` (unknown keys, wrong types, unknown metric columns).
"""

from __future__ import annotations

import copy
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Optional, Sequence, Tuple, Union

import yaml

from ..errors import GStereoError
from .schema import validate

PACKAGED = Path(__file__).with_name("experiments.yaml")
PACKAGE_PARENT = Path(__file__).resolve().parents[2]
# Entries of these sections are replaced whole by an override (a dataset spec of one profile never
# inherits stray keys from another); everything else merges key by key.
REPLACE_WHOLE = ("networks", "datasets", "recipes", "models")

Key = Union[str, int]
Path_ = Tuple[Key, ...]


def dotted(path: Sequence[Key]) -> str:
    """``("tables", "kitti15", "blocks", 0)`` -> ``"tables.kitti15.blocks[0]"``."""
    out = ""
    for k in path:
        out += f"[{k}]" if isinstance(k, int) else (f".{k}" if out else str(k))
    return out or "<top>"


@dataclass
class Config:
    """A merged experiments file: ``data`` plus, for every merged node, its file and source path."""

    data: Dict[str, Any]
    path: Path
    origin: Dict[Path_, Tuple[str, Path_]] = field(default_factory=dict)

    def where(self, path: Sequence[Key]) -> str:
        """``"file: entry"`` of a node of ``data`` (its longest recorded prefix gives the file)."""
        path = tuple(path)
        for n in range(len(path), -1, -1):
            if path[:n] in self.origin:
                fname, src = self.origin[path[:n]]
                return f"{fname}: {dotted(src + path[n:])}"
        return f"{self.path.name}: {dotted(path)}"

    def error(self, path: Sequence[Key], msg: str) -> GStereoError:
        return GStereoError(f"{self.where(path)}: {msg}")


class _UniqueKeyLoader(yaml.SafeLoader):
    """``yaml.safe_load`` that refuses a key given twice in one mapping (YAML keeps the last silently)."""

    def construct_mapping(self, node, deep=False):
        seen = {}
        for key_node, _ in node.value:
            if key_node.tag == "tag:yaml.org,2002:merge":  # `<<: *anchor`: its keys may be overridden
                continue
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise yaml.constructor.ConstructorError(
                    None, None, f"duplicate key {key!r} (first at line {seen[key] + 1})", key_node.start_mark)
            seen[key] = key_node.start_mark.line
        return super().construct_mapping(node, deep)


def find_config(path: Optional[Union[str, Path]] = None) -> Path:
    """The experiments file to use: ``path``, else ./experiments.yaml, else the packaged copy."""
    if path is not None:
        p = Path(path)
        if not p.is_file():
            raise GStereoError(f"experiments file {p} not found")
        return p
    local = Path("experiments.yaml")
    return local if local.is_file() else PACKAGED


def load_config(path: Optional[Union[str, Path]] = None) -> Config:
    """Load an experiments file and its ``include:`` chain (the including file wins), validated
    against :mod:`.schema` (every section, profiles included)."""
    p = find_config(path)
    data, origin = _load(p, ())
    cfg = Config(data, p, origin)
    validate(data, cfg.where)
    return cfg


def _load(path: Path, seen: Tuple[Path, ...]) -> Tuple[Dict[str, Any], Dict[Path_, Tuple[str, Path_]]]:
    real = path.resolve()
    if real in seen:
        raise GStereoError(f"{path}: include cycle ({' -> '.join(str(s) for s in seen + (real,))})")
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as e:
        raise GStereoError(f"cannot read experiments file {path}: {e.strerror}") from None
    except UnicodeDecodeError as e:
        raise GStereoError(f"{path}: not a text (UTF-8) experiments file: byte {e.start} is {e.object[e.start]:#04x}") from None
    try:
        data = yaml.load(text, Loader=_UniqueKeyLoader)
    except yaml.YAMLError as e:
        mark = getattr(e, "problem_mark", None)
        at = f" at line {mark.line + 1}, column {mark.column + 1}" if mark is not None else ""
        problem = getattr(e, "problem", None) or str(e).splitlines()[0]
        if isinstance(e, yaml.constructor.ConstructorError) and str(problem).startswith("could not determine a constructor"):
            problem = f"{problem} (only plain YAML is read: no !!python or other tags)"
        raise GStereoError(f"{path}: invalid YAML{at}: {problem}") from None
    if data is None:
        raise GStereoError(f"{path}: the experiments file is empty (start from `include: gstereo/experiments/"
                           "experiments.yaml` and write what you change below it)")
    if not isinstance(data, dict):
        raise GStereoError(f"{path}: the top level must be a mapping, got {type(data).__name__}")
    inc = data.pop("include", None)
    origin: Dict[Path_, Tuple[str, Path_]] = {}
    base: Dict[str, Any] = {}
    if inc is not None:
        if not isinstance(inc, str):
            raise GStereoError(f"{path}: include: must be a file path, got {inc!r}")
        base, origin = _load(_resolve_include(path, inc), seen + (real,))
    merge(base, data, origin, path.name, ())
    return base, origin


def _resolve_include(path: Path, inc: str) -> Path:
    """``include:`` relative to the including file, else to the installed package's parent folder."""
    for cand in (path.parent / inc, PACKAGE_PARENT / inc):
        if cand.is_file():
            return cand
    if inc.replace("\\", "/").endswith("gstereo/experiments/experiments.yaml"):
        return PACKAGED  # an installed gstereo: the packaged copy
    raise GStereoError(f"{path}: include: {inc} not found (relative to {path.parent} or {PACKAGE_PARENT})")


def merge(
    base: Dict[str, Any],
    over: Dict[str, Any],
    origin: Dict[Path_, Tuple[str, Path_]],
    fname: str,
    src: Path_,
    at: Path_ = (),
) -> Dict[str, Any]:
    """Deep-merge ``over`` into ``base`` in place; record ``origin[at + key] = (fname, src + key)``."""
    for k, v in over.items():
        p = at + (k,)
        origin[p] = (fname, src + (k,))
        whole = (len(p) == 2 and p[0] in REPLACE_WHOLE) or (len(p) == 4 and p[0] == "profiles" and p[2] in REPLACE_WHOLE)
        if isinstance(v, dict) and isinstance(base.get(k), dict) and not whole:
            merge(base[k], v, origin, fname, src + (k,), p)
        else:
            for q in [q for q in origin if q[: len(p)] == p and len(q) > len(p)]:
                del origin[q]  # a replaced subtree forgets where its old children came from
            base[k] = copy.deepcopy(v)
    return base


def with_profile(cfg: Config, profile: Optional[str] = None) -> Tuple[Config, str]:
    """The config with ``profiles.<profile>`` merged over it (``profiles`` removed)."""
    data = copy.deepcopy(cfg.data)
    origin = dict(cfg.origin)
    profiles = data.pop("profiles", {}) or {}
    if not isinstance(profiles, dict):
        raise cfg.error(("profiles",), "must be a mapping of profile name -> overrides")
    name = profile or data.get("default_profile")
    if name is None:
        return Config(data, cfg.path, origin), "base"
    if name not in profiles:
        raise GStereoError(
            f"{cfg.where(('profiles',))}: unknown profile {name!r}; known: {', '.join(profiles) or 'none'}"
        )
    over = profiles[name] or {}
    if not isinstance(over, dict):
        raise cfg.error(("profiles", name), "must be a mapping of overrides")
    fname, src = cfg.origin.get(("profiles", name), (cfg.path.name, ("profiles", name)))
    merge(data, over, origin, fname, src)
    return Config(data, cfg.path, origin), name


def data_root(cfg: Config, override: Optional[str] = None) -> str:
    """``--data-root``, else ``$GSTEREO_DATA_ROOT``, else the file's ``data_root`` (relative to cwd)."""
    return str(override or os.environ.get("GSTEREO_DATA_ROOT") or cfg.data.get("data_root") or "data")
