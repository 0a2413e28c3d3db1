"""CLI: the run record, --json, and one-line errors (exit != 0, no traceback) on bad input."""

from __future__ import annotations

import functools
import json
import sys

import cv2
import numpy as np
import pytest

from gstereo import cli, io

SMALL = ["--model", "sgm", "--max-disp", "32"]


def gst(capsys, monkeypatch, *args):
    """Run ``gstereo *args`` in-process; returns (exit code, stdout, stderr)."""
    monkeypatch.setattr(sys, "argv", ["gstereo", *map(str, args)])
    with pytest.raises(SystemExit) as e:
        cli.main()
        sys.exit(0)
    out = capsys.readouterr()
    return e.value.code or 0, out.out, out.err


def _kitti_layout(root, left_shape=(48, 96, 3), right_shape=(48, 96, 3), gt=True):
    rng = np.random.default_rng(0)
    for sub, shape in (("image_2", left_shape), ("image_3", right_shape)):
        (root / "training" / sub).mkdir(parents=True, exist_ok=True)
        cv2.imwrite(str(root / "training" / sub / "000000_10.png"), rng.integers(0, 255, shape, np.uint8))
    if gt:
        (root / "training" / "disp_occ_0").mkdir(parents=True, exist_ok=True)
        d = np.full(left_shape[:2], 5.0, np.float32)
        io.write_kitti_png(root / "training" / "disp_occ_0" / "000000_10.png", d)
    return root


def _one_line_error(code, err, *words):
    """Exit 2 with exactly one ``error:`` line on stderr that names what is wrong (each of ``words``)."""
    assert code == 2 and "Traceback" not in err, (code, err)
    lines = [line for line in err.strip().splitlines() if line.strip()]
    assert len(lines) == 1 and lines[0].startswith("error:"), err
    assert words and all(w in lines[0] for w in words), (words, lines[0])


def test_run_json_record(tmp_path, capsys, monkeypatch):
    code, out, err = gst(capsys, monkeypatch, "run", "synthetic", *SMALL, "--guide", "test",
                         "--limit", "1", "--results", tmp_path, "--json")
    assert code == 0, err
    rec = json.loads(out)
    assert {"bad2", "bad3", "bad4", "bad5", "avg"} <= set(rec["metrics"])
    assert rec["config"]["guide"] == "test" and rec["hint_density"]["image"] > 0.03
    assert (tmp_path / f"{rec['id']}.json").is_file()
    assert {"all", "nog", "noc", "occ"} <= set(rec["regions"])
    assert rec["config"]["split"] is None and rec["dataset"]["split"] == "train"  # the split read, said


def test_density_zero_equals_baseline(tmp_path, capsys, monkeypatch):
    base = ("run", "synthetic", *SMALL, "--limit", "1", "--results", tmp_path, "--json")
    _, out0, _ = gst(capsys, monkeypatch, *base)
    code, out1, err = gst(capsys, monkeypatch, *base, "--guide", "test", "--density", "0")
    assert code == 0 and "equals the baseline" in err
    assert json.loads(out0)["metrics"] == json.loads(out1)["metrics"]


def test_missing_data_root(tmp_path, capsys, monkeypatch):
    _one_line_error(*gst(capsys, monkeypatch, "run", "kitti15", "--data-root", tmp_path / "nope", "--results", tmp_path)[::2],
                    "KITTI 2015 stereo not found", str(tmp_path / "nope"), "cvlibs.net")


def test_scene_without_gt(tmp_path, capsys, monkeypatch):
    root = _kitti_layout(tmp_path / "k", gt=False)
    _one_line_error(*gst(capsys, monkeypatch, "run", "kitti15", "--data-root", root, *SMALL, "--results", tmp_path)[::2],
                    "KITTI 2015 stereo GT not found", "disp_occ_0")


def test_left_right_size_mismatch(tmp_path, capsys, monkeypatch):
    root = _kitti_layout(tmp_path / "k", right_shape=(40, 96, 3))
    code, _, err = gst(capsys, monkeypatch, "run", "kitti15", "--data-root", root, *SMALL, "--results", tmp_path)
    _one_line_error(code, err, "differ")


def test_corrupt_pfm(tmp_path, capsys, monkeypatch):
    scene = tmp_path / "mb" / "trainingQ" / "Bad"
    scene.mkdir(parents=True)
    img = np.random.default_rng(0).integers(0, 255, (32, 48, 3), np.uint8)
    cv2.imwrite(str(scene / "im0.png"), img)
    cv2.imwrite(str(scene / "im1.png"), img)
    (scene / "calib.txt").write_text("cam0=[100 0 24; 0 100 16; 0 0 1]\ncam1=[100 0 24; 0 100 16; 0 0 1]\n"
                                     "doffs=0\nbaseline=100\nwidth=48\nheight=32\nndisp=32\n")
    (scene / "disp0GT.pfm").write_bytes(b"Pf\n48 32\n-1.0\n" + b"\x00" * 100)  # truncated
    code, _, err = gst(capsys, monkeypatch, "run", "middlebury", "--data-root", tmp_path / "mb", *SMALL, "--results", tmp_path)
    _one_line_error(code, err, "PFM", "disp0GT.pfm")


@pytest.mark.parametrize("bad", [np.nan, -3.0])
def test_nan_or_negative_hints(tmp_path, capsys, monkeypatch, bad):
    root = _kitti_layout(tmp_path / "k")
    hints = np.zeros((48, 96), np.float32)
    hints[10, 10], hints[20, 20] = 4.0, bad
    (tmp_path / "h").mkdir()
    np.save(tmp_path / "h" / "000000_10.npy", hints)
    code, _, err = gst(capsys, monkeypatch, "run", "kitti15", "--data-root", root, *SMALL, "--guide", "test",
                       "--hints-dir", tmp_path / "h", "--results", tmp_path)
    _one_line_error(code, err, "NaN" if np.isnan(bad) else "negative")


def test_unknown_model_did_you_mean(tmp_path, capsys, monkeypatch):
    code, _, err = gst(capsys, monkeypatch, "run", "synthetic", "--model", "psmnett", "--results", tmp_path)
    _one_line_error(code, err, "(did you mean 'psmnet'?)")


def test_unknown_dataset(tmp_path, capsys, monkeypatch):
    _one_line_error(*gst(capsys, monkeypatch, "run", "kitti2015", "--results", tmp_path)[::2], "(did you mean 'kitti15'?)")


def test_bad_option_values(tmp_path, capsys, monkeypatch):
    for extra, says in ((["--density", "1.5"], "--density must be in [0, 1], got 1.5"), (["--c", "0"], "--c (the modulation's width"),
                        (["--guide", "train"], "guide must be 'none' or 'test', got 'train'")):
        _one_line_error(*gst(capsys, monkeypatch, "run", "synthetic", *extra, "--results", tmp_path)[::2], says)


def test_show_writes_png(tmp_path, capsys, monkeypatch):
    out = tmp_path / "panel.png"
    code, said, err = gst(capsys, monkeypatch, "show", "synthetic", "--max-disp", "32", "--out", out)
    assert code == 0, err
    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] > 100
    assert "sgm-gd synthetic/" in said and "split train" in said  # the same default split and model as `run`
    code, said, err = gst(capsys, monkeypatch, "show", "synthetic", "--max-disp", "32", "--out", out, "--guidance", "vpp")
    assert code == 0 and "sgm-vpp synthetic/" in said, err  # show displays VPP too


@functools.lru_cache(maxsize=None)
def _help(*cmd: str) -> str:
    """``gstereo CMD --help`` as the app renders it, 400 columns wide (in this process: the registries are
    imported once; ``test_the_installed_script_shows_the_same_help`` runs the script itself)."""
    from typer.testing import CliRunner

    res = CliRunner().invoke(cli.app, [*cmd, "--help"], env={"COLUMNS": "400", "TERM": "dumb"}, terminal_width=400)
    assert res.exit_code == 0, res.output
    return res.output


def test_the_installed_script_shows_the_same_help():
    import os
    import subprocess

    env = dict(os.environ, COLUMNS="400", TERM="dumb")
    text = subprocess.run(["gstereo", "run", "--help"], capture_output=True, text=True, env=env, check=True).stdout
    assert "kitti-velodyne" in text and "raft-stereo-realtime" in text and "lidar-sim" in text
    assert "--json " in text and "<bool>" not in text


def test_help_lists_come_from_the_registries():
    """--help names every table and figure of the packaged experiments.yaml, every recipe, network, dataset,
    pipeline, hint protocol and sweep, as they are registered (the installed script, as a user reads it)."""
    import subprocess

    import yaml

    from gstereo.hints import PROTOCOLS
    from gstereo.experiments.config import PACKAGED
    from gstereo.sweeps import SWEEPS

    # the names as a fresh process registers them (tests register entries of their own in this one)
    code = ("import json; from gstereo.datasets import list_datasets; from gstereo.networks import list_models; "
            "from gstereo.pipelines import list_pipelines; from gstereo.training.recipes import list_recipes; "
            "print(json.dumps([list_datasets(), list_models(), list_pipelines(), list_recipes()]))")
    datasets, models, pipelines, recipes = json.loads(
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout)
    data = yaml.safe_load(PACKAGED.read_text())
    for cmd in ("reproduce", "report"):
        text = _help(cmd)
        for name in [*data["tables"], *data.get("figures", {})]:
            assert name in text, (cmd, name)
    text = _help("train")
    for name in [*recipes, *models]:
        assert name in text, name
    for cmd in ("run", "predict", "show", "sweep"):
        text = _help(cmd)
        for name in [*datasets, *pipelines, *PROTOCOLS]:
            assert name in text, (cmd, name, text)
    assert all(k in _help("sweep") for k in SWEEPS)


def test_run_commands_take_the_same_options_and_flags_take_no_value():
    """run, predict, show and sweep take one shared set of run options (VPP for show, --model-opt for sweep),
    and no flag is shown as if it took a value (``--json <bool>``)."""
    import re

    from gstereo.options import RunOptions

    shared = {"--" + f.replace("_", "-") for f in RunOptions.__dataclass_fields__}
    for cmd in ("run", "predict", "show", "sweep"):
        text = _help(cmd)
        assert shared <= set(re.findall(r"--[a-z][a-z0-9-]*", text)), (cmd, shared - set(re.findall(r"--[a-z-]+", text)))
        assert "<bool>" not in text, cmd
    for cmd in ("reproduce", "train", "report"):
        assert "<bool>" not in _help(cmd), cmd
