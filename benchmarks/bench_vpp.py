"""VPP vs modulation on the real KITTI 2015 frames: OpenCV SGBM (a black box) and SGM.

    python benchmarks/bench_vpp.py [--data-root ../shared/data] [--seeds 3] [--datasets kitti15,middlebury]

Hints: 1% and 5% of the GT pixels (``--hints gt``, seeded per pair as ``gstereo run`` does, seeds
0..N-1; VPP's pattern is seeded from the same seed). Every run goes through
:func:`gstereo.evaluate.run_split` exactly as ``gstereo run DATASET --model M --guide test --hints gt
--density D [--guidance vpp]`` (no record written). Prints per dataset and method bad-2 / bad-3 / avg
(All region, per-image mean, then the mean over seeds) and, for OpenCV SGBM, bad-3 of VPP over the
unguided bad-3 (the target: <= 0.7 at 5%), and the seconds VPP painting takes per frame.

Measured (3 seeds, ../shared/data, 2-core VM shared with other jobs), bad-3 as a share of unguided:

    dataset          SGBM-vpp 1% / 5%   SGM-gd 1% / 5%   SGM-vpp 1% / 5%
    KITTI 2015 (2)   0.74 / 0.50        0.85 / 0.49      0.72 / 0.36
    KITTI 2012 (1)   0.78 / 0.59        0.66 / 0.17      0.53 / 0.16
    Middlebury Q (1) 0.94 / 0.83        0.85 / 0.60      0.87 / 0.72
    ETH3D (1)        0.85 / 0.69        0.82 / 0.41      0.55 / 0.22

(KITTI 2015 bad-3: SGBM 16.49 -> 8.29 with VPP at 5%; SGM 5.93 -> 2.89 gd, 2.14 vpp.) VPP painting
of one KITTI frame (5% of GT, wsize 3): 0.08 s.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from gstereo.evaluate import RunConfig, run_split

SPECS = {  # dataset -> (folder under the data root, split, thresholds)
    "kitti15": ("kitti2015", "training", [2, 3, 4, 5]),
    "kitti12": ("kitti2012", "training", [2, 3, 4, 5]),
    "middlebury": ("middlebury2014", "trainingQ", [2, 3]),
    "eth3d": ("eth3d", "all", [2, 3]),
}
SETTINGS = [("none", "modulation", None), ("test", "modulation", 0.01), ("test", "vpp", 0.01),
            ("test", "modulation", 0.05), ("test", "vpp", 0.05)]


def measure(dataset: str, root: Path, model: str, guide: str, guidance: str, density, seeds: int):
    folder, split, thr = SPECS[dataset]
    out = []
    for seed in range(seeds if guide == "test" else 1):
        cfg = RunConfig(dataset=dataset, data_root=str(root / folder), split=split, model=model, guide=guide,
                        guidance=guidance, hints="gt", density=density or 0.05, thresholds=thr, seed=seed)
        m = run_split(cfg, results_dir=None, progress=False)["metrics"]
        out.append([m["bad2"], m["bad3"], m["avg"]])
    return np.mean(out, axis=0)


def paint_seconds(root: Path) -> float:
    from gstereo import hints as H
    from gstereo.datasets import create_dataset
    from gstereo.vpp import paint

    ds = create_dataset("kitti15", root=str(root / "kitti2015"), split="training")
    s = ds[0]
    g, m = H.sample_from_gt(s.disp, s.valid, 0.05, 0, of="gt")
    paint(s.left, s.right, g, m)  # compile
    t = time.perf_counter()
    paint(s.left, s.right, g, m)
    return time.perf_counter() - t


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-root", type=Path, default=Path("../shared/data"))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--datasets", default="kitti15")
    args = ap.parse_args()
    for ds in args.datasets.split(","):
        print(f"\n{ds} ({args.data_root / SPECS[ds][0]}), {args.seeds} hint seed(s): bad-2 / bad-3 / avg")
        for model in ("opencv-sgbm", "sgm"):
            base = None
            for guide, guidance, density in SETTINGS:
                if model == "opencv-sgbm" and guide == "test" and guidance == "modulation":
                    continue  # a black box: only VPP can guide it
                t = time.perf_counter()
                b2, b3, avg = measure(ds, args.data_root, model, guide, guidance, density, args.seeds)
                base = b3 if guide == "none" else base
                name = "no guide" if guide == "none" else f"{'-vpp' if guidance == 'vpp' else '-gd'} {density:.0%}"
                ratio = f"  bad-3 x{b3 / base:.2f} of unguided" if guide == "test" else ""
                print(f"  {model:12s} {name:9s} {b2:6.2f} / {b3:6.2f} / {avg:5.2f}{ratio}"
                      f"   ({time.perf_counter() - t:.0f} s)")
    print(f"\nVPP painting, KITTI 2015 frame 0, 5% of GT, wsize 3: {paint_seconds(args.data_root):.3f} s")


if __name__ == "__main__":
    main()
