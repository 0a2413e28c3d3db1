"""Fixtures for the experiment-matrix tests: the packaged matrix expanded with no real data present."""

from __future__ import annotations

from pathlib import Path

import pytest

from gstereo.experiments.config import PACKAGED, load_config, with_profile
from gstereo.experiments.expansion import expand


@pytest.fixture
def no_data(tmp_path, monkeypatch) -> Path:
    """An empty data root: `requires:` specs (real samples) drop out and ids do not depend on ../shared."""
    root = tmp_path / "data"
    root.mkdir()
    monkeypatch.delenv("GSTEREO_DATA_ROOT", raising=False)
    return root


@pytest.fixture
def make_matrix(tmp_path, no_data):
    """``make_matrix(profile, results=None, path=None, retrain=True)`` -> Matrix of the packaged (or given)
    YAML; by default every training is planned (``retrain``), shipped weights or not."""

    def make(profile: str = "cpu", results: Path = None, path: Path = None, retrain: bool = True):
        cfg, name = with_profile(load_config(path or PACKAGED), profile)
        return expand(cfg, name, results or tmp_path / "results", str(no_data), retrain=retrain)

    return make
