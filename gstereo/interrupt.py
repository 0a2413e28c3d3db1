"""Ctrl-C and SIGTERM as one interrupt, raised only at safe points.

SLURM sends SIGTERM before it kills a job (time limit, preemption); every command treats it as Ctrl-C:
finished work is saved and the process exits 130. An interrupt that arrives inside :func:`critical`
(a training step, a compiled SGM kernel) is held until the section ends, so a step is either done
and counted or not started, and no exception lands inside numba-compiled code. One that arrives
while a module is being imported (commands import torch and the registries lazily) is delivered
again every 50 ms until the import is over: raised inside an extension's import (torch runs Python
code from C++ there), KeyboardInterrupt cannot be caught and aborts the process.
"""

from __future__ import annotations

import _thread
import contextlib
import signal
import threading
from typing import Any, Iterator

_DEPTH = 0
_PENDING = False
_RETRYING = False  # a delivery after an import is on its way
RETRY_S = 0.05


def request() -> None:
    """Interrupt now (KeyboardInterrupt), or when the current :func:`critical` section ends."""
    global _PENDING
    if _DEPTH > 0:
        _PENDING = True
        return
    raise KeyboardInterrupt


def _importing(frame: Any) -> bool:
    while frame is not None:
        if frame.f_code.co_filename.startswith("<frozen importlib._bootstrap"):
            return True
        frame = frame.f_back
    return False


def _redeliver(signum: int) -> None:
    global _RETRYING
    _RETRYING = False
    _thread.interrupt_main(signum)  # the handler runs again, in the main thread


def _handler(signum: int, frame: Any) -> None:
    global _RETRYING
    if _DEPTH == 0 and _importing(frame):
        if not _RETRYING:
            _RETRYING = True
            t = threading.Timer(RETRY_S, _redeliver, (signum,))
            t.daemon = True
            t.start()
        return
    request()


def install() -> None:
    """SIGINT and SIGTERM raise KeyboardInterrupt at the next safe point (main thread only)."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, _handler)
        signal.signal(signal.SIGTERM, _handler)


@contextlib.contextmanager
def critical() -> Iterator[None]:
    """A section no interrupt cuts: one that arrives meanwhile is raised when it ends."""
    global _DEPTH, _PENDING
    _DEPTH += 1
    try:
        yield
    finally:
        _DEPTH -= 1
        if _DEPTH == 0 and _PENDING:
            _PENDING = False
            raise KeyboardInterrupt


def pending() -> bool:
    """Whether an interrupt arrived inside the current :func:`critical` section (it is raised when the
    outermost one ends)."""
    return _PENDING


def hold() -> bool:
    """From now on every interrupt is held, never raised (the command's work is over: its exit code
    and last lines are being written); True when one arrived while the work was ending."""
    global _DEPTH
    _DEPTH += 1
    return _PENDING
