"""KITTI raw drives with Velodyne scans (``kitti-raw``) and object-style LiDAR frames (``kitti-velodyne``).

``kitti-raw`` lists the official raw layout under ``root``::

    <date>/calib_cam_to_cam.txt, calib_velo_to_cam.txt
    <date>/<date>_drive_<nnnn>_sync/image_02/data/<frame>.png   (left), image_03/data (right)
    <date>/<date>_drive_<nnnn>_sync/velodyne_points/data/<frame>.bin

with GT from the KITTI depth-completion annotations (Uhrig et al. 2017): uint16 PNG, depth (m) =
value / 256, 0 = none, in ``<drive>_sync/proj_depth/groundtruth/image_02/<frame>.png`` inside the
drive folder, or under ``gt_root`` as the depth-completion release lays it out
(``data_depth_annotated/<train|val>/<drive>_sync/proj_depth/groundtruth/image_02``). Depth becomes
disparity with the rectified calibration, ``d = f b / z`` (:class:`gstereo.lidar.Calib`). The
annotations skip the first and last 5 frames of each drive: frames without GT are not listed and
their number is in ``dataset.skipped``. Names are ``<date>_drive_<nnnn>/<frame>``.

``kitti-velodyne`` lists a folder in the KITTI object layout (``image_2``, ``image_3``,
``velodyne/*.bin``, ``calib/*.txt`` with P2/P3/R0_rect/Tr_velo_to_cam), frames without GT: a hint
source (``--hints lidar``) for prediction, not for scoring.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, Optional

import numpy as np

from ..errors import GStereoError
from ..hints import depth_to_disparity
from ..io import read_kitti_png, read_pair
from ..lidar import Calib, read_object_calib, read_raw_calib
from . import DATASETS
from .base import StereoDataset, StereoSample, require_dir, select_scenes

RAW_SOURCE = "KITTI raw data (synced+rectified drive and calibration zips) from cvlibs.net"
GT_SOURCE = "data_depth_annotated.zip, KITTI depth completion, from cvlibs.net"


def read_depth_png(path: Path) -> np.ndarray:
    """A depth-completion PNG (uint16, metres = value / 256, 0 = none) as (H, W) float32 metres."""
    depth, _ = read_kitti_png(path)  # same encoding as KITTI disparity PNGs
    return depth


class KITTIRaw(StereoDataset):
    """Frames of KITTI raw drives that have depth-completion GT."""

    name = "kitti-raw"
    default_max_disp = 192

    def __init__(
        self,
        root: str | Path,
        drives: Optional[List[str]] = None,
        gt_root: Optional[str | Path] = None,
        scenes: Optional[List[str]] = None,
        max_disp: Optional[int] = None,
    ) -> None:
        super().__init__()
        root = require_dir(root, "KITTI raw", RAW_SOURCE)
        gt_root = require_dir(gt_root, "KITTI depth-completion GT", GT_SOURCE) if gt_root else None
        drive_dirs = sorted(root.glob("*/*_drive_*_sync"))
        if not drive_dirs:
            raise GStereoError(f"KITTI raw: no <date>/<date>_drive_<nnnn>_sync folders in {root} ({RAW_SOURCE})")
        found = {d.name[: -len("_sync")]: d for d in drive_dirs}
        if drives:
            missing = [d for d in drives if d.removesuffix("_sync") not in found]
            if missing:
                raise GStereoError(f"KITTI raw: drive(s) {', '.join(missing)} not in {root}; found {', '.join(found)}")
            found = {d.removesuffix("_sync"): found[d.removesuffix("_sync")] for d in drives}
        self.skipped = 0
        self._calibs: Dict[Path, Calib] = {}
        items: List[Dict[str, Any]] = []
        for drive, ddir in found.items():
            gt_dir = self._gt_dir(ddir, gt_root)
            left_dir = ddir / "image_02" / "data"
            frames = sorted(left_dir.glob("*.png"))
            if not frames:
                raise GStereoError(f"KITTI raw: no frames in {left_dir}")
            for left in frames:
                gt = gt_dir / left.name if gt_dir is not None else None
                if gt is None or not gt.is_file():
                    self.skipped += 1
                    continue
                velo = ddir / "velodyne_points" / "data" / f"{left.stem}.bin"
                items.append(dict(name=f"{drive}/{left.stem}", left=left, right=ddir / "image_03" / "data" / left.name,
                                  gt=gt, velodyne=velo if velo.is_file() else None, date_dir=ddir.parent))
        self.items = select_scenes(items, scenes, "KITTI raw")
        self.max_disp = max_disp

    @staticmethod
    def _gt_dir(drive_dir: Path, gt_root: Optional[Path]) -> Optional[Path]:
        rel = Path(drive_dir.name) / "proj_depth" / "groundtruth" / "image_02"
        candidates = [drive_dir / "proj_depth" / "groundtruth" / "image_02"]
        if gt_root is not None:
            candidates = [gt_root / s / rel for s in ("train", "val", ".")] + candidates
        return next((c for c in candidates if c.is_dir()), None)

    def calib(self, date_dir: Path) -> Calib:
        if date_dir not in self._calibs:
            self._calibs[date_dir] = read_raw_calib(date_dir)
        return self._calibs[date_dir]

    def load(self, item: Dict[str, Any]) -> StereoSample:
        calib = self.calib(item["date_dir"])
        depth = read_depth_png(item["gt"])
        left, right = read_pair(item["left"], item["right"])
        if depth.shape != left.shape[:2]:
            raise GStereoError(f"{item['gt']}: GT {depth.shape} does not match image {left.shape[:2]}")
        disp = depth_to_disparity(depth, calib.focal, calib.baseline)
        return StereoSample(
            name=item["name"], left=left, right=right, disp=disp, valid=depth > 0,
            calib=dict(calib.as_dict(), source=str(item["date_dir"])),
            max_disp=self.max_disp or self.default_max_disp,
            extra={"velodyne": item["velodyne"], "calib": calib, "depth_gt": depth},
        )


class KITTIVelodyneFrames(StereoDataset):
    """Object-layout frames with a Velodyne scan and no GT (``valid`` is all False)."""

    name = "kitti-velodyne"
    default_max_disp = 192

    def __init__(self, root: str | Path, scenes: Optional[List[str]] = None) -> None:
        super().__init__()
        root = require_dir(root, "KITTI Velodyne frames", "KITTI object layout: image_2, image_3, velodyne, calib")
        folders = [root] if (root / "image_2").is_dir() else sorted(p for p in root.iterdir() if (p / "image_2").is_dir())
        items: List[Dict[str, Any]] = []
        for f in folders:
            calibs = sorted((f / "calib").glob("*.txt"))
            for left in sorted((f / "image_2").glob("*.png")):
                velo = f / "velodyne" / f"{left.stem}.bin"
                calib = f / "calib" / f"{left.stem}.txt"
                if not calib.is_file() and len(calibs) == 1:
                    calib = calibs[0]  # one calibration for the folder
                if not velo.is_file() or not calib.is_file():
                    raise GStereoError(f"KITTI Velodyne frames: {left.name} in {f} needs velodyne/{velo.name} and a calib/*.txt")
                name = left.stem if f == root else f"{f.name}/{left.stem}"
                items.append(dict(name=name, left=left, right=f / "image_3" / left.name, velodyne=velo, calib=calib))
        if not items:
            raise GStereoError(f"KITTI Velodyne frames: no image_2/*.png under {root}")
        self.items = select_scenes(items, scenes, "KITTI Velodyne frames")

    def load(self, item: Dict[str, Any]) -> StereoSample:
        left, right = read_pair(item["left"], item["right"])
        calib = read_object_calib(item["calib"])
        H, W = left.shape[:2]
        return StereoSample(
            name=item["name"], left=left, right=right, disp=np.zeros((H, W), np.float32),
            valid=np.zeros((H, W), bool), calib=dict(calib.as_dict(), source=str(item["calib"])),
            max_disp=self.default_max_disp, extra={"velodyne": item["velodyne"], "calib": calib},
        )


@DATASETS.register("kitti-raw")
def kitti_raw(root: str | Path, drives: Optional[List[str]] = None, gt_root: Optional[str | Path] = None,
              scenes: Optional[List[str]] = None, max_disp: Optional[int] = None) -> KITTIRaw:
    """KITTI raw drives (root holds <date>/ folders) with depth-completion GT; Velodyne hints."""
    return KITTIRaw(root, drives, gt_root, scenes, max_disp)


@DATASETS.register("kitti-velodyne")
def kitti_velodyne(root: str | Path, scenes: Optional[List[str]] = None) -> KITTIVelodyneFrames:
    """KITTI object-layout frames with Velodyne scans (image_2, image_3, velodyne, calib), no GT."""
    return KITTIVelodyneFrames(root, scenes)
