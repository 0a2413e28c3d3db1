"""What the ``full`` profile costs on GPUs: GPU-hours per table, from CPU step times measured here.

    python benchmarks/estimate_full_cost.py [--nets psmnet,iresnet] [--threads 2] [--steps 2]

Method (an estimate, not a GPU run):
1. Measure one guided training step (forward + backward, fp32, batch 1, the recipe's crop) of each
   full-size network on this CPU: the median of ``--steps`` steps after one warm-up step.
2. Anchor: the PSMNet paper (Chang and Chen, CVPR 2018, Sec. 4.1) trains 10 SceneFlow epochs
   (35,454 pairs, crops 256x512) in about 13 h on four Titan Xp, i.e. 35,454 * 10 / (13 h * 4 GPUs)
   = 1.89 training pairs per GPU-second. The CPU / GPU ratio measured for PSMNet is applied to every
   network (an assumption: convolution-bound networks scale alike).
3. Every training of the ``full`` profile (``gstereo reproduce --profile full --dry-run`` lists them)
   costs pairs seen (epochs * dataset size, or steps * batch) * GPU-seconds per pair. A table's cost is
   the trainings its runs need (shared ones counted in each table); the total counts each once.
   Evaluation (a few hundred forwards per table) is left out: minutes, not hours.
Dataset sizes are those of the official releases (``gstereo.training.cost.PAIRS``), not what is on
this disk; the per-network rates this prints are the ones ``gstereo.training.cost`` schedules with.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Dict

import torch

from gstereo.training.cost import ANCHOR_GPU_S_PER_PAIR, pairs_seen  # the anchor and dataset sizes, defined once


def step_seconds(net: str, crop, steps: int) -> float:
    """Median wall seconds of one guided fp32 training step (batch 1) of ``net`` at ``crop`` (H, W)."""
    from gstereo.networks import create_model

    model = create_model(net).train()
    h, w = crop
    left, right = torch.rand(1, 3, h, w), torch.rand(1, 3, h, w)
    gt = torch.rand(1, 1, h, w) * 100
    valid = (torch.rand(1, 1, h, w) < 0.05).float()
    opt = torch.optim.Adam(model.parameters(), lr=1e-5)
    times = []
    for i in range(steps + 1):
        t0 = time.perf_counter()
        out = model(left, right, hints=gt * valid, valid=valid)
        outs = out if isinstance(out, (list, tuple)) else [out]
        loss = sum((o.reshape(1, 1, *o.shape[-2:]) - gt).abs().mean() for o in outs if o.shape[-2:] == (h, w))
        opt.zero_grad()
        loss.backward()
        opt.step()
        if i:
            times.append(time.perf_counter() - t0)
    return statistics.median(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--nets", default="psmnet,iresnet", help="full-size networks to measure (raft-stereo too: slow)")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--steps", type=int, default=2)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)

    from gstereo.experiments.expansion import load_matrix
    from gstereo.training.recipes import get_recipe

    m = load_matrix(profile="full")
    nets = a.nets.split(",")
    if "psmnet" not in nets:
        raise SystemExit("--nets must include psmnet: it carries the GPU anchor")
    cpu: Dict[str, float] = {}
    for net in nets:
        recipe = next(t.config["recipe"] for t in m.trains.values()
                      if t.config["model"] == net and t.config["dataset"] == "sceneflow")
        crop = get_recipe(recipe).crop
        cpu[net] = step_seconds(net, crop, a.steps)
        print(f"{net}: {cpu[net]:.1f} s per training pair on this CPU ({a.threads} threads, crop {crop[0]}x{crop[1]}, fp32)")
    ratio = cpu["psmnet"] / ANCHOR_GPU_S_PER_PAIR
    print(f"CPU / Titan Xp ratio from the PSMNet anchor: {ratio:.0f}x "
          f"(anchor {ANCHOR_GPU_S_PER_PAIR:.3f} GPU-s per pair)")

    hours: Dict[str, float] = {}
    for tid, t in m.trains.items():
        c = t.config
        net = c["model"]
        if net not in cpu:
            continue
        pairs = pairs_seen(c)
        hours[tid] = pairs * cpu[net] / ratio / 3600
    print("\nGPU-hours (Titan Xp class) of the full profile, trainings only:")
    print("| table | trainings | GPU-hours |\n|---|--:|--:|")
    for name, table in m.tables.items():
        tids = [t for t in m.trains_for(table.run_ids()) if t in hours]
        if tids:
            print(f"| {name} | {len(tids)} | {sum(hours[t] for t in tids):.0f} |")
    print(f"| all tables (each training once) | {len(hours)} | {sum(hours.values()):.0f} |")
    skipped = sorted({m.trains[t].config["model"] for t in m.trains if t not in hours})
    if skipped:
        print(f"not estimated (not in --nets): {', '.join(skipped)}")


if __name__ == "__main__":
    main()
