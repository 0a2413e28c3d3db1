"""`gstereo train`: options wired to TrainConfig, one-line errors."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
import torch
import yaml
from typer.testing import CliRunner

from gstereo.cli import app
from tests.conftest import gstereo, one_error


def test_smoke_train_command_writes_a_checkpoint(tmp_path):
    out = tmp_path / "run"
    args = ["train", "--model", "psmnet-tiny", "--dataset", "synthetic", "--data-opt", "n=2", "--data-opt", "height=32",
            "--data-opt", "width=64", "--data-opt", "max_disp=16", "--model-opt", "maxdisp=32", "--guide", "train",
            "--crop", "32x64", "--batch-size", "2", "--steps", "1", "--no-amp", "--out", str(out)]
    res = CliRunner().invoke(app, args, catch_exceptions=False)
    assert res.exit_code == 0, res.output
    assert "step 1/1" in res.output
    st = torch.load(out / "checkpoint.pt", weights_only=False)
    assert st["guide"] == "train" and st["train_config"]["dataset_kwargs"]["n"] == 2 and st["amp"] is None


@pytest.mark.parametrize("option, value, says", [
    ("crop", "256by512", "--crop takes HxW"), ("lr", "0", "--lr must be > 0"), ("steps", "-3", "--steps must be > 0"),
    ("density", "1.5", "hint density must be in (0, 1]"),
])
def test_training_rules_are_the_same_from_the_cli_and_an_experiments_file(tmp_path, option, value, says):
    """TrainConfig holds every rule of a training: `gstereo train --OPTION VALUE` and an experiments file whose
    recipe (or training) says the same fail with the same one line, before anything runs."""
    from gstereo.errors import GStereoError
    from gstereo.experiments import load_matrix
    from gstereo.experiments.config import PACKAGED

    extra = ["--guide", "train"] if option == "density" else []
    one_error(gstereo("train", f"--{option}", value, *extra, "--out", tmp_path / "run"), says)
    assert not (tmp_path / "run").exists()
    over = tmp_path / "over.yaml"
    recipe = {"recipe": "cpu-tiny-ft", "steps": 160, "batch_size": 3,
              option: value if option == "crop" else yaml.safe_load(value)}
    over.write_text(f"include: {PACKAGED}\nprofiles:\n  cpu:\n    recipes:\n      kitti: {json.dumps(recipe)}\n")
    (tmp_path / "data").mkdir()
    with pytest.raises(GStereoError) as e:  # what `gstereo reproduce --config over.yaml` reports, before any work
        load_matrix(str(over), "cpu", tmp_path / "res", str(tmp_path / "data"), check=True)
    assert says in str(e.value) and "recipe 'kitti'" in str(e.value) and "over.yaml" in str(e.value)


def test_exception_bad_guide_exits_2_without_traceback(tmp_path):
    p = subprocess.run([sys.executable, "-m", "gstereo.cli", "train", "--guide", "test", "--out", str(tmp_path)],
                       capture_output=True, text=True, timeout=120)
    assert p.returncode == 2 and p.stderr.strip().startswith("error: --guide must be one of none, train")
    assert "Traceback" not in p.stderr
