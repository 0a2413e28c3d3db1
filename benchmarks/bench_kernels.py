"""The kernels behind the CPU main job's speed, each against its plain reference in the same run.

    python benchmarks/bench_kernels.py [--repeats 3] [--threads 1]

- ``correlation``: :func:`gstereo.networks.correlation.band_correlation` (tiled GEMMs) against the
  elementwise definition (a strided view of the padded right map times the left, summed over
  channels), forward + backward, at the tiny iResNet's training size and at KITTI size.
- ``conv3d``: :func:`gstereo.networks.psmnet.conv3d` against ``F.conv3d`` / ``F.conv_transpose3d`` on
  one image whose small size sends PyTorch to its reference kernel (no autograd).
- ``modulate``: :func:`gstereo.sgm.modulate_cost` (Gaussian on a 7c window, numba apply) against the
  dense formula on every bin of the hinted rows (:func:`gstereo.guidance.modulate`), KITTI size (both
  in place on one volume: a timing, not a result).
- ``iresnet``: iResNet-tiny forward at KITTI size with its channels-last weights against contiguous ones.
- ``psmnet-train``: a PSMNet-tiny training step (batch 3, 128x256) at maxdisp 48 against 192.

Times are process CPU seconds, medians of ``--repeats`` alternating runs; each line prints the ratio.
"""

from __future__ import annotations

import argparse
import statistics
import time
from typing import Callable, Dict

import numpy as np
import torch
import torch.nn.functional as F


def _median(fns: Dict[str, Callable[[], object]], repeats: int) -> Dict[str, float]:
    for f in fns.values():
        f()  # warm-up: oneDNN primitives, numba
    t: Dict[str, list] = {k: [] for k in fns}
    for _ in range(repeats):
        for k, f in fns.items():
            t0 = time.process_time()
            f()
            t[k].append(time.process_time() - t0)
    return {k: statistics.median(v) for k, v in t.items()}


def _row(name: str, t: Dict[str, float]) -> None:
    (a, ta), (b, tb) = t.items()
    print(f"{name:<44} {a} {ta:8.4f} s  {b} {tb:8.4f} s  ratio {ta / tb:6.3f}")


def _correlation_definition(left: torch.Tensor, right: torch.Tensor, lo: int, hi: int) -> torch.Tensor:
    W = left.shape[-1]
    padded = F.pad(right, (-lo, hi))
    return (left.unsqueeze(3) * padded.unfold(-1, W, 1)).sum(1).transpose(1, 2)  # B x K x H x W


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--threads", type=int, default=1)
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    from gstereo import guidance
    from gstereo.networks import create_model
    from gstereo.networks.correlation import band_correlation
    from gstereo.networks.psmnet import conv3d
    from gstereo.sgm import modulate_cost

    print(f"threads {a.threads}; process CPU seconds, medians of {a.repeats}")
    for shape in ((4, 32, 32, 64), (1, 32, 96, 312)):
        left, right = (torch.randn(shape, requires_grad=True) for _ in range(2))
        grad = torch.randn(shape[0], 81, *shape[2:])
        assert torch.allclose(band_correlation(left, right, -40, 40), _correlation_definition(left, right, -40, 40), atol=1e-4)

        def run(f):
            return lambda: f(left, right, -40, 40).backward(grad)

        _row(f"correlation 81 ch {tuple(shape)} fwd+bwd", _median({"gstereo": run(band_correlation),
                                                                   "definition": run(_correlation_definition)}, a.repeats))

    with torch.inference_mode():
        for shape, cout, transposed in (((1, 16, 24, 48, 156), 16, False), ((1, 32, 12, 24, 78), 16, True)):
            x = torch.randn(shape)
            w = torch.randn(*((shape[1], cout) if transposed else (cout, shape[1])), 3, 3, 3)
            ours = (lambda: conv3d(x, w, None, 2, 1, 1, 1, 1)) if transposed else (lambda: conv3d(x, w, None, 1, 1))
            plain = (lambda: F.conv_transpose3d(x, w, None, 2, 1, 1)) if transposed else (lambda: F.conv3d(x, w, None, 1, 1))
            assert torch.allclose(ours(), plain(), rtol=1e-4, atol=1e-3)
            _row(f"conv3d{' transposed' if transposed else ''} {shape}", _median({"gstereo": ours, "plain": plain}, a.repeats))

    rng = np.random.default_rng(0)
    H, W, D = 375, 1242, 128
    cost = rng.integers(0, 25, (H, W, D)).astype(np.uint16)
    hints = rng.uniform(0, D - 1, (H, W)).astype(np.float32)
    mask = rng.random((H, W)) < 0.05

    def dense() -> None:
        flat = cost.reshape(H * W, D)
        idx = np.flatnonzero(mask)
        rows = torch.from_numpy(flat[idx].astype(np.float32)).t().reshape(1, D, 1, -1)
        g = torch.from_numpy(hints.reshape(-1)[idx]).view(1, 1, 1, -1)
        out = guidance.modulate(rows, g, torch.ones_like(g), k=10.0, c=1.0, kind="dissimilarity")
        flat[idx] = np.clip(np.rint(out.reshape(D, -1).t().numpy()), 0, 65535).astype(np.uint16)

    _row(f"SGM modulation {H}x{W} D={D}, 5% hints", _median({"gstereo": lambda: modulate_cost(cost, hints, mask, inplace=True),
                                                              "dense": dense}, a.repeats))

    net = create_model("iresnet-tiny").eval()
    plain = create_model("iresnet-tiny").eval().to(memory_format=torch.contiguous_format)
    plain.load_state_dict(net.state_dict())
    img = torch.rand(1, 3, 375, 1242), torch.rand(1, 3, 375, 1242)
    with torch.inference_mode():
        _row("iresnet-tiny forward 375x1242", _median({"channels-last": lambda: net(*img), "contiguous": lambda: plain(*img)},
                                                      a.repeats))

    def step(maxdisp: int) -> Callable[[], None]:
        m = create_model("psmnet-tiny", maxdisp=maxdisp).train()
        opt = torch.optim.Adam(m.parameters(), 1e-3)
        left, right, disp = torch.rand(3, 3, 128, 256), torch.rand(3, 3, 128, 256), torch.rand(3, 1, 128, 256) * 40

        def one() -> None:
            loss = F.smooth_l1_loss(m(left, right)[-1], disp)
            opt.zero_grad()
            loss.backward()
            opt.step()

        return one

    _row("psmnet-tiny training step, batch 3, 128x256", _median({"maxdisp 48": step(48), "maxdisp 192": step(192)}, a.repeats))


if __name__ == "__main__":
    main()
