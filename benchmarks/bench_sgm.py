"""Time gstereo SGM against OpenCV StereoSGBM (MODE_HH, 8 paths; MODE_SGBM, 5 paths) on one KITTI 2015 pair.

    python benchmarks/bench_sgm.py [--left L.png --right R.png] [--disp 128] [--repeat 7] [--threads N]

All sides run in one process, interleaved round by round (a load spike hits each of them), best
of ``--repeat``; numba is warmed up first (compile or cache load excluded). gstereo runs on
``--threads`` numba threads (default: numba's, i.e. ``NUMBA_NUM_THREADS`` or all cores) and
on one thread; its aggregation + WTA uses two of them (two path chains), the Hamming cost all.
OpenCV's MODE_HH and MODE_SGBM run single-threaded code whatever ``cv2.getNumThreads()`` says
(the benchmark times them with OpenCV's default threads and with ``cv2.setNumThreads(1)``).
The bars: gstereo <= 0.55x MODE_HH's time (stretch: <= MODE_SGBM's). Each line also gives the
process CPU time of that run: CPU / wall near 1 with two threads means the other core was taken
(another job's process group).
OpenCV gets blockSize 5 (its 5x5 SAD window against gstereo's 5x5 census), no uniqueness or
speckle filter, disp12MaxDiff 1 (its LR check); gstereo reads its right view from the same
volume, as OpenCV does. On a machine shared with other jobs the ratio moves: run it a few times.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import cv2
import numba
import numpy as np

from gstereo.sgm import SGMParams, sgm

KITTI = Path(__file__).resolve().parents[1].parent / "shared" / "data" / "kitti2015" / "training"
STAGES = ("census_cost", "modulate", "aggregate_wta", "refine")


def _opencv(mode: int, disp: int, block: int = 5):
    return cv2.StereoSGBM_create(
        minDisparity=0, numDisparities=disp, blockSize=block, P1=8 * block * block,
        P2=32 * block * block, disp12MaxDiff=1, uniquenessRatio=0, speckleWindowSize=0, mode=mode,
    )


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--left", default=str(KITTI / "image_2" / "000000_10.png"))
    ap.add_argument("--right", default=str(KITTI / "image_3" / "000000_10.png"))
    ap.add_argument("--disp", type=int, default=128)
    ap.add_argument("--repeat", type=int, default=7)
    ap.add_argument("--threads", type=int, default=None, help="numba threads (default: numba's)")
    a = ap.parse_args()
    if a.threads:
        numba.set_num_threads(a.threads)
    L, R = cv2.imread(a.left), cv2.imread(a.right)
    if L is None or R is None:
        raise SystemExit(f"cannot read {a.left} / {a.right}")
    L, R = cv2.cvtColor(L, cv2.COLOR_BGR2RGB), cv2.cvtColor(R, cv2.COLOR_BGR2RGB)
    gl, gr = cv2.cvtColor(L, cv2.COLOR_RGB2GRAY), cv2.cvtColor(R, cv2.COLOR_RGB2GRAY)
    params = SGMParams(paths=8, right_view="shared")
    nthreads, cv_threads = numba.get_num_threads(), cv2.getNumThreads()

    def gstereo(threads: int):
        def run(tm):
            numba.set_num_threads(threads)
            sgm(L, R, a.disp, params=params, timings=tm)
        return run

    def opencv(mode: int, threads: int):
        matcher = _opencv(mode, a.disp)

        def run(tm):
            cv2.setNumThreads(threads)
            matcher.compute(gl, gr)
        return run

    sides = {
        f"gstereo SGM, {nthreads} numba threads": gstereo(nthreads),
        "gstereo SGM, 1 numba thread": gstereo(1),
        f"cv2 MODE_HH, cv2 threads {cv_threads}": opencv(cv2.STEREO_SGBM_MODE_HH, cv_threads),
        "cv2 MODE_HH, cv2 threads 1": opencv(cv2.STEREO_SGBM_MODE_HH, 1),
        f"cv2 MODE_SGBM (5 paths), cv2 threads {cv_threads}": opencv(cv2.STEREO_SGBM_MODE_SGBM, cv_threads),
    }
    t = time.perf_counter()
    for run in sides.values():
        run({})  # numba compile / cache load, OpenCV's first allocation
    print(f"warm-up (numba compile or cache load included): {time.perf_counter() - t:.2f} s")

    best = {k: np.inf for k in sides}
    stages, cpu = {k: {} for k in sides}, {}
    for _ in range(a.repeat):
        for k, run in sides.items():
            tm = {}
            c, t = time.process_time(), time.perf_counter()
            run(tm)
            dt = time.perf_counter() - t
            if dt < best[k]:
                best[k], stages[k], cpu[k] = dt, tm, time.process_time() - c
    numba.set_num_threads(nthreads)
    cv2.setNumThreads(cv_threads)

    print(f"image {L.shape[0]}x{L.shape[1]}, D={a.disp}, best of {a.repeat}, interleaved; "
          f"{os.cpu_count()} CPUs, load average {os.getloadavg()[0]:.2f}")
    for k, v in best.items():
        print(f"{k:<44} {v:.3f} s   (CPU time {cpu[k]:.3f} s: {cpu[k] / v:.1f} cores busy)")
        if stages[k]:
            print("    " + ", ".join(f"{s} {stages[k].get(s, 0.0):.3f}" for s in STAGES))
    g, hh = best[f"gstereo SGM, {nthreads} numba threads"], best[f"cv2 MODE_HH, cv2 threads {cv_threads}"]
    sg = best[f"cv2 MODE_SGBM (5 paths), cv2 threads {cv_threads}"]
    print(f"ratio gstereo ({nthreads} threads) / MODE_HH: {g / hh:.2f} (bar: <= 0.55)")
    print(f"ratio gstereo ({nthreads} threads) / MODE_SGBM: {g / sg:.2f} (stretch: <= 1.00)")
    print(f"gstereo speed-up {nthreads} threads vs 1: {best['gstereo SGM, 1 numba thread'] / g:.2f}x")


if __name__ == "__main__":
    main()
