"""Stereo networks, created by name with a size preset (timm-style registry).

``create_model("psmnet")``, ``create_model("psmnet-tiny", maxdisp=96)``, ``list_models("psmnet*")``.
Each model module (psmnet, iresnet, raft_stereo) registers its variants into :data:`MODELS` on import and
keeps beside them ``default_cfgs`` (architecture: the only ``--model-opt`` keys) and ``pretrained_cfgs``
(paper, code, official weight files); :func:`~gstereo.networks.base.build_model_with_cfg` builds a variant
from both. Every model has ``.cfg``, ``.pretrained_cfg`` and the shared forward
``(left, right, hints=None, valid=None, k=10.0, c=1.0)`` of :class:`~gstereo.networks.base.StereoNet`.

Registering a variant (in a model module)::

    from . import MODELS
    @MODELS.register("psmnet-tiny")
    def psmnet_tiny(**overrides):
        return build_model_with_cfg(PSMNet, "psmnet-tiny", default_cfgs, overrides, pretrained_cfgs)
"""

from __future__ import annotations

from typing import Any, List

from ..registry import Registry, import_modules

MODELS = Registry("network")

_MODULES = ("psmnet", "iresnet", "mccnn", "raft_stereo")


def _import_all() -> None:
    import_modules(__name__, _MODULES)


def create_model(name: str, **overrides: Any):
    """Build the network ``name`` (an ``nn.Module`` with ``.cfg``); ``None`` overrides are dropped."""
    _import_all()
    return MODELS.create(name, **overrides)


def list_models(pattern: str = "*") -> List[str]:
    """Registered network names matching the shell-style ``pattern`` (e.g. ``"*-tiny"``)."""
    _import_all()
    return MODELS.names(pattern)


__all__ = ["MODELS", "create_model", "list_models"]
