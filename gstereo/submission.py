"""Predicted disparity maps in each benchmark's own submission format (``--save-disp DIR``).

Layouts (:func:`layout_of`), so that the official devkits / SDKs can re-score them and the folder
can be zipped for a leaderboard:

- ``kitti`` (kitti12, kitti15): ``DIR/disp_0/<frame>.png``, 16-bit PNG of disparity * 256; predictions
  of 0 or below 1/256 px are stored as 1 (0 means "no value" to the devkit, which would fill them in).
- ``middlebury`` (MiddEval3): ``DIR/<split>/<scene>/disp0<NAME>.pfm`` and ``time<NAME>.txt``
  (seconds), the SDK's layout; ``NAME`` is the method (model, ``gd`` when guided).
- ``eth3d`` (two-view): ``DIR/low_res_two_view/<scene>.pfm`` and ``<scene>.txt`` (``runtime <s>``).
- ``pfm`` (every other dataset): ``DIR/<pair>.pfm``.

``fmt`` (``npy`` | ``pfm`` | ``png16``) overrides the layout: ``DIR/<pair>.<npy|pfm|png>`` for every
pair (``png16`` = the KITTI encoding). :func:`read_disparity` reads any of them back in px.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any, Dict, List, Optional, Union

import numpy as np

from . import io
from .atomic import atomic_write, atomic_write_text, require_writable_dir
from .datasets import default_split
from .errors import GStereoError

PathLike = Union[str, Path]
FORMATS = ("npy", "pfm", "png16")
LAYOUTS = {"kitti12": "kitti", "kitti15": "kitti", "middlebury": "middlebury", "eth3d": "eth3d"}
_SUFFIX = {"npy": ".npy", "pfm": ".pfm", "png16": ".png"}


def layout_of(dataset: str) -> str:
    """The submission layout of a dataset: ``kitti``, ``middlebury``, ``eth3d`` or ``pfm``."""
    return LAYOUTS.get(dataset, "pfm")


def check_disp_format(fmt: str) -> str:
    """``fmt`` when it is one of :data:`FORMATS`, else a one-line error naming them."""
    if fmt not in FORMATS:
        raise GStereoError(f"--save-disp-format must be one of {', '.join(FORMATS)}; got {fmt!r}")
    return fmt


def method_name(model: str, guided: bool) -> str:
    """The MiddEval3 method name of a run: the model's letters and digits, ``gd`` when guided (``sgmgd``)."""
    return re.sub(r"[^A-Za-z0-9]", "", model) + ("gd" if guided else "")


class DisparityWriter:
    """Writes each predicted map of a split into ``folder`` in ``dataset``'s submission layout.

    Args:
        folder: output folder (checked writable at construction). dataset, split: the run's.
        fmt: ``None`` (the dataset's layout) or one of :data:`FORMATS`. method: MiddEval3 ``NAME``.
    """

    def __init__(self, folder: PathLike, dataset: str, split: Optional[str] = None, fmt: Optional[str] = None,
                 method: str = "gstereo") -> None:
        if fmt is not None:
            check_disp_format(fmt)
        self.folder = require_writable_dir(folder, "--save-disp")
        self.layout = fmt or layout_of(dataset)
        self.split, self.method = split or "", method
        self.written: List[Path] = []

    def path(self, name: str) -> Path:
        """Where the map of pair ``name`` goes."""
        f, lay = self.folder, self.layout
        if lay == "kitti":
            return f / "disp_0" / f"{name}.png"
        if lay == "middlebury":
            return f / self.split / name / f"disp0{self.method}.pfm"
        if lay == "eth3d":
            return f / "low_res_two_view" / f"{name}.pfm"
        return f / f"{name}{_SUFFIX.get(lay, '.pfm')}"

    def write(self, name: str, disp: np.ndarray, seconds: float) -> List[Path]:
        """Write the (H, W) disparity in px of pair ``name`` (and its runtime, s, where the layout has one)."""
        d = np.asarray(disp, np.float32)
        if d.ndim != 2:
            raise GStereoError(f"{name}: a disparity map is (H, W), got shape {d.shape}")
        p = self.path(name)
        p.parent.mkdir(parents=True, exist_ok=True)
        if p.suffix == ".png":
            # round(d * 256) clipped to [1, 65535]: a prediction of 0 or below 1/256 px is kept (as 1), not "no value"
            io.write_kitti_png(p, d, valid=np.isfinite(d) & (d >= 0))
        elif p.suffix == ".npy":
            atomic_write(p, lambda fh: np.save(fh, d, allow_pickle=False))
        else:
            io.write_pfm(p, d)
        out = [p]
        if self.layout == "middlebury":
            out.append(atomic_write_text(p.with_name(f"time{self.method}.txt"), f"{seconds:.6g}\n"))
        elif self.layout == "eth3d":
            out.append(atomic_write_text(p.with_suffix(".txt"), f"runtime {seconds:.6g}\n"))
        self.written += out
        return out

    def on_pair(self, entry: Dict[str, Any], pred: np.ndarray, *_: Any) -> None:
        """The ``on_pair`` hook of :func:`gstereo.evaluate.run_split`."""
        self.write(entry["name"], pred, entry["seconds"])


def writer_for(folder: Optional[PathLike], fmt: Optional[str], cfg: Any) -> Optional[DisparityWriter]:
    """The ``--save-disp`` writer of a run config (None without a folder); checks the folder before any work."""
    if fmt is not None:
        check_disp_format(fmt)
        if folder is None:
            raise GStereoError(f"--save-disp-format {fmt} needs --save-disp DIR")
    if folder is None:
        return None
    return DisparityWriter(folder, cfg.dataset, cfg.split or default_split(cfg.dataset), fmt,
                           method_name(cfg.model, cfg.guide == "test"))


def read_disparity(path: PathLike) -> np.ndarray:
    """A saved map back as (H, W) float32 px: KITTI 16-bit ``.png`` (0 -> 0), ``.pfm`` or ``.npy``."""
    p = Path(path)
    if p.suffix == ".png":
        return io.read_kitti_png(p)[0]
    if p.suffix == ".pfm":
        return io.read_pfm(p)
    if p.suffix == ".npy":
        try:
            return np.load(p, allow_pickle=False).astype(np.float32)
        except (OSError, ValueError) as e:
            raise GStereoError(f"{p}: unreadable .npy disparity ({e})") from None
    raise GStereoError(f"{p}: unknown disparity file type (expected .png, .pfm or .npy)")


def predict_split(cfg: Any, writer: DisparityWriter, progress: bool = True) -> Dict[str, Any]:
    """Predict every pair of ``cfg``'s split (no GT needed, no metrics, no record) into ``writer``.

    Hints come only from files (``hints="file"``) or the LiDAR scan (``hints="lidar"``): a split
    without GT has nothing to sample from. Returns ``{"pairs", "seconds_per_pair", "files"}``.
    """
    from .evaluate import run_split

    if cfg.guide == "test" and cfg.hints not in ("file", "lidar"):
        raise GStereoError("predict takes hints only from files (--hints-dir) or LiDAR (--hints lidar), "
                           f"got --hints {cfg.hints or 'default'}: a split without GT has none to sample")
    rec = run_split(cfg, results_dir=None, progress=progress, on_pair=writer.on_pair, score=False)
    return {"pairs": rec["dataset"]["pairs"], "seconds_per_pair": rec["seconds_per_image"], "files": writer.written}
