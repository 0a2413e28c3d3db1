"""Everything that predicts disparity, behind one interface and registered by name.

``create_pipeline("sgm")``, ``create_pipeline("psmnet-tiny", weights=...)``, ``"mccnn-sgm"``, ``"opencv-sgbm"``,
fusion baselines (``"marin"``, ``"martins"``) wrap another pipeline. See :class:`Pipeline`.
"""

from __future__ import annotations

from ..registry import Registry, import_modules
from .base import Pipeline

PIPELINES = Registry("model")


def create_pipeline(name: str, **kwargs) -> Pipeline:
    """Build a registered pipeline by name; ``None`` kwargs are dropped."""
    _import_all()
    return PIPELINES.create(name, **kwargs)


def takes(name: str, arg: str) -> bool:
    """Whether pipeline ``name``'s factory names keyword ``arg`` (what the runner offers: the run's
    ``device`` and ``search_range``; SGM takes neither)."""
    _import_all()
    return arg in PIPELINES.parameters(name)


def list_pipelines() -> list:
    _import_all()
    return PIPELINES.names()


def _import_all() -> None:
    import_modules(__name__, ("sgm", "nets", "fusion", "mccnn_sgm", "opencv_sgbm"))


__all__ = ["PIPELINES", "Pipeline", "create_pipeline", "list_pipelines", "takes"]
