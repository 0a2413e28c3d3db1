"""SIGTERM (SLURM's time limit) and Ctrl-C: every command saves, says so and exits 130; the same command resumes."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch

TRAIN = ["gstereo", "train", "--model", "psmnet-tiny", "--model-opt", "maxdisp=16", "--dataset", "synthetic",
         "--data-opt", "n=4", "--data-opt", "height=32", "--data-opt", "width=64", "--data-opt", "max_disp=16",
         "--crop", "32x64", "--batch-size", "2", "--steps", "60", "--log-every", "1", "--save-every", "0",
         "--threads", "1", "--no-amp"]


def _wait_for(proc: subprocess.Popen, path: Path, lines: int, timeout: float = 120.0) -> None:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if path.is_file() and len(path.read_text().splitlines()) > lines:
            return
        if proc.poll() is not None:
            raise AssertionError(f"ended early: {proc.communicate()}")
        time.sleep(0.05)
    raise AssertionError("no progress")


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_train_saves_on_signal_and_the_same_command_resumes_bit_identical(tmp_path, sig):
    ref = subprocess.run(TRAIN + ["--out", str(tmp_path / "ref")], capture_output=True, text=True)
    assert ref.returncode == 0, ref.stderr
    out = tmp_path / "run"
    proc = subprocess.Popen(TRAIN + ["--out", str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    _wait_for(proc, out / "train_log.csv", 5)
    proc.send_signal(sig)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    assert "interrupted: finished work is saved; run the same command again to resume" in err
    assert "Traceback" not in err
    saved = torch.load(out / "checkpoint.pt", weights_only=False)
    assert 0 < saved["step"] < 60 and not saved["finished"]
    again = subprocess.run(TRAIN + ["--out", str(out)], capture_output=True, text=True)
    assert again.returncode == 0, again.stderr
    a = torch.load(tmp_path / "ref" / "checkpoint.pt", weights_only=False)
    b = torch.load(out / "checkpoint.pt", weights_only=False)
    assert b["step"] == 60
    for k, v in a["state_dict"].items():  # parameters and BatchNorm buffers alike
        assert torch.equal(v, b["state_dict"][k]), k
    assert a["metrics"]["first_losses"] == b["metrics"]["first_losses"]


def test_train_refuses_an_existing_run_with_no_resume(tmp_path):
    out = tmp_path / "run"
    cmd = TRAIN[:TRAIN.index("--steps") + 1] + ["2"] + TRAIN[TRAIN.index("--steps") + 2:] + ["--out", str(out)]
    assert subprocess.run(cmd, capture_output=True, text=True).returncode == 0
    p = subprocess.run(cmd + ["--no-resume"], capture_output=True, text=True)
    assert p.returncode == 2
    assert p.stderr.strip().splitlines() == [f"error: {out / 'checkpoint.pt'} exists: leave out --no-resume to continue it, or give another --out"]


@pytest.mark.slow
def test_run_stops_on_sigterm_between_pairs(tmp_path):
    cmd = ["gstereo", "run", "synthetic", "--model", "sgm", "--data-opt", "n=200", "--data-opt", "height=64",
           "--data-opt", "width=128", "--data-opt", "max_disp=16", "--max-disp", "16", "--results", str(tmp_path / "r")]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=dict(os.environ))
    first = proc.stderr.readline()  # off a terminal the run says when its first pair is done
    assert first.startswith("sgm synthetic guide=none: pairs 1/200"), first + proc.communicate()[1]
    time.sleep(1)
    assert proc.poll() is None, proc.communicate()
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=60)
    assert proc.returncode == 130, err
    assert "interrupted: finished work is saved" in err and "Traceback" not in err and "SystemError" not in err
    assert not list((tmp_path / "r").glob("*.json"))  # a run's record is written whole or not at all


def test_an_interrupt_as_the_command_ends_is_held(tmp_path):
    """A Ctrl-C that lands while the command writes its last lines: exit 130 with the interrupted line,
    never a signal death (-2) or a traceback."""
    script = (
        "import os, signal, sys\n"
        "from gstereo import cli, interrupt\n"
        "real = interrupt.install\n"
        "def install():\n"
        "    real()\n"
        "    cli.app = lambda standalone_mode: os.kill(os.getpid(), signal.SIGINT) if interrupt.hold() is False else 0\n"
        "interrupt.install = install\n"
        "cli.main()\n"
    )
    p = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True)
    assert p.returncode == 130, p.stderr
    assert p.stderr.strip() == "interrupted: finished work is saved; run the same command again to resume"


def test_an_interrupt_during_an_import_waits_for_the_import(tmp_path):
    """Ctrl-C while a module is imported (torch raises KeyboardInterrupt from C++ there, which aborts the
    process) is raised once the import is over, at the next Python line."""
    (tmp_path / "slow_mod.py").write_text(
        "import os, signal, time\n"
        "os.kill(os.getpid(), signal.SIGINT)\n"
        "time.sleep(0.3)\n"
        "DONE = True\n")
    script = (
        "import sys, time\n"
        f"sys.path.insert(0, {str(tmp_path)!r})\n"
        "from gstereo import interrupt\n"
        "interrupt.install()\n"
        "try:\n"
        "    import slow_mod\n"
        "    t = time.monotonic()\n"
        "    while time.monotonic() - t < 5:\n"
        "        time.sleep(0.01)\n"
        "    print('never interrupted')\n"
        "except KeyboardInterrupt:\n"
        "    print('interrupted after the import' if sys.modules.get('slow_mod') and slow_mod.DONE else 'inside it')\n")
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == "interrupted after the import"
