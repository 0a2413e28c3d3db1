"""KITTI 2012 (``kitti12``) and KITTI 2015 (``kitti15``) stereo: lists the official ``training/`` layout
(and ``testing/``, the same image folders without GT).

KITTI 2015: ``training/image_2``, ``image_3``, ``disp_occ_0`` (all), ``disp_noc_0`` (non-occluded),
optional ``calib_cam_to_cam/<id>.txt``. KITTI 2012: ``training/colored_0``, ``colored_1``,
``disp_occ``, ``disp_noc``, optional ``calib/<id>.txt``. Only ``*_10`` frames have GT. Disparity
PNGs are uint16 / 256 with 0 = no GT; ``noc`` is None when the noc folder is absent.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, Optional

from ..errors import GStereoError
from ..io import read_kitti_calib, read_kitti_png, read_pair
from . import DATASETS
from .base import StereoDataset, StereoSample, no_gt, require_dir, select_scenes

# 2011_09_26 rectified calibration (P_rect_02 / P_rect_03), used when a frame has no calib file
DEFAULT_CALIB = {"focal": 721.5377, "baseline": 0.5327, "cx": 609.5593, "cy": 172.854}

LAYOUTS: Dict[str, Dict[str, str]] = {
    "kitti15": dict(label="KITTI 2015 stereo", left="image_2", right="image_3", occ="disp_occ_0",
                    noc="disp_noc_0", calib="calib_cam_to_cam", p_left="P_rect_02", p_right="P_rect_03",
                    source="data_scene_flow.zip (+ data_scene_flow_calib.zip) from cvlibs.net, KITTI Stereo 2015"),
    "kitti12": dict(label="KITTI 2012 stereo", left="colored_0", right="colored_1", occ="disp_occ",
                    noc="disp_noc", calib="calib", p_left="P2", p_right="P3",
                    source="data_stereo_flow.zip (+ data_stereo_flow_calib.zip) from cvlibs.net, KITTI Stereo 2012"),
}


class KITTIStereo(StereoDataset):
    """KITTI frames: ``training`` with GT, ``testing`` without (for ``gstereo predict``); ``name`` is
    the frame id (``000000_10``)."""

    default_max_disp = 192

    def __init__(self, which: str, root: Optional[str | Path], split: str = "training",
                 scenes: Optional[List[str]] = None, max_disp: Optional[int] = None) -> None:
        super().__init__()
        self.name, self.layout = which, LAYOUTS[which]
        lay = self.layout
        if split not in ("training", "testing"):
            raise GStereoError(f"{lay['label']}: split must be 'training' (with GT) or 'testing' (no GT), got {split!r}")
        base = require_dir(require_dir(root, lay["label"], lay["source"]) / split, lay["label"], lay["source"])
        left_dir = require_dir(base / lay["left"], lay["label"], lay["source"])
        has_gt = split == "training"
        if has_gt:
            require_dir(base / lay["occ"], f"{lay['label']} GT", lay["source"])
        items: List[Dict[str, Any]] = []
        for left in sorted(left_dir.glob("*_10.png")):
            fid = left.stem
            occ = base / lay["occ"] / left.name
            if has_gt and not occ.is_file():
                raise GStereoError(f"{lay['label']}: frame {fid} has no GT ({occ} missing)")
            noc = base / lay["noc"] / left.name
            calib = base / lay["calib"] / f"{fid.split('_')[0]}.txt"
            items.append(dict(name=fid, left=left, right=base / lay["right"] / left.name, disp=occ if has_gt else None,
                              noc=noc if has_gt and noc.is_file() else None, calib=calib if calib.is_file() else None))
        if not items:
            raise GStereoError(f"{lay['label']}: no *_10.png frames in {left_dir} ({lay['source']})")
        self.items = select_scenes(items, scenes, lay["label"])
        self.max_disp = max_disp

    def _calib(self, path: Optional[Path]) -> Dict[str, Any]:
        if path is None:
            return dict(DEFAULT_CALIB, source="default (2011_09_26)")
        c = read_kitti_calib(path)
        pl, pr = c.get(self.layout["p_left"]), c.get(self.layout["p_right"])
        if pl is None or pr is None or pl.size != 12 or pr.size != 12:
            raise GStereoError(f"{path}: needs 3x4 {self.layout['p_left']} and {self.layout['p_right']}")
        f = float(pl[0])
        return dict(focal=f, baseline=float(pl[3] - pr[3]) / f, cx=float(pl[2]), cy=float(pl[6]), source=str(path))

    def load(self, item: Dict[str, Any]) -> StereoSample:
        left, right = read_pair(item["left"], item["right"])
        disp, valid = read_kitti_png(item["disp"]) if item["disp"] is not None else no_gt(left)
        if disp.shape != left.shape[:2]:
            raise GStereoError(f"{item['disp']}: GT is {_wh(disp)}, its image {item['left']} is {_wh(left)}")
        noc = None
        if item["noc"] is not None:
            _, noc = read_kitti_png(item["noc"])
            if noc.shape != valid.shape:
                raise GStereoError(f"{item['noc']}: non-occlusion GT is {_wh(noc)}, {item['disp']} is {_wh(disp)}")
            noc &= valid
        return StereoSample(
            name=item["name"], left=left, right=right,
            disp=disp, valid=valid, noc=noc, calib=self._calib(item["calib"]),
            max_disp=self.max_disp or self.default_max_disp,
        )


def _wh(a) -> str:
    return f"{a.shape[1]}x{a.shape[0]}"


@DATASETS.register("kitti15")
def kitti15(root: Optional[str | Path] = None, split: str = "training", scenes: Optional[List[str]] = None,
            max_disp: Optional[int] = None) -> KITTIStereo:
    """KITTI 2015 stereo frames (root holds training/image_2 ..., testing/image_2 ...); max_disp 192."""
    return KITTIStereo("kitti15", root, split, scenes, max_disp)


@DATASETS.register("kitti12")
def kitti12(root: Optional[str | Path] = None, split: str = "training", scenes: Optional[List[str]] = None,
            max_disp: Optional[int] = None) -> KITTIStereo:
    """KITTI 2012 stereo frames (root holds training/colored_0 ..., testing/colored_0 ...); max_disp 192."""
    return KITTIStereo("kitti12", root, split, scenes, max_disp)
