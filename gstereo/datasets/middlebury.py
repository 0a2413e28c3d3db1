"""Middlebury stereo: MiddEval3 / 2014 (``middlebury``), v2 (``middlebury-v2``), 2005/2006 (``middlebury-2006``).

``middlebury`` splits are ``<subset><resolution>``: ``trainingQ|H|F`` lists MiddEval3
``training<R>/<scene>/{im0,im1.png, disp0GT.pfm, mask0nocc.png, calib.txt}``; ``additionalQ|H|F``
lists the 13 full-size 2014 scenes ``<Scene>-perfect/{im0,im1.png, disp0.pfm, calib.txt}`` and
downscales them on load (images INTER_AREA, disparity / scale over whole blocks of GT, masks nearest);
``testQ|H|F`` lists MiddEval3 ``test<R>/<scene>/{im0,im1.png, calib.txt}`` (no GT, for ``gstereo predict``).
GT inf = unknown; mask 255 = non-occluded (128 occluded). ``max_disp`` is calib ``ndisp`` at the
loaded resolution.
"""

from __future__ import annotations

import math
import re
from pathlib import Path
from typing import Any, Dict, List, Optional, Tuple

import cv2
import numpy as np

from ..errors import GStereoError
from ..io import read_gray, read_middlebury_calib, read_pair, read_pfm_disparity, read_scaled_png
from . import DATASETS
from .base import StereoDataset, StereoSample, no_gt, require_dir, select_scenes

# The 2014 scenes with GT outside MiddEval3 training (PROTOCOLS.md, the paper's "additional" split)
ADDITIONAL = ["Backpack", "Bicycle1", "Cable", "Classroom1", "Couch", "Flowers", "Mask", "Shopvac",
              "Sticks", "Storage", "Sword1", "Sword2", "Umbrella"]
SCALE = {"F": 1, "H": 2, "Q": 4}
SRC_EVAL3 = ("MiddEval3-data-<R>.zip + MiddEval3-GT0-<R>.zip from vision.middlebury.edu/stereo/submit3")
SRC_2014 = "<Scene>-perfect.zip from vision.middlebury.edu/stereo/data/scenes2014"
SRC_V2 = ("Middlebury v2 pairs (vision.middlebury.edu/stereo/data, 2001/2003 scenes) laid out as "
          "<scene>/imL.png, imR.png, groundtruth.png, info.txt")
SRC_2006 = "vision.middlebury.edu/stereo/data/scenes2005 and scenes2006 (<Size> zips: view1, view5, disp1)"
# calib entries in pixels, divided by the scale factor when a full-size scene is downscaled
_PIXEL_KEYS = ("focal", "cx0", "cx1", "cy", "doffs", "vmin", "vmax")


def downscale_disparity(disp: np.ndarray, valid: np.ndarray, scale: int) -> Tuple[np.ndarray, np.ndarray]:
    """Downscale GT disparity by an integer factor, keeping unknown pixels unknown.

    Args:
        disp: (H, W) float32 px at full size. valid: (H, W) bool. scale: factor s >= 1.

    Returns:
        (ceil(H/s), ceil(W/s)) disparity in px of the small image (block mean / s) and validity:
        a block is valid only when all its pixels are (unknown values are never averaged in); the
        partial blocks at the bottom and right edges use the pixels they have.
    """
    if disp.shape != valid.shape or disp.ndim != 2:
        raise GStereoError(f"downscale_disparity: disp {disp.shape} and valid {valid.shape} must be equal (H, W)")
    if scale == 1:
        return disp, valid
    H, W = disp.shape
    h, w = math.ceil(H / scale), math.ceil(W / scale)
    d = np.zeros((h * scale, w * scale), np.float64)
    v = np.zeros((h * scale, w * scale), np.int32)
    inside = np.zeros((h * scale, w * scale), np.int32)
    d[:H, :W] = np.where(valid, disp, 0.0)
    v[:H, :W] = valid
    inside[:H, :W] = 1
    n_valid = v.reshape(h, scale, w, scale).sum(axis=(1, 3))  # h x w
    ok = n_valid == inside.reshape(h, scale, w, scale).sum(axis=(1, 3))
    mean = d.reshape(h, scale, w, scale).sum(axis=(1, 3)) / np.maximum(n_valid, 1)
    return np.where(ok, mean / scale, 0.0).astype(np.float32), ok


def _resize(img: np.ndarray, shape: Tuple[int, int], interp: int) -> np.ndarray:
    return img if img.shape[:2] == shape else cv2.resize(img, (shape[1], shape[0]), interpolation=interp)


class Middlebury(StereoDataset):
    """MiddEval3 training pairs or the 2014 "additional" scenes at Q, H or F resolution."""

    name = "middlebury"
    default_max_disp = 256  # only when calib.txt has no ndisp

    def __init__(self, root: Optional[str | Path] = None, split: str = "trainingQ",
                 scenes: Optional[List[str]] = None, max_disp: Optional[int] = None,
                 resolution: Optional[str] = None) -> None:
        super().__init__()
        m = re.fullmatch(r"(training|additional|test)[-/]?([QHF]?)", split)
        if m is None:
            raise GStereoError(f"middlebury: split must be training|additional|test + Q|H|F (e.g. 'additionalQ'), got {split!r}")
        subset, res = m.group(1), m.group(2) or resolution or "Q"
        if resolution is not None and resolution != res:
            raise GStereoError(f"middlebury: split {split!r} and resolution {resolution!r} disagree")
        if res not in SCALE:
            raise GStereoError(f"middlebury: resolution must be Q, H or F, got {res!r}")
        self.split, self.resolution, self.max_disp = f"{subset}{res}", res, max_disp
        label = f"Middlebury {subset}{res}"
        src = SRC_2014 if subset == "additional" else SRC_EVAL3.replace("<R>", res)
        base = require_dir(root, label, src)
        items = self._list_additional(base, res, label) if subset == "additional" else \
            self._list_eval3(base, subset, res, label, src)
        if not items:
            want = "Backpack-perfect/ ... Umbrella-perfect/" if subset == "additional" else f"{subset}{res}/<scene>/im0.png"
            raise GStereoError(f"{label}: no scenes found, expected {base}/{want} ({src})")
        self.items = select_scenes(items, scenes, label)

    @staticmethod
    def _list_eval3(base: Path, subset: str, res: str, label: str, src: str) -> List[Dict[str, Any]]:
        folder = require_dir(base / f"{subset}{res}", label, src)
        items = []
        for d in sorted(p for p in folder.iterdir() if (p / "im0.png").is_file()):
            if subset == "test":
                items.append(dict(name=d.name, left=d / "im0.png", right=d / "im1.png", disp=None, noc=None,
                                  calib=d / "calib.txt", scale=1))
                continue
            if not (d / "disp0GT.pfm").is_file():
                raise GStereoError(f"{label}: scene {d.name} has no GT ({d / 'disp0GT.pfm'} missing; {src})")
            items.append(dict(name=d.name, left=d / "im0.png", right=d / "im1.png", disp=d / "disp0GT.pfm",
                              noc=d / "mask0nocc.png" if (d / "mask0nocc.png").is_file() else None,
                              calib=d / "calib.txt", scale=1))
        return items

    @staticmethod
    def _list_additional(base: Path, res: str, label: str) -> List[Dict[str, Any]]:
        items = []
        for scene in ADDITIONAL:
            d = base / f"{scene}-perfect"
            if not d.is_dir():
                continue
            if not (d / "disp0.pfm").is_file():
                raise GStereoError(f"{label}: scene {scene} has no GT ({d / 'disp0.pfm'} missing; {SRC_2014})")
            items.append(dict(name=scene, left=d / "im0.png", right=d / "im1.png", disp=d / "disp0.pfm",
                              noc=d / "mask0nocc.png" if (d / "mask0nocc.png").is_file() else None,
                              calib=d / "calib.txt", scale=SCALE[res]))
        return items

    def load(self, item: Dict[str, Any]) -> StereoSample:
        s = item["scale"]
        left, right = read_pair(item["left"], item["right"])
        disp, valid = read_pfm_disparity(item["disp"]) if item["disp"] is not None else no_gt(left)
        mask = read_gray(item["noc"], "occlusion mask") if item["noc"] is not None else None
        for what, path, a in (("right image", item["right"], right), ("GT", item["disp"], disp),
                              ("occlusion mask", item["noc"], mask)):
            if a is not None and a.shape[:2] != left.shape[:2]:  # never resized to fit: a wrong file
                raise GStereoError(f"{item['name']}: {what} {path} is {a.shape[1]}x{a.shape[0]} px but the left "
                                   f"image {item['left']} is {left.shape[1]}x{left.shape[0]}; they must be the same size")
        disp, valid = downscale_disparity(disp, valid, s)
        shape = disp.shape
        left, right = _resize(left, shape, cv2.INTER_AREA), _resize(right, shape, cv2.INTER_AREA)
        noc = None
        if mask is not None:
            noc = (_resize(mask, shape, cv2.INTER_NEAREST) == 255) & valid
        calib: Dict[str, Any] = read_middlebury_calib(item["calib"])
        for k in _PIXEL_KEYS:
            if k in calib:
                calib[k] /= s
        calib.update(width=shape[1], height=shape[0], scale=s)
        if "ndisp" in calib:
            calib["ndisp"] = math.ceil(calib["ndisp"] / s)
        return StereoSample(
            name=item["name"], left=left, right=right, disp=disp, valid=valid, noc=noc, calib=calib,
            max_disp=self.max_disp or int(calib.get("ndisp", self.default_max_disp)),
        )


class MiddleburyV2(StereoDataset):
    """Middlebury v2 pairs ``<scene>/imL.png, imR.png, groundtruth.png`` (value / scale, 0 unknown),
    ``nonocc.png`` (255 = non-occluded), ``info.txt`` (line 1 scale, line 2 max disparity)."""

    name = "middlebury-v2"
    default_max_disp = 64

    def __init__(self, root: Optional[str | Path] = None, split: str = "all",
                 scenes: Optional[List[str]] = None, max_disp: Optional[int] = None) -> None:
        super().__init__()
        if split != "all":
            raise GStereoError(f"middlebury-v2: the only split is 'all' (choose pairs with scenes), got {split!r}")
        base = require_dir(root, "Middlebury v2", SRC_V2)
        items = [dict(name=d.name, left=d / "imL.png", right=d / "imR.png", disp=d / "groundtruth.png",
                      noc=d / "nonocc.png" if (d / "nonocc.png").is_file() else None, info=d / "info.txt")
                 for d in sorted(p for p in base.iterdir() if (p / "imL.png").is_file())]
        for it in items:
            for key in ("disp", "info"):
                if not it[key].is_file():
                    raise GStereoError(f"Middlebury v2: scene {it['name']} has no GT ({it[key]} missing)")
        if not items:
            raise GStereoError(f"Middlebury v2: no <scene>/imL.png folders in {base} ({SRC_V2})")
        self.items = select_scenes(items, scenes, "Middlebury v2")
        self.max_disp = max_disp

    @staticmethod
    def _info(path: Path) -> Tuple[float, Optional[int]]:
        vals = path.read_text().split()
        try:
            return float(vals[0]), (int(float(vals[1])) if len(vals) > 1 else None)
        except (ValueError, IndexError):
            raise GStereoError(f"{path}: expected the disparity scale (and max disparity), got {vals[:2]}") from None

    def load(self, item: Dict[str, Any]) -> StereoSample:
        scale, top = self._info(item["info"])
        disp, valid = read_scaled_png(item["disp"], scale)
        noc = None if item["noc"] is None else (read_gray(item["noc"], "occlusion mask") == 255) & valid
        calib = {"scale": scale} if top is None else {"scale": scale, "ndisp": top + 1}
        left, right = read_pair(item["left"], item["right"])
        return StereoSample(
            name=item["name"], left=left, right=right,
            disp=disp, valid=valid, noc=noc, calib=calib,
            max_disp=self.max_disp or calib.get("ndisp", self.default_max_disp),
        )


class Middlebury2006(StereoDataset):
    """Middlebury 2005/2006 ``<Size>/<scene>/view1.png`` (left), ``view5.png`` (right), ``disp1.png``
    (value / size factor: FullSize 1, HalfSize 2, ThirdSize 3; 0 unknown). No occlusion masks."""

    name = "middlebury-2006"
    FACTOR = {"FullSize": 1, "HalfSize": 2, "ThirdSize": 3}

    def __init__(self, root: Optional[str | Path] = None, split: str = "HalfSize",
                 scenes: Optional[List[str]] = None, max_disp: Optional[int] = None) -> None:
        super().__init__()
        if split not in self.FACTOR:
            raise GStereoError(f"middlebury-2006: split must be one of {', '.join(self.FACTOR)}, got {split!r}")
        self.factor = self.FACTOR[split]
        self.default_max_disp = math.ceil(256 / self.factor)  # 8-bit GT bounds the range
        label = f"Middlebury 2005/2006 {split}"
        folder = require_dir(require_dir(root, label, SRC_2006) / split, label, SRC_2006)
        items = [dict(name=d.name, left=d / "view1.png", right=d / "view5.png", disp=d / "disp1.png")
                 for d in sorted(p for p in folder.iterdir() if (p / "view1.png").is_file())]
        for it in items:
            if not it["disp"].is_file():
                raise GStereoError(f"{label}: scene {it['name']} has no GT ({it['disp']} missing)")
        if not items:
            raise GStereoError(f"{label}: no <scene>/view1.png folders in {folder} ({SRC_2006})")
        self.items = select_scenes(items, scenes, label)
        self.max_disp = max_disp

    def load(self, item: Dict[str, Any]) -> StereoSample:
        disp, valid = read_scaled_png(item["disp"], self.factor)
        left, right = read_pair(item["left"], item["right"])
        return StereoSample(
            name=item["name"], left=left, right=right,
            disp=disp, valid=valid, noc=None, calib={"scale": self.factor},
            max_disp=self.max_disp or self.default_max_disp,
        )


@DATASETS.register("middlebury")
def middlebury(root: Optional[str | Path] = None, split: str = "trainingQ", scenes: Optional[List[str]] = None,
               max_disp: Optional[int] = None, resolution: Optional[str] = None) -> Middlebury:
    """Middlebury 2014: MiddEval3 training<R> or the 13 additional -perfect scenes, R in Q|H|F."""
    return Middlebury(root, split, scenes, max_disp, resolution)


@DATASETS.register("middlebury-v2")
def middlebury_v2(root: Optional[str | Path] = None, split: str = "all", scenes: Optional[List[str]] = None,
                  max_disp: Optional[int] = None) -> MiddleburyV2:
    """Middlebury v2 pairs (tsukuba, venus, teddy, cones) with info.txt scale."""
    return MiddleburyV2(root, split, scenes, max_disp)


@DATASETS.register("middlebury-2006")
def middlebury_2006(root: Optional[str | Path] = None, split: str = "HalfSize", scenes: Optional[List[str]] = None,
                    max_disp: Optional[int] = None) -> Middlebury2006:
    """Middlebury 2005/2006 scenes (view1/view5, disp1 / size factor); root holds HalfSize/."""
    return Middlebury2006(root, split, scenes, max_disp)
