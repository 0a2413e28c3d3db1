"""Shared fixtures: the real samples in ../shared/data (skipped when absent), devices; the installed
``gstereo`` script as users and schedulers call it, and its one-line error contract."""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("GSTEREO_SHARED_DATA", ROOT.parent / "shared" / "data"))


def pytest_addoption(parser):
    parser.addoption("--device", default="cpu", help="torch device for tests (cpu or cuda)")


@pytest.fixture
def device(request):
    return request.config.getoption("--device")


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Path of ../shared/data; tests that need it skip cleanly when it is absent."""
    if not SHARED.is_dir():
        pytest.skip(f"shared sample data not found at {SHARED}")
    return SHARED


def need(shared: Path, rel: str) -> Path:
    """``shared / rel``, or skip the test when that sample is missing."""
    p = shared / rel
    if not p.exists():
        pytest.skip(f"sample {rel} not in {shared}")
    return p


def gstereo(*args, cwd=None, env=None, timeout: float = 300) -> subprocess.CompletedProcess:
    """Run the installed console script ``gstereo *args`` in a subprocess (text output captured)."""
    exe = shutil.which("gstereo")
    assert exe, "console script gstereo not installed (pip install -e .)"
    return subprocess.run([exe, *map(str, args)], cwd=cwd, env=env, capture_output=True, text=True, timeout=timeout)


def one_error(p: subprocess.CompletedProcess, *words: str) -> str:
    """Exit 2 and exactly one ``error: ...`` line on stderr, the last one (progress and warnings may come
    before it), naming each of ``words`` (case-insensitive); no traceback. Returns the line."""
    assert "Traceback" not in p.stderr and "Traceback" not in p.stdout, p.stderr
    lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
    assert p.returncode == 2, (p.returncode, p.stderr)
    assert [ln for ln in lines if ln.startswith("error:")] == lines[-1:] and lines[-1].startswith("error: "), p.stderr
    for w in words:
        assert w.lower() in lines[-1].lower(), (w, lines[-1])
    return lines[-1]
