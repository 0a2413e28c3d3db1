"""`reproduce --launcher slurm` and `status` against a real SLURM (scripts/slurm-local.sh starts a one-node
cluster with accounting; .ci/run does). Without one the tests skip, saying why; with
GSTEREO_REQUIRE_SLURM=1 (CI) a missing cluster is a failure, not a skip."""

from __future__ import annotations

import json
import os
import re
import subprocess
import textwrap
import time
from pathlib import Path

import pytest

from gstereo.experiments.launch import slurm
from tests.conftest import gstereo

pytestmark = pytest.mark.slurm


@pytest.fixture(scope="module")
def cluster():
    why = slurm.available()
    if why is not None:
        if os.environ.get("GSTEREO_REQUIRE_SLURM") == "1":
            pytest.fail(f"GSTEREO_REQUIRE_SLURM=1 but {why}")
        pytest.skip(f"{why}: start a local one with scripts/slurm-local.sh (root, Debian 12)")


def _config(tmp_path: Path, steps: int = 6, batch: int = 2, extra: str = "") -> Path:
    """A pretraining, a fine-tune from it, and five evaluation runs (two need no training)."""
    p = tmp_path / "exp.yaml"
    p.write_text(textwrap.dedent(f"""\
        default_profile: null
        learned_nets: [psmnet]
        networks: {{psmnet: {{pipeline: psmnet-tiny, kwargs: {{maxdisp: 16}}}}, sgm: {{pipeline: sgm}}}}
        defaults: {{k: 10, c: 1, density: 0.1, hints: gt, max_disp: 16, seed: 0}}
        datasets:
          src: {{dataset: synthetic, split: train, kwargs: {{n: 4, height: 32, width: 64, max_disp: 16, seed: 1}}}}
          tgt: {{dataset: synthetic, split: train, kwargs: {{domain: target, n: 4, height: 32, width: 64, max_disp: 16, seed: 2}}}}
          ev: {{dataset: synthetic, split: test, thresholds: [1, 2], kwargs: {{n: 2, height: 32, width: 64, max_disp: 16, seed: 3}}}}
        recipes:
          pre: {{recipe: cpu-tiny, steps: {steps}, batch_size: {batch}, crop: [32, 64], amp: false, save_every: 20}}
          ft: {{recipe: cpu-tiny-ft, steps: 2, batch_size: 2, crop: [32, 64], amp: false}}
        models:
          psmnet: {{net: psmnet, train: {{dataset: src, guide: none, recipe: pre}}}}
          psmnet-ft: {{net: psmnet, train: {{dataset: tgt, guide: none, init: psmnet, recipe: ft}}}}
          sgm: {{net: sgm}}
        slurm: {{runs_per_task: 2{extra}}}
        tables:
          t:
            title: Tiny
            eval: ev
            columns: [bad1, avg]
            blocks:
              - rows: [{{name: SGM, model: sgm}}, {{name: SGM-gd, model: sgm, guide: test}}, {{name: PSMNet, model: psmnet}},
                       {{name: PSMNet-gd, model: psmnet, guide: test}}, {{name: PSMNet-ft, model: psmnet-ft}}]
        """))
    return p


def _submit(cfg: Path, results: Path, *more: str) -> subprocess.CompletedProcess:
    return gstereo("reproduce", "--config", str(cfg), "--results", str(results), "--launcher", "slurm", *more)


def _ledger(results: Path) -> dict:
    return json.loads((results / "slurm" / "jobs.json").read_text())


def _job(results: Path, model: str) -> str:
    """The current job of the training of ``model``."""
    led = _ledger(results)
    return next(j for j in led["trains"].values() if led["jobs"][j]["name"] == model)


def _idle(results: Path, timeout: float = 240) -> None:
    """Until no job of the ledger is queued or running."""
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        st = slurm.states(list(_ledger(results)["jobs"]))
        if not any(s[0] in slurm.ACTIVE for s in st.values()):
            return
        time.sleep(1.0)
    raise AssertionError(f"jobs still queued or running after {timeout} s: {st}")


def _state(job: str) -> tuple:
    return slurm.states([job])[job]


def _records(results: Path) -> dict:
    return {p.name: json.loads(p.read_text()) for p in results.glob("*.json")}


def test_graph_through_slurm_resubmits_and_equals_local(cluster, tmp_path):
    """Submit; a second call submits nothing twice; a cancelled fine-tune (and its runs) is named by status
    and resubmitted by the next call; the records equal a local run's with the jobs' thread count."""
    cfg, res = _config(tmp_path, steps=20), tmp_path / "slurm"
    p = _submit(cfg, res)
    assert p.returncode == 0, p.stderr
    assert "slurm: submitted 5 job(s)" in p.stderr and "training psmnet-ft" in p.stderr
    ft = _job(res, "psmnet-ft")
    assert _state(ft)[0] == "PENDING"  # waits (afterok) for the pretraining
    subprocess.run(["scontrol", "hold", ft], check=True)  # still queued when it is cancelled below
    again = _submit(cfg, res)
    assert again.returncode == 0 and "slurm: submitted 0 job(s)" in again.stderr, again.stderr
    assert len(_ledger(res)["jobs"]) == 5
    subprocess.run(["scancel", ft], check=True)
    _idle(res)
    st = gstereo("status", "--results", str(res))
    assert st.returncode == 1, st.stdout + st.stderr
    lines = st.stdout.splitlines()
    assert any(ln.startswith("cancelled") and f" {ft} " in ln and "psmnet-ft" in ln for ln in lines), st.stdout
    assert any(ln.startswith("cancelled") and "needs training psmnet-ft" in ln and "was cancelled" in ln for ln in lines)
    assert "3 done, 0 running, 0 pending, 0 failed, 2 cancelled" in st.stdout

    third = _submit(cfg, res, "--wait")
    assert third.returncode == 0, third.stderr
    assert "slurm: submitted 2 job(s)" in third.stderr and "### Tiny" in third.stdout
    assert _job(res, "psmnet-ft") != ft
    assert "5 done, 0 running, 0 pending, 0 failed, 0 cancelled" in gstereo("status", "--results", str(res)).stdout
    last = _submit(cfg, res)
    assert last.returncode == 0 and "slurm: submitted 0 job(s), 0 training(s)/run(s) already queued or running, 5 run(s) already done" in last.stderr

    local = tmp_path / "local"
    p = gstereo("reproduce", "--config", str(cfg), "--results", str(local), "--jobs", "1", "--threads", "1")
    assert p.returncode == 0, p.stderr
    import torch

    for ckpt in [*res.glob("checkpoints/*/checkpoint.pt"), *local.glob("checkpoints/*/checkpoint.pt")]:
        assert "optimizer" not in torch.load(ckpt, weights_only=False)  # done: kept without its training state
    a, b = _records(res), _records(local)
    assert a.keys() == b.keys() and len(a) == 5
    for k in a:  # the same runs, metrics bit for bit; only timing, host and the weights' path differ
        assert a[k]["metrics"] == b[k]["metrics"] and a[k]["pooled"] == b[k]["pooled"], k
        strip = lambda rec: [{x: v for x, v in i.items() if x != "seconds"} for i in rec["per_image"]]  # noqa: E731
        assert strip(a[k]) == strip(b[k]), k


def test_failed_training_cancels_its_dependants(cluster, tmp_path):
    """A training that fails (batch larger than its dataset): its fine-tune and runs are cancelled by SLURM
    and named; the runs that need no training finish; exit codes 1."""
    cfg, res = _config(tmp_path, batch=8), tmp_path / "r"
    p = _submit(cfg, res, "--wait")
    assert p.returncode == 1, p.stderr
    st = gstereo("status", "--results", str(res))
    assert st.returncode == 1
    lines = st.stdout.splitlines()
    pre = next(ln for ln in lines if "training psmnet (" in ln)
    assert pre.startswith("failed") and "fewer than one batch" in pre, st.stdout
    assert any(ln.startswith("cancelled") and "training psmnet-ft" in ln and "needs training psmnet" in ln for ln in lines)
    assert "1 done, 0 running, 0 pending, 1 failed, 3 cancelled" in st.stdout
    assert len(_records(res)) == 2  # the SGM runs


def test_training_requeued_on_its_signal_resumes(cluster, tmp_path):
    """The time-limit signal (USR2, sent by hand): the training saves a checkpoint at a step boundary, is
    requeued by submitit and resumes from it; with DDP over the job's two tasks."""
    cfg, res = _config(tmp_path, steps=80, extra=", tasks_per_node: 2"), tmp_path / "r"
    assert _submit(cfg, res, "--table", "t").returncode == 0
    job = _job(res, "psmnet")
    end = time.monotonic() + 120
    while time.monotonic() < end and not list(res.glob("checkpoints/*/checkpoint.pt")):  # saved at step 20
        time.sleep(0.2)
    subprocess.run(["scancel", "--signal=USR2", job], check=True)  # to the job steps, as --signal=USR2@90 does
    end = time.monotonic() + 60
    while time.monotonic() < end and not ("Restarts=1" in _show(job) and "Reason=BeginTime" in _show(job)):
        time.sleep(0.5)
    assert "Restarts=1" in _show(job), _show(job)
    subprocess.run(["scontrol", "update", f"JobId={job}", "StartTime=now"], check=True)  # SLURM holds a requeued job 2 min
    _idle(res)
    entry = _ledger(res)["jobs"][job]
    logs = Path(entry["stdout"]).read_text() + Path(entry["stderr"]).read_text()
    assert "Caught signal SIGUSR2" in logs and "Calling checkpoint method" in logs
    starts = re.findall(r"\(unguided\): steps (\d+)/80", logs)  # the trainer's first line, per start
    assert len(starts) == 2 and starts[0] == "0" and int(starts[1]) > 0, starts  # resumed, not restarted
    import torch

    ckpt = torch.load(Path(entry["done"]).with_name("checkpoint.pt"), weights_only=False)
    assert ckpt["finished"] and ckpt["step"] == 80 and ckpt["data"]["world_size"] == 2
    assert gstereo("status", "--results", str(res)).returncode == 0


def _show(job: str) -> str:
    return subprocess.run(["scontrol", "show", "job", job], capture_output=True, text=True).stdout


def test_unknown_partition_is_sbatchs_message(cluster, tmp_path):
    p = _submit(_config(tmp_path), tmp_path / "r", "--partition", "nope")
    lines = p.stderr.strip().splitlines()
    assert p.returncode == 2 and lines == ["error: sbatch: error: invalid partition specified: nope"], p.stderr
    assert not (tmp_path / "r" / "slurm" / "jobs.json").exists()


def test_refused_submissions_are_named_exit_1(cluster, tmp_path):
    """sbatch refuses the trainings (GPUs asked of a cluster without any): each is named with sbatch's reason,
    and so are the jobs that need them; the runs that need no training go; exit 1."""
    res = tmp_path / "r"
    p = _submit(_config(tmp_path), res, "--gpus-per-node", "1")
    assert p.returncode == 1, p.stderr
    failed = [ln for ln in p.stderr.splitlines() if ln.startswith("failed to submit ")]
    assert len(failed) == 4 and "slurm: submitted 1 job(s)" in p.stderr and "4 submission(s) failed" in p.stderr
    assert any("train-" in ln and "gres" in ln.lower() for ln in failed), p.stderr
    assert any("needs training" in ln and "which could not be submitted" in ln for ln in failed)
    _idle(res)
