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
