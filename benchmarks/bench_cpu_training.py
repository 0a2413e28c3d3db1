"""Why `gstereo reproduce --profile cpu` trains in float32 where bf16 is emulated, on 2 worker processes.

    python benchmarks/bench_cpu_training.py [--nets psmnet-tiny,iresnet-tiny] [--steps 5] [--jobs 2]

For each tiny network (batch 4, 128x256 random pairs, Adam, one warm-up step), in one run:
1. bf16 autocast vs float32 seconds per training step, one process with every core's thread;
   the CPU's native bf16 support (:func:`gstereo.precision.bf16_native`) is printed beside it.
2. throughput (steps/s, all processes together) of one process with ``--jobs`` threads vs ``--jobs``
   processes of one thread each, running at the same time (what ``reproduce --jobs`` does).
Wall time: on a shared machine rerun it, and compare ratios, not seconds.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time


def step_seconds(net: str, threads: int, amp: bool, steps: int) -> float:
    """Mean wall seconds of one training step of ``net`` (after one warm-up step)."""
    import torch

    from gstereo.networks import create_model

    torch.set_num_threads(threads)
    torch.manual_seed(0)
    model = create_model(net).train()
    opt = torch.optim.Adam(model.parameters(), 1e-3)
    left, right = torch.rand(4, 3, 128, 256), torch.rand(4, 3, 128, 256)

    def step() -> None:
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=amp):
            out = model(left, right)
        out = out if isinstance(out, (list, tuple)) else [out]
        opt.zero_grad()
        sum(o.float().mean() for o in out).backward()
        opt.step()

    step()
    t0 = time.perf_counter()
    for _ in range(steps):
        step()
    return (time.perf_counter() - t0) / steps


def _child(net: str, threads: int, steps: int) -> float:
    out = subprocess.run([sys.executable, __file__, "--child", net, str(threads), str(steps)],
                         capture_output=True, text=True, check=True)
    return float(out.stdout.split()[-1])


def main() -> None:
    if len(sys.argv) > 1 and sys.argv[1] == "--child":
        print(step_seconds(sys.argv[2], int(sys.argv[3]), False, int(sys.argv[4])))
        return
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--nets", default="psmnet-tiny,iresnet-tiny")
    ap.add_argument("--steps", type=int, default=5)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    from gstereo.precision import bf16_native

    print(f"native bf16 on this CPU: {bf16_native('cpu')}")
    for net in a.nets.split(","):
        fp32 = _child(net, a.jobs, a.steps)
        bf16 = step_seconds(net, a.jobs, True, a.steps)
        print(f"{net}: {a.jobs} threads, s/step float32 {fp32:.3f}, bf16 autocast {bf16:.3f}, ratio bf16/fp32 {bf16 / fp32:.2f}")
        one = 1.0 / _child(net, a.jobs, a.steps)
        procs = [subprocess.Popen([sys.executable, __file__, "--child", net, "1", str(a.steps)],
                                  stdout=subprocess.PIPE, text=True) for _ in range(a.jobs)]
        many = sum(1.0 / float(p.communicate()[0].split()[-1]) for p in procs)
        print(f"{net}: steps/s 1 process x {a.jobs} threads {one:.3f}, {a.jobs} processes x 1 thread {many:.3f}, "
              f"ratio {many / one:.2f}")


if __name__ == "__main__":
    main()
