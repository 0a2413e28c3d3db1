"""The job graph a SLURM launch submits (pure: no scheduler), cluster settings, and the CLI's checks of
cluster options (one line, exit code 2, before anything is submitted)."""

from __future__ import annotations


import pytest

from gstereo.errors import GStereoError
from gstereo.experiments.launch import graph
from gstereo.experiments.launch.settings import ClusterSettings, settings
from tests.conftest import gstereo, one_error


def _job(id, hours, after=(), gpus=1, kind="train"):
    return graph.Job(id=f"train-{id}", kind=kind, items=(id,), after=tuple(after), array="", hours=hours, minutes=60,
                     requeues=3, nodes=1, tasks_per_node=1, gpus_per_node=gpus, cpus_per_task=1)


class TestSettings:
    def test_cli_over_block_and_sbatch_passthrough(self):
        s = settings({"partition": "gpu", "runs_per_task": 4}, partition="a100", qos=None,
                     slurm_opt={"runs_per_task": 2, "exclude": "node1", "mail_type": "END"})
        assert s.partition == "a100" and s.runs_per_task == 2
        assert s.opts == {"exclude": "node1", "mail-type": "END"}

    def test_bad_value_names_the_option(self):
        with pytest.raises(GStereoError, match=r"slurm option time_factor: .*greater than or equal to 1"):
            settings(None, slurm_opt={"time_factor": 0.5})
        with pytest.raises(GStereoError, match="slurm option gpus_per_node"):
            settings(None, gpus_per_node=-1)

    def test_time_limits(self):
        s = ClusterSettings(time_factor=1.5, min_minutes=10, max_hours=48)
        assert s.limit_minutes(1.0) == 100 and s.limit_minutes(100.0) == 48 * 60 and s.limit_minutes(None) == 48 * 60


class TestGraph:
    def test_makespan_and_critical_path(self):
        a, b = _job("a", 10.0), _job("b", 4.0, after=["a"])
        c, d = _job("c", 6.0), _job("d", 6.0)
        jobs = [a, b, c, d]
        assert graph.critical_path(jobs) == 14.0
        assert graph.makespan(jobs, 1) == 26.0  # one GPU: everything in a row
        assert graph.makespan(jobs, 2) == 14.0  # a then b on one GPU, c and d on the other
        assert graph.makespan(jobs, 8) == 14.0

    def test_full_profile_graph(self, make_matrix):
        m = make_matrix("full")
        ids = m.select(["all"])
        jobs = graph.build(m, ids, settings(None))
        trains = [j for j in jobs if j.kind == "train"]
        assert len(trains) == len(m.trains_for(ids)) == 25
        # every fine-tune waits for the training it starts from; runs for the training they need
        by_id = {j.items[0]: j for j in trains}
        for tid, j in by_id.items():
            assert j.after == ((m.trains[tid].needs,) if m.trains[tid].needs else ())
            assert j.gpus_per_node == 1 and j.cpus_per_task == 4
        runs = [r for j in jobs if j.kind == "runs" for r in j.items]
        assert sorted(runs) == sorted(ids)
        for j in jobs:
            if j.kind == "runs":
                assert j.after == tuple(x for x in {m.runs[r].needs for r in j.items} if x)
        # iResNet's SceneFlow pretraining (650k steps, ~133 h) does not fit 48 h: requeued from its checkpoint
        iresnet = next(j for j in trains if m.trains[j.items[0]].model == "iresnet")
        assert iresnet.minutes == 48 * 60 and iresnet.requeues * iresnet.minutes >= iresnet.hours * 60 * 1.5
        assert graph.critical_path(jobs) >= iresnet.hours

    def test_plan_lines(self, make_matrix):
        m = make_matrix("full")
        lines = graph.plan(m, ["kitti15"], settings(None, gpus_per_node=4))
        text = "\n".join(lines)
        assert "training(s)" in lines[0] and "4 task(s), 4 GPUs" in text and "after training" in text
        assert "critical path (unlimited GPUs)" in text and "with --shard i/8" in text


class TestCli:
    def test_dry_run_full_profile_without_slurm(self, tmp_path):
        p = gstereo("reproduce", "--profile", "full", "--launcher", "slurm", "--dry-run", "--results", str(tmp_path / "r"))
        assert p.returncode == 0, p.stderr
        assert "25 training(s)" in p.stdout.splitlines()[0] and "critical path" in p.stdout
        assert "requeued up to" in p.stdout and "afterok" in p.stdout
        assert not (tmp_path / "r").exists()  # a dry run writes nothing

    @pytest.mark.parametrize("args, words", [
        (["--launcher", "pbs"], "--launcher must be local or slurm, got 'pbs'"),
        (["--partition", "gpu"], "--partition need(s) --launcher slurm"),
        (["--gpus-per-node", "0", "--wait"], "--gpus-per-node, --wait need(s) --launcher slurm"),
        (["--launcher", "slurm", "--slurm-opt", "time_factor=0.5"], "slurm option time_factor"),
        (["--launcher", "slurm", "--slurm-opt", "nokey"], "--slurm-opt takes KEY=VALUE"),
        (["--launcher", "slurm", "--shard", "0/2"], "--shard and --jobs are for --launcher local"),
    ])
    def test_bad_cluster_options_one_line(self, tmp_path, args, words):
        one_error(gstereo("reproduce", "--profile", "full", "--dry-run", "--results", str(tmp_path / "r"), *args), words)


def test_slurm_block_checked_by_the_schema(tmp_path):
    from tests.experiments.test_cli import TINY

    cfg = tmp_path / "exp.yaml"
    for block, words in [("{partitoin: gpu}", "slurm: unknown field 'partitoin' in the slurm block (did you mean 'partition'?)"),
                         ("{max_hours: -1}", "slurm.max_hours: Input should be greater than 0, got -1")]:
        cfg.write_text(TINY + f"slurm: {block}\n")
        p = gstereo("reproduce", "--config", str(cfg), "--launcher", "slurm", "--dry-run")
        assert p.returncode == 2 and p.stderr.strip().startswith(f"error: exp.yaml: {words}"), p.stderr
        assert len(p.stderr.strip().splitlines()) == 1
    cfg.write_text(TINY + "slurm: {partition: gpu, runs_per_task: 1}\n")
    p = gstereo("reproduce", "--config", str(cfg), "--launcher", "slurm", "--dry-run", "--results", str(tmp_path / "r"))
    assert p.returncode == 0 and "array of 2 task(s), 2 run(s)" in p.stdout, p.stdout + p.stderr


def test_status_without_jobs(tmp_path):
    p = gstereo("status", "--results", str(tmp_path))
    assert p.returncode == 0 and "no SLURM jobs recorded under" in p.stdout
    (tmp_path / "slurm").mkdir()
    (tmp_path / "slurm" / "jobs.json").write_text("{not json")
    p = gstereo("status", "--results", str(tmp_path))
    assert p.returncode == 2 and p.stderr.startswith("error: ") and "not a readable job ledger" in p.stderr
