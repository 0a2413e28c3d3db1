"""iResNet's guided correlation: the paper's whole volume against the 41 disparity channels only.

The paper (Sec. 3) multiplies "the whole correlation or 3D volume"; iResNet's ``Correlation1D`` has 81
channels, displacements -40..+40 at 1/4. ``guide_channels=all`` (gstereo's default) weights every channel
at its signed disparity, so at a hinted pixel the 40 negative-disparity channels are damped to ~0;
``guide_channels=nonnegative`` weights the 41 disparity channels and leaves the others at 1. This prints,
on the cpu profile's KITTI 2015 rows (its synthetic target pairs; the real frames of ../shared/data when
present), bad-3 and avg of:

- -gd: the unguided network guided at test time with each reading (the same weights);
- -gd-tr: a network trained with each reading, tested with it (``--gd-tr-all`` / ``--gd-tr-nonnegative``).

    python benchmarks/bench_iresnet_channels.py --base shipped:iresnet-tiny-source \
        --gd-tr-all shipped:iresnet-tiny-source-gd-tr --gd-tr-nonnegative OLD/iresnet-tiny-source-gd-tr.pt
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

from gstereo.evaluate import RunConfig, run_split

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
SETS = {
    "synthetic target, 8 pairs": dict(dataset="synthetic", split="test", max_disp=48, thresholds=[2, 3, 4, 5], hints="gt", density=0.05,
                                      dataset_kwargs=dict(domain="target", n=8, height=128, width=256, max_disp=48, seed=15)),
    "KITTI 2015, real frames": dict(dataset="kitti15", data_root=str(SHARED / "kitti2015"), split="training", hints="kitti",
                                    density=0.15, max_disp=192, thresholds=[2, 3, 4, 5]),
}


def score(weights: str, channels: str, guide: str, spec: dict) -> str:
    cfg = RunConfig(model="iresnet-tiny", weights=weights, guide=guide,
                    model_kwargs=dict(guide_mode="nearest", guide_channels=channels, amp=True), **spec)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        m = run_split(cfg, results_dir=None, progress=False)["metrics"]
    return f"{m['bad3']:7.2f} {m['avg']:6.3f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="iresnet-tiny trained without hints")
    ap.add_argument("--gd-tr-all", required=True, help="iresnet-tiny trained with the whole-volume modulation")
    ap.add_argument("--gd-tr-nonnegative", required=True, help="iresnet-tiny trained with the 41-channel modulation")
    a = ap.parse_args()
    for name, spec in SETS.items():
        if spec.get("data_root") and not Path(spec["data_root"]).is_dir():
            print(f"{name}: {spec['data_root']} not found, skipped")
            continue
        print(f"{name}: bad-3 / avg px     all (paper)   nonnegative")
        print(f"  baseline              {score(a.base, 'all', 'none', spec)}")
        print(f"  -gd                   {score(a.base, 'all', 'test', spec)}   {score(a.base, 'nonnegative', 'test', spec)}")
        print(f"  -gd-tr                {score(a.gd_tr_all, 'all', 'test', spec)}   "
              f"{score(a.gd_tr_nonnegative, 'nonnegative', 'test', spec)}")


if __name__ == "__main__":
    main()
