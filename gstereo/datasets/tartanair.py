"""TartanAir (``tartanair``): rectified 640x480 pairs, fx = 320 px, baseline 0.25 m.

Two layouts are listed below the root (the folder holding the environments):
- the official one, ``<env>/<Easy|Hard>/<PNNN>/image_left/NNNNNN_left.png``, ``image_right/NNNNNN_right.png``
  and ``depth_left/NNNNNN_left_depth.npy`` (metres; disparity = fx * baseline / depth = 80 / depth);
- the flat one of the samples, ``<env>/<Difficulty>P<NNN>/NNNNNN_left.png``, ``NNNNNN_right.png`` and
  ``NNNNNN_left_disp.npy`` (disparity in px).
Disparity is dense; pixels that are not finite or not > 0 are unknown.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

from ..errors import GStereoError
from ..io import read_pair
from . import DATASETS
from .base import StereoDataset, StereoSample, require_dir, select_scenes

SOURCE = "TartanAir from theairlab.org/tartanair-dataset (image_left, image_right, depth_left per trajectory)"
CALIB = {"focal": 320.0, "baseline": 0.25, "cx": 320.0, "cy": 240.0}
SPLITS = ("all", "easy", "hard")


def _read_npy(path: Path) -> np.ndarray:
    try:
        a = np.load(path, allow_pickle=False)
    except (OSError, ValueError, EOFError) as e:
        raise GStereoError(f"{path}: unreadable .npy ({str(e).splitlines()[0]})") from None
    if a.ndim != 2:
        raise GStereoError(f"{path}: expected an (H, W) array, got shape {a.shape}")
    return a.astype(np.float32)


class TartanAir(StereoDataset):
    """TartanAir frames; ``name`` is ``<folders below root>/<frame>`` (``OldTown/EasyP000/001116``)."""

    name = "tartanair"
    default_max_disp = 128

    def __init__(self, root: Optional[str | Path] = None, split: str = "all",
                 scenes: Optional[List[str]] = None, max_disp: Optional[int] = None) -> None:
        super().__init__()
        if split not in SPLITS:
            raise GStereoError(f"tartanair: split must be one of {', '.join(SPLITS)}, got {split!r}")
        base = require_dir(root, "TartanAir", SOURCE)
        items: List[Dict[str, Any]] = []
        for disp in base.rglob("*_left_disp.npy"):  # flat layout
            fid, d = disp.name[: -len("_left_disp.npy")], disp.parent
            items.append(dict(name=f"{d.relative_to(base).as_posix()}/{fid}", left=d / f"{fid}_left.png",
                              right=d / f"{fid}_right.png", disp=disp, kind="disp"))
        for depth in base.rglob("depth_left/*_left_depth.npy"):  # official layout
            fid, d = depth.name[: -len("_left_depth.npy")], depth.parent.parent
            items.append(dict(name=f"{d.relative_to(base).as_posix()}/{fid}", left=d / "image_left" / f"{fid}_left.png",
                              right=d / "image_right" / f"{fid}_right.png", disp=depth, kind="depth"))
        if split != "all":
            items = [it for it in items if any(p.lower().startswith(split) for p in it["name"].split("/")[:-1])]
        if not items:
            raise GStereoError(f"TartanAir: no {split} frames (*_left_disp.npy or depth_left/*_left_depth.npy) "
                               f"below {base} ({SOURCE})")
        items.sort(key=lambda it: it["name"])
        self.items = select_scenes(items, scenes, "TartanAir")
        self.max_disp = max_disp

    def load(self, item: Dict[str, Any]) -> StereoSample:
        a = _read_npy(item["disp"])
        with np.errstate(divide="ignore", invalid="ignore"):
            disp = a if item["kind"] == "disp" else (CALIB["focal"] * CALIB["baseline"]) / a
        valid = np.isfinite(disp) & (disp > 0)
        disp = np.where(valid, disp, 0.0).astype(np.float32)
        left, right = read_pair(item["left"], item["right"])
        return StereoSample(
            name=item["name"], left=left, right=right,
            disp=disp, valid=valid, noc=None, calib=dict(CALIB), max_disp=self.max_disp or self.default_max_disp,
        )


@DATASETS.register("tartanair")
def tartanair(root: Optional[str | Path] = None, split: str = "all", scenes: Optional[List[str]] = None,
              max_disp: Optional[int] = None) -> TartanAir:
    """TartanAir pairs (split all | easy | hard), disparity = 80 / depth; max_disp 128."""
    return TartanAir(root, split, scenes, max_disp)
