"""Stereo networks, created by name with a size preset (timm-style registry).

``create_model("psmnet")``, ``create_model("psmnet-tiny", maxdisp=96)``, ``list_models("psmnet*")``.
Each model module (psmnet, iresnet, mccnn, raft_stereo) registers its variants into :data:`MODELS` on import
and keeps a ``default_cfgs`` dict beside them; every model has ``.cfg`` and the shared forward
``(left, right, hints=None, valid=None, k=10.0, c=1.0)`` of :class:`~gstereo.networks.base.StereoNet`.

Registering a variant (in a model module)::

    from . import MODELS
    @MODELS.register("psmnet-tiny")
    def psmnet_tiny(**overrides): return _create("psmnet-tiny", **overrides)
"""

from __future__ import annotations

import importlib
from typing import Any, List

from ..registry import Registry

MODELS = Registry("network")

_MODULES = ("psmnet", "iresnet", "mccnn", "raft_stereo")


def _import_all() -> None:
    for mod in _MODULES:
        try:
            importlib.import_module(f"{__name__}.{mod}")
        except ModuleNotFoundError as e:
            if e.name != f"{__name__}.{mod}":
                raise


def create_model(name: str, **overrides: Any):
    """Build the network ``name`` (an ``nn.Module`` with ``.cfg``); ``None`` overrides are dropped."""
    _import_all()
    return MODELS.create(name, **overrides)


def list_models(pattern: str = "*") -> List[str]:
    """Registered network names matching the shell-style ``pattern`` (e.g. ``"*-tiny"``)."""
    _import_all()
    return MODELS.names(pattern)


__all__ = ["MODELS", "create_model", "list_models"]
