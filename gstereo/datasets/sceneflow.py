"""SceneFlow (``sceneflow``): FlyingThings3D, Driving and Monkaa frames with left PFM disparity.

A family folder holds ``frames_cleanpass`` (or ``frames_finalpass``) and ``disparity``:
FlyingThings3D ``frames_<pass>/<TRAIN|TEST>/<A|B|C>/<NNNN>/{left,right}/NNNN.png``, Driving
``frames_<pass>/<focal>/<direction>/<speed>/{left,right}/*.png``, Monkaa ``frames_<pass>/<scene>/{left,right}/*.png``;
``disparity/`` mirrors ``frames_<pass>/`` with ``left/*.pfm``. The root is one family folder or a folder
holding ``flyingthings3d/``, ``driving/``, ``monkaa/`` (any case). ``TEST`` is FlyingThings3D's test set;
``TRAIN`` is its training set plus every Driving and Monkaa frame present.

The split string may also name the pass and the family, joined by ``-`` or ``/``: ``"TEST"``,
``"TRAIN-finalpass"``, ``"TRAIN-driving"``.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, List, Optional


from ..errors import GStereoError
from ..io import read_pair, read_pfm_disparity
from . import DATASETS
from .base import StereoDataset, StereoSample, require_dir, select_scenes

SOURCE = ("frames_cleanpass / frames_finalpass and disparity archives of FlyingThings3D, Driving and Monkaa "
          "from lmb.informatik.uni-freiburg.de (SceneFlow datasets)")
FAMILIES = ("flyingthings3d", "driving", "monkaa")
# left-image glob below frames_<pass>/ (FlyingThings3D: below its TRAIN|TEST folder)
PATTERNS = {"flyingthings3d": "*/*/left/*.png", "driving": "*/*/*/left/*.png", "monkaa": "*/left/*.png"}
CHOICES = {"split": ["TRAIN", "TEST"], "frames": ["cleanpass", "finalpass"], "subset": ["all", *FAMILIES]}


def _family_of(folder: Path, frames: str) -> str:
    top = folder / f"frames_{frames}"
    if (top / "TRAIN").is_dir() or (top / "TEST").is_dir():
        return "flyingthings3d"
    return "driving" if any(p.name.endswith("mm_focallength") for p in top.iterdir()) else "monkaa"


def find_families(root: Path, frames: str) -> Dict[str, Path]:
    """Family name -> its folder (the one holding ``frames_<pass>``) under ``root``."""
    if (root / f"frames_{frames}").is_dir():
        return {_family_of(root, frames): root}
    found = {}
    for child in sorted(p for p in root.iterdir() if p.is_dir()):
        fam = child.name.lower()
        if fam in FAMILIES and (child / f"frames_{frames}").is_dir():
            found[fam] = child
    return found


def parse_split(split: str) -> Dict[str, str]:
    """``"TRAIN-finalpass-driving"`` -> {split, frames, subset}; parts in any order, case-insensitive."""
    out: Dict[str, str] = {}
    for tok in (t for t in split.replace("/", "-").split("-") if t):
        hits = [(f, v) for f, vals in CHOICES.items() for v in vals if v.lower() == tok.lower()]
        if not hits:
            allowed = " | ".join("|".join(v) for v in CHOICES.values())
            raise GStereoError(f"sceneflow: unknown split part {tok!r} in {split!r} (parts: {allowed})")
        out[hits[0][0]] = hits[0][1]
    return out


class SceneFlow(StereoDataset):
    """SceneFlow frames; ``name`` is ``<family>/<path below frames_<pass>>/<frame>``."""

    name = "sceneflow"
    default_max_disp = 192

    def __init__(self, root: Optional[str | Path] = None, split: str = "TEST", scenes: Optional[List[str]] = None,
                 max_disp: Optional[int] = None, frames: Optional[str] = None, subset: Optional[str] = None) -> None:
        super().__init__()
        opts = {"split": "TEST", "frames": "cleanpass", "subset": "all", **parse_split(split)}
        for key, val in (("frames", frames), ("subset", subset)):
            if val is not None:
                if val not in CHOICES[key]:
                    raise GStereoError(f"sceneflow: {key} must be one of {', '.join(CHOICES[key])}, got {val!r}")
                opts[key] = val
        sp, fr, sub = opts["split"], opts["frames"], opts["subset"]
        base = require_dir(root, "SceneFlow", SOURCE)
        fams = find_families(base, fr)
        if not fams:
            raise GStereoError(f"SceneFlow: no frames_{fr}/ in {base} or in its flyingthings3d/driving/monkaa "
                               f"folders ({SOURCE})")
        wanted = [f for f in FAMILIES if sub in ("all", f)]
        if sp == "TEST":
            wanted = [f for f in wanted if f == "flyingthings3d"]
            if not wanted:
                raise GStereoError(f"SceneFlow: {sub} has no TEST split (only FlyingThings3D has one)")
        missing = [f for f in wanted if f not in fams]
        if missing and (sub != "all" or sp == "TEST"):
            raise GStereoError(f"SceneFlow: {', '.join(missing)} (frames_{fr}) not found in {base} ({SOURCE})")
        items: List[Dict[str, Any]] = []
        for fam in (f for f in wanted if f in fams):
            items += self._list(fam, fams[fam], fr, sp)
        if not items:
            raise GStereoError(f"SceneFlow: no {sp} frames in {', '.join(str(fams[f]) for f in wanted if f in fams)}")
        self.items = select_scenes(items, scenes, "SceneFlow")
        self.split, self.frames, self.max_disp = sp, fr, max_disp

    @staticmethod
    def _list(fam: str, folder: Path, frames: str, split: str) -> List[Dict[str, Any]]:
        img_top, disp_top = folder / f"frames_{frames}", folder / "disparity"
        if fam == "flyingthings3d":
            img_top, disp_top = img_top / split, disp_top / split
            prefix = f"{fam}/{split}"
        else:
            prefix = fam
        require_dir(disp_top, f"SceneFlow {fam} disparity", SOURCE)
        focal = 1050.0
        items = []
        for left in sorted(img_top.glob(PATTERNS[fam])):
            rel = left.parent.parent.relative_to(img_top)
            disp = disp_top / rel / "left" / f"{left.stem}.pfm"
            if not disp.is_file():
                raise GStereoError(f"SceneFlow: frame {fam}/{rel.as_posix()}/{left.stem} has no GT ({disp} missing)")
            if fam == "driving":
                focal = 450.0 if rel.parts[0].startswith("15mm") else 1050.0
            items.append(dict(name=f"{prefix}/{rel.as_posix()}/{left.stem}", left=left,
                              right=left.parent.parent / "right" / left.name, disp=disp, focal=focal))
        return items

    def load(self, item: Dict[str, Any]) -> StereoSample:
        disp, valid = read_pfm_disparity(item["disp"])
        left, right = read_pair(item["left"], item["right"])
        return StereoSample(
            name=item["name"], left=left, right=right,
            disp=disp, valid=valid, noc=None, calib={"focal": item["focal"], "baseline": 1.0},
            max_disp=self.max_disp or self.default_max_disp,
        )


@DATASETS.register("sceneflow")
def sceneflow(root: Optional[str | Path] = None, split: str = "TEST", scenes: Optional[List[str]] = None,
              max_disp: Optional[int] = None, frames: Optional[str] = None, subset: Optional[str] = None) -> SceneFlow:
    """SceneFlow: FlyingThings3D TEST, or TRAIN (+ Driving, Monkaa); cleanpass | finalpass; max_disp 192."""
    return SceneFlow(root, split, scenes, max_disp, frames, subset)
