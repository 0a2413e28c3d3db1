"""--guidance on the installed `gstereo` console script (subprocess): VPP end to end, the black-box
opencv-sgbm, and bad input (unknown guidance, VPP options out of range, a RAFT-Stereo checkpoint of
another variant) as one line and exit 2. On the real KITTI frames, VPP guides OpenCV SGBM."""

from __future__ import annotations

import json

import pytest
import torch

from tests.conftest import gstereo, need, one_error
from tests.test_outputs_cli import SYNTH

@pytest.mark.parametrize("args,words", [
    (["--guide", "test", "--guidance", "paint"], ["--guidance", "modulation, vpp", "paint"]),
    (["--guide", "test", "--guidance", "vpp", "--vpp-opt", "wsize=4"], ["wsize", "odd"]),
    (["--guide", "test", "--guidance", "vpp", "--vpp-opt", "wsize=0"], ["wsize", ">= 1"]),
    (["--guide", "test", "--guidance", "vpp", "--vpp-opt", "alpha=1.5"], ["alpha", "[0, 1]"]),
    (["--guide", "test", "--guidance", "vpp", "--vpp-opt", "alpha=-0.2"], ["alpha", "[0, 1]"]),
    (["--guide", "test", "--guidance", "vpp", "--vpp-opt", "wsise=3"], ["unknown VPP option", "wsise"]),
    (["--guide", "test", "--vpp-opt", "wsize=5"], ["VPP options", "modulation"]),
    (["--guide", "test", "--model", "opencv-sgbm"], ["black box", "--guidance vpp"]),
])
def test_bad_guidance_is_one_line(tmp_path, args, words):
    one_error(gstereo("run", *SYNTH, "--results", tmp_path, *args), *words)

def test_train_rejects_unknown_guidance(tmp_path):
    one_error(gstereo("train", "--model", "psmnet-tiny", "--guide", "train", "--guidance", "paint",
                           "--out", tmp_path / "t"), "--guidance")

def test_wrong_variant_checkpoint_names_its_arguments(tmp_path):
    from gstereo.networks import create_model

    torch.save({"module." + k: v for k, v in create_model("raft-stereo-realtime").state_dict().items()},
               tmp_path / "raftstereo-realtime.pth")
    p = gstereo("run", *SYNTH, "--model", "raft-stereo", "--weights", tmp_path / "raftstereo-realtime.pth",
                "--results", tmp_path)
    one_error(p, "--model raft-stereo-realtime", "--shared_backbone", "--n_downsample 3")

def test_vpp_runs_opencv_sgbm_and_raft_stereo(tmp_path):
    for model in ("opencv-sgbm", "raft-stereo-tiny"):
        p = gstereo("run", *SYNTH, "--model", model, "--guide", "test", "--guidance", "vpp", "--vpp-opt", "wsize=5",
                    "--model-opt", "iters=2" if model.startswith("raft") else "mode=hh", "--json", "--results", tmp_path)
        assert p.returncode == 0, p.stderr
        rec = json.loads(p.stdout)
        assert rec["config"]["guidance"] == "vpp" and rec["config"]["vpp"]["wsize"] == 5
        assert rec["pipeline"]["vpp_inputs"]

def test_vpp_guides_opencv_sgbm_on_real_kitti(shared_data, tmp_path):
    root = need(shared_data, "kitti2015")
    bad3 = {}
    for g in (["--guide", "none"], ["--guide", "test", "--guidance", "vpp"]):
        p = gstereo("run", "kitti15", "--data-root", root, "--model", "opencv-sgbm", "--hints", "gt", "--density",
                    "0.05", *g, "--json", "--results", tmp_path)
        assert p.returncode == 0, p.stderr
        bad3[g[1]] = json.loads(p.stdout)["metrics"]["bad3"]
    assert bad3["test"] <= 0.7 * bad3["none"], bad3
