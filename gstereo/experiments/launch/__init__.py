"""Launchers: how the matrix's work leaves this process.

- Local (the default): :mod:`.local` runs the work here, with :mod:`gstereo.experiments.runner` (one
  process) or on ``--jobs N`` worker processes.
- SLURM (``--launcher slurm``): :mod:`.graph` turns the work left into a graph of jobs (trainings,
  fine-tunes after them, evaluation arrays after those) with the resources each needs; :mod:`.slurm`
  submits it through submitit, keeps the job ids in the results folder and reads their states back
  (``gstereo status``); :mod:`.jobs` is what runs inside a job. :mod:`.settings` holds the cluster
  options (the ``slurm:`` block of experiments.yaml and the command line), checked once.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Dict, List, Optional, Sequence

from ...errors import EXIT_FAILED, GStereoError

LAUNCHERS = ("local", "slurm")
SLURM_ONLY = ("partition", "account", "qos", "constraint", "gpus_per_node", "slurm_opt", "wait")


@dataclass
class Launched:
    """What :func:`launch` did: the plan of a dry run (nothing ran), or the summary of the work done (locally,
    or on SLURM when waited for), or jobs submitted without waiting; ``exit_code`` as in :mod:`gstereo.errors`."""

    plan: Optional[List[str]] = None
    summary: Any = None  # runner.Summary
    exit_code: int = 0

    @property
    def report(self) -> bool:
        """Whether the tables are to be printed (the work ran here or was waited for)."""
        return self.summary is not None


def launch(matrix: Any, tables: Sequence[str], launcher: str = "local", shard: Optional[str] = None,
           jobs: Optional[int] = None, threads: Optional[int] = None, dry_run: bool = False, retrain: bool = False,
           log: Callable[[str], None] = lambda s: None, **cluster: Any) -> Launched:
    """Run (``local``) or submit (``slurm``) the selected tables' work left; ``cluster``: the SLURM options
    (:data:`SLURM_ONLY`, None / empty when not given), refused for a local run, as ``--shard`` / ``--jobs``
    are for SLURM (it schedules the jobs itself). ``retrain``: the matrix trains the shipped networks anew
    (:func:`~gstereo.experiments.load_matrix`); it then says how long they took."""
    from ..runner import Summary, parse_shard, plan
    from .local import reproduce

    if launcher not in LAUNCHERS:
        raise GStereoError(f"--launcher must be local or slurm, got {launcher!r}")
    given = [k for k in SLURM_ONLY if launcher == "local" and _given(cluster.get(k))]
    if given:
        raise GStereoError(f"{', '.join('--' + k.replace('_', '-') for k in given)} need(s) --launcher slurm")
    if launcher == "slurm" and (shard or jobs):
        raise GStereoError("--shard and --jobs are for --launcher local (SLURM schedules the jobs itself)")
    if threads:
        import numba
        import torch

        torch.set_num_threads(threads)
        numba.set_num_threads(min(threads, numba.config.NUMBA_NUM_THREADS))  # SGM's sweeps and cost
    if launcher == "slurm":
        return _slurm(matrix, tables, dry_run, log, **cluster)
    if dry_run:
        return Launched(plan=plan(matrix, tables, parse_shard(shard)))
    from ...atomic import require_writable_dir

    require_writable_dir(matrix.results_dir, "results folder (--results)")
    summary: Summary = reproduce(matrix, tables, parse_shard(shard), log=log, progress=True, jobs=jobs,
                                 threads=threads)
    log(summary.line())
    for rid, msg in summary.failed.items():
        log(f"failed {rid}: {msg}")
    if retrain and matrix.shipped:
        from ..runner import training_seconds

        secs = training_seconds(matrix, [t for t in matrix.shipped_trains.values() if t in matrix.trains])
        log(f"the trainings of the {len(matrix.shipped)} shipped networks took {secs / 60:.1f} min of work "
            f"(write them into the package: python -m gstereo.networks.shipped --results {matrix.results_dir})")
    return Launched(summary=summary, exit_code=EXIT_FAILED if summary.failed else 0)


def _given(value: Any) -> bool:
    """Whether a SLURM option was given (``--gpus-per-node 0`` is; an unset flag or ``--slurm-opt`` is not)."""
    return not (value is None or value is False or value == {} or value == [])


def _slurm(matrix: Any, tables: Sequence[str], dry_run: bool, log: Callable[[str], None], wait: bool = False,
           slurm_opt: Optional[Dict[str, Any]] = None, **given: Any) -> Launched:
    from ..runner import Summary
    from . import graph, slurm
    from .settings import settings

    s = settings(matrix.slurm, slurm_opt=slurm_opt, **given)
    if dry_run:
        return Launched(plan=graph.plan(matrix, tables, s))
    why = slurm.available()
    if why:
        raise GStereoError(f"--launcher slurm: {why}")
    sub, failed = slurm.launch(matrix, tables, s, wait, log=log)
    if not wait:
        return Launched(exit_code=EXIT_FAILED if sub.failed else 0)
    return Launched(summary=Summary(failed=failed), exit_code=EXIT_FAILED if failed else 0)
