"""Memory a pipeline needs for one pair, checked against what the machine has before it starts.

The estimates are bytes per cost-volume voxel (pixels x disparities), measured here with peak RSS
on random pairs (CPU, float32): guided census SGM 4.3-5.1 B (8 paths, LR check, right view),
PSMNet (width 32) 18.6 B and PSMNet-tiny (width 8) 5.6 B at 256x512 px, 192 disparities. They are
rounded up; each pipeline declares its own (``Pipeline.bytes_per_voxel``, a network's ``StereoNet.bytes_per_voxel``);
pipelines without an estimate (iResNet, whose volumes are 2D) are not checked.
"""

from __future__ import annotations

from pathlib import Path
from typing import Optional

from .errors import GStereoError

SGM_BYTES = 6.0  # per pixel x disparity
MCCNN_SGM_BYTES = SGM_BYTES + 4.0  # plus the float32 cosine volume
PSMNET_BYTES_AT_WIDTH_32 = 22.0  # scales with the network's feature width


def available_bytes(device: str = "cpu") -> Optional[int]:
    """Free memory: the CUDA device's, else the smaller of MemAvailable and the cgroup's headroom
    (Linux); None when unknown."""
    if device.startswith("cuda"):
        import torch

        return int(torch.cuda.mem_get_info()[0]) if torch.cuda.is_available() else None
    free = []
    try:
        for line in Path("/proc/meminfo").read_text().splitlines():
            if line.startswith("MemAvailable:"):
                free.append(int(line.split()[1]) * 1024)
        limit = Path("/sys/fs/cgroup/memory.max").read_text().strip()
        if limit != "max":
            free.append(int(limit) - int(Path("/sys/fs/cgroup/memory.current").read_text()))
    except (OSError, ValueError, IndexError):
        pass
    return min(free) if free else None


def check_memory(what: str, height: int, width: int, max_disp: int, per_voxel: Optional[float],
                 device: str = "cpu", hint: str = "") -> None:
    """Raise :class:`GStereoError` when ``height x width x max_disp x per_voxel`` bytes exceed the
    free memory; the message says how much is needed, what is free, and ``hint`` (how to lower it)."""
    if per_voxel is None:
        return
    need = float(height) * width * max_disp * per_voxel
    free = available_bytes(device)
    if free is not None and need > free:
        raise GStereoError(
            f"{what} on {height}x{width} px with {max_disp} disparities needs about {need / 2**30:.1f} GiB, "
            f"{free / 2**30:.1f} GiB are free on {device}: {hint or 'use smaller images or fewer disparities'}"
        )
