"""Everything that predicts disparity, behind one interface and registered by name.

``create_pipeline("sgm")``, ``create_pipeline("psmnet-tiny", weights=...)``, ``"mccnn-sgm"``, ``"opencv-sgbm"``,
fusion baselines (``"marin"``, ``"martins"``) wrap another pipeline. See :class:`Pipeline`.
"""

from __future__ import annotations

import importlib

from ..registry import Registry
from .base import Pipeline

PIPELINES = Registry("model")


def create_pipeline(name: str, **kwargs) -> Pipeline:
    """Build a registered pipeline by name; ``None`` kwargs are dropped."""
    _import_all()
    return PIPELINES.create(name, **kwargs)


def list_pipelines() -> list:
    _import_all()
    return PIPELINES.names()


def _import_all() -> None:
    for mod in ("sgm", "nets", "fusion", "mccnn_sgm", "opencv_sgbm"):
        try:
            importlib.import_module(f"{__name__}.{mod}")
        except ModuleNotFoundError as e:
            if e.name != f"{__name__}.{mod}":
                raise


__all__ = ["PIPELINES", "Pipeline", "create_pipeline", "list_pipelines"]
