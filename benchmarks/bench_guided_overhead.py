"""What the guide costs: guided vs unguided training and inference, PSMNet, iResNet and SGM, one run.

    python benchmarks/bench_guided_overhead.py [--nets psmnet-tiny,iresnet-tiny] [--steps 12] [--repeats 2]
                                               [--amp|--no-amp] [--flush-denormal] [--threads 1] [--sgm-repeats 15]

Training: ``gstereo.training.train`` (what ``gstereo train --guide none|train`` runs) on the cpu
profile's source domain (synthetic, 64 pairs 128x256, max_disp 48, the recipes ``cpu-tiny`` /
``cpu-tiny-iresnet``: batch 4, crops 128x256, their bf16 default unless ``--amp/--no-amp``), same
seed; process CPU seconds per step (steadier than wall time on a shared machine) from the
trainer's step callback, the first ``--warmup`` steps of each run left out, the median of the
rest; guide none and train alternate ``--repeats`` times. Inference: one eval forward per network
at ``--size`` with and without 5% hints, alternating, median (bf16 where the pipeline takes it:
CPUs with native bf16); SGM: :func:`gstereo.sgm.sgm` at ``--sgm-size`` / ``--sgm-disp`` (the
issue's KITTI size, 375x1242, D = 128) with and without 5% hints, numba warmed up, ``--sgm-repeats``
alternating calls per side (a call takes a third of a second: many are cheap and steady the median).
``OMP_WAIT_POLICY`` is ``PASSIVE`` unless set: OpenMP threads (numba's SGM threads, torch's) then
sleep when idle instead of spinning, so process CPU seconds count work, not waiting; spinning
added 10-15% to SGM's CPU seconds on 2 threads and moved its ratio between 0.99 and 1.06.
Prints each case's ratio guided / unguided (goal: <= 1.03). ``--flush-denormal`` sets
``torch.set_flush_denormal(True)`` first (flush-to-zero), to tell denormal slowdowns apart.
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")  # read when the OpenMP runtime loads: before torch / numba

import argparse
import statistics
import tempfile
import time
from typing import Callable, Dict, List

import numpy as np
import torch

from gstereo.precision import bf16_native

RECIPES = {"psmnet-tiny": "cpu-tiny", "iresnet-tiny": "cpu-tiny-iresnet"}
SOURCE = dict(domain="source", n=64, height=128, width=256, max_disp=48, seed=1)


def _train_seconds(net: str, guide: str, a: argparse.Namespace, tmp: str) -> float:
    from gstereo.training import TrainConfig, train

    stamps: List[float] = []
    cfg = TrainConfig(model=net, model_kwargs={"maxdisp": 48} if net.startswith("psmnet") else {"max_disp": 48},
                      dataset="synthetic", dataset_kwargs=dict(SOURCE), recipe=RECIPES[net], guide=guide,
                      steps=a.steps, seed=0, amp=a.amp, threads=a.threads, save_every=0, progress=False,
                      out=f"{tmp}/{net}-{guide}-{time.monotonic_ns()}")
    train(cfg, on_step=lambda *_: stamps.append(time.process_time()))
    per_step = np.diff(stamps)[a.warmup:]
    return float(statistics.median(per_step))


def _alternate(fn: Callable[[bool], float], repeats: int) -> Dict[str, float]:
    t: Dict[str, List[float]] = {"unguided": [], "guided": []}
    for _ in range(repeats):
        t["unguided"].append(fn(False))
        t["guided"].append(fn(True))
    return {k: statistics.median(v) for k, v in t.items()}


def _inputs(h: int, w: int, density: float, max_disp: int):
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    right = np.roll(left, -8, axis=1)
    hints = rng.uniform(0, max_disp - 1, (h, w)).astype(np.float32)
    return left, right, hints, rng.random((h, w)) < density


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nets", default="psmnet-tiny,iresnet-tiny")
    ap.add_argument("--steps", type=int, default=12, help="optimiser steps per training run")
    ap.add_argument("--warmup", type=int, default=3, help="first steps of each run left out")
    ap.add_argument("--repeats", type=int, default=2)
    ap.add_argument("--size", default="256x512", help="inference image HxW")
    ap.add_argument("--sgm-size", default="375x1242", help="SGM image HxW")
    ap.add_argument("--sgm-disp", type=int, default=128, help="SGM disparities D")
    ap.add_argument("--sgm-repeats", type=int, default=15, help="alternating SGM calls per side")
    ap.add_argument("--amp", action=argparse.BooleanOptionalAction, default=None,
                    help="bf16 autocast forced on / off (default: the recipe's, off on CPUs that only emulate bf16)")
    ap.add_argument("--flush-denormal", action="store_true")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--skip-train", action="store_true")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    if a.flush_denormal and not torch.set_flush_denormal(True):
        raise SystemExit("error: this CPU cannot flush denormals (no SSE3)")
    h, w = (int(x) for x in a.size.split("x"))
    rows = []
    nets = [n for n in a.nets.split(",") if n]
    with tempfile.TemporaryDirectory() as tmp:
        if not a.skip_train:
            for net in nets:
                t = _alternate(lambda g: _train_seconds(net, "train" if g else "none", a, tmp), a.repeats)
                rows.append((f"train {net}", t))
        from gstereo.pipelines import create_pipeline
        from gstereo.sgm import sgm

        left, right, hints, mask = _inputs(h, w, 0.05, 48)
        for net in nets:
            pipe = create_pipeline(net, amp=a.amp is not False, **({"maxdisp": 48} if net.startswith("psmnet") else {}))

            def infer(g: bool) -> float:
                t0 = time.process_time()
                pipe.predict(left, right, hints if g else None, mask if g else None)
                return time.process_time() - t0

            infer(True)  # oneDNN kernels created
            rows.append((f"infer {net} {h}x{w}", _alternate(infer, 2 * a.repeats)))
        sh, sw = (int(x) for x in a.sgm_size.split("x"))
        sl, sr, shints, smask = _inputs(sh, sw, 0.05, a.sgm_disp)
        sgm(sl, sr, a.sgm_disp, shints, smask)  # numba compile / cache load

        def run_sgm(g: bool) -> float:
            t0 = time.process_time()
            sgm(sl, sr, a.sgm_disp, shints if g else None, smask if g else None)
            return time.process_time() - t0

        rows.append((f"sgm {sh}x{sw} D={a.sgm_disp}", _alternate(run_sgm, a.sgm_repeats)))
    amp = {None: "recipe default", True: "bf16 forced", False: "off"}[a.amp]
    print(f"threads {a.threads}, amp {amp} (bf16 native here: {bf16_native()}), flush denormal {a.flush_denormal}, "
          f"OMP_WAIT_POLICY {os.environ['OMP_WAIT_POLICY']}; "
          "process CPU seconds (training: per step), medians of alternating runs")
    print(f"{'case':<28} {'unguided':>9} {'guided':>9} {'ratio':>7}")
    for name, t in rows:
        print(f"{name:<28} {t['unguided']:>9.4f} {t['guided']:>9.4f} {t['guided'] / t['unguided']:>7.3f}")
    print("goal: ratio <= 1.03")


if __name__ == "__main__":
    main()
