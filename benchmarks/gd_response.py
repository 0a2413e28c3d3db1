"""Why test-time guidance helps one pretrained network and not another: its response to the modulation.

For each checkpoint: the average error on the cpu profile's synthetic target pairs without guidance and
with the paper's modulation at k in {1, 10} (c = 1), at the hinted 1/4-resolution cells and elsewhere,
and, for PSMNet, how the first 3D convolution weighs the two halves of the concatenation volume: the
cosine of its left- and right-feature weights per output channel. A unit with cosine near -1 responds
to the difference of the two views' features (a mismatch detector): multiplying both halves by k at
the hinted disparity multiplies their residual difference too, which such a unit reads as a worse
match. A unit with cosine near +1 responds to features present in both.

    python benchmarks/gd_response.py --weights shipped:psmnet-tiny-source shipped:psmnet-tiny-source-gd-tr \
        shipped:iresnet-tiny-source
"""

from __future__ import annotations

import argparse
import json

import numpy as np
import torch


def first_layer_cosines(net) -> np.ndarray:
    """cos(W_left, W_right) of each output channel of PSMNet's first 3D convolution."""
    w = net.dres0[0][0].weight.detach()
    half = w.shape[1] // 2
    return torch.nn.functional.cosine_similarity(w[:, :half].flatten(1), w[:, half:].flatten(1), dim=1).numpy()


def response(net, pairs, density: float, seed: int) -> dict:
    """Mean |d - gt| (px) unguided and guided (k = 1, 10; c = 1), on the hinted 4x4 blocks and the rest."""
    rng = np.random.default_rng(seed)
    out = {}
    for s in pairs:
        left = torch.from_numpy(s.left).permute(2, 0, 1)[None].float() / 255
        right = torch.from_numpy(s.right).permute(2, 0, 1)[None].float() / 255
        hinted = rng.random(s.disp.shape) < density
        g = torch.from_numpy(np.where(hinted, s.disp, 0.0))[None, None].float()
        v = torch.from_numpy(hinted)[None, None].float()
        cells = np.zeros_like(hinted)
        cells[::4, ::4] = hinted[::4, ::4]  # the pixels the paper's nearest sampling keeps at 1/4
        block = np.kron(cells[::4, ::4], np.ones((4, 4), bool))[: s.disp.shape[0], : s.disp.shape[1]]
        with torch.no_grad():
            preds = {"none": net(left, right)}
            for k in (1, 10):
                preds[f"k={k}"] = net(left, right, g, v, k=float(k), c=1.0)
        for name, p in preds.items():
            err = np.abs(p[0, 0].numpy() - s.disp)
            for where, m in (("hinted cells", block), ("elsewhere", ~block)):
                out.setdefault((name, where), []).append(float(err[m].mean()))
    return {f"{a} ({b})": round(float(np.mean(v)), 3) for (a, b), v in out.items()}


def main() -> None:
    from gstereo.datasets import create_dataset
    from gstereo.networks import create_model
    from gstereo.networks.checkpoints import load_checkpoint, load_state
    from gstereo.networks.shipped import resolve

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--weights", nargs="+", required=True, help="checkpoints (or shipped:<name>) of psmnet-tiny / iresnet-tiny")
    ap.add_argument("--pairs", type=int, default=8)
    ap.add_argument("--seed", type=int, default=15, help="seed of the synthetic target pairs (the cpu profile's KITTI 2015 stand-in)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args()
    torch.set_num_threads(1)
    pairs = [create_dataset("synthetic", domain="target", n=args.pairs, height=128, width=256, max_disp=48,
                            seed=args.seed, split="test")[i] for i in range(args.pairs)]
    rows = []
    for spec in args.weights:
        path, _ = resolve(spec)
        cfg = load_state(path).get("cfg") or {}
        name = cfg.get("name", "psmnet-tiny")
        net = create_model(name, guide_mode="nearest", **({"maxdisp": 48} if name.startswith("psmnet") else {}))
        load_checkpoint(net, path)
        net.eval()
        row = {"weights": spec, "model": name, **response(net, pairs, 0.05, 0)}
        if name.startswith("psmnet"):
            cos = first_layer_cosines(net)
            row["first 3D conv cos(W_L, W_R)"] = [round(float(x), 2) for x in cos]
        rows.append(row)
    if args.json:
        print(json.dumps(rows, indent=1))
        return
    for r in rows:
        print(f"{r['weights']} ({r['model']})")
        for k, v in r.items():
            if k not in ("weights", "model"):
                print(f"  {k}: {v}")


if __name__ == "__main__":
    main()
