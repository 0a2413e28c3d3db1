"""Reading ahead: the next pair is read (and its hints drawn) on a worker thread while the caller works on this one."""

from __future__ import annotations

import os
import sys
import threading
from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterator, TypeVar

T = TypeVar("T")

BACKGROUND_NICE = 19  # the reader's niceness: it takes what the caller's threads leave


def background() -> None:
    """Give the calling thread the lowest CPU priority (Linux, where niceness is per thread; elsewhere
    nothing): it then runs when a core is idle instead of sharing one with the caller's kernels, whose
    rows are split evenly between their threads, so that one slowed thread slows them all."""
    if sys.platform.startswith("linux"):
        try:
            os.setpriority(os.PRIO_PROCESS, threading.get_native_id(), BACKGROUND_NICE)
        except OSError:  # not allowed here: the thread keeps its priority
            pass


def read_ahead(read: Callable[[int], T], n: int) -> Iterator[T]:
    """``read(0) .. read(n - 1)`` in order, ``read(i + 1)`` on one worker thread while the caller has
    ``read(i)``: decoding (PNG, PFM) and drawing hints fill the core the caller's single-threaded
    stages leave idle (the worker runs in the :func:`background`). An error of ``read(i)`` is raised
    where item ``i`` is asked for, as a plain loop would raise it; closing the iterator waits for the
    read under way, then stops."""
    if n <= 0:
        return
    with ThreadPoolExecutor(1, thread_name_prefix="gstereo-read", initializer=background) as pool:
        pending = pool.submit(read, 0)
        for i in range(n):
            item = pending.result()
            if i + 1 < n:
                pending = pool.submit(read, i + 1)
            yield item
