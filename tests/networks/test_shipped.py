"""Shipped weights: made by the matrix's own training, used in its place, refused when stale, reproducible."""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest
import torch

from gstereo.errors import GStereoError
from gstereo.networks import shipped
from tests.conftest import gstereo


def _config(tmp_path, steps: int = 3):
    """psmnet-tiny pretrained (shipped as tiny-src) and fine-tuned from it, evaluated on 2 tiny pairs."""
    p = tmp_path / "tiny.yaml"
    p.write_text(textwrap.dedent(f"""\
        default_profile: null
        learned_nets: [psmnet]
        networks: {{psmnet: {{pipeline: psmnet-tiny, kwargs: {{maxdisp: 16}}}}}}
        defaults: {{k: 10, c: 1, density: 0.1, hints: gt, max_disp: 16, seed: 0}}
        datasets:
          src: {{dataset: synthetic, split: train, kwargs: {{n: 4, height: 32, width: 64, max_disp: 16, seed: 1}}}}
          tgt: {{dataset: synthetic, split: train, kwargs: {{domain: target, n: 4, height: 32, width: 64, max_disp: 16, seed: 2}}}}
          ev: {{dataset: synthetic, split: test, thresholds: [1, 2], kwargs: {{n: 2, height: 32, width: 64, max_disp: 16, seed: 3}}}}
        recipes:
          pre: {{recipe: cpu-tiny, steps: {steps}, batch_size: 2, crop: [32, 64], amp: false}}
          ft: {{recipe: cpu-tiny-ft, steps: 2, batch_size: 2, crop: [32, 64], amp: false}}
        models:
          psmnet: {{net: psmnet, train: {{dataset: src, guide: none, recipe: pre}}}}
          psmnet-ft: {{net: psmnet, train: {{dataset: tgt, guide: none, init: psmnet, recipe: ft}}}}
        shipped: {{psmnet: tiny-src}}
        tables:
          t:
            eval: ev
            columns: [bad1, avg]
            blocks:
              - rows: [{{name: PSMNet, model: psmnet}}, {{name: PSMNet-ft, model: psmnet-ft}}]
        """))
    return p


@pytest.mark.slow
def test_retrain_export_and_use(tmp_path, monkeypatch):
    cfg, weights = _config(tmp_path), tmp_path / "weights"
    r1, r2 = tmp_path / "r1", tmp_path / "r2"
    env = dict(__import__("os").environ, GSTEREO_SHIPPED_DIR=str(weights))
    # no weights shipped yet: the plan says the model is trained here, and why
    p = gstereo("reproduce", "--config", str(cfg), "--results", str(r2), "--dry-run", env=env)
    assert p.returncode == 0 and "psmnet: trained here, not taken from shipped weights tiny-src: none are installed" in p.stdout
    p = gstereo("reproduce", "--config", str(cfg), "--results", str(r1), "--retrain", "--jobs", "1", env=env)
    assert p.returncode == 0, p.stderr
    assert "the trainings of the 1 shipped networks took" in p.stderr
    p = subprocess.run([sys.executable, "-m", "gstereo.networks.shipped", "--config", str(cfg), "--results", str(r1),
                        "--out", str(weights)], capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    man = json.loads((weights / "manifest.json").read_text())["weights"]["tiny-src"]
    assert man["steps"] == 3 and len(man["first_losses"]) == 3 and man["train_command"].startswith("gstereo train --model psmnet-tiny")
    assert man["recipe"]["name"] == "cpu-tiny" and man["seed"] == 0 and man["code_version"]
    sd = torch.load(weights / man["file"], weights_only=True)["state_dict"]
    assert all(v.dtype == torch.float16 for v in sd.values() if v.is_floating_point())
    # with the weights installed, the matrix takes them instead of training: one training (the fine-tune) left
    p = gstereo("reproduce", "--config", str(cfg), "--results", str(r2), "--dry-run", env=env)
    assert p.returncode == 0 and "starts from 1 shipped pretrained network(s) (psmnet;" in p.stdout
    assert "trainings (dependencies first):\n  [1/1]" in p.stdout and "init " in p.stdout
    p = gstereo("reproduce", "--config", str(cfg), "--results", str(r2), "--jobs", "1", env=env)
    assert p.returncode == 0, p.stderr
    recs = [json.loads(f.read_text()) for f in r2.glob("*.json")]
    base = next(r for r in recs if r["config"]["weights_id"] and r["config"]["weights_id"].startswith("shipped:"))
    assert base["config"]["weights_id"] == f"shipped:tiny-src@{man['sha256'][:12]}"
    assert base["pipeline"]["weights_sha256"] == man["sha256"]
    # another recipe: the shipped weights no longer stand for the training, which runs again
    p = gstereo("reproduce", "--config", str(_config(tmp_path, steps=4)), "--results", str(r2), "--dry-run", env=env)
    assert "psmnet: trained here, not taken from shipped weights tiny-src: they were made by another training" in p.stdout


def test_resolve_and_errors(tmp_path, monkeypatch):
    assert shipped.resolve("/some/file.pt") == ("/some/file.pt", None)
    monkeypatch.setenv(shipped.ENV, str(tmp_path))
    with pytest.raises(GStereoError, match="no shipped weights 'x'; shipped: none"):
        shipped.resolve("shipped:x")
    (tmp_path / "manifest.json").write_text(json.dumps({"weights": {"tiny-src": {"file": "tiny-src.pt", "sha256": "ab" * 32}}}))
    shipped._manifest.cache_clear()
    with pytest.raises(GStereoError, match=r"no shipped weights 'tiny-sr' \(did you mean 'tiny-src'\?\)"):
        shipped.resolve("shipped:tiny-sr")
    with pytest.raises(GStereoError, match="is missing from this installation"):
        shipped.resolve("shipped:tiny-src")
    (tmp_path / "tiny-src.pt").write_bytes(b"")
    assert shipped.resolve("shipped:tiny-src") == (str(tmp_path / "tiny-src.pt"), "shipped:tiny-src@" + "ab" * 6)
    shipped._manifest.cache_clear()


PACKAGED = shipped.manifest(shipped.WEIGHTS_DIR)


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(PACKAGED))
def test_packaged_weights_reproduce_their_first_steps(tmp_path, name):
    """Each shipped file: its sha256, its training id in the packaged cpu profile, and the losses of its
    first steps when its recipe runs again here. Step 0 (data, initial weights, forward) and step 1 (the
    first update: loss gradient, optimizer, learning rate) are checked closely; the later steps drift
    with the CPU's float arithmetic and library versions (a Zen 4 host with native bf16 dot products and
    OpenCV 5.1: step 0 within 6e-4, step 1 within 2.5e-3, steps 2-9 up to 3.4% off; a learning rate 1.5x
    the recipe's moves step 1 by 4-10%), so they only have to stay near the recorded trajectory."""
    from gstereo.experiments import load_matrix
    from gstereo.networks.checkpoints import sha256_file
    from gstereo.training.loop import TrainConfig, Trainer

    e = PACKAGED[name]
    assert sha256_file(shipped.WEIGHTS_DIR / e["file"]) == e["sha256"]
    m = load_matrix(None, "cpu", tmp_path / "r", str(tmp_path), retrain=True)
    assert m.shipped_trains[e["model"]] == e["train_id"], "the cpu profile no longer trains what was shipped"
    n = len(e["first_losses"])
    cfg = dict(e["train_config"], steps=n, out=str(tmp_path / "t"), resume=False, save_every=0, progress=False, threads=1)
    trainer = Trainer(TrainConfig(**cfg))
    trainer.fit()
    got, want = trainer.first_losses, e["first_losses"]
    assert got[0] == pytest.approx(want[0], rel=2e-3)
    assert got[1] == pytest.approx(want[1], rel=1e-2)
    assert got[2:] == pytest.approx(want[2:], rel=0.1)


def test_packaged_weights_fit_size_budget():
    files = [shipped.WEIGHTS_DIR / e["file"] for e in PACKAGED.values()]
    assert sum(f.stat().st_size for f in files) < 25 << 20


def test_main_job_trains_only_fine_tunes_from_the_packaged_weights(tmp_path):
    """With the package's weights every source pretraining of the cpu profile (its -avg aliases included)
    is taken from them; what is left to train starts from one of them."""
    from gstereo.experiments import load_matrix

    m = load_matrix(None, "cpu", tmp_path / "r", str(tmp_path))
    assert not m.notes, m.notes
    assert m.trains and all(str(t.config["init"]).startswith(str(shipped.WEIGHTS_DIR)) for t in m.trains.values())
    assert {e["train_id"] for e in PACKAGED.values()}.isdisjoint(m.trains)
