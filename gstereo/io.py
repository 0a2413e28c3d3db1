"""File readers and writers: PFM, KITTI 16-bit PNG, scaled 8-bit disparity PNG, images, calib files.

Every reader raises :class:`~gstereo.errors.GStereoError` with one line naming the file when it is
missing, unreadable or malformed. Disparities come back as (H, W) float32 pixels; writers are atomic
(temp file in the same folder, then ``os.replace``).
"""

from __future__ import annotations

import os
import re
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import Dict, Tuple, Union

import cv2
import numpy as np

from .atomic import atomic_write_bytes as _atomic_write
from .errors import GStereoError

PathLike = Union[str, Path]

# type, width, height, scale, then exactly one whitespace (or CRLF) before the raw floats
_PFM_HEADER = re.compile(rb"\A(P[Ff])\s+(\d+)\s+(\d+)\s+([-+]?[0-9.]+(?:[eE][-+]?\d+)?)(?:\r\n|\s)")


def _existing(path: PathLike, what: str) -> Path:
    p = Path(path)
    if not p.is_file():
        raise GStereoError(f"{what} not found: {p}")
    return p


# ----------------------------------------------------------------------------------------- PFM
def read_pfm(path: PathLike) -> np.ndarray:
    """Read a PFM file (grayscale ``Pf`` or colour ``PF``, either endianness).

    Returns:
        (H, W) or (H, W, 3) float32, top row first (PFM stores rows bottom-up). Values are as
        stored (inf stays inf); the header's scale only gives the byte order (negative = little).
    """
    p = _existing(path, "PFM file")
    raw = p.read_bytes()
    m = _PFM_HEADER.match(raw[:256])
    if m is None:
        raise GStereoError(f"{p}: not a PFM file (header {raw[:16]!r})")
    kind, w, h, scale = m.group(1), int(m.group(2)), int(m.group(3)), float(m.group(4))
    if w <= 0 or h <= 0 or scale == 0:
        raise GStereoError(f"{p}: bad PFM header (width {w}, height {h}, scale {scale})")
    ch = 3 if kind == b"PF" else 1
    n = w * h * ch
    body = raw[m.end():]
    if len(body) < 4 * n:
        raise GStereoError(f"{p}: truncated PFM, {len(body)} data bytes for {w}x{h}x{ch} floats ({4 * n})")
    data = np.frombuffer(body, dtype="<f4" if scale < 0 else ">f4", count=n)
    shape = (h, w, 3) if ch == 3 else (h, w)
    return np.ascontiguousarray(np.flipud(data.reshape(shape)).astype(np.float32))


def read_pfm_disparity(path: PathLike) -> Tuple[np.ndarray, np.ndarray]:
    """Read a 1-channel PFM disparity map: (disp (H, W) float32 px, 0 where unknown; valid (H, W) bool).

    Unknown = non-finite (Middlebury / ETH3D store inf) or <= 0.
    """
    disp = read_pfm(path)
    if disp.ndim != 2:
        raise GStereoError(f"{path}: expected a 1-channel (Pf) disparity, got shape {disp.shape}")
    valid = np.isfinite(disp) & (disp > 0)
    return np.where(valid, disp, 0.0).astype(np.float32), valid


def write_pfm(path: PathLike, array: np.ndarray, little_endian: bool = True) -> None:
    """Write (H, W) or (H, W, 3) values as PFM (rows bottom-up, scale -1 little / 1 big endian)."""
    a = np.asarray(array)
    if not (a.ndim == 2 or (a.ndim == 3 and a.shape[2] == 3)) or a.size == 0:
        raise GStereoError(f"write_pfm: expected (H, W) or (H, W, 3) values, got shape {a.shape}")
    kind = "PF" if a.ndim == 3 else "Pf"
    h, w = a.shape[:2]
    header = f"{kind}\n{w} {h}\n{-1.0 if little_endian else 1.0}\n".encode()
    body = np.flipud(a).astype("<f4" if little_endian else ">f4").tobytes()
    _atomic_write(path, header + body)


# ------------------------------------------------------------------------ disparity PNG formats
def _read_unchanged(p: Path, what: str) -> np.ndarray:
    img = cv2.imread(str(p), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise GStereoError(f"{p}: unreadable {what}")
    return img


def read_kitti_png(path: PathLike) -> Tuple[np.ndarray, np.ndarray]:
    """Read a KITTI disparity PNG (uint16, disparity = value / 256, 0 = no GT).

    Returns:
        (disp (H, W) float32 px with 0 where unknown, valid (H, W) bool).
    """
    p = _existing(path, "KITTI disparity PNG")
    raw = _read_unchanged(p, "KITTI disparity PNG")
    if raw.dtype != np.uint16 or raw.ndim != 2:
        raise GStereoError(f"{p}: KITTI disparity must be a 1-channel 16-bit PNG, got {raw.dtype} shape {raw.shape}")
    # one pass into one new array (astype then divide: two, whose page faults took 2 ms a KITTI frame); exact
    return np.multiply(raw, np.float32(1 / 256), dtype=np.float32), raw > 0


def write_kitti_png(path: PathLike, disp: np.ndarray, valid: np.ndarray | None = None) -> None:
    """Write (H, W) disparity px as KITTI uint16 PNG: round(disp * 256), clipped to [1, 65535]
    where valid (default: finite and > 0), 0 elsewhere."""
    d = np.asarray(disp, dtype=np.float64)
    if d.ndim != 2:
        raise GStereoError(f"write_kitti_png: expected (H, W) disparity, got shape {d.shape}")
    v = d > 0 if valid is None else np.asarray(valid, dtype=bool)
    if v.shape != d.shape:
        raise GStereoError(f"write_kitti_png: valid {v.shape} does not match disparity {d.shape}")
    v = v & np.isfinite(d)
    out = np.zeros(d.shape, np.uint16)
    out[v] = np.clip(np.round(d[v] * 256.0), 1, 65535).astype(np.uint16)
    ok, buf = cv2.imencode(".png", out)
    if not ok:  # pragma: no cover - OpenCV always encodes uint16 PNG
        raise GStereoError(f"{path}: PNG encoding failed")
    _atomic_write(path, buf.tobytes())


def read_pair_map(folder: PathLike, name: str, what: str = "map") -> np.ndarray:
    """A per-pair (H, W) map given by the user: ``folder/<name>.npy``, ``.pfm`` or KITTI 16-bit
    ``.png`` (``/`` in ``name`` may also be written ``_``). Values as stored, float32."""
    for stem in dict.fromkeys((name, name.replace("/", "_"))):
        for ext in (".npy", ".pfm", ".png"):
            p = Path(folder) / f"{stem}{ext}"
            if not p.is_file():
                continue
            if ext == ".npy":
                try:
                    m = np.load(p, allow_pickle=False)
                except (OSError, ValueError) as e:
                    raise GStereoError(f"{p}: unreadable .npy {what} ({e})") from None
            elif ext == ".pfm":
                m = read_pfm(p)
            else:
                m = read_kitti_png(p)[0]
            m = np.squeeze(np.asarray(m, np.float32))
            if m.ndim != 2:
                raise GStereoError(f"{p}: {what} must be one (H, W) channel, got shape {m.shape}")
            return m
    raise GStereoError(f"no {what} for {name!r} in {folder} (expected {name}.npy, .pfm or .png)")


def read_gray(path: PathLike, what: str = "image") -> np.ndarray:
    """Read an 8- or 16-bit PNG as (H, W) integers as stored (first channel of a colour file)."""
    p = _existing(path, what)
    img = _read_unchanged(p, what)
    return img[..., 0] if img.ndim == 3 else img


def read_scaled_png(path: PathLike, scale: float) -> Tuple[np.ndarray, np.ndarray]:
    """Read an integer disparity PNG with disparity = value / ``scale``, 0 = unknown
    (Middlebury v2 ``groundtruth.png``, 2005/2006 ``disp1.png``). Returns (disp float32, valid)."""
    if not scale > 0:
        raise GStereoError(f"{path}: disparity scale must be > 0, got {scale}")
    raw = read_gray(path, "disparity PNG")
    return raw.astype(np.float32) / np.float32(scale), raw > 0


# ----------------------------------------------------------------------------------------- images
def read_image(path: PathLike) -> np.ndarray:
    """Read an image as (H, W, 3) uint8 RGB (gray becomes 3 channels, 16-bit is scaled to 8)."""
    p = _existing(path, "image")
    img = cv2.imread(str(p), cv2.IMREAD_COLOR)
    if img is None:
        raise GStereoError(f"{p}: unreadable image")
    return cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


_READERS: Dict[int, ThreadPoolExecutor] = {}  # one reader thread per process (a forked worker makes its own)


def read_pair(left: PathLike, right: PathLike) -> Tuple[np.ndarray, np.ndarray]:
    """:func:`read_image` of a stereo pair, the right image decoded on a second thread meanwhile
    (OpenCV's decoders release the GIL: a KITTI pair takes about as long as one image). Errors as
    :func:`read_image`, the left image's first."""
    pool = _READERS.get(os.getpid())
    if pool is None:
        pool = _READERS[os.getpid()] = ThreadPoolExecutor(1, thread_name_prefix="gstereo-read")
    right_img = pool.submit(read_image, right)
    return read_image(left), right_img.result()


# ------------------------------------------------------------------------------------ calib files
def read_middlebury_calib(path: PathLike) -> Dict[str, float]:
    """Parse a Middlebury / ETH3D ``calib.txt`` (``cam0=[f 0 cx; 0 f cy; 0 0 1]``, ``key=value``).

    Returns:
        dict with ``focal``, ``cx0``, ``cx1``, ``cy`` (px) from the camera matrices and every numeric
        ``key=value`` line (``baseline`` mm, ``doffs`` px, ``ndisp``, ``width``, ``height``, ...).
    """
    p = _existing(path, "calib.txt")
    out: Dict[str, float] = {}
    for line in p.read_text(errors="replace").splitlines():
        if "=" not in line:
            continue
        key, val = (s.strip() for s in line.split("=", 1))
        try:
            if key in ("cam0", "cam1"):
                m = np.array([float(x) for x in val.strip("[]").replace(";", " ").split()]).reshape(3, 3)
                out["focal"] = float(m[0, 0])
                out["cx" + key[-1]] = float(m[0, 2])
                out["cy"] = float(m[1, 2])
            else:
                out[key] = float(val)
        except ValueError:
            raise GStereoError(f"{p}: cannot parse calib line {line.strip()!r}") from None
    if "focal" not in out:
        raise GStereoError(f"{p}: no cam0=[...] matrix in calib file")
    return out


def read_kitti_calib(path: PathLike) -> Dict[str, np.ndarray]:
    """Parse a KITTI calib text file (``KEY: v1 v2 ...`` lines) into float64 arrays by key."""
    p = _existing(path, "KITTI calib file")
    out: Dict[str, np.ndarray] = {}
    for line in p.read_text(errors="replace").splitlines():
        key, sep, val = line.partition(":")
        if not sep:
            continue
        try:
            out[key.strip()] = np.array([float(x) for x in val.split()], dtype=np.float64)
        except ValueError:
            continue  # non-numeric entries such as calib_time
    return out
