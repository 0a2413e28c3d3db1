"""Run records: one self-describing JSON file per run, written atomically, read by the report."""

from __future__ import annotations

import functools
import json
import re
import subprocess
from pathlib import Path
from typing import Any, Dict, Iterator, List, Optional, Tuple, Union

from pydantic import BaseModel, ConfigDict, ValidationError

from . import __version__
from .atomic import atomic_write_text
from .errors import GStereoError

PathLike = Union[str, Path]
_RUN_ID = re.compile(r"[0-9a-f]{12}")  # gstereo.evaluate.run_id


@functools.lru_cache(maxsize=1)
def code_version() -> str:
    """``<version>+<git short sha>`` of the source tree gstereo runs from (the version alone outside git)."""
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=Path(__file__).parent,
                             capture_output=True, text=True, timeout=5)
        sha = out.stdout.strip() if out.returncode == 0 else ""
    except (OSError, subprocess.SubprocessError):
        sha = ""
    return f"{__version__}+{sha}" if sha else __version__


def write_record(path: PathLike, record: Dict[str, Any]) -> Path:
    """Atomically write one run record as pretty JSON (NaN written as null)."""
    return atomic_write_text(path, json.dumps(_nan_to_none(record), indent=1, sort_keys=False) + "\n")


def read_record(path: PathLike) -> Dict[str, Any]:
    try:
        with open(path, encoding="utf-8") as f:
            return json.load(f)
    except (OSError, ValueError) as e:  # ValueError: JSON errors and bytes that are not UTF-8
        raise GStereoError(f"cannot read run record {path}: {e}") from None


Number = Optional[float]
Metrics = Dict[str, Number]


class RecordShape(BaseModel):
    """What readers of a run record rely on (:func:`check_record`); other keys are free."""

    model_config = ConfigDict(extra="allow")
    id: str
    config: Dict[str, Any]
    metrics: Metrics
    regions: Optional[Dict[str, Metrics]] = None
    pooled: Optional[Dict[str, Metrics]] = None
    dataset: Optional[Dict[str, Any]] = None
    per_image: Optional[List[Dict[str, Any]]] = None
    hint_density: Optional[Dict[str, Number]] = None
    pipeline: Optional[Dict[str, Any]] = None


def check_record(rec: Any) -> Optional[str]:
    """None when ``rec`` has the shape of a run record, else what is wrong (one line)."""
    try:
        RecordShape.model_validate(rec)
    except ValidationError as e:
        err = e.errors(include_url=False)[0]
        where = ".".join(str(x) for x in err["loc"]) or "the record"
        return f"{where}: {err['msg']}"
    return None


def iter_records(results_dir: PathLike, damaged: Optional[List[Tuple[str, str]]] = None) -> Iterator[Dict[str, Any]]:
    """Every run record (``*.json`` with an ``id`` and ``metrics``) under ``results_dir``, sorted by path.

    ``damaged``, when given, receives ``(path, why)`` for every ``*.json`` that does not parse
    (a truncated record) and every ``<run id>.json`` that is not a whole record.
    """
    root = Path(results_dir)
    if not root.is_dir():
        return
    for p in sorted(root.rglob("*.json")):
        if p.name.startswith("."):
            continue
        try:
            rec = read_record(p)
        except GStereoError as e:
            if damaged is not None:
                damaged.append((str(p), str(e).split(f"{p}: ", 1)[-1]))
            continue
        if not (isinstance(rec, dict) and "id" in rec and "metrics" in rec):
            if damaged is not None and _RUN_ID.fullmatch(p.stem):
                damaged.append((str(p), "not a whole run record (no id or metrics)"))
            continue
        why = check_record(rec)
        if why is not None:
            if damaged is not None:
                damaged.append((str(p), f"not a run record: {why}"))
            continue
        rec.setdefault("_path", str(p))
        yield rec


def load_records(results_dir: PathLike, damaged: Optional[List[Tuple[str, str]]] = None) -> List[Dict[str, Any]]:
    return list(iter_records(results_dir, damaged))


def _nan_to_none(obj: Any) -> Any:
    if isinstance(obj, float) and obj != obj:
        return None
    if isinstance(obj, dict):
        return {k: _nan_to_none(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_nan_to_none(v) for v in obj]
    return obj
