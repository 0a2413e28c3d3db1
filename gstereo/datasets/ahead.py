"""Reading ahead: the next pair is read (and its hints drawn) on a worker thread while the caller works on this one."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor
from typing import Callable, Iterator, TypeVar

T = TypeVar("T")


def read_ahead(read: Callable[[int], T], n: int) -> Iterator[T]:
    """``read(0) .. read(n - 1)`` in order, ``read(i + 1)`` on one worker thread while the caller has
    ``read(i)``: decoding (PNG, PFM) and drawing hints fill the core the caller's single-threaded
    stages leave idle. An error of ``read(i)`` is raised where item ``i`` is asked for, as a plain
    loop would raise it; closing the iterator waits for the read under way, then stops."""
    if n <= 0:
        return
    with ThreadPoolExecutor(1, thread_name_prefix="gstereo-read") as pool:
        pending = pool.submit(read, 0)
        for i in range(n):
            item = pending.result()
            if i + 1 < n:
                pending = pool.submit(read, i + 1)
            yield item
