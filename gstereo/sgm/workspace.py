"""Per-thread arrays the SGM stages reuse from one call to the next (the cost and sum volumes,
the P2 maps, the sweeps' scratch): a fresh array of that size costs its page faults again on
every call, in the order of a millisecond per few MB on a virtual machine (``benchmarks/bench_sgm.py``)."""

from __future__ import annotations

import threading
from typing import Tuple

import numpy as np

_WORKSPACE = threading.local()


def aligned_empty(shape, dtype, align: int = 64, lead: int = 0) -> np.ndarray:
    """``np.empty(shape, dtype)`` (C-contiguous) whose flat element ``lead`` starts an ``align``-byte
    boundary. NumPy puts large arrays 16 bytes past a page, so every other 32-byte SIMD access of
    a (H, W, 128) uint16 volume would straddle two cache lines, which slows the sweeps."""
    dt = np.dtype(dtype)
    n = int(np.prod(shape))
    raw = np.empty(n + lead + align // dt.itemsize, dt)
    off = ((-(raw.ctypes.data + lead * dt.itemsize)) % align) // dt.itemsize
    return raw[off : off + n].reshape(shape)


def buffer(name: str, shape: Tuple[int, ...], dtype, align: int = 64, lead: int = 0) -> np.ndarray:
    """This thread's array ``name`` (contents undefined), reused while shape, dtype and alignment
    stay the same (:func:`aligned_empty`)."""
    key = (tuple(shape), np.dtype(dtype), align, lead)
    held = getattr(_WORKSPACE, name, None)
    if held is None or held[0] != key:
        setattr(_WORKSPACE, name, None)  # free the old one before allocating
        held = (key, aligned_empty(shape, dtype, align, lead))
        setattr(_WORKSPACE, name, held)
    return held[1]


def clear() -> None:
    """Free this thread's reused arrays."""
    _WORKSPACE.__dict__.clear()
