"""Atomic file writes (temp file + fsync + ``os.replace``) and output folders checked up front.

A reader never sees a half-written file and a crash never corrupts an existing one. Files get
the mode any other tool would give them (``0666`` less the user's umask), not the temp file's 0600.
"""

from __future__ import annotations

import os
import tempfile
from pathlib import Path
from typing import Callable, IO, Union

from .errors import GStereoError

PathLike = Union[str, Path]


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def atomic_write(path: PathLike, write: Callable[[IO[bytes]], None]) -> Path:
    """Call ``write(f)`` on a temp file next to ``path``, then move it over ``path``."""
    p = Path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(prefix=f".{p.name}.", suffix=".tmp", dir=p.parent)
    except OSError as e:
        raise GStereoError(f"cannot write {p}: {e.strerror or e}") from None
    try:
        with os.fdopen(fd, "wb") as f:
            write(f)
            f.flush()
            os.fchmod(f.fileno(), 0o666 & ~_umask())
            os.fsync(f.fileno())
        os.replace(tmp, p)
    except BaseException as e:
        if os.path.exists(tmp):
            os.unlink(tmp)
        if isinstance(e, OSError):  # a full disk, a quota: the file named, the old one untouched
            raise GStereoError(f"cannot write {p}: {e.strerror or e} (the previous file, if any, is unchanged)") from None
        raise
    return p


def atomic_write_bytes(path: PathLike, data: bytes) -> Path:
    return atomic_write(path, lambda f: f.write(data))


def atomic_write_text(path: PathLike, text: str) -> Path:
    return atomic_write_bytes(path, text.encode("utf-8"))


def require_writable_dir(path: PathLike, what: str) -> Path:
    """Create folder ``path`` if needed and check that files can be written in it, before any work.

    ``what`` names it in the error (e.g. ``"--results"``). Raises :class:`GStereoError` when it is
    a file, sits below a file, or cannot be written.
    """
    p = Path(path).expanduser()
    if p.exists() and not p.is_dir():
        raise GStereoError(f"{what} {p} is a file, not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
        with tempfile.TemporaryFile(dir=p):
            pass
    except OSError as e:
        raise GStereoError(f"{what} {p} is not a writable folder: {e.strerror or e}") from None
    return p
