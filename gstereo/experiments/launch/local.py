"""The local launcher: run the selected tables here (:func:`reproduce`), in one process or on several
worker processes (``gstereo reproduce --jobs N``).

Runs are grouped as shards group them (by the first training of their dependency chain, so every
checkpoint is made by one worker), and the groups are handed out longest first (estimated from
their runs and training steps) to whichever worker is free. Each worker is a fresh (spawned) process with its own torch thread count: on a
small CPU, N single-threaded trainings side by side waste none of the synchronisation that N
threads inside one small convolution do. Every event of a worker (log lines, training steps)
comes back to the parent's :class:`~gstereo.experiments.progress.JobProgress` through a queue.
Records and checkpoints are written by the workers, atomically, exactly as in one process.
"""

from __future__ import annotations

import multiprocessing as mp
import os
import signal
import threading
import time
from concurrent.futures import ProcessPoolExecutor
from concurrent.futures.process import BrokenProcessPool
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

from ... import interrupt
from ...errors import GStereoError
from ..matrix import Matrix
from ..progress import JobProgress
from ..runner import (RunFn, Summary, TrainFn, absent_report, execute, expected_time, record_done, shard_runs,
                      shipped_report, train_done, train_length, work_groups)

_QUEUE: Any = None  # the worker's end of the event queue (set by _init)
_INTERRUPTED = False  # set in a worker by its first SIGINT: it then starts no new group
_ORPHANED = False  # set in a worker whose parent died: it exits once its group has stopped


def default_jobs(matrix: Matrix, run_ids: Sequence[str]) -> int:
    """Workers for a job: 2 for a CPU-only job with trainings still to do and other work beside them,
    on 2+ cores; else 1 (evaluation-only jobs are short, and one GPU is shared better by one process)."""
    trains = [t for t in matrix.trains_for(run_ids) if not train_done(matrix.trains[t])]
    devices = {str(matrix.runs[r].config.get("device", "cpu")) for r in run_ids}
    devices |= {str(matrix.trains[t].config.get("device", "cpu")) for t in trains}
    groups = {matrix.root(r) for r in run_ids}
    return 2 if trains and devices <= {"cpu"} and len(groups) > 1 and (os.cpu_count() or 1) >= 2 else 1


def _interrupt_once(signum: int, frame: Any) -> None:
    """A worker's first SIGINT interrupts it; later ones (the terminal's and the parent's) are ignored,
    so that the trainer's checkpoint save on the way out cannot be cut short."""
    global _INTERRUPTED
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _INTERRUPTED = True
    interrupt.request()  # at once, or when the step / kernel under way is done


def _orphan_watch(parent: int) -> None:
    """A worker whose parent died (SIGKILL, a crashed shell) interrupts itself instead of running on."""
    global _ORPHANED
    while os.getppid() == parent:
        time.sleep(2.0)
    _ORPHANED = True
    os.kill(os.getpid(), signal.SIGINT)


def _on_sigterm(signum: int, frame: Any) -> None:
    """SIGTERM (a scheduler's cancel or time limit) stops the job like Ctrl-C: checkpoints are saved."""
    raise KeyboardInterrupt


def _init(queue: Any, threads: int, parent: int) -> None:
    global _QUEUE
    _QUEUE = queue
    signal.signal(signal.SIGINT, _interrupt_once)
    signal.signal(signal.SIGTERM, lambda *_: os.kill(os.getpid(), signal.SIGINT))
    threading.Thread(target=_orphan_watch, args=(parent,), daemon=True).start()
    import torch

    torch.set_num_threads(threads)


class _Relay:
    """JobProgress's event methods in a worker: each event goes to the parent, tagged with the worker."""

    def __init__(self, queue: Any) -> None:
        self.q, self.w = queue, os.getpid()

    def log(self, text: str) -> None:
        self.q.put(("log", self.w, text))

    def start_train(self, tid: str, text: str, label: str = "") -> None:
        self.q.put(("start_train", self.w, tid, text, label))

    def on_step(self, step: int, total: int, loss: float, epe: float, rate: float) -> None:
        self.q.put(("on_step", self.w, step, total, loss, epe, rate))

    def end_train(self, tid: str) -> None:
        self.q.put(("end_train", self.w, tid))

    def start_run(self, rid: str, text: str, label: str = "") -> None:
        self.q.put(("start_run", self.w, rid, text, label))

    def end_run(self, rid: str, seconds: float) -> None:
        self.q.put(("end_run", self.w, rid, seconds))


def _work(matrix: Matrix, ids: List[str], run_fn: Optional[RunFn],
          train_fn: Optional[TrainFn]) -> Tuple[Summary, bool]:
    """One group in a worker -> (its summary, whether Ctrl-C stopped it)."""
    if _INTERRUPTED:
        return Summary(), True
    try:
        return execute(matrix, ids, run_fn, train_fn, display=_Relay(_QUEUE), count=False), False  # type: ignore[arg-type]
    except KeyboardInterrupt:  # the trainer saved its checkpoint on the way out; records are atomic
        if _ORPHANED:  # nobody is left to collect the result
            os._exit(130)
        return Summary(), True


def _stop(pool: ProcessPoolExecutor, procs: List[Any]) -> None:
    """Ctrl-C: pending groups are cancelled and every worker gets SIGINT (a worker that already had
    one ignores it), so it ends its group (a training saves its checkpoint) and the pool drains."""
    pool.shutdown(wait=False, cancel_futures=True)
    for proc in procs:
        if proc.is_alive():
            os.kill(proc.pid, signal.SIGINT)
    pool.shutdown(wait=True)


def _pump(queue: Any, display: Optional[JobProgress], log: Callable[[str], None]) -> None:
    """Parent side: worker events -> the display (workers numbered 0, 1, ... in order of appearance)."""
    slots: Dict[int, int] = {}
    while True:
        ev = queue.get()
        if ev is None:
            return
        kind, pid, *args = ev
        if display is None:
            if kind == "log":
                log(args[0])
            elif kind in ("start_train", "start_run"):
                log(args[1])
            continue
        w = slots.setdefault(pid, len(slots))
        if kind == "log":
            display.log(args[0])
        else:
            getattr(display, kind)(*args, worker=w)


def execute_parallel(
    matrix: Matrix,
    run_ids: Sequence[str],
    jobs: int,
    threads: Optional[int] = None,
    run_fn: Optional[RunFn] = None,
    train_fn: Optional[TrainFn] = None,
    log: Callable[[str], None] = lambda s: None,
    display: Optional[JobProgress] = None,
) -> Summary:
    """:func:`~gstereo.experiments.runner.execute` on ``jobs`` worker processes of ``threads`` torch
    threads each (default: the cores shared out); ``run_fn`` / ``train_fn`` must be picklable."""
    groups, cost = work_groups(matrix, run_ids)
    order = sorted(groups, key=lambda g: (-cost[g], g))  # longest first
    threads = threads or max(1, (os.cpu_count() or 1) // jobs)
    ctx = mp.get_context("spawn")
    queue = ctx.Queue()
    pump = threading.Thread(target=_pump, args=(queue, display, log), daemon=True)
    pump.start()
    out, t0 = Summary(), time.perf_counter()
    env = os.environ.get("NUMBA_NUM_THREADS")
    os.environ["NUMBA_NUM_THREADS"] = str(threads)  # read by the spawned workers when numba loads
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=_init,
                               initargs=(queue, threads, os.getpid()))
    term = signal.signal(signal.SIGTERM, _on_sigterm) if threading.current_thread() is threading.main_thread() else None
    try:
        futures = [pool.submit(_work, matrix, groups[g], run_fn, train_fn) for g in order]
        procs = list(getattr(pool, "_processes", {}).values())  # all spawned by the first submit
        try:
            for f in futures:
                part, interrupted = f.result()
                out.ran += part.ran
                out.skipped += part.skipped
                out.trained += part.trained
                out.failed.update(part.failed)
                if interrupted:  # a worker saw Ctrl-C before this process did
                    raise KeyboardInterrupt
        except KeyboardInterrupt:
            _stop(pool, procs)
            raise
        except BrokenProcessPool:
            raise GStereoError("a worker process died (out of memory?): run again to resume, or with --jobs 1") from None
        pool.shutdown(wait=True)
    finally:
        if term is not None:
            signal.signal(signal.SIGTERM, term)
        if env is None:
            os.environ.pop("NUMBA_NUM_THREADS", None)
        else:
            os.environ["NUMBA_NUM_THREADS"] = env
        queue.put(None)
        pump.join(timeout=5.0)
    out.seconds = time.perf_counter() - t0
    return out


def reproduce(
    matrix: Matrix,
    tables: Sequence[str] = ("all",),
    shard: Tuple[int, int] = (0, 1),
    run_fn: Optional[RunFn] = None,
    train_fn: Optional[TrainFn] = None,
    log: Callable[[str], None] = lambda s: None,
    progress: bool = False,
    jobs: Optional[int] = 1,
    threads: Optional[int] = None,
) -> Summary:
    """Run this shard's part of the selected tables (``all``: every table and figure).

    What is left out because its data is absent is logged first; ``progress`` shows the whole job
    (runs, trainings, the current step, elapsed, ETA) on stderr. ``jobs`` > 1 runs it on that many
    worker processes of ``threads`` torch threads (:func:`execute_parallel`; ``None``: :func:`default_jobs`).
    """
    ids = matrix.select(list(tables))
    mine = shard_runs(matrix, ids, shard)
    lines, missing = absent_report(matrix, mine, tables)
    todo = [r for r in mine if r not in missing]
    trains = matrix.trains_for(todo)
    log(f"profile {matrix.profile}: {len(ids)} runs in {', '.join(tables)}; shard {shard[0]}/{shard[1]} has "
        f"{len(mine)} runs ({sum(record_done(matrix.results_dir, r) for r in mine)} done) and {len(trains)} "
        f"trainings ({sum(train_done(matrix.trains[t]) for t in trains)} done)")
    for line in lines + shipped_report(matrix) + expected_time(matrix, tables):
        log(line)
    pending = [matrix.trains[t] for t in trains if not train_done(matrix.trains[t])]
    if pending:
        log(f"trains {len(pending)} network(s) first (not done under {matrix.results_dir}): "
            + ", ".join(f"{t.model} ({t.config['model']}, {train_length(t.config)})" for t in pending))
    if jobs is None:
        jobs = default_jobs(matrix, todo)
    if jobs > 1:
        log(f"{jobs} worker processes, {threads or max(1, (os.cpu_count() or 1) // jobs)} torch thread(s) each")
    display = None
    if progress:
        runs_left = {r: matrix.runs[r].config["model"] for r in todo if not record_done(matrix.results_dir, r)}
        trains_left = {}
        for t in trains:
            c = matrix.trains[t].config
            if not train_done(matrix.trains[t]):
                kind, n = train_length(c).split()
                trains_left[t] = (c["model"], c["guide"], int(n) if kind == "steps" else None)
        display = JobProgress(runs_left, trains_left, workers=jobs)

    def go() -> Summary:
        if jobs > 1:
            return execute_parallel(matrix, todo, jobs, threads, run_fn, train_fn, log, display)
        return execute(matrix, todo, run_fn, train_fn, log, display)

    if display is None:
        out = go()
    else:
        with display:
            out = go()
    out.absent = missing
    return out
