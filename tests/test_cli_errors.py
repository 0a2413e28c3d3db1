"""The installed ``gstereo`` console script over bad inputs and faults, in a subprocess (as users and
SLURM call it): exit codes 0 / 1 / 2 / 130, exactly one ``error:`` line, never a traceback.

Every case builds its own data root (tiny KITTI / Middlebury layouts, a copy per case) in its own
tmp folder, and fails early or runs on 32x48 px pairs, so the module stays fast.
"""

from __future__ import annotations

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import cv2
import numpy as np
import pytest

from gstereo import io
from tests.conftest import gstereo, one_error
from tests.test_cli import _kitti_layout

EXE = shutil.which("gstereo") or str(Path(sys.executable).with_name("gstereo"))
ENV = dict(os.environ, OMP_NUM_THREADS="1", NUMBA_NUM_THREADS="1", MKL_NUM_THREADS="1", COLUMNS="200")
TINY = ["--data-opt", "n=1", "--data-opt", "height=32", "--data-opt", "width=48", "--data-opt", "max_disp=16",
        "--max-disp", "16"]
NET = ["--model", "psmnet-tiny", "--limit", "1", *TINY]


def gst(cwd: Path, *args, timeout: float = 120) -> subprocess.CompletedProcess:
    return gstereo(*args, cwd=cwd, env=ENV, timeout=timeout)


# ----------------------------------------------------------------------------- data roots
def _middlebury(root: Path, gt_shape=(32, 48), pfm: bytes = b"") -> Path:
    scene = root / "trainingQ" / "Tiny"
    scene.mkdir(parents=True)
    img = np.random.default_rng(0).integers(0, 255, (32, 48, 3), np.uint8)
    cv2.imwrite(str(scene / "im0.png"), img)
    cv2.imwrite(str(scene / "im1.png"), img)
    (scene / "calib.txt").write_text("cam0=[100 0 24; 0 100 16; 0 0 1]\ncam1=[100 0 24; 0 100 16; 0 0 1]\n"
                                     "doffs=0\nbaseline=100\nwidth=48\nheight=32\nndisp=16\n")
    if pfm:
        (scene / "disp0GT.pfm").write_bytes(pfm)
    else:
        io.write_pfm(scene / "disp0GT.pfm", np.full(gt_shape, 4.0, np.float32))
    return root


def _hints(tmp: Path, value: float) -> Path:
    h = np.zeros((48, 96), np.float32)
    h[10, 10], h[20, 20] = 4.0, value
    (tmp / "h").mkdir()
    np.save(tmp / "h" / "000000_10.npy", h)
    return tmp / "h"


class _Evil:
    """Unpickling this runs ``open(marker, "w")``: what a crafted checkpoint would do."""

    def __init__(self, marker: Path):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def _checkpoint(tmp: Path, kind: str) -> Path:
    import torch

    p = tmp / f"{kind}.pt"
    if kind == "empty":
        p.write_bytes(b"")
    elif kind == "garbage":
        p.write_bytes(np.random.default_rng(0).bytes(300))
    elif kind == "evil":
        torch.save({"state_dict": {"w": torch.zeros(1)}, "payload": _Evil(tmp / "MARKER")}, p)
    return p


def _yaml(tmp: Path, text: str) -> Path:
    p = tmp / "exp.yaml"
    p.write_text(text)
    return p


MINI = """version: 1
defaults: {guide: none, k: 10, c: 1, hints: image, density: 0.05, seed: 0, max_disp: 16, device: cpu}
networks: {sgm: {pipeline: sgm}}
datasets:
  ok: {dataset: synthetic, split: test, kwargs: {n: 1, height: 32, width: 48, max_disp: 16}}
  bad: {dataset: synthetic, split: test, kwargs: {n: 1, height: 8, width: 48, max_disp: 16}}
models: {sgm: {net: sgm}}
profiles: {cpu: {defaults: {seed: 0}}}
tables:
  t:
    columns: [bad2, avg]
    blocks:
      - {eval: ok, rows: [{name: SGM, model: sgm}]}
"""


# ----------------------------------------------------------------------------- bad input -> exit 2
# (case id, argv builder(tmp) -> list, words the error line must contain)
CASES = [
    # usage errors (typer's own parser; the handler must not need click)
    ("unknown-option", lambda t: ["run", "synthetic", "--bogus"], ["--bogus"]),
    ("missing-dataset", lambda t: ["run"], ["dataset"]),
    ("k-not-a-number", lambda t: ["run", "synthetic", "--k", "abc"], ["--k"]),
    ("limit-not-an-int", lambda t: ["run", "synthetic", "--limit", "1.5"], ["--limit"]),
    ("unknown-command", lambda t: ["rn", "synthetic"], ["rn"]),
    # numbers that mean nothing
    ("k-negative", lambda t: ["run", "synthetic", "--k", "-1"], ["--k", "> 0"]),
    ("k-zero", lambda t: ["run", "synthetic", "--k", "0"], ["--k"]),
    ("limit-zero", lambda t: ["run", "synthetic", "--limit", "0"], ["--limit", "1"]),
    ("limit-negative", lambda t: ["run", "synthetic", "--limit", "-1"], ["--limit"]),
    ("thresholds-text", lambda t: ["run", "synthetic", "--thresholds", "abc"], ["--thresholds"]),
    ("thresholds-nonpositive", lambda t: ["run", "synthetic", "--thresholds", "-1,0"], ["--thresholds", "> 0"]),
    ("density-above-1", lambda t: ["run", "synthetic", "--density", "1.5"], ["--density"]),
    ("c-zero", lambda t: ["run", "synthetic", "--c", "0"], ["--c"]),
    ("noise-negative", lambda t: ["run", "synthetic", "--noise", "-1"], ["--noise"]),
    ("max-disp-zero", lambda t: ["run", "synthetic", "--max-disp", "0"], ["--max-disp"]),
    ("guide-train-at-test", lambda t: ["run", "synthetic", "--guide", "train"], ["guide"]),
    # options of pipelines and datasets
    ("model-opt-no-value", lambda t: ["run", "synthetic", "--model-opt", "P2"], ["--model-opt", "KEY=VALUE"]),
    ("model-opt-wrong-type", lambda t: ["run", "synthetic", "--model-opt", "P2=abc"], ["P2", "number"]),
    ("model-opt-unknown", lambda t: ["run", "synthetic", "--model-opt", "P3=1"], ["P3", "known"]),
    ("model-opt-float-for-int", lambda t: ["run", "synthetic", "--model-opt", "paths=4.5"], ["paths", "integer"]),
    ("model-opt-network-type", lambda t: ["run", "synthetic", *NET, "--model-opt", "maxdisp=abc"], ["maxdisp", "integer"]),
    ("data-opt-unknown", lambda t: ["run", "synthetic", "--data-opt", "foo=1"], ["foo", "synthetic"]),
    ("data-opt-wrong-type", lambda t: ["run", "synthetic", "--data-opt", "n=abc"], ["n=", "integer"]),
    ("unknown-model", lambda t: ["run", "synthetic", "--model", "psmnett"], ["did you mean"]),
    ("unknown-dataset", lambda t: ["run", "kitti2015"], ["kitti2015"]),
    ("data-root-nowhere", lambda t: ["run", "kitti15", "--data-root", t / "nope"], ["nope"]),
    ("show-index-out-of-range", lambda t: ["show", "synthetic", "--index", "5", *TINY], ["--index"]),
    ("sweep-unknown-kind", lambda t: ["sweep", "densty", "synthetic"], ["densty"]),
    ("report-unknown-format", lambda t: ["report", "--format", "html"], ["--format"]),
    # output folders checked before the work
    ("results-is-a-file", lambda t: ["run", "synthetic", *TINY, "--results", _touch(t / "f")], ["--results", "file"]),
    ("results-below-a-file", lambda t: ["run", "synthetic", *TINY, "--results", _touch(t / "f") / "r"], ["--results"]),
    # data that is wrong
    ("kitti-no-gt", lambda t: ["run", "kitti15", "--data-root", _kitti_layout(t / "k", gt=False), "--max-disp", "16"], ["gt"]),
    ("kitti-left-right-sizes", lambda t: ["run", "kitti15", "--data-root", _kitti_layout(t / "k", right_shape=(40, 96, 3)),
                                          "--max-disp", "16"], ["differ"]),
    ("middlebury-gt-size", lambda t: ["run", "middlebury", "--data-root", _middlebury(t / "mb", gt_shape=(16, 24)),
                                      "--max-disp", "16"], ["24x16", "48x32"]),
    ("middlebury-corrupt-pfm", lambda t: ["run", "middlebury", "--data-root",
                                          _middlebury(t / "mb", pfm=b"Pf\n48 32\n-1.0\n" + b"\0" * 100)], ["pfm"]),
    ("hints-nan", lambda t: ["run", "kitti15", "--data-root", _kitti_layout(t / "k"), "--max-disp", "16", "--guide", "test",
                             "--hints-dir", _hints(t, np.nan)], ["nan"]),
    ("hints-negative", lambda t: ["run", "kitti15", "--data-root", _kitti_layout(t / "k"), "--max-disp", "16",
                                  "--guide", "test", "--hints-dir", _hints(t, -3.0)], ["negative"]),
    ("memory-estimate", lambda t: ["run", "synthetic", *TINY[:-2], "--max-disp", "1000000000"], ["needs about", "--max-disp"]),
    # checkpoints
    ("weights-missing", lambda t: ["run", "synthetic", *NET, "--weights", t / "none.pt"], ["not found"]),
    ("weights-empty", lambda t: ["run", "synthetic", *NET, "--weights", _checkpoint(t, "empty")], ["empty"]),
    ("weights-garbage", lambda t: ["run", "synthetic", *NET, "--weights", _checkpoint(t, "garbage")], ["not a pytorch checkpoint"]),
    # training options
    ("train-crop-text", lambda t: ["train", "--crop", "abc", "--out", t / "o"], ["--crop"]),
    ("train-lr-negative", lambda t: ["train", "--lr", "-1", "--out", t / "o"], ["--lr"]),
    ("train-threads-zero", lambda t: ["train", "--threads", "0", "--out", t / "o"], ["--threads"]),
    ("train-out-is-a-file", lambda t: ["train", "--out", _touch(t / "f")], ["--out", "file"]),
    ("train-steps-zero", lambda t: ["train", "--steps", "0", "--out", t / "o", *TINY[:8]], ["--steps"]),
    ("train-batch-1-batchnorm", lambda t: ["train", "--model", "psmnet-tiny", *TINY[:8], "--steps", "1", "--batch-size", "1",
                                           "--crop", "32x48", "--threads", "1", "--out", t / "o"], ["--batch-size"]),
    # experiments.yaml
    ("yaml-profile-typo", lambda t: ["reproduce", "--config", _yaml(t, MINI.replace("{defaults:", "{defaluts:"))],
     ["profiles.cpu", "did you mean 'defaults'"]),
    ("yaml-blocks-not-a-list", lambda t: ["reproduce", "--config", _yaml(t, MINI.split("    blocks:")[0] + "    blocks: 5\n")],
     ["tables.t.blocks", "list"]),
    ("yaml-k-text", lambda t: ["reproduce", "--config", _yaml(t, MINI.replace("k: 10", 'k: "ten"'))], ["defaults.k", "number"]),
    ("yaml-unknown-metric", lambda t: ["reproduce", "--config", _yaml(t, MINI.replace("[bad2, avg]", "[bad2, avgg]"))],
     ["columns[1]", "did you mean 'avg'"]),
    ("yaml-invalid", lambda t: ["reproduce", "--config", _yaml(t, "tables: [\n")], ["invalid yaml"]),
    ("reproduce-data-root-nowhere", lambda t: ["reproduce", "--config", _yaml(t, MINI), "--data-root", t / "nope"],
     ["--data-root", "no such folder"]),
    ("report-results-nowhere", lambda t: ["report", "--results", t / "nope"], ["results folder not found"]),
    ("reproduce-results-is-a-file", lambda t: ["reproduce", "--config", _yaml(t, MINI), "--results", _touch(t / "f")],
     ["--results", "file"]),
    # numbers and devices that were accepted and ignored, or ended in a traceback
    ("run-batch-size-zero", lambda t: ["run", "synthetic", "--batch-size", "0"], ["--batch-size"]),
    ("train-batch-size-zero", lambda t: ["train", "--batch-size", "0", "--out", t / "o"], ["--batch-size"]),
    ("reproduce-threads-zero", lambda t: ["reproduce", "--config", _yaml(t, MINI), "--threads", "0"], ["--threads"]),
    ("reproduce-threads-negative", lambda t: ["reproduce", "--config", _yaml(t, MINI), "--threads", "-1"], ["--threads"]),
    ("sweep-kc-threads-zero", lambda t: ["sweep-kc", "--config", _yaml(t, MINI), "--threads", "0"], ["--threads"]),
    ("run-device-unknown", lambda t: ["run", "synthetic", *TINY, "--device", "tpu"], ["--device", "tpu"]),
    ("run-device-absent", lambda t: ["run", "synthetic", *TINY, "--device", "cuda:7"], ["--device cuda:7", "no such device"]),
    ("show-index-negative", lambda t: ["show", "synthetic", "--index", "-1", *TINY], ["--index"]),
    ("yaml-init-cycle", lambda t: ["reproduce", "--config", _yaml(t, MINI.replace(
        "models: {sgm: {net: sgm}}",
        "models: {sgm: {net: sgm}, a: {net: sgm, train: {dataset: ok, init: b, recipe: r}},"
        " b: {net: sgm, train: {dataset: ok, init: a, recipe: r}}}\nrecipes: {r: {recipe: cpu-tiny}}").replace(
        "[{name: SGM, model: sgm}]", "[{name: SGM, model: a}]"))], ["models.a.train.init", "cycle: a -> b -> a"]),
    ("yaml-duplicate-key", lambda t: ["reproduce", "--config", _yaml(t, MINI.replace("profiles:", "defaults: {seed: 1}\nprofiles:"))],
     ["duplicate key 'defaults' (first at line 2)"]),
    ("yaml-empty", lambda t: ["reproduce", "--config", _yaml(t, "# nothing\n")], ["empty", "include:"]),
    ("yaml-python-tag", lambda t: ["reproduce", "--config", _yaml(t, "data_root: !!python/object/apply:os.getcwd []\n")],
     ["no !!python"]),
    ("yaml-binary", lambda t: ["reproduce", "--config", _touch_bytes(t / "exp.yaml", b"\xff\xfe\x00")], ["exp.yaml"]),
    ("kitti-gt-size", lambda t: ["run", "kitti15", "--data-root", _kitti_sizes(t / "k", gt=(32, 96)), "--max-disp", "16"],
     ["disp_occ_0/000000_10.png", "GT is 96x32", "image_2/000000_10.png", "is 96x48"]),
    ("kitti-noc-size", lambda t: ["run", "kitti15", "--data-root", _kitti_sizes(t / "k", noc=(48, 64)), "--max-disp", "16"],
     ["disp_noc_0/000000_10.png", "64x48", "96x48"]),
    ("scenes-without-scenes", lambda t: ["run", "synthetic", *TINY, "--scenes", "a"], ["--scenes", "'synthetic' has no named scenes"]),
]


def _kitti_sizes(root: Path, gt=(48, 96), noc=None) -> Path:
    """A KITTI 2015 frame of 48x96 whose GT (and non-occlusion GT) may be of another size."""
    _kitti_layout(root, gt=False)
    for sub, shape in (("disp_occ_0", gt), ("disp_noc_0", noc or gt)):
        (root / "training" / sub).mkdir(parents=True, exist_ok=True)
        io.write_kitti_png(root / "training" / sub / "000000_10.png", np.full(shape, 5.0, np.float32))
    return root


def _touch_bytes(p: Path, data: bytes) -> Path:
    p.write_bytes(data)
    return p


def _touch(p: Path) -> Path:
    p.write_text("x")
    return p


@pytest.fixture(scope="module")
def outcomes(request, tmp_path_factory):
    """The selected cases, two subprocesses at a time (each in a fresh folder): id -> result."""
    chosen = {item.callspec.params["case"][0] for item in request.session.items
              if getattr(item, "originalname", "") == "test_bad_input_exits_2_with_one_line"}

    def one(case):
        folder = tmp_path_factory.mktemp(case[0])
        return case[0], gst(folder, *case[1](folder))

    with ThreadPoolExecutor(max_workers=2) as pool:
        return dict(pool.map(one, [c for c in CASES if c[0] in chosen]))


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input_exits_2_with_one_line(outcomes, case):
    name, _, words = case
    one_error(outcomes[name], *words)


def test_case_count():
    assert len(CASES) >= 40


# ----------------------------------------------------------------------------- checkpoints never run code
def test_crafted_checkpoint_does_not_run(tmp_path):
    evil = _checkpoint(tmp_path, "evil")
    line = one_error(gst(tmp_path, "run", "synthetic", *NET, "--weights", evil), "--trust-weights")
    assert not (tmp_path / "MARKER").exists(), "the checkpoint's payload ran"
    assert "io.open" in line or "builtins.open" in line


def test_trust_weights_unpickles_with_a_warning(tmp_path):
    evil = _checkpoint(tmp_path, "evil")
    res = gst(tmp_path, "run", "synthetic", *NET, "--weights", evil, "--trust-weights", "--results", tmp_path / "r")
    assert (tmp_path / "MARKER").exists()  # the option does what it says
    assert any(ln.startswith("warning: --trust-weights") for ln in res.stderr.splitlines()), res.stderr
    one_error(res, "does not fit")  # and then its keys do not fit psmnet-tiny


# ----------------------------------------------------------------------------- exit 0, 1, 130
def test_out_of_range_hints_dropped_with_warning(tmp_path):
    root = _kitti_layout(tmp_path / "k")
    res = gst(tmp_path, "run", "kitti15", "--data-root", root, "--max-disp", "16", "--guide", "test",
              "--hints-dir", _hints(tmp_path, 1e6), "--results", tmp_path / "r", "--json")
    assert res.returncode == 0, res.stderr
    warn = [ln for ln in res.stderr.splitlines() if ln.startswith("warning:") and "dropped" in ln]
    assert len(warn) == 1 and "1 of 2 hints" in warn[0], res.stderr


def test_written_files_follow_the_umask(tmp_path):
    """Records, checkpoints, figures and this file share gstereo.atomic: 0666 less the umask, not 0600."""
    res = subprocess.run(f"umask 027 && exec {EXE} schema --out s.json", shell=True, cwd=tmp_path, env=ENV,
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert (tmp_path / "s.json").stat().st_mode & 0o777 == 0o640


def test_some_runs_failed_exits_1(tmp_path):
    res = gst(tmp_path, "reproduce", "--config", _yaml(tmp_path, MINI.replace("eval: ok", "eval: bad")), "--results", tmp_path / "r")
    assert res.returncode == 1, res.stderr
    assert "Traceback" not in res.stderr
    failed = [ln for ln in res.stderr.splitlines() if ln.startswith("failed ")]
    assert len(failed) == 1 and "height" in failed[0], res.stderr


def test_interrupt_exits_130_and_says_work_is_saved(tmp_path):
    proc = subprocess.Popen([EXE, "run", "synthetic", "--data-opt", "n=100000", *TINY[2:], "--results", "r"], cwd=tmp_path,
                            env=ENV, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            # a background job inherits SIGINT ignored, and Python then never raises KeyboardInterrupt
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 60
    while not (tmp_path / "r").is_dir() and time.monotonic() < deadline:  # the command has started working
        time.sleep(0.1)
    time.sleep(1.0)
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "Traceback" not in err
    assert any(ln.startswith("interrupted:") and "saved" in ln for ln in err.splitlines()), err


def test_published_schema_is_current(tmp_path):
    res = gst(tmp_path, "schema")
    assert res.returncode == 0, res.stderr
    published = Path(__file__).resolve().parents[1] / "gstereo" / "experiments" / "experiments.schema.json"
    assert res.stdout == published.read_text(), "run `gstereo schema --out gstereo/experiments/experiments.schema.json`"


def test_usage_errors_without_click(tmp_path):
    """typer >= 0.29 bundles its own click and does not install ``click``: the handler must not need it."""
    import importlib.util

    block = "sys.modules['click'] = None; " if importlib.util.find_spec("typer._click") else ""
    code = (f"import sys; {block}from gstereo.cli import main; "
            "sys.argv = ['gstereo', 'run', 'synthetic', '--bogus']; main()")
    res = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=60)
    one_error(res, "--bogus")


class TestPairsWithoutGT:
    """A pair whose GT has no valid pixel is never a result: named and left out, an error when it is all."""

    @staticmethod
    def _kitti(root, frames=("000000_10", "000001_10"), empty=("000000_10",)):
        rng = np.random.default_rng(0)
        for f in frames:
            for sub in ("image_2", "image_3"):
                (root / "training" / sub).mkdir(parents=True, exist_ok=True)
                cv2.imwrite(str(root / "training" / sub / f"{f}.png"), rng.integers(0, 255, (64, 128, 3), np.uint8))
            (root / "training" / "disp_occ_0").mkdir(parents=True, exist_ok=True)
            io.write_kitti_png(root / "training" / "disp_occ_0" / f"{f}.png",
                               np.zeros((64, 128), np.float32) if f in empty else np.full((64, 128), 5.0, np.float32))
        return root

    def test_all_zero_kitti_gt_is_an_error(self, tmp_path):
        root = self._kitti(tmp_path / "k", frames=("000000_10",))
        p = gst(tmp_path, "run", "kitti15", "--data-root", str(root), "--model", "sgm", "--max-disp", "16",
                     "--results", str(tmp_path / "r"))
        assert one_error(p).startswith("error: kitti15: none of the 1 pair(s) has a valid GT pixel (000000_10)")
        assert not list((tmp_path / "r").glob("*.json"))

    def test_all_inf_middlebury_gt_is_an_error(self, tmp_path):
        root = _middlebury(tmp_path / "mb")
        io.write_pfm(root / "trainingQ" / "Tiny" / "disp0GT.pfm", np.full((32, 48), np.inf, np.float32))
        p = gst(tmp_path, "run", "middlebury", "--data-root", str(root), "--split", "trainingQ", "--model", "sgm",
                "--results", str(tmp_path / "r"))
        assert one_error(p).startswith("error: middlebury: none of the 1 pair(s) has a valid GT pixel")

    def test_one_pair_without_gt_is_named_and_left_out(self, tmp_path):
        root = self._kitti(tmp_path / "k")
        p = gst(tmp_path, "run", "kitti15", "--data-root", str(root), "--model", "sgm", "--max-disp", "16",
                     "--results", str(tmp_path / "r"), "--json")
        assert p.returncode == 0, p.stderr
        assert "warning: 000000_10: no valid GT pixel, the pair is left out of the metrics" in p.stderr
        rec = json.loads(p.stdout)
        assert rec["dataset"]["pairs"] == 1 and rec["dataset"]["no_gt"] == ["000000_10"]
        assert [e["name"] for e in rec["per_image"]] == ["000001_10"] and rec["metrics"]["avg"] >= 0

    def test_predict_needs_no_gt(self, tmp_path):
        root = self._kitti(tmp_path / "k", frames=("000000_10",))
        p = gst(tmp_path, "predict", "kitti15", "--data-root", str(root), "--split", "training", "--model", "sgm",
                     "--max-disp", "16", "--save-disp", str(tmp_path / "out"))
        assert p.returncode == 0, p.stderr
        assert list((tmp_path / "out").rglob("000000_10.png"))


@pytest.fixture
def tiny_disk(tmp_path):
    """A 200 KB tmpfs (root only; skipped where it cannot be mounted)."""
    d = tmp_path / "disk"
    d.mkdir()
    if os.geteuid() != 0 or subprocess.run(["mount", "-t", "tmpfs", "-o", "size=200k", "tmpfs", str(d)],
                                           capture_output=True).returncode != 0:
        pytest.skip("cannot mount a small tmpfs here (needs root)")
    yield d
    subprocess.run(["umount", str(d)], capture_output=True)


def test_full_disk_names_the_file(tiny_disk, tmp_path):
    out = tiny_disk / "run"
    res = gst(tmp_path, "train", "--model", "psmnet-tiny", *TINY[:8], "--crop", "32x48", "--batch-size", "2",
              "--data-opt", "n=2", "--steps", "2", "--threads", "1", "--out", out)
    line = one_error(res, "cannot write", "No space left on device")
    assert str(out) in line
    log = out / "train_log.csv"
    assert not log.exists() or log.stat().st_size > 0  # never truncated to nothing
    (tiny_disk / "r").mkdir()
    try:  # fill what is left
        with open(tiny_disk / "filler", "wb") as f:
            while True:
                f.write(b"\0" * 4096)
                f.flush()
    except OSError:
        pass
    res = gst(tmp_path, "run", "synthetic", "--model", "sgm", *TINY, "--results", tiny_disk / "r")
    line = one_error(res, "No space left on device")
    assert str(tiny_disk / "r") in line
