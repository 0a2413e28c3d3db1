"""Network checkpoints: official layouts in, gstereo's atomic format out.

Accepted on load (users of the official code meet all of these): a state dict bare or wrapped
under ``state_dict`` / ``model``, keys with or without the ``module.`` prefix of
``nn.DataParallel``, with or without BatchNorm ``num_batches_tracked`` buffers (older PyTorch).
Loading is then strict: any other missing or unexpected key, or a shape mismatch, is a
:class:`~gstereo.errors.GStereoError` naming a few of them.

A checkpoint never runs code: files are read with ``torch.load(weights_only=True)``, which besides
tensors and containers accepts only :data:`SAFE_GLOBALS` (numpy scalars and arrays: the losses of
old official PSMNet ``.tar`` files, the RNG states of gstereo's own). A file that needs anything
else is refused with an error, unless loaded inside :func:`trust_weights` (``--trust-weights``),
which unpickles it fully after a warning.

gstereo's own file (:func:`save_checkpoint`) is a dict ``{"format", "state_dict", "cfg", ...}``
written to a temporary file and moved into place, so an interrupted save never leaves half a file;
training adds its own entries (optimizer, epoch, ...) as keyword arguments and reads them back
with :func:`load_state`.
"""

from __future__ import annotations

import contextlib
import contextvars
import hashlib
import io
import os
import pickle
import re
import warnings
from pathlib import Path
from typing import Any, Dict, Iterator, List, Mapping, Optional, Union

import numpy as np

import torch
import torch.nn as nn

from ..atomic import atomic_write_bytes
from ..errors import GStereoError

FORMAT = "gstereo-checkpoint-1"
PathLike = Union[str, os.PathLike]


def sha256_file(path: PathLike, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file's bytes (the weights' identity in run records)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(chunk), b""):
            h.update(block)
    return h.hexdigest()


def _where_from(model: Optional[nn.Module]) -> str:
    name = (getattr(model, "cfg", None) or {}).get("name", "the model")
    origin = getattr(model, "pretrained_cfg", None) or {}
    files = origin.get("weights")
    if not files:
        return f"train {name} with `gstereo train` to get weights"
    names = ", ".join(files.values()) if isinstance(files, dict) else str(files)
    return f"official {name} weights ({names}) come from {origin.get('source', 'the authors')}"


def _numpy_globals() -> List[Any]:
    """numpy's pickle entry points under their current and their numpy 1.x module names."""
    core = getattr(np, "_core", None) or np.core
    dtypes = getattr(np, "dtypes", None)  # numpy >= 1.25: one class per dtype (np.dtype("u4") is a UInt32DType)
    out: List[Any] = [np.ndarray, np.dtype] + [getattr(dtypes, n) for n in dir(dtypes) if n.endswith("DType")]
    for name in ("_reconstruct", "scalar"):
        fn = getattr(core.multiarray, name)
        out += [fn] + [(fn, f"{mod}.multiarray.{name}") for mod in ("numpy.core", "numpy._core")]
    return out


SAFE_GLOBALS = _numpy_globals()
torch.serialization.add_safe_globals(SAFE_GLOBALS)
_TRUST: contextvars.ContextVar[bool] = contextvars.ContextVar("gstereo_trust_weights", default=False)


@contextlib.contextmanager
def trust_weights(enabled: bool = True) -> Iterator[None]:
    """Inside this block, checkpoints that need more than :data:`SAFE_GLOBALS` are unpickled fully
    (with a warning): arbitrary code in them runs. Only for files whose source you trust."""
    token = _TRUST.set(bool(enabled))
    try:
        yield
    finally:
        _TRUST.reset(token)


def _first_line(e: BaseException) -> str:
    return (str(e).strip().splitlines() or [type(e).__name__])[0]


def load_state(path: PathLike, model: Optional[nn.Module] = None, trust: Optional[bool] = None) -> Dict[str, Any]:
    """Read a checkpoint file onto the CPU; ``model`` only makes the missing-file message precise.

    Uses ``torch.load(weights_only=True)`` (tensors, containers, :data:`SAFE_GLOBALS`). A file that
    needs other globals is a :class:`GStereoError` naming the first one, unless ``trust`` (default:
    inside :func:`trust_weights`), which warns and unpickles it fully.
    """
    p = Path(path).expanduser()
    if not p.is_file():
        raise GStereoError(f"checkpoint not found: {p}; {_where_from(model)}")
    if p.stat().st_size == 0:
        raise GStereoError(f"cannot read checkpoint {p}: the file is empty")
    trust = _TRUST.get() if trust is None else trust
    try:
        obj = torch.load(p, map_location="cpu", weights_only=True)
    except pickle.UnpicklingError as e:
        if not trust:
            m = re.search(r"GLOBAL (\S+) (?:was not an allowed global|whose module)|but got <class '([^']+)'>", str(e))
            if m is None:  # not a pickle the weights-only reader understands: corrupt or foreign
                detail = str(e).split("WeightsUnpickler error:")[-1]
                raise GStereoError(f"cannot read checkpoint {p}: not a PyTorch checkpoint ({_first_line(detail)})") from None
            raise GStereoError(
                f"checkpoint {p} holds a Python object ({m.group(1) or m.group(2)}) besides weights and was not "
                "unpickled (that could run code); if you trust its source, pass --trust-weights"
            ) from None
        warnings.warn(f"--trust-weights: fully unpickling {p}; any code it holds runs now")
        try:
            obj = torch.load(p, map_location="cpu", weights_only=False)
        except Exception as e2:  # corrupt or not a torch file
            raise GStereoError(f"cannot read checkpoint {p}: {_first_line(e2)}") from None
    except Exception as e:
        raise GStereoError(f"cannot read checkpoint {p}: not a PyTorch checkpoint ({type(e).__name__}: {_first_line(e)})") from None
    if not isinstance(obj, Mapping):
        raise GStereoError(f"checkpoint {p} holds a {type(obj).__name__}, not a dict of weights")
    return dict(obj)


def extract_state_dict(obj: Mapping[str, Any]) -> Dict[str, torch.Tensor]:
    """The weights of a loaded checkpoint: ``obj["state_dict"]``, ``obj["model"]`` or ``obj`` itself."""
    for key in ("state_dict", "model"):
        if isinstance(obj.get(key), Mapping):
            obj = obj[key]
            break
    sd = {k: v for k, v in obj.items() if isinstance(v, torch.Tensor)}
    if not sd:
        raise GStereoError(f"checkpoint holds no tensors (top-level keys: {sorted(obj)[:6]})")
    return sd


def remap_state_dict(sd: Mapping[str, torch.Tensor], model: nn.Module) -> Dict[str, torch.Tensor]:
    """Bring an official-layout state dict to ``model``'s keys.

    Strips a ``module.`` prefix (all keys or none) and fills absent ``num_batches_tracked``
    buffers with the model's own value; nothing else is renamed.
    """
    own = model.state_dict()
    out = dict(sd)
    if out and all(k.startswith("module.") for k in out) and not any(k.startswith("module.") for k in own):
        out = {k[len("module."):]: v for k, v in out.items()}
    for k, v in own.items():
        if k.endswith("num_batches_tracked") and k not in out:
            out[k] = v.clone()
    return out


def _few(keys: List[str], n: int = 4) -> str:
    more = f" (+{len(keys) - n} more)" if len(keys) > n else ""
    return ", ".join(keys[:n]) + more


def load_checkpoint(model: nn.Module, path: PathLike, strict: bool = True) -> Dict[str, Any]:
    """Load weights from ``path`` (official or gstereo format) into ``model``.

    Returns:
        ``{"path", "sha256", "format", "cfg"}`` for the run record (``cfg``: the one saved with a
        gstereo checkpoint, else None).

    Raises:
        GStereoError: file missing (says where official weights come from), unreadable, or keys /
        shapes that do not fit (lists a few missing and unexpected keys). With ``strict=False``
        missing and unexpected keys are allowed, shape mismatches never are.
    """
    obj = load_state(path, model)
    sd = remap_state_dict(extract_state_dict(obj), model)
    own = model.state_dict()
    missing = sorted(set(own) - set(sd))
    unexpected = sorted(set(sd) - set(own))
    shapes = sorted(k for k in set(own) & set(sd) if tuple(own[k].shape) != tuple(sd[k].shape))
    saved_cfg = obj.get("cfg") if isinstance(obj.get("cfg"), Mapping) else None
    name = (getattr(model, "cfg", None) or {}).get("name", type(model).__name__)
    origin = f" (saved from {saved_cfg.get('name')!r})" if saved_cfg and saved_cfg.get("name") != name else ""
    explain = getattr(model, "explain_checkpoint", None)  # a model that knows its sibling variants says which fits
    why = explain(sd) if callable(explain) and (shapes or (strict and (missing or unexpected))) else None
    if why:
        raise GStereoError(f"checkpoint {path} does not fit {name}{origin}: {why}")
    if shapes:
        k = shapes[0]
        raise GStereoError(
            f"checkpoint {path} does not fit {name}{origin}: {len(shapes)} shape mismatches, e.g. {k} "
            f"{tuple(sd[k].shape)} vs model {tuple(own[k].shape)}"
        )
    if strict and (missing or unexpected):
        raise GStereoError(
            f"checkpoint {path} does not fit {name}{origin}: {len(missing)} missing keys "
            f"[{_few(missing)}], {len(unexpected)} unexpected keys [{_few(unexpected)}]"
        )
    model.load_state_dict({k: v for k, v in sd.items() if k in own}, strict=False)
    return {
        "path": str(Path(path).expanduser().resolve()),
        "sha256": sha256_file(Path(path).expanduser()),
        "format": obj.get("format", "official"),
        "cfg": dict(saved_cfg) if saved_cfg else None,
    }


def save_checkpoint(
    path: PathLike,
    model: nn.Module,
    optimizer: Optional[torch.optim.Optimizer] = None,
    extra: Optional[Mapping[str, Any]] = None,
    **state: Any,
) -> str:
    """Write ``model`` (and optionally optimizer / extra entries) atomically; returns the sha256.

    The file holds ``format``, ``state_dict`` (no ``module.`` prefix), ``cfg`` (the model's),
    ``optimizer`` (its state dict, when given), ``extra`` and every keyword in ``state``
    (e.g. ``epoch=3, step=1200``), readable with :func:`load_state`.
    """
    net = model.module if isinstance(model, (nn.DataParallel, nn.parallel.DistributedDataParallel)) else model
    obj: Dict[str, Any] = {
        "format": FORMAT,
        "state_dict": net.state_dict(),
        "cfg": dict(getattr(net, "cfg", {}) or {}),
    }
    if optimizer is not None:
        obj["optimizer"] = optimizer.state_dict()
    if extra:
        obj["extra"] = dict(extra)
    obj.update(state)
    p = atomic_write_bytes(Path(path).expanduser(), to_bytes(obj))
    return sha256_file(p)


def to_bytes(obj: Any) -> bytes:
    """``torch.save`` into memory: the file write that follows fails with the OS's own error (a full disk
    says so), where torch's zip writer reports a failed write as an opaque RuntimeError."""
    buf = io.BytesIO()
    torch.save(obj, buf)
    return buf.getvalue()
