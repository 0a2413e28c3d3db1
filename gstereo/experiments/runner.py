"""Execute an experiment matrix: train what the runs need, run what has no record, resume, shard.

- A run is done when ``<results>/<run id>.json`` holds a record with that id: it is skipped, so a
  killed sweep resumes where it stopped (records are written atomically by ``run_split``).
- A training is done when ``<results>/checkpoints/<id>/done.json`` exists; an unfinished one is
  resumed by the trainer from its own checkpoint (``TrainConfig.resume``).
- ``shard=(i, n)`` keeps the runs of shard ``i``: runs are grouped by the first training of their
  dependency chain (so a checkpoint is made by exactly one shard) and groups are dealt to shards by
  longest-processing-time first; every shard computes the same partition, with no coordination.
- Runs whose inputs (data roots, weights) are absent are listed up front and left out, as are the
  evaluation sets whose ``requires:`` path is absent; :func:`plan` prints the whole matrix without
  running it (``--dry-run``).
"""

from __future__ import annotations

import json
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable, Dict, List, Optional, Sequence, Tuple

from ..errors import GStereoError
from ..records import atomic_write_text, check_record, read_record
from .matrix import Matrix, Train
from .progress import JobProgress

if TYPE_CHECKING:  # the trainer's progress callback; importing it at run time would load torch
    from ..training.loop import StepFn

RunFn = Callable[[Dict[str, Any], Path], Dict[str, Any]]
TrainFn = Callable[[Dict[str, Any], Optional["StepFn"]], Any]  # (TrainConfig kwargs, on_step) -> checkpoint
TRAIN_COST = 50  # a training of unknown length weighs this many evaluation runs when balancing work
STEP_COST = 0.6  # a step of a fixed-length training (`steps`) weighs this many runs (cpu profile, measured)
DONE = "done.json"


def parse_shard(text: Optional[str]) -> Tuple[int, int]:
    """``"1/4"`` -> ``(1, 4)``; ``None`` -> ``(0, 1)``."""
    if text is None:
        return (0, 1)
    try:
        i, n = (int(x) for x in str(text).split("/"))
    except ValueError:
        raise GStereoError(f"--shard must look like i/n (e.g. 0/2), got {text!r}") from None
    if n < 1 or not 0 <= i < n:
        raise GStereoError(f"--shard i/n needs 0 <= i < n, got {text!r}")
    return (i, n)


def shard_runs(matrix: Matrix, run_ids: Sequence[str], shard: Tuple[int, int]) -> List[str]:
    """The runs of shard ``i`` of ``n`` (in ``run_ids`` order); the shards partition ``run_ids``."""
    i, n = shard
    if n == 1:
        return list(run_ids)
    groups, cost = work_groups(matrix, run_ids)
    load = [0.0] * n
    owner: Dict[str, int] = {}
    for g in sorted(groups, key=lambda g: (-cost[g], g)):
        s = min(range(n), key=lambda s: (load[s], s))
        owner[g] = s
        load[s] += cost[g]
    return [rid for rid in run_ids if owner[matrix.root(rid)] == i]


def work_groups(matrix: Matrix, run_ids: Sequence[str]) -> Tuple[Dict[str, List[str]], Dict[str, float]]:
    """Runs grouped by the first training of their dependency chain (one worker or shard makes each
    checkpoint), and each group's estimated cost in evaluation runs: its runs, plus each training at
    ``STEP_COST`` per step (``TRAIN_COST`` when its length is in epochs). Progress does not enter:
    every shard of a job computes the same partition."""
    groups: Dict[str, List[str]] = {}
    for rid in run_ids:
        groups.setdefault(matrix.root(rid), []).append(rid)

    def train_cost(t: str) -> float:
        steps = matrix.trains[t].config.get("steps")
        return STEP_COST * steps if steps else TRAIN_COST

    return groups, {g: len(ids) + sum(train_cost(t) for t in matrix.trains_for(ids)) for g, ids in groups.items()}


def record_done(results_dir: Path, rid: str) -> bool:
    p = Path(results_dir) / f"{rid}.json"
    if not p.is_file():
        return False
    try:
        rec = read_record(p)
    except GStereoError:
        return False  # a foreign or damaged file: run again (the new record replaces it atomically)
    return isinstance(rec, dict) and rec.get("id") == rid and check_record(rec) is None


def train_done(job: Train) -> bool:
    return (Path(job.config["out"]) / DONE).is_file() and Path(job.checkpoint).is_file()


def default_run(config: Dict[str, Any], results_dir: Path) -> Dict[str, Any]:
    from ..evaluate import RunConfig, run_split

    return run_split(RunConfig(**config), results_dir=results_dir, progress=False)


def default_train(config: Dict[str, Any], on_step: Optional["StepFn"] = None) -> Any:
    """The real trainer; its steps go to ``on_step`` (the job's display) instead of a bar of its own.
    The finished checkpoint keeps no optimizer state (:func:`~gstereo.training.loop.drop_training_state`)."""
    from ..training.loop import TrainConfig, drop_training_state, train

    path = train(TrainConfig(**dict(config, progress=on_step is None)), on_step=on_step)
    if int(os.environ.get("RANK", "0")) == 0:  # under DDP (a SLURM job's tasks) rank 0 owns the file
        drop_training_state(path)
    return path


@dataclass
class Summary:
    """What one execution did (ids per outcome) and how long it took."""

    ran: List[str] = field(default_factory=list)
    skipped: List[str] = field(default_factory=list)
    failed: Dict[str, str] = field(default_factory=dict)  # run or training id -> message
    trained: List[str] = field(default_factory=list)
    absent: Dict[str, List[str]] = field(default_factory=dict)  # run id -> its inputs absent here (not run)
    seconds: float = 0.0

    def line(self) -> str:
        gone = f", {len(self.absent)} left out (inputs absent)" if self.absent else ""
        return (f"{len(self.ran)} run, {len(self.skipped)} already done, {len(self.trained)} trained, "
                f"{len(self.failed)} failed{gone}, {self.seconds:.0f} s")


def execute(
    matrix: Matrix,
    run_ids: Sequence[str],
    run_fn: Optional[RunFn] = None,
    train_fn: Optional[TrainFn] = None,
    log: Callable[[str], None] = lambda s: None,
    display: Optional[JobProgress] = None,
    count: bool = True,
) -> Summary:
    """Run ``run_ids`` (training their models first), skipping every finished run and training.

    A run or training that fails with a user error (missing data, unknown name) is reported in
    ``Summary.failed`` and the others go on; runs that need a failed training are not attempted.
    ``display`` gets every event (and the log lines) when given. ``count``: number the run lines
    ``[n/total]`` (off for a worker's share of a job: the display counts the whole job).
    """
    run_fn = run_fn or default_run
    train_fn = train_fn or default_train
    say = display.log if display is not None else log
    results = matrix.results_dir
    out = Summary()
    t0 = time.perf_counter()
    # runs without a training first (fast), then model by model so each checkpoint is used at once
    order = sorted(run_ids, key=lambda r: (matrix.runs[r].needs is not None, matrix.root(r)))
    total = len(order)
    for n, rid in enumerate(order, 1):
        if record_done(results, rid):
            out.skipped.append(rid)
            continue
        chain = matrix.trains_for([rid])
        bad = [t for t in chain if t in out.failed]
        if bad:
            out.failed[rid] = f"needs training {bad[0]}, which failed"
            continue
        try:
            for tid in chain:
                train_once(matrix.trains[tid], train_fn, out, say, display)
        except GStereoError as e:
            out.failed[tid] = str(e)
            out.failed[rid] = f"needs training {tid}, which failed"
            say(f"training {tid} ({matrix.trains[tid].model}) failed: {e}")
            continue
        cfg = matrix.runs[rid].config
        guide = f"guide k={cfg.get('k', 10):g} c={cfg.get('c', 1):g}" if cfg["guide"] == "test" else "no guide"
        text = (f"{f'[{n}/{total}] ' if count else ''}run {rid}: {cfg['model']} on {cfg['dataset']} {cfg.get('split') or ''}, {guide}, "
                f"hints {cfg.get('hints')} {cfg.get('density')}")
        if display is not None:
            display.start_run(rid, text, f"run {rid} ({cfg['model']}, {cfg['dataset']}, {guide})")
        else:
            log(text)
        t_run = time.perf_counter()
        try:
            rec = run_fn(cfg, results)
        except GStereoError as e:
            out.failed[rid] = str(e)
            say(f"run {rid} failed: {e}")
            continue
        finally:
            if display is not None:
                display.end_run(rid, time.perf_counter() - t_run)
        if rec.get("id") != rid:
            raise GStereoError(f"run {rid} wrote a record with id {rec.get('id')!r}: the run id is not stable")
        out.ran.append(rid)
    out.seconds = time.perf_counter() - t0
    return out


def train_once(job: Train, train_fn: TrainFn, out: Summary, log: Callable[[str], None],
               display: Optional[JobProgress] = None) -> None:
    """Train ``job`` unless it is done, then mark it done (``done.json``); here and in a SLURM job."""
    if train_done(job):
        return
    text = (f"training {job.id}: {job.model} ({job.config['model']}, guide={job.config['guide']}, "
            f"recipe {job.config.get('recipe')}, on {job.config['dataset']})")
    if display is not None:
        display.start_train(job.id, text, f"training {job.model} ({job.config['model']})")
    else:
        log(text)
    t0 = time.perf_counter()
    try:
        path = Path(str(train_fn(job.config, display.on_step if display is not None else None)))
    finally:
        if display is not None:
            display.end_train(job.id)
    if path.resolve() != Path(job.checkpoint).resolve():
        raise GStereoError(f"training {job.id} wrote {path}, expected {job.checkpoint}")
    atomic_write_text(Path(job.config["out"]) / DONE, json.dumps(
        {"id": job.id, "model": job.model, "config": job.config, "seconds": time.perf_counter() - t0},
        indent=1, default=str) + "\n")
    out.trained.append(job.id)


def training_seconds(matrix: Matrix, train_ids: Sequence[str]) -> float:
    """Seconds the finished trainings among ``train_ids`` took (their ``done.json``)."""
    total = 0.0
    for tid in train_ids:
        done = Path(matrix.trains[tid].config["out"]) / DONE if tid in matrix.trains else None
        if done is not None and done.is_file():
            try:
                total += float(json.loads(done.read_text(encoding="utf-8")).get("seconds") or 0.0)
            except (OSError, ValueError):
                pass
    return total


def train_length(config: Dict[str, Any]) -> str:
    """``"steps 250"`` / ``"epochs 300"``: the training's length (its own, else its recipe's)."""
    from ..training.recipes import get_recipe

    for k in ("steps", "epochs"):
        if config.get(k):
            return f"{k} {config[k]}"
    r = get_recipe(config.get("recipe") or "cpu-tiny")
    return f"steps {r.steps}" if r.steps else f"epochs {r.epochs}"


def absent_report(matrix: Matrix, run_ids: Sequence[str],
                  tables: Sequence[str] = ("all",)) -> Tuple[List[str], Dict[str, List[str]]]:
    """Lines naming what is left out because its data is absent here, and run id -> missing paths.

    One line per evaluation set dropped by ``requires:`` and one per table / figure whose runs need
    a path that does not exist (with the paths), e.g. ``skipped table kitti15, variant real (KITTI
    2015 training, real): ../shared/data/kitti2015 not found``.
    """
    lines = [f"skipped {a.owner}, variant {a.why}" for a in _absent(matrix, tables)]
    missing = {rid: m for rid in run_ids if (m := matrix.missing(rid))}
    owners = matrix.owners()
    by_owner: Dict[str, Tuple[int, Dict[str, None]]] = {}
    for rid, paths in missing.items():
        for o in owners.get(rid, ["(no table)"]):
            n, ps = by_owner.get(o, (0, {}))
            by_owner[o] = (n + 1, {**ps, **dict.fromkeys(paths)})
    lines += [f"skipped {n} run(s) of {o}: {', '.join(ps)} not found" for o, (n, ps) in by_owner.items()]
    return lines, missing


def _absent(matrix: Matrix, tables: Sequence[str]) -> List[Any]:
    """The evaluation sets dropped by ``requires:`` in the selected tables / figures (``all``: every one)."""
    if not tables or "all" in tables:
        return list(matrix.absent)
    return [a for a in matrix.absent if a.name in tables]


def expected_time(matrix: Matrix, tables: Sequence[str]) -> List[str]:
    """The profile's measured time of the whole job (``expected:``), with or without the real samples."""
    e = matrix.expected
    if not e or (tables and "all" not in tables) or matrix.retrain:
        return []
    real = not any(a.variant == "real" for a in matrix.absent)
    minutes = e["minutes"] if real or e.get("minutes_without_real") is None else e["minutes_without_real"]
    return [f"expected: about {minutes:g} min from an empty results folder ({'with' if real else 'without'} the "
            f"real samples; measured {e['measured']})"]


def shipped_report(matrix: Matrix) -> List[str]:
    """What the matrix takes from the package's shipped weights, what it trains in their place and why,
    and what ``--retrain`` costs (the manifest's seconds of the trainings that made them)."""
    from ..networks import shipped

    made = shipped.manifest()
    used = [a for a in matrix.shipped if matrix.shipped_trains.get(a) not in matrix.trains]
    secs = sum(made[matrix.shipped[a]].get("seconds") or 0 for a in matrix.shipped if matrix.shipped[a] in made)
    cost = f"about {secs / 60:.0f} min of training on the machine that made them" if secs else "their full recipes"
    out = list(matrix.notes)
    if used:
        out.append(f"starts from {len(used)} shipped pretrained network(s) ({', '.join(used)}; gstereo/networks/weights); "
                   f"`--retrain` trains them from scratch instead: {cost}")
    retrained = [a for a in matrix.shipped if matrix.shipped_trains.get(a) in matrix.trains]
    if retrained and matrix.retrain:
        out.append(f"retrains {len(retrained)} shipped network(s) from scratch ({', '.join(retrained)}): {cost}")
    return out


def plan(matrix: Matrix, tables: Sequence[str] = ("all",), shard: Tuple[int, int] = (0, 1)) -> List[str]:
    """The job without running it: every training (dependencies first) and every run of this shard,
    with its inputs, whether each exists here, and whether it is already done."""
    ids = shard_runs(matrix, matrix.select(list(tables)), shard)
    trains = matrix.trains_for(ids)
    ok = lambda p: "ok" if Path(p).exists() else "ABSENT"  # noqa: E731
    lines = [f"profile {matrix.profile}: {len(ids)} runs and {len(trains)} trainings in {', '.join(tables)} "
             f"(shard {shard[0]}/{shard[1]}), results in {matrix.results_dir}"]
    lines += [f"  skipped {a.owner}, variant {a.why}" for a in _absent(matrix, tables)]
    lines += [f"  {line}" for line in shipped_report(matrix)]
    lines.append("trainings (dependencies first):")
    for i, tid in enumerate(trains, 1):
        t, c = matrix.trains[tid], matrix.trains[tid].config
        length = train_length(c)
        src = f"init <- training {t.needs}" if t.needs else (f"init {c['init']} [{ok(c['init'])}]" if c.get("init") else "from scratch")
        data = f"{c['data_root']} [{ok(c['data_root'])}]" if c.get("data_root") else "no data root (procedural)"
        lines.append(f"  [{i}/{len(trains)}] {tid} {t.model}: {c['model']}, guide {c['guide']}, recipe {c.get('recipe')} "
                     f"({length}), on {c['dataset']} {c.get('split') or ''}: {data}; {src}"
                     + ("; done" if train_done(t) else ""))
    lines.append("runs:")
    owners = matrix.owners()
    for i, rid in enumerate(ids, 1):
        c, r = matrix.runs[rid].config, matrix.runs[rid]
        ins = "; ".join(f"{what} {p} [{ok(p)}]" for what, p in matrix.inputs(rid)) or "procedural data"
        w = f", weights <- training {r.needs}" if r.needs else ""
        guide = f"guide k={c.get('k', 10):g} c={c.get('c', 1):g}" if c["guide"] == "test" else "no guide"
        lines.append(f"  [{i}/{len(ids)}] {rid} ({', '.join(owners.get(rid, []))}): {c['model']} on {c['dataset']} "
                     f"{c.get('split') or ''}, {guide}{w}; {ins}" + ("; done" if record_done(matrix.results_dir, rid) else ""))
    return lines
