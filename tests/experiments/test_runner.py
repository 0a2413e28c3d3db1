"""Runner: resume after a kill, shards that partition the matrix, training dependencies, a real tiny run."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from gstereo.errors import GStereoError
from gstereo.evaluate import RunConfig, run_id
from gstereo.experiments.matrix import stable_hash
from gstereo.experiments.report import render
from gstereo.experiments.launch.local import reproduce
from gstereo.experiments.runner import execute, parse_shard, shard_runs
from gstereo.records import load_records, write_record


class FakeExecutor:
    """Deterministic stand-ins for run_split / train: metrics derive from the config's content."""

    def __init__(self, fail_after=None):
        self.runs, self.trains, self.fail_after = [], [], fail_after

    def run(self, config, results_dir: Path):
        if self.fail_after is not None and len(self.runs) >= self.fail_after:
            raise KeyboardInterrupt  # the sweep is killed
        rid = run_id(RunConfig(**config))
        # the same run in another results folder (other checkpoint paths) gets the same numbers
        semantic = json.dumps(config, sort_keys=True).replace(str(Path(results_dir).resolve()), "").replace(str(results_dir), "")
        h = int(stable_hash(semantic), 16)
        m = {f"bad{t:g}": (h % 1000) / 10.0 / (1 + t) for t in (0.5, 1, 2, 3, 4, 5)}
        m["avg"] = (h % 997) / 100.0
        rec = {"id": rid, "config": config, "metrics": m, "regions": {"all": m, "nog": m}, "dataset": {"pairs": 1}}
        write_record(Path(results_dir) / f"{rid}.json", rec)
        self.runs.append(rid)
        return rec

    def train(self, config, on_step=None):
        out = Path(config["out"]) / "checkpoint.pt"
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text("weights")
        self.trains.append(config["out"])
        return out


def _records(results):
    return {r["id"]: r for r in load_records(results)}


class TestShard:
    def test_parse(self):
        assert parse_shard("1/4") == (1, 4) and parse_shard(None) == (0, 1)
        for bad in ("4/4", "x", "1/0", "-1/2"):
            with pytest.raises(GStereoError, match="--shard"):
                parse_shard(bad)

    def test_partition(self, make_matrix):
        m = make_matrix("cpu")
        ids = m.select(["all"])
        parts = [shard_runs(m, ids, (i, 3)) for i in range(3)]
        assert sorted(sum(parts, [])) == sorted(ids)
        assert all(p for p in parts) and not set(parts[0]) & set(parts[1])
        trains = [set(m.trains_for(p)) for p in parts]
        # each checkpoint is made by exactly one shard
        assert not (trains[0] & trains[1]) and not (trains[0] & trains[2]) and not (trains[1] & trains[2])
        assert set().union(*trains) == set(m.trains)

    def test_two_shards_equal_one_run(self, tmp_path, make_matrix):
        one, two = tmp_path / "one", tmp_path / "two"
        ex = FakeExecutor()
        s = reproduce(make_matrix("cpu", one), ["all"], (0, 1), ex.run, ex.train)
        assert not s.failed
        ex0, ex1 = FakeExecutor(), FakeExecutor()
        reproduce(make_matrix("cpu", two), ["all"], (0, 2), ex0.run, ex0.train)
        reproduce(make_matrix("cpu", two), ["all"], (1, 2), ex1.run, ex1.train)
        assert not set(ex0.runs) & set(ex1.runs) and not set(ex0.trains) & set(ex1.trains)
        assert render(make_matrix("cpu", one), _records(one)) == render(make_matrix("cpu", two), _records(two))


class TestResume:
    def test_killed_sweep_resumes(self, tmp_path, make_matrix):
        full, killed = tmp_path / "full", tmp_path / "killed"
        ex = FakeExecutor()
        reproduce(make_matrix("cpu", full), ["all"], (0, 1), ex.run, ex.train)
        m = make_matrix("cpu", killed)
        first = FakeExecutor(fail_after=7)
        with pytest.raises(KeyboardInterrupt):
            reproduce(m, ["all"], (0, 1), first.run, first.train)
        second = FakeExecutor()
        s = reproduce(make_matrix("cpu", killed), ["all"], (0, 1), second.run, second.train)
        assert len(s.skipped) == 7 and not set(second.runs) & set(first.runs)
        assert len(first.runs) + len(second.runs) == len(ex.runs)
        assert render(make_matrix("cpu", full), _records(full)) == render(make_matrix("cpu", killed), _records(killed))
        # a third run computes nothing
        third = FakeExecutor()
        s = reproduce(make_matrix("cpu", killed), ["all"], (0, 1), third.run, third.train)
        assert not third.runs and not third.trains and len(s.skipped) == len(ex.runs)

    def test_damaged_record_reruns(self, tmp_path, make_matrix):
        m = make_matrix("cpu", tmp_path / "r")
        ex = FakeExecutor()
        reproduce(m, ["sgm_kitti"], (0, 1), ex.run, ex.train)
        victim = ex.runs[0]
        (tmp_path / "r" / f"{victim}.json").write_text("{half a reco")
        again = FakeExecutor()
        reproduce(m, ["sgm_kitti"], (0, 1), again.run, again.train)
        assert again.runs == [victim]


class TestDependencies:
    def test_trains_before_runs_once(self, tmp_path, make_matrix):
        m = make_matrix("cpu", tmp_path / "r")
        ex = FakeExecutor()
        reproduce(m, ["kitti15"], (0, 1), ex.run, ex.train)
        assert len(ex.trains) == len(set(ex.trains)) == 8
        gd_tr = next(t for t in m.trains.values() if t.model == "psmnet-gd-tr")
        ft_gd_tr = next(t for t in m.trains.values() if t.model == "psmnet-ft-gd-tr-kitti")
        assert ex.trains.index(gd_tr.config["out"]) < ex.trains.index(ft_gd_tr.config["out"])
        assert (Path(gd_tr.config["out"]) / "done.json").is_file()

    def test_failed_training_skips_its_runs(self, tmp_path, make_matrix):
        m = make_matrix("cpu", tmp_path / "r")
        ex = FakeExecutor()

        def train(config, on_step=None):
            if config["guide"] == "train":
                raise GStereoError("out of data")
            return ex.train(config)

        s = execute(m, m.select(["kitti15"]), ex.run, train)
        assert len(ex.runs) == 6 * 2 - 4  # the -gd-tr and -ft-gd-tr rows of both nets failed
        assert sum("out of data" in v for v in s.failed.values()) == 2
        assert len(s.failed) == 2 + 4


def _tiny_sgm_config(tmp_path, *extra_rows: str):
    """A one-table experiments.yaml: SGM and SGM-gd (+ ``extra_rows``) on two tiny synthetic pairs."""
    from gstereo.experiments.config import load_config, with_profile

    rows = ", ".join(["{name: SGM, model: sgm, ref: [10, 1]}", "{name: SGM-gd, model: sgm, guide: test, ref: [5, 0.5]}",
                      *extra_rows])
    p = tmp_path / "tiny.yaml"
    p.write_text(
        "default_profile: null\n"
        "networks: {sgm: {pipeline: sgm}}\n"
        "models: {sgm: {net: sgm}}\n"
        "defaults: {k: 10, c: 1, density: 0.1, hints: gt, max_disp: 16}\n"
        "datasets:\n  tiny: {dataset: synthetic, split: test, thresholds: [1, 2],\n"
        "          kwargs: {n: 2, height: 32, width: 64, max_disp: 16, seed: 3}}\n"
        "tables:\n  t:\n    eval: tiny\n    columns: [bad1, avg]\n    blocks:\n"
        f"      - rows: [{rows}]\n"
    )
    return with_profile(load_config(p))


def test_real_tiny_end_to_end(tmp_path, no_data):
    """One table through the real run_split: SGM on two tiny synthetic pairs, resumed without rerunning."""
    from gstereo.experiments.expansion import expand

    cfg, name = _tiny_sgm_config(tmp_path)
    m = expand(cfg, name, tmp_path / "results", str(no_data))
    s = reproduce(m, ["all"])
    assert len(s.ran) == 2 and not s.failed
    again = reproduce(m, ["all"])
    assert again.ran == [] and len(again.skipped) == 2
    text = render(m, _records(tmp_path / "results"))
    assert "| SGM-gd | **5.00** |" in text and "—" not in text
    recs = _records(tmp_path / "results")
    base, guided = (recs[r.runs["main"]]["metrics"]["avg"] for r in m.tables["t"].rows)
    assert guided < base


class TestAbsentInputs:
    def test_requires_and_missing_roots_are_listed_up_front(self, tmp_path, make_matrix, no_data):
        m = make_matrix("cpu", tmp_path / "r")
        kitti_real = [a for a in m.absent if a.owner == "table kitti15" and a.variant == "real"]
        assert kitti_real and kitti_real[0].path == str(no_data / "kitti2015")
        lines = []
        reproduce(m, ["kitti15"], (0, 1), FakeExecutor().run, FakeExecutor().train, log=lines.append)
        assert f"skipped table kitti15, variant real (KITTI 2015 training, real): {no_data / 'kitti2015'} not found" in lines
        assert not any(x.startswith("skipped table") and "table kitti15," not in x for x in lines)  # only the table asked for
        trains = next(x for x in lines if x.startswith("trains 8 network(s) first"))  # said before it starts
        assert "psmnet-gd-tr (psmnet-tiny, steps 1500)" in trains

    def test_runs_without_their_data_are_left_out_not_failed(self, tmp_path, make_matrix, no_data):
        m = make_matrix("full", tmp_path / "r")
        ex, lines = FakeExecutor(), []
        s = reproduce(m, ["middlebury", "sgm_kitti"], (0, 1), ex.run, ex.train, log=lines.append)
        assert not ex.runs and not ex.trains and not s.failed
        assert len(s.absent) == 12 + 4 and "16 left out (inputs absent)" in s.line()
        mb = next(x for x in lines if x.startswith("skipped 12 run(s) of table middlebury"))
        assert str(no_data / "middlebury2014") in mb and str(no_data / "sceneflow") in mb  # eval and training data

    def test_plan_lists_every_training_and_run_with_its_inputs(self, tmp_path, make_matrix, no_data):
        from gstereo.experiments.runner import plan

        m = make_matrix("full", tmp_path / "r")
        lines = plan(m, ["kitti15"])
        trains, runs = lines.index("trainings (dependencies first):"), lines.index("runs:")
        assert len(lines[trains + 1: runs]) == 8 and len(lines[runs + 1:]) == 12
        assert f"{no_data / 'kitti2015'} [ABSENT]" in lines[runs + 1] and "recipe psmnet-kitti-ft (epochs 300)" in "\n".join(lines)
        assert not (tmp_path / "r").exists()  # nothing ran


class TestProgress:
    def test_eta_from_measured_times_and_plain_lines(self, monkeypatch):
        import io
        import time as _time
        import types

        from rich.console import Console

        from gstereo.experiments import progress as P

        now = [100.0]
        monkeypatch.setattr(P, "time", types.SimpleNamespace(monotonic=lambda: now[0]))
        buf = io.StringIO()
        jp = P.JobProgress({"r1": "sgm", "r2": "sgm", "r3": "psmnet-tiny"},
                           {"t1": ("psmnet-tiny", "none", 10), "t2": ("psmnet-tiny", "train", None)},
                           live=False, every=30.0, console=Console(file=buf, width=300))
        assert jp.eta() == (None, 5)  # nothing timed yet: three runs, two trainings
        jp.start_run("r1", "run r1")
        now[0] += 4.0
        jp.end_run("r1", 4.0)
        jp.start_train("t1", "training t1")
        for step in (1, 2, 3):  # 2 s per step after the first
            now[0] += 2.0
            jp.on_step(step, 10, 0.5, 1.5, 3.0)
        # r2 as r1, r3 (no psmnet-tiny run measured yet) as the mean run, t1's 7 steps left at 2 s;
        # t2's length is unknown before it starts (epochs): the ETA says so
        assert jp.eta() == (4.0 + 4.0 + 7 * 2.0, 1)
        st = jp.status()
        assert "runs 1/3 | trainings 0/2" in st and "step 3/10, loss 0.500" in st and "ETA 0:22 + 1 not timed yet" in st
        jp.end_train("t1")
        assert jp.step_s.get(("psmnet-tiny", "none")) == 2.0
        # off a terminal: a plain status line when nothing was printed for `every` seconds
        monkeypatch.setattr(P, "time", _time)
        jp2 = P.JobProgress({"r": "sgm"}, {}, live=False, every=0.5, console=Console(file=buf, width=300))
        with jp2:
            _time.sleep(2.2)
        # never more than `every` without a line (it wakes on the deadline, not on a coarse poll)
        assert buf.getvalue().count("runs 0/1 | trainings 0/0") >= 4

    def test_runner_feeds_training_steps_to_the_display(self, tmp_path, make_matrix, capsys):
        m = make_matrix("cpu", tmp_path / "r")
        seen = []

        class Stepping(FakeExecutor):
            def train(self, config, on_step=None):
                assert on_step is not None
                for i in range(1, 4):
                    on_step(i, 3, 1.0, 2.0, 4.0)
                    seen.append(i)
                return super().train(config)

        ex = Stepping()
        s = reproduce(m, ["kitti15"], (0, 1), ex.run, ex.train, progress=True)
        assert not s.failed and len(seen) == 3 * 8
        err = capsys.readouterr().err
        assert "training " in err and "[1/" in err  # the item lines go through the display


def test_two_worker_processes_equal_one(tmp_path, no_data):
    """--jobs 2: the same records as one process (SGM is deterministic), events reach the display."""
    from gstereo.experiments.expansion import expand

    cfg, name = _tiny_sgm_config(tmp_path, "{name: SGM-gd k1, model: sgm, guide: test, run: {k: 1}, ref: [5, 0.5]}")
    one, two = (expand(cfg, name, tmp_path / d, str(no_data)) for d in ("one", "two"))
    reproduce(one, ["all"])
    lines = []
    s = reproduce(two, ["all"], jobs=2, threads=1, log=lines.append)
    assert len(s.ran) == 3 and not s.failed and "2 worker processes, 1 torch thread(s) each" in lines
    assert sum("run " in x and "sgm on synthetic" in x for x in lines) == 3  # the workers' lines came back
    assert not any(x.startswith("[") for x in lines)  # no per-worker counters beside the job's own
    a, b = _records(tmp_path / "one"), _records(tmp_path / "two")
    assert a.keys() == b.keys() and all(a[k]["metrics"] == b[k]["metrics"] for k in a)


def test_default_jobs(tmp_path, make_matrix, monkeypatch):
    from gstereo.experiments.launch import local as parallel

    monkeypatch.setattr(parallel.os, "cpu_count", lambda: 2)
    cpu, full = make_matrix("cpu", tmp_path / "c"), make_matrix("full", tmp_path / "f")
    assert parallel.default_jobs(cpu, cpu.select(["kitti15"])) == 2  # trainings to do, on CPU
    assert parallel.default_jobs(cpu, cpu.select(["sgm_kitti"])) == 1  # evaluation only
    assert parallel.default_jobs(full, full.select(["kitti15"])) == 1  # cuda
    monkeypatch.setattr(parallel.os, "cpu_count", lambda: 1)
    assert parallel.default_jobs(cpu, cpu.select(["kitti15"])) == 1
