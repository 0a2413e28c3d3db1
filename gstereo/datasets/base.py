"""The one sample type every dataset returns, and the dataset base class."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

from ..errors import GStereoError, did_you_mean


@dataclass
class StereoSample:
    """One rectified stereo pair with ground truth.

    Attributes:
        name: stable id of the pair inside its dataset (e.g. ``"000000_10"``, ``"Motorcycle"``).
        left, right: (H, W, 3) uint8 RGB images.
        disp: (H, W) float32 GT disparity of the left image in pixels; 0 where unknown.
        valid: (H, W) bool, True where ``disp`` is known.
        noc: (H, W) bool non-occluded mask (subset of ``valid``), or None when the dataset has none.
        calib: camera facts: ``focal`` (px), ``baseline`` (m or mm, as the dataset gives),
            ``doffs`` (px), ``ndisp`` ... whatever the dataset provides.
        max_disp: search range the dataset suggests for this pair (pixels, exclusive bound).
        extra: anything else (e.g. ``depth_gt`` for KITTI raw, hint files).
    """

    name: str
    left: np.ndarray
    right: np.ndarray
    disp: np.ndarray
    valid: np.ndarray
    noc: Optional[np.ndarray] = None
    calib: Dict[str, Any] = field(default_factory=dict)
    max_disp: Optional[int] = None
    extra: Dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.left.shape != self.right.shape:
            raise GStereoError(
                f"{self.name}: left {self.left.shape} and right {self.right.shape} differ in size"
            )
        if self.disp.shape != self.left.shape[:2]:
            raise GStereoError(
                f"{self.name}: GT disparity {self.disp.shape} does not match image {self.left.shape[:2]}"
            )


class StereoDataset:
    """A list of pairs; ``__getitem__`` reads one :class:`StereoSample` from disk.

    Subclasses set ``name``, ``default_max_disp`` and fill ``self.items`` (anything that
    ``load(item)`` understands, usually a dict of paths) in ``__init__``.
    """

    name: str = "dataset"
    default_max_disp: int = 192

    def __init__(self) -> None:
        self.items: List[Any] = []

    def __len__(self) -> int:
        return len(self.items)

    def __getitem__(self, i: int) -> StereoSample:
        return self.load(self.items[i])

    def load(self, item: Any) -> StereoSample:  # pragma: no cover - abstract
        raise NotImplementedError

    def names(self) -> List[str]:
        return [self.item_name(it) for it in self.items]

    def item_name(self, item: Any) -> str:
        return item["name"] if isinstance(item, dict) else str(item)


# ---------------------------------------------------------------- helpers for the dataset modules
def no_gt(image: np.ndarray) -> tuple:
    """GT of a pair from a split without GT (a benchmark's test set): (disp zeros (H, W) float32,
    valid all False (H, W) bool) for an (H, W, 3) image. Metrics of such a pair are empty."""
    h, w = image.shape[:2]
    return np.zeros((h, w), np.float32), np.zeros((h, w), bool)


def require_dir(path: Path | str | None, label: str, source: str) -> Path:
    """``path`` as a Path, or a one-line error saying what was expected there and where to get it.

    Args:
        path: the folder (None: no data root was given).
        label: dataset name in words ("KITTI 2015 stereo"). source: where it comes from, in words.
    """
    if path is None:
        raise GStereoError(f"{label}: no data root given (pass --data-root, or root: in experiments.yaml, the folder "
                           f"holding its official layout; {source})")
    p = Path(path).expanduser()
    if not p.is_dir():
        raise GStereoError(f"{label} not found: expected folder {p} ({source})")
    return p


def select_scenes(items: List[Dict[str, Any]], scenes: Optional[List[str] | str], label: str) -> List[Dict[str, Any]]:
    """Keep the items named in ``scenes`` (a list, or one comma-separated string; a name matches itself
    and every ``name/...`` below it), in the order of ``items``; an unknown scene raises with a "did you mean"."""
    if scenes is None:
        return items
    if isinstance(scenes, str):
        scenes = [s for s in scenes.split(",") if s]
    names = [it["name"] for it in items]
    wanted = [str(s).strip("/") for s in scenes]
    for s in wanted:
        if not any(n == s or n.startswith(s + "/") for n in names):
            raise GStereoError(f"{label}: no pair named {s!r}{did_you_mean(s, names)} ({len(names)} pairs available)")
    return [it for it in items if any(it["name"] == s or it["name"].startswith(s + "/") for s in wanted)]

