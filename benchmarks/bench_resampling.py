"""Hints at 1/4 resolution: how many 4x4 cells mix depths, and which resampling represents them best.

    python benchmarks/bench_resampling.py [--data-root ../shared/data] [--seeds 5] [--spread 1.0]

On the real KITTI 2015 / 2012 frames with the paper's KITTI hints (15% of the image, then GT-only), and
on Middlebury / ETH3D with 5% of GT (hints seeded per pair as ``gstereo run`` does, seeds 0..N-1), every
4x4 cell of the 1/4-resolution grid is brought to one hint by each candidate and scored against the GT
of every pixel in the cell, in 1/4-resolution pixels (what the network's volume cell stands for):

    good  share of GT pixels whose cell hint is within 0.5 px of gt/4: with k=10, c=1/4 the true bin's
          weight is >= 10 exp(-2) = 1.35, a boost
    bad   share of GT pixels whose cell hint is > 1 px off: the true bin's weight is < 10 exp(-8) = 0.003,
          the right answer is suppressed
    net   good - bad (points of GT pixels); cover: share of GT pixels whose cell has a hint
    (pooled over pairs and seeds; the last columns count the GT pixels of mixed cells alone)

A cell is *mixed* when its hints spread (max - min) more than ``--spread`` px at 1/4 resolution.
Candidates: ``nearest`` (pixel (4i, 4j), the paper's), ``mean`` (every valid hint), and ``mean`` on
unmixed cells with, on mixed cells, ``median`` (the lower middle hint), ``nearest-valid`` (the valid
hint closest to (4i, 4j)) or ``drop`` (no hint). The two modes gstereo ships are recomputed with
:func:`gstereo.guidance.resample_hints` and must equal their candidate (checked here).

Measured (5 seeds, ../shared/data): mixed cells are 0.02% of the hinted cells on KITTI 2015 and 2012
(about 2 per frame), 1.1% on Middlebury Motorcycle Q, none on ETH3D. There the plain mean is wrong for
most of their GT pixels (Middlebury 7611 bad vs 471 good); nearest-valid does best (5687 good / 5103 bad,
median 5598 / 5230, drop 0 / 0), so ``average`` = mean, nearest-valid on mixed cells.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Dict, Tuple

import numpy as np
import torch

S = 4  # the volume stride of PSMNet and iResNet


def cells(a: np.ndarray) -> np.ndarray:
    """(H, W) -> (H/S, W/S, S*S) blocks, row-major inside each cell (H, W cropped to multiples of S)."""
    H, W = (a.shape[0] // S) * S, (a.shape[1] // S) * S
    return a[:H, :W].reshape(H // S, S, W // S, S).transpose(0, 2, 1, 3).reshape(H // S, W // S, S * S)


def candidates(g: np.ndarray, m: np.ndarray, spread: float) -> Dict[str, Tuple[np.ndarray, np.ndarray]]:
    """Full-res hints (H, W) and mask -> {name: (hint at 1/4 in 1/4 px, valid)} per cell."""
    gc, mc = cells(g) / S, cells(m)
    n = mc.sum(-1)
    has = n > 0
    big, small = np.where(mc, gc, -np.inf).max(-1), np.where(mc, gc, np.inf).min(-1)
    mixed = has & (big - small > spread)
    mean = np.where(has, (gc * mc).sum(-1) / np.maximum(n, 1), 0.0)
    srt = np.sort(np.where(mc, gc, np.inf), -1)  # valid hints first, ascending
    median = np.take_along_axis(srt, np.maximum(n - 1, 0)[..., None] // 2, -1)[..., 0]
    yy, xx = np.divmod(np.arange(S * S), S)
    dist = np.where(mc, (yy ** 2 + xx ** 2)[None, None], 10 ** 6)  # row-major order breaks ties
    nv = np.take_along_axis(gc, dist.argmin(-1)[..., None], -1)[..., 0]
    clean = has & ~mixed
    return {
        "nearest": (gc[..., 0] * mc[..., 0], mc[..., 0]),
        "mean": (mean, has),
        "mean+median": (np.where(mixed, median, mean), has),
        "mean+nearest-valid": (np.where(mixed, nv, mean), has),
        "mean+drop": (np.where(clean, mean, 0.0), clean),
    }, mixed


def score(h: np.ndarray, v: np.ndarray, disp: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Counts over the GT pixels: (pixels, covered, good, bad, sum of |error| over covered in 1/4 px)."""
    gt, gv = cells(disp) / S, cells(valid)
    cov = gv & v[..., None]
    err = np.abs(h[..., None] - gt)
    return np.array([gv.sum(), cov.sum(), (cov & (err <= 0.5)).sum(), (cov & (err > 1.0)).sum(), err[cov].sum()])


def shipped(g: np.ndarray, m: np.ndarray, mode: str) -> Tuple[np.ndarray, np.ndarray]:
    from gstereo.guidance import resample_hints

    H, W = (g.shape[0] // S) * S, (g.shape[1] // S) * S
    t = lambda a: torch.from_numpy(np.ascontiguousarray(a[:H, :W], np.float32))[None, None]  # noqa: E731
    hs, vs = resample_hints(t(g), t(m), S, mode)
    return hs[0, 0].double().numpy(), vs[0, 0].numpy() > 0


DATASETS = (("kitti15", "kitti2015", "training"), ("kitti12", "kitti2012", "training"),
            ("middlebury", "middlebury2014", "trainingQ"), ("eth3d", "eth3d", "all"))


def main() -> None:
    from gstereo.datasets import create_dataset
    from gstereo.evaluate import RunConfig, make_hints

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data-root", default=str(Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--spread", type=float, default=1.0, help="mixed cell: hint spread > this, px at 1/4")
    args = ap.parse_args()
    ship = {"nearest": "nearest", "average": "mean+nearest-valid"}
    for name, folder, split in DATASETS:
        root = Path(args.data_root) / folder
        if not root.is_dir():
            print(f"{name}: {root} absent, skipped")
            continue
        ds = create_dataset(name, root=str(root), split=split)
        tot: Dict[str, np.ndarray] = {}
        on_mixed: Dict[str, np.ndarray] = {}
        n_hinted = n_mixed = 0
        for i in range(len(ds)):
            s = ds[i]
            for seed in range(args.seeds):
                g, m = make_hints(s, RunConfig(dataset=name, seed=seed, guide="test").resolved())
                cand, mixed = candidates(g.astype(np.float64), m, args.spread)
                n_hinted += cells(m).any(-1).sum()
                n_mixed += mixed.sum()
                for c, (h, v) in cand.items():
                    tot[c] = tot.get(c, 0) + score(h, v, s.disp, s.valid)
                    on_mixed[c] = on_mixed.get(c, 0) + score(h, v & mixed, s.disp, s.valid)
                for mode, c in ship.items():
                    hs, vs = shipped(g, m, mode)
                    assert np.array_equal(vs, cand[c][1]), (mode, c)
                    assert np.allclose(hs, cand[c][0], atol=1e-4), (mode, c)
        runs = len(ds) * args.seeds
        print(f"\n{name} ({split}, hints {RunConfig(dataset=name).resolved().hints}): {len(ds)} pair(s) x {args.seeds} "
              f"seeds; {n_hinted / runs:.0f} hinted cells per pair, {n_mixed / runs:.1f} mixed "
              f"({100 * n_mixed / max(n_hinted, 1):.2f}%, spread > {args.spread} px at 1/4)")
        print(f"{'candidate':<20} {'cover %':>8} {'good %':>8} {'bad %':>8} {'net':>8} {'mae 1/4px':>10}"
              f"   | GT px in mixed cells: {'good':>6} {'bad':>6}")
        for c, (n, cov, good, bad, err) in tot.items():
            mixed_px = on_mixed["mean"][1]  # every GT pixel of a mixed cell (mean covers them all)
            mg, mb = on_mixed[c][2:4]
            tag = "  <- " + ", ".join(k for k, v in ship.items() if v == c) if c in ship.values() else ""
            pct = [100 * x / n for x in (cov, good, bad, good - bad)]
            print(f"{c:<20} " + " ".join(f"{x:8.2f}" for x in pct) + f" {err / max(cov, 1):10.3f}"
                  f"   | {int(mixed_px):>20} {int(mg):>6} {int(mb):>6}{tag}")


if __name__ == "__main__":
    main()
