"""The benchmark scripts run as documented (tiny sizes: they are not timed here) and fail with one
``error:`` line on bad input. The official PSMNet side needs a checkout, which CI does not have."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch

from gstereo.networks import create_model
from gstereo.networks.checkpoints import save_checkpoint

BENCH = Path(__file__).resolve().parents[1] / "benchmarks"
ENV = dict(os.environ, OMP_NUM_THREADS="1")


def _bench(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(BENCH / "bench_psmnet.py"), *args],
                          capture_output=True, text=True, env=ENV, timeout=300)


def test_bench_psmnet_on_a_real_pair_and_trained_weights(tmp_path):
    """``--pair`` sets the size from the images, ``--weights`` loads a checkpoint for every case,
    ``--fp64`` reports each fp32 side's distance to float64; the JSON holds what was printed."""
    rng = np.random.default_rng(0)
    pair = [str(tmp_path / f"{s}.png") for s in "lr"]
    for p in pair:
        cv2.imwrite(p, (rng.random((64, 96, 3)) * 255).astype(np.uint8))
    torch.manual_seed(1)
    ckpt = tmp_path / "w.pt"
    save_checkpoint(ckpt, create_model("psmnet-tiny"))
    out = tmp_path / "r.json"
    r = _bench("--model", "psmnet-tiny", "--pair", *pair, "--weights", str(ckpt), "--repeats", "1",
               "--no-guide", "--fp64", "--threads", "1", "--json", str(out))
    assert r.returncode == 0, r.stderr
    assert "psmnet-tiny 64x96 fp32, weights " + str(ckpt) in r.stdout
    res = json.loads(out.read_text())
    err = res["fp32_error_px"]["gstereo"]
    assert 0 <= err["mean"] <= err["p99.9"] <= err["max"] < 0.1
    assert [row["case"] for row in res["rows"]] == ["gstereo", "fp64", "fp64-input32"]
    assert f"max {err['max']:.2e}" in r.stdout
    rounding = res["fp64_input32_error_px"]  # the input's float32 rounding alone moves it, but less than fp32 does
    assert 0 < rounding["mean"] < err["mean"]


@pytest.mark.parametrize("args, message", [
    (["--weights", "/nonexistent/w.pt"], "error: checkpoint not found: /nonexistent/w.pt"),
    (["--pair", "/nonexistent/l.png", "/nonexistent/r.png"], "error: image not found: /nonexistent/l.png"),
    (["--official", "/nonexistent"], "error: /nonexistent is not a PSMNet checkout"),
])
def test_bench_psmnet_bad_input_is_one_line(args, message):
    r = _bench("--model", "psmnet-tiny", *args)
    assert r.returncode != 0 and "Traceback" not in r.stderr
    assert r.stderr.strip().splitlines() == [r.stderr.strip()] and r.stderr.startswith(message)


def test_bench_sgm_pipeline_runs_what_the_cli_runs(shared_data):
    """The end-to-end SGM benchmark times the run's loop per image (copies of a real KITTI frame) and every
    stage of a guided `gstereo run` on it, and the two OpenCV modes in the same rounds, then the aggregations'
    memory floor; a missing data root is one line."""
    from tests.conftest import need

    script = BENCH / "bench_sgm_pipeline.py"
    r = subprocess.run([sys.executable, str(script), "--data-root", str(need(shared_data, "kitti2015")), "--repeat", "1",
                        "--disp", "64", "--copies", "2"], capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr
    assert "end to end over 2 + 1 copies" in r.stdout
    assert 0 < float(next(ln for ln in r.stdout.splitlines() if ln.startswith("gstereo run, per image")).split()[-2])
    stages = next(line for line in r.stdout.splitlines() if line.startswith("gstereo stages:"))
    for stage in ("read", "hints", "right_view", "census_cost", "aggregate_wta", "refine", "metrics", "record"):
        assert f"{stage} " in stages
    assert "ratio end to end / MODE_SGBM" in r.stdout and "right_view=own" in r.stdout
    floor = next(line for line in r.stdout.splitlines() if line.startswith("memory floor of the two aggregations"))
    assert 0 < float(floor.split(": ")[1].split(" s")[0])
    assert "end to end with both aggregations at that floor" in r.stdout
    alone = next(line for line in r.stdout.splitlines() if line.startswith("SGM alone"))
    assert 0 < float(alone.split(": ")[1].split("x")[0]) and "(bar: <= 0.60)" in alone
    bad = subprocess.run([sys.executable, str(script), "--data-root", "/nonexistent"], capture_output=True, text=True,
                         timeout=300)
    assert bad.returncode != 0 and bad.stderr.strip().splitlines() == [bad.stderr.strip()]
    assert bad.stderr.startswith("error: KITTI 2015 stereo not found")
