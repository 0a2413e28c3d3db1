"""ETH3D two-view (``eth3d``): ``two_view_training/<scene>/{im0,im1.png, calib.txt}`` with GT in
``two_view_training_gt/<scene>/{disp0GT.pfm, mask0nocc.png}`` (inf = no GT, mask 255 = non-occluded).

Splits follow the paper (PROTOCOLS.md): ``finetune`` = the 11 scenes below, ``test`` = the other training
scenes present, ``all`` = every scene present; ``testing`` lists the benchmark's test scenes
``two_view_test/<scene>/`` (no GT, for ``gstereo predict``). The search range is a per-dataset default (64 px): the
calib files' ``ndisp`` is the image width, not a disparity bound, so it is kept as ``ndisp_calib``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, Optional


from ..errors import GStereoError
from ..io import read_gray, read_middlebury_calib, read_pair, read_pfm_disparity
from . import DATASETS
from .base import StereoDataset, StereoSample, no_gt, require_dir, select_scenes

FINETUNE = ["delivery_area_1l", "delivery_area_1s", "electro_1l", "electro_1s", "facade_1s", "forest_1s",
            "playground_1l", "playground_1s", "terrace_1s", "terrains_1l", "terrains_1s"]
SOURCE = "two_view_training.7z + two_view_training_gt.7z from eth3d.net (Low-res two-view)"
SPLITS = ("all", "finetune", "test", "testing")


class ETH3D(StereoDataset):
    """ETH3D low-res two-view training scenes; ``name`` is the scene (``playground_1l``)."""

    name = "eth3d"
    default_max_disp = 64

    def __init__(self, root: Optional[str | Path] = None, split: str = "all",
                 scenes: Optional[List[str]] = None, max_disp: Optional[int] = None) -> None:
        super().__init__()
        if split not in SPLITS:
            raise GStereoError(f"eth3d: split must be one of {', '.join(SPLITS)}, got {split!r}")
        base = require_dir(root, "ETH3D two-view", SOURCE)
        has_gt = split != "testing"
        img_dir = require_dir(base / ("two_view_training" if has_gt else "two_view_test"), "ETH3D two-view images",
                              SOURCE if has_gt else "two_view_test.7z from eth3d.net")
        gt_dir = require_dir(base / "two_view_training_gt", "ETH3D two-view GT", SOURCE) if has_gt else None
        items: List[Dict[str, Any]] = []
        for d in sorted(p for p in img_dir.iterdir() if (p / "im0.png").is_file()):
            in_ft = d.name in FINETUNE
            if (split == "finetune" and not in_ft) or (split == "test" and in_ft):
                continue
            if not has_gt:
                items.append(dict(name=d.name, left=d / "im0.png", right=d / "im1.png", calib=d / "calib.txt",
                                  disp=None, noc=None))
                continue
            g = gt_dir / d.name
            if not (g / "disp0GT.pfm").is_file():
                raise GStereoError(f"ETH3D: scene {d.name} has no GT ({g / 'disp0GT.pfm'} missing; {SOURCE})")
            items.append(dict(name=d.name, left=d / "im0.png", right=d / "im1.png", calib=d / "calib.txt",
                              disp=g / "disp0GT.pfm",
                              noc=g / "mask0nocc.png" if (g / "mask0nocc.png").is_file() else None))
        if not items:
            raise GStereoError(f"ETH3D: no scenes of split {split!r} in {img_dir} ({SOURCE})")
        self.items = select_scenes(items, scenes, "ETH3D")
        self.max_disp = max_disp

    def load(self, item: Dict[str, Any]) -> StereoSample:
        left, right = read_pair(item["left"], item["right"])
        disp, valid = read_pfm_disparity(item["disp"]) if item["disp"] is not None else no_gt(left)
        noc = None
        if item["noc"] is not None:
            noc = (read_gray(item["noc"], "occlusion mask") == 255) & valid
        calib: Dict[str, Any] = read_middlebury_calib(item["calib"])
        if "ndisp" in calib:
            calib["ndisp_calib"] = calib.pop("ndisp")
        return StereoSample(
            name=item["name"], left=left, right=right,
            disp=disp, valid=valid, noc=noc, calib=calib, max_disp=self.max_disp or self.default_max_disp,
        )


@DATASETS.register("eth3d")
def eth3d(root: Optional[str | Path] = None, split: str = "all", scenes: Optional[List[str]] = None,
          max_disp: Optional[int] = None) -> ETH3D:
    """ETH3D two-view training scenes (split all | finetune | test, the paper's) or the test scenes
    without GT (split testing); max_disp 64."""
    return ETH3D(root, split, scenes, max_disp)
