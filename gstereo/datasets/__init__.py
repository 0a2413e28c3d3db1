"""Dataset registry: ``create_dataset(name, root=..., split=...)``; one module per family."""

from __future__ import annotations

from typing import Optional

from ..registry import Registry, import_modules
from .base import StereoDataset, StereoSample

DATASETS = Registry("dataset")


def create_dataset(name: str, **kwargs) -> StereoDataset:
    """Build a registered dataset by name (``kitti15``, ``middlebury``, ``synthetic``, ...)."""
    _import_all()
    return DATASETS.create(name, **kwargs)


def list_datasets() -> list:
    _import_all()
    return DATASETS.names()


def default_split(name: str) -> Optional[str]:
    """The split ``create_dataset(name)`` reads when none is given (its constructor's default), e.g.
    ``trainingQ``; None for a dataset without splits."""
    _import_all()
    p = DATASETS.parameters(name).get("split")
    return None if p is None or p.default is p.empty else p.default


def _import_all() -> None:
    import_modules(__name__, ("kitti", "middlebury", "eth3d", "sceneflow", "tartanair", "synthetic", "kitti_raw"))


__all__ = ["DATASETS", "StereoDataset", "StereoSample", "create_dataset", "default_split", "list_datasets"]
