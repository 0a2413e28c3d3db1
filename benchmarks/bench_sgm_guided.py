"""SGM vs SGM-gd on every real dataset in ../shared/data, settings chosen leave-one-dataset-out.

For each setting of a small grid (the landed post-processing, the right view read from the left
volume or from its own guided SGM, hint protection radius, gstereo's or rSGM's penalties) it
runs SGM and SGM-gd with the paper's hint protocol through ``gstereo.evaluate.run_split`` (KITTI:
15% of the image then GT-only, bad-3; Middlebury / ETH3D: 5% of GT, bad-2; k=10, c=1). Then, for
each held-out dataset, it picks the setting with the best score on the *other* main datasets
(KITTI 2015, KITTI 2012, Middlebury 2014, ETH3D; Middlebury v2 and 2005/06 are held out only)
and prints the held-out SGM, SGM-gd and ratio. Score of a setting on a dataset: the mean of its
SGM and SGM-gd errors, each divided by the landed setting's, so a setting wins by being good
for both, never by a weak baseline.

Targets (issue 8): SGM-gd bad-3 <= 0.55x SGM on KITTI, bad-2 <= 0.65x on Middlebury.

    python benchmarks/bench_sgm_guided.py [--data ../shared/data] [--radii 0,3,6]

13 settings x 6 datasets x 2 runs: about 11 minutes on 2 busy cores (SGM time is not measured here).
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path
from typing import Dict, List, Tuple

from gstereo.evaluate import RunConfig, run_split

# name -> (dataset, folder, split, metric, main); main datasets choose, the others are held out only
DATASETS = {
    "kitti15": ("kitti15", "kitti2015", None, "bad3", True),
    "kitti12": ("kitti12", "kitti2012", None, "bad3", True),
    "middlebury": ("middlebury", "middlebury2014", "trainingQ", "bad2", True),
    "eth3d": ("eth3d", "eth3d", None, "bad2", True),
    "middlebury-v2": ("middlebury-v2", "middlebury_v2", None, "bad2", False),
    "middlebury-2006": ("middlebury-2006", "middlebury2005_2006", None, "bad2", False),
}
TARGETS = {"kitti15": 0.55, "kitti12": 0.55, "middlebury": 0.65}
LANDED = "landed"


def settings(radii: List[int]) -> Dict[str, Dict]:
    """The grid: name -> --model-opt overrides."""
    grid = {LANDED: dict(right_view="shared", protect_hints=False)}
    for preset, view, r in itertools.product(("default", "rsgm"), ("shared", "own"), radii):
        grid[f"{preset}/{view}/r{r}"] = dict(preset=preset, right_view=view, protect_radius=r)
    return grid


def measure(name: str, data: Path, opts: Dict) -> Tuple[float, float, float, float]:
    """(SGM, SGM-gd) error of dataset ``name`` with SGM options ``opts`` on all GT pixels, then
    the same on NoG (GT pixels without a hint)."""
    dataset, folder, split, metric, _ = DATASETS[name]
    out = []
    for guide in ("none", "test"):
        cfg = RunConfig(dataset=dataset, data_root=str(data / folder), split=split, model="sgm",
                        model_kwargs=dict(opts), guide=guide, k=10.0, c=1.0)
        rec = run_split(cfg, results_dir=None, progress=False)
        out.append((rec["metrics"][metric], rec["regions"]["nog"][metric]))
    return out[0][0], out[1][0], out[0][1], out[1][1]


def score(res: Dict[str, Dict[str, Tuple[float, float]]], setting: str, on: List[str]) -> float:
    """Mean over datasets ``on`` of (SGM / SGM landed + SGM-gd / SGM-gd landed) / 2."""
    return sum((res[setting][d][0] / res[LANDED][d][0] + res[setting][d][1] / res[LANDED][d][1]) / 2
               for d in on) / len(on)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[1].parent / "shared" / "data")
    ap.add_argument("--radii", default="0,3,6", help="protect_radius values of the grid (px)")
    a = ap.parse_args(argv)
    names = [n for n, (_, folder, *_r) in DATASETS.items() if (a.data / folder).is_dir()]
    main_sets = [n for n in names if DATASETS[n][4]]
    if len(main_sets) < 2:
        print(f"need at least two of {', '.join(n for n in DATASETS if DATASETS[n][4])} under {a.data}")
        return 1
    grid = settings([int(r) for r in a.radii.split(",")])
    res: Dict[str, Dict[str, Tuple[float, float]]] = {}
    print(f"{'setting':24s} " + " ".join(f"{n:>21s} " for n in names) + "   (SGM / SGM-gd / ratio)")
    for sname, opts in grid.items():
        t = time.perf_counter()
        res[sname] = {n: measure(n, a.data, opts) for n in names}
        cells = " ".join(f"{b0:6.2f} {b1:6.2f} {b1 / b0:5.2f}  " for b0, b1, *_ in res[sname].values())
        print(f"{sname:24s} {cells} {time.perf_counter() - t:4.0f} s", flush=True)

    print("\nleave-one-dataset-out (setting chosen on the other main datasets):")
    print(f"{'held out':16s} {'metric':6s} {'chosen':24s} {'SGM':>7s} {'SGM-gd':>7s} {'ratio':>6s}  target")
    ok = True
    for held in names:
        train = [n for n in main_sets if n != held]
        best = min(grid, key=lambda s: score(res, s, train))
        b0, b1, *_ = res[best][held]
        tgt = TARGETS.get(held)
        mark = "" if tgt is None else (f"<= {tgt:.2f} " + ("met" if b1 / b0 <= tgt else "MISSED"))
        ok &= tgt is None or b1 / b0 <= tgt
        print(f"{held:16s} {DATASETS[held][3]:6s} {best:24s} {b0:7.2f} {b1:7.2f} {b1 / b0:6.3f}  {mark}")
    chosen = min(grid, key=lambda s: score(res, s, main_sets))
    print(f"\nchosen on all main datasets (the defaults): {chosen} = {grid[chosen]}")
    for n in names:
        b0, b1, n0, n1 = res[chosen][n]
        l0, l1, *_ = res[LANDED][n]
        print(f"  {n:16s} {DATASETS[n][3]} SGM {b0:6.2f}  SGM-gd {b1:6.2f}  ratio {b1 / b0:.3f}"
              f"  NoG ratio {n1 / n0:.3f}   (landed: {l0:6.2f} {l1:6.2f} {l1 / l0:.3f})")
    print("all targets met" if ok else "some target MISSED")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
