"""What `gstereo run kitti15 --model sgm --guide test` does per image, stage by stage, beside OpenCV StereoSGBM.

    python benchmarks/bench_sgm_pipeline.py [--data-root ../shared/data/kitti2015] [--index 0] [--disp 128]
                                            [--repeat 5] [--copies 8] [--right-view own|shared]

End to end (issue 21's bar: <= 1.0x MODE_SGBM on 2 cores): the run's own loop (``run_split``, as
`gstereo run` calls it, the record written to a scratch folder) over a KITTI 2015 layout holding
``--copies`` + 1 copies of one pair, less the same run over one copy, per copy: the time one more
image adds, with the next pair read and its hints drawn while this one is computed (as the CLI
does). OpenCV MODE_SGBM (5 paths) and MODE_HH (8 paths) run on the same grey pair in the same
rounds (blockSize 5, disp12MaxDiff 1, no uniqueness / speckle filter, as ``bench_sgm.py``). Best
of ``--repeat`` rounds per side, numba warmed up first.

Stages, on one pair, in this process and in the CLI's order, one after the other: read and decode
the pair (the dataset class), draw the paper's KITTI hints (the run's config), guided SGM with the
default parameters (its own stage times: the modulation plan, the right view's SGM from the shared
census, the census of both images + the left Hamming cost, the left aggregation + WTA, the LR check /
fill / filters), the metrics of every region, and the record entry written to disk atomically. Their
sum is the pair read in line; the SGM's own stages (plan to filters) are set against MODE_SGBM (the
issue's second bar: <= 0.6x).

Then the memory floor of the two 8-path aggregations: the volume traffic their sweeps cannot avoid
(``gstereo.sgm.aggregate._run``: per view, each of the two chains reads the cost volume once and the
sum volume is written once and read back once; the cost in the dtype the pipeline uses,
``cost_volume_dtype``), streamed on the same threads with no arithmetic, and the end-to-end time the
pipeline would take with both aggregations at that floor (its other stages as measured; the right view's
aggregation taken as its stage less the census cost stage, which is close to the right view's Hamming cost).
"""

from __future__ import annotations

import argparse
import atexit
import dataclasses
import json
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from numba import njit, prange

from gstereo import metrics as M
from gstereo.atomic import atomic_write_text
from gstereo.errors import GStereoError
from gstereo.evaluate import RunConfig, build_dataset, build_pipeline, make_hints, run_split
from gstereo.sgm import cost_volume_dtype, sgm
from gstereo.sgm.workspace import aligned_empty

KITTI = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "kitti2015"
STAGES = ("read", "hints", "modulate", "right_view", "census_cost", "aggregate_wta", "refine", "metrics", "record")


@njit(parallel=True)
def _stream(C, S, m, second):
    """One of the sweeps' two calls, as volume traffic only: chain g (0 forward, 1 backward) stores its
    partial sum over its first half of the rows (``S = C``), then reads ``C`` and ``S`` over the other half."""
    H, W, D = C.shape
    acc = np.zeros(2, np.uint16)
    for g in prange(2):
        lo, hi = (0, m) if (g == 0) != second else (m, H)
        a = np.uint16(0xFFFF)
        if second:
            for y in range(lo, hi):
                for x in range(W):
                    for d in range(D):
                        a = min(a, np.uint16(C[y, x, d] + S[y, x, d]))
        else:
            for y in range(lo, hi):
                for x in range(W):
                    for d in range(D):
                        S[y, x, d] = np.uint16(C[y, x, d])
        acc[g] = a
    return acc


def memory_floor(shape, cost_dtype, repeat: int) -> float:
    """Seconds (best of ``repeat``) to stream one view's aggregation volumes (the cost as the pipeline
    has it, the sum uint16)."""
    C, S = aligned_empty(shape, cost_dtype), aligned_empty(shape, np.uint16)
    C[...] = 1
    m = (shape[0] + 1) // 2
    best = np.inf
    for _ in range(repeat + 1):  # the first call compiles
        t = time.perf_counter()
        _stream(C, S, m, False)
        _stream(C, S, m, True)
        best = min(best, time.perf_counter() - t)
    return best


def copies_layout(sample_dir: Path, name: str, copies: int, out: Path) -> Path:
    """A KITTI 2015 ``training`` layout under ``out`` whose ``copies`` pairs are all ``name`` of the
    layout at ``sample_dir`` (links, or copies where links fail), for every folder that has it."""
    for sub in ("image_2", "image_3", "disp_occ_0", "disp_noc_0"):
        src = sample_dir / "training" / sub / f"{name}.png"
        if not src.is_file():
            continue
        (out / "training" / sub).mkdir(parents=True, exist_ok=True)
        for i in range(copies):
            dst = out / "training" / sub / f"{i:06d}_10.png"
            try:
                dst.symlink_to(src.resolve())
            except OSError:
                shutil.copyfile(src, dst)
    return out


def _opencv(mode: int, disp: int, block: int = 5):
    return cv2.StereoSGBM_create(minDisparity=0, numDisparities=disp, blockSize=block, P1=8 * block * block,
                                 P2=32 * block * block, disp12MaxDiff=1, uniquenessRatio=0, speckleWindowSize=0,
                                 mode=mode)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--data-root", default=str(KITTI), help="KITTI 2015 (official layout)")
    ap.add_argument("--index", type=int, default=0)
    ap.add_argument("--disp", type=int, default=128)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--right-view", default=None, help="own (the default of `gstereo run`) | shared")
    ap.add_argument("--copies", type=int, default=8, help="images the end-to-end time is taken over")
    a = ap.parse_args(argv)
    try:
        kw = {"right_view": a.right_view} if a.right_view else {}
        cfg = RunConfig(dataset="kitti15", data_root=a.data_root, model="sgm", guide="test", max_disp=a.disp,
                        model_kwargs=kw).resolved()
        ds = build_dataset(cfg)
        if not 0 <= a.index < len(ds):
            raise GStereoError(f"--index {a.index} out of range: {len(ds)} pairs")
        pipe = build_pipeline(cfg)
    except GStereoError as e:
        sys.exit(f"error: {e}")
    out_dir = Path(tempfile.mkdtemp(prefix="bench_sgm_pipeline_"))
    atexit.register(shutil.rmtree, out_dir, True)

    def gstereo_run(tm):
        t = time.perf_counter()
        s = ds[a.index]
        tm["read"] = time.perf_counter() - t
        t = time.perf_counter()
        g, m = make_hints(s, cfg)
        tm["hints"] = time.perf_counter() - t
        pred = sgm(s.left, s.right, a.disp, g, m, cfg.k, cfg.c, pipe.params, timings=tm)
        t = time.perf_counter()
        c = M.evaluate_image(pred, s.disp, s.valid, cfg.thresholds, s.noc, m)
        entry = {"name": s.name, "regions": {r: M.counts_to_metrics(v, cfg.thresholds) for r, v in c.items()}}
        tm["metrics"] = time.perf_counter() - t
        t = time.perf_counter()
        atomic_write_text(out_dir / "record.json", json.dumps(entry))
        tm["record"] = time.perf_counter() - t
        return s

    s = gstereo_run({})  # numba compile / cache load
    runs = {n: dataclasses.replace(cfg, data_root=str(copies_layout(Path(a.data_root), s.name, n, out_dir / f"x{n}")))
            for n in (1, a.copies + 1)}

    def per_image(tm):
        """Seconds one more image adds to the run's loop (``--copies`` + 1 images less 1)."""
        t = {}
        for n, c in runs.items():
            t0 = time.perf_counter()
            run_split(c, results_dir=out_dir / f"records{n}", progress=False)
            t[n] = time.perf_counter() - t0
        return (t[a.copies + 1] - t[1]) / a.copies

    gl, gr = (cv2.cvtColor(im, cv2.COLOR_RGB2GRAY) for im in (s.left, s.right))
    E2E, STAGED, SGBM, HH = ("gstereo run, per image", "gstereo stages in line", "cv2 MODE_SGBM (5 paths)",
                             "cv2 MODE_HH (8 paths)")
    sides = {E2E: per_image, STAGED: gstereo_run,
             SGBM: lambda tm, mt=_opencv(cv2.STEREO_SGBM_MODE_SGBM, a.disp): mt.compute(gl, gr),
             HH: lambda tm, mt=_opencv(cv2.STEREO_SGBM_MODE_HH, a.disp): mt.compute(gl, gr)}
    for run in sides.values():
        run({})
    best, stages = {k: np.inf for k in sides}, {}
    for _ in range(a.repeat):
        for k, run in sides.items():
            tm = {}
            t = time.perf_counter()
            got = run(tm)
            dt = got if k == E2E else time.perf_counter() - t
            if dt < best[k]:
                best[k], stages[k] = dt, tm
    g = best[E2E]
    print(f"KITTI 2015 {s.name} {s.left.shape[0]}x{s.left.shape[1]}, D={a.disp}, right_view={pipe.params.right_view}, "
          f"best of {a.repeat}, interleaved; end to end over {a.copies} + 1 copies; {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.2f}")
    for k, v in best.items():
        print(f"{k:<28} {v:.3f} s")
    st = stages[STAGED]
    print("gstereo stages: " + ", ".join(f"{k} {st.get(k, 0.0):.3f}" for k in STAGES))
    print(f"ratio end to end / MODE_SGBM: {g / best[SGBM]:.2f} (bar: <= 1.00)")
    print(f"ratio end to end / MODE_HH:   {g / best[HH]:.2f}")
    alone = sum(st[k] for k in ("modulate", "right_view", "census_cost", "aggregate_wta", "refine"))
    print(f"SGM alone (plan to filters) {alone:.3f} s: {alone / best[SGBM]:.2f}x MODE_SGBM (bar: <= 0.60)")
    aggregation = st["aggregate_wta"] + st["right_view"] - st["census_cost"]
    floor = 2 * memory_floor(s.left.shape[:2] + (a.disp,), cost_volume_dtype(pipe.params, cfg.k), a.repeat)
    at_floor = g - aggregation + floor
    print(f"memory floor of the two aggregations (their volumes streamed, no arithmetic): {floor:.3f} s "
          f"(measured: {aggregation:.3f} s)")
    print(f"end to end with both aggregations at that floor: {at_floor:.3f} s, "
          f"{at_floor / best[SGBM]:.2f}x MODE_SGBM")


if __name__ == "__main__":
    main()
