"""The reproduce / sweep-kc / report commands: wiring, one-line errors."""

from __future__ import annotations

import sys

from gstereo.records import write_record


def _main(monkeypatch, *argv):
    from gstereo.cli import main

    monkeypatch.setattr(sys, "argv", ["gstereo", *argv])
    try:
        main()
    except SystemExit as e:
        return e.code
    return 0


TINY = (
    "default_profile: null\n"
    "networks: {sgm: {pipeline: sgm}}\n"
    "models: {sgm: {net: sgm}}\n"
    "defaults: {density: 0.1, hints: gt, max_disp: 16}\n"
    "datasets:\n  tiny: {dataset: synthetic, split: test, thresholds: [1, 2],\n"
    "          kwargs: {n: 1, height: 32, width: 64, max_disp: 16, seed: 3}}\n"
    "tables:\n  t:\n    title: Tiny\n    eval: tiny\n    columns: [bad1, avg]\n    blocks:\n"
    "      - rows: [{name: SGM, model: sgm, ref: [10, 1]}, {name: SGM-gd, model: sgm, guide: test, ref: [5, 0.5]}]\n"
)


class TestSmoke:
    def test_reproduce_then_report(self, tmp_path, monkeypatch, capsys):
        cfg = tmp_path / "exp.yaml"
        cfg.write_text(TINY)
        res = tmp_path / "results"
        assert _main(monkeypatch, "reproduce", "--config", str(cfg), "--results", str(res)) == 0
        out = capsys.readouterr()
        assert "### Tiny" in out.out and "| SGM-gd | **5.00** |" in out.out and "2 run, 0 already done" in out.err
        write_record(res / "foreign.json", {"id": "foreign", "config": {"dataset": "x", "model": "y"},
                                            "metrics": {"avg": 1.0}})
        assert _main(monkeypatch, "report", "--config", str(cfg), "--results", str(res), "--format", "latex") == 0
        out = capsys.readouterr().out
        assert "\\toprule" in out and "All run records" in out and "foreign" in out  # records of no table too


class TestException:
    def test_malformed_yaml_one_line(self, tmp_path, monkeypatch, capsys):
        cfg = tmp_path / "exp.yaml"
        cfg.write_text(TINY.replace("model: sgm, guide", "model: sgn, guide"))
        assert _main(monkeypatch, "reproduce", "--config", str(cfg), "--results", str(tmp_path / "r")) == 2
        err = capsys.readouterr().err.strip()
        assert err == ("error: exp.yaml: tables.t.blocks[0].rows[1].model: unknown model 'sgn' "
                       "(did you mean 'sgm'?); known: sgm")

    def test_bad_shard_and_table(self, tmp_path, monkeypatch, capsys):
        cfg = tmp_path / "exp.yaml"
        cfg.write_text(TINY)
        assert _main(monkeypatch, "reproduce", "--config", str(cfg), "--shard", "2/2") == 2
        assert "--shard i/n needs 0 <= i < n" in capsys.readouterr().err
        assert _main(monkeypatch, "reproduce", "--config", str(cfg), "--table", "kiti") == 2
        assert "unknown table 'kiti'; known: t, all" in capsys.readouterr().err


def test_missing_data_root_is_an_error(tmp_path, monkeypatch, capsys):
    cfg = tmp_path / "exp.yaml"
    cfg.write_text(TINY)
    nowhere = tmp_path / "nowhere"
    assert _main(monkeypatch, "reproduce", "--config", str(cfg), "--data-root", str(nowhere)) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(f"error: --data-root {nowhere}: no such folder")


def test_dry_run_prints_the_plan_and_runs_nothing(tmp_path, monkeypatch, capsys):
    cfg = tmp_path / "exp.yaml"
    cfg.write_text(TINY)
    res = tmp_path / "results"
    assert _main(monkeypatch, "reproduce", "--config", str(cfg), "--results", str(res), "--dry-run") == 0
    out = capsys.readouterr().out.splitlines()
    assert out[0].startswith("profile base: 2 runs and 0 trainings in all") and "runs:" in out
    assert sum(" (table t): sgm on synthetic test" in line and "procedural data" in line for line in out) == 2
    assert not res.exists()


def test_sweep_kc_marks_best(tmp_path, monkeypatch, capsys):
    cfg = tmp_path / "exp.yaml"
    cfg.write_text(TINY.split("tables:")[0] + (
        "tables:\n  ablation:\n    kind: grid\n    eval: tiny\n    metric: avg\n"
        "    rows: {param: c, values: [1, 4]}\n    cols: {param: k, values: [2, 10]}\n"
        "    groups: [{name: SGM, model: sgm, baseline_ref: 2.0, ref: [[1.5, 1.0], [1.8, 1.2]]}]\n"))
    assert _main(monkeypatch, "sweep-kc", "--config", str(cfg), "--results", str(tmp_path / "r")) == 0
    out = capsys.readouterr().out
    grid = out.split("### ")[0]
    cells = " ".join(grid.splitlines()[3:]).split()
    assert "SGM [k=10, c=1]" in grid and sum(c.endswith("*") for c in cells) == 1
    assert "| c | SGM k=2 paper | ours ↓ | Δ |" in out
