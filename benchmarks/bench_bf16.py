"""What bf16 autocast costs in accuracy: a network's EPE and bad-3 in float32 and in bf16 on real frames.

    python benchmarks/bench_bf16.py --weights CKPT [--model psmnet-tiny] [--dataset kitti15]
                                    [--data-root ../shared/data] [--threads N]

Each pair of the dataset (the shared samples: the two KITTI 2015 frames) goes through the same
:class:`gstereo.pipelines.nets.NetworkPipeline` twice, float32 and under bf16 autocast, unguided
and guided (the hints ``gstereo run DATASET --guide test`` draws: the dataset's paper protocol,
seed 0). The
pipeline only autocasts where bf16 is native (:func:`gstereo.precision.bf16_native`); here it is
forced on for the bf16 side, so the accuracy cost can be measured on any CPU (where bf16 is
emulated its time is not a bf16 time: the time ratio is printed with that caveat). The guide
itself runs in float32 in both (the network's modulation is kept out of bf16). Prints, per mode,
EPE (px) and bad-3 (%) on all valid GT pixels for both precisions, their difference, and the
largest per-pixel difference between the two disparity maps.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from gstereo.datasets import create_dataset
from gstereo.evaluate import RunConfig, make_hints
from gstereo.metrics import aggregate, evaluate_image
from gstereo.pipelines import create_pipeline
from gstereo.precision import bf16_native


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--model", default="psmnet-tiny")
    ap.add_argument("--weights", default=None, help="checkpoint (omit: random weights, whose EPE means nothing)")
    ap.add_argument("--dataset", default="kitti15")
    ap.add_argument("--data-root", default=os.path.join(os.path.dirname(__file__), "..", "..", "shared", "data"))
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    roots = {"kitti15": "kitti2015", "kitti12": "kitti2012"}
    root = os.path.join(a.data_root, roots.get(a.dataset, a.dataset))
    if not os.path.isdir(root):
        raise SystemExit(f"error: no {a.dataset} data at {root} (--data-root)")
    ds = create_dataset(a.dataset, root=root)
    if a.weights is None:
        print(f"warning: no --weights: {a.model} is random, its EPE means nothing (the difference still shows rounding)")
    pipe = create_pipeline(a.model, weights=a.weights)
    hint_cfg = RunConfig(dataset=a.dataset, model=a.model, guide="test").resolved()
    print(f"{a.model} on {a.dataset} ({len(ds)} pairs), {a.threads} threads; bf16 native here: {bf16_native()}"
          f"{'' if bf16_native() else ' (emulated: bf16 times are not bf16 speed)'}")
    print(f"{'mode':<9} {'precision':<9} {'EPE px':>8} {'bad-3 %':>8} {'s/pair':>8}")
    for mode in ("unguided", "guided"):
        counts = {"fp32": [], "bf16": []}
        secs = {"fp32": 0.0, "bf16": 0.0}
        worst = 0.0
        for i in range(len(ds)):
            s = ds[i]
            g, m = make_hints(s, hint_cfg) if mode == "guided" else (None, None)
            out = {}
            for prec in ("fp32", "bf16"):
                pipe.amp = prec == "bf16"  # forced: the pipeline alone would keep float32 where bf16 is emulated
                t = time.perf_counter()
                out[prec] = pipe.predict(s.left, s.right, g, m)
                secs[prec] += time.perf_counter() - t
                counts[prec].append(evaluate_image(out[prec], s.disp, s.valid, (3.0,)))
            worst = max(worst, float(np.nanmax(np.abs(out["fp32"] - out["bf16"]))))
        res = {p: aggregate(c, (3.0,))["all"] for p, c in counts.items()}
        for p in ("fp32", "bf16"):
            print(f"{mode:<9} {p:<9} {res[p]['avg']:>8.3f} {res[p]['bad3']:>8.2f} {secs[p] / len(ds):>8.2f}")
        print(f"{mode:<9} bf16-fp32 {res['bf16']['avg'] - res['fp32']['avg']:>+8.3f} "
              f"{res['bf16']['bad3'] - res['fp32']['bad3']:>+8.2f}   largest pixel difference {worst:.3f} px")


if __name__ == "__main__":
    main()
