"""gstereo's ``preset=rsgm`` against rSGM as the VPP reference executes it, stage by stage.

The reference is a scratch build of rSGM's Python wrapper (``pyrSGM``, bartn8/stereo-vision,
``reconstruction/base/rSGM``, the fork bartn8/vppstereo pins) driven by vppstereo's
``models/rsgm/rsgm.py`` (``compute_rsgm``), both outside this tree. It runs in its own
interpreter (its wrapper needs numpy < 2 headers to build), so this script hands it the pair as a
``.npz`` and reads its stages back:

    python -m venv /tmp/rsgmvenv && /tmp/rsgmvenv/bin/pip install "numpy<2" numba opencv-python-headless setuptools
    (cd stereo-vision/reconstruction/base/rSGM && /tmp/rsgmvenv/bin/python setup.py build_ext --inplace)
    python benchmarks/bench_rsgm_reference.py --python /tmp/rsgmvenv/bin/python \\
        --rsgm stereo-vision/reconstruction/base/rSGM --vpp vppstereo [--pair LEFT RIGHT] [--max-disp 64]
    python benchmarks/bench_rsgm_reference.py ... --synthetic --write tests/data/rsgm_reference_48x96.npz

Without ``--pair`` it takes a 128x512 crop of the KITTI 2015 sample in ``../shared/data`` (or, with
``--synthetic``, a procedural pair). ``--write`` stores the input and the reference's stages for
``tests/test_rsgm_reference.py``. Printed: the share of equal cells or pixels per stage, for
``rsgm``, ``banz-noiseless`` and the settings gstereo called "rSGM's" before (the penalties the
callers pass, rounded to nearest, uniqueness 0.95, gstereo's post-processing order).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from gstereo.sgm import SGMParams, aggregate, census_cost, p2_maps, preset_params, sgm, winner_takes_all

# Run by the reference's interpreter: argv = rsgm dir, vpp dir, input npz, output npz. It only calls
# the reference's own functions, in compute_rsgm's order.
REFERENCE_SIDE = r'''
import sys, numpy as np
sys.path[:0] = [sys.argv[1], sys.argv[2]]
import pyrSGM as P
from models.rsgm import rsgm as R
d = np.load(sys.argv[3]); L, Rr, D = d["left"], d["right"], int(d["max_disp"]); H, W = L.shape
ctl, ctr = R._census_transform(L, Rr)
dsi = R._hamming_matching(ctl, ctr, D)
agg = R._aggregate_dsi(L, dsi)                                   # the penalties vppstereo passes
agg_other = R._aggregate_dsi(L, dsi, 30, 40, 1.0, 100)           # other penalties: same result?
wta = np.zeros((H, W), np.float32); P.matchWTA_SSE(agg, wta, W, H, D, 0.95)
sub = wta.copy(); P.subPixelRefine(agg, sub, W, H, D, 0)
wr = np.zeros((H, W), np.float32); P.matchWTARight_SSE(agg, wr, W, H, D, 0.95)
g, v = d["hints"].astype(np.float32), d["valid"].astype(np.uint8)
out = dict(dsi=dsi, agg=agg, params_ignored=np.array((agg == agg_other).all()), wta=wta, sub=sub, wta_right=wr,
           plain=R.compute_rsgm(L, L, Rr, dmax=D), guided=R.compute_rsgm(L, L, Rr, g, v, dmax=D))
if "left_rgb" in d:   # what vppstereo's callers pass: 3-channel images
    out["plain_rgb"] = R.compute_rsgm(d["left_rgb"], d["left_rgb"], d["right_rgb"], dmax=D)
np.savez_compressed(sys.argv[4], **out)
'''

#: gstereo's "rsgm" preset before it followed the executed code (the arguments the callers pass).
BEFORE = SGMParams(census=(5, 5), P1=11.0, P2=35.0, p2_gamma=0.5, p2_min=17.0, uniqueness=0.95,
                   subpixel_fit="equiangular", right_view="shared", protect_hints=False)


def kitti_pair(root: Path):
    """A 128x512 crop of KITTI 2015 frame 000000 (gray and RGB) with 5% of its GT below 64 px as hints."""
    import cv2

    t = root / "kitti2015" / "training"
    rgb = [cv2.imread(str(t / f / "000000_10.png"))[150:278, 400:912, ::-1].copy() for f in ("image_2", "image_3")]
    gt = cv2.imread(str(t / "disp_occ_0" / "000000_10.png"), cv2.IMREAD_UNCHANGED)[150:278, 400:912] / 256.0
    gray = [cv2.cvtColor(x, cv2.COLOR_RGB2GRAY) for x in rgb]
    valid = (gt > 0) & (gt < 64) & (np.random.default_rng(0).random(gt.shape) < 0.05)
    return dict(left=gray[0], right=gray[1], left_rgb=rgb[0], right_rgb=rgb[1], hints=np.where(valid, gt, 0), valid=valid)


def synthetic_pair(h: int = 48, w: int = 96, seed: int = 0):
    """A textured slanted plane and a nearer box, gray uint8 (right view sampled at the right pixel's
    disparity), with hints at 5% of the pixels (px)."""
    import cv2

    rng = np.random.default_rng(seed)
    tex = cv2.GaussianBlur(rng.integers(0, 256, (h, w + 32)).astype(np.float32), (3, 3), 0.8)
    disp = np.tile(np.linspace(4, 9, w, dtype=np.float32), (h, 1))
    disp[h // 4: h // 2, w // 3: w // 2] = 12
    x = np.arange(w)[None, :] + 16
    left = tex[:, 16: 16 + w]
    right = np.take_along_axis(tex, (x + np.round(disp)).astype(int), 1)
    valid = rng.random((h, w)) < 0.05
    return dict(left=np.clip(left, 0, 255).astype(np.uint8), right=np.clip(right, 0, 255).astype(np.uint8),
                hints=np.where(valid, disp, 0).astype(np.float32), valid=valid)


def run_reference(python: str, rsgm: Path, vpp: Path, pair: dict, max_disp: int) -> dict:
    with tempfile.TemporaryDirectory() as tmp:
        src, dst, script = Path(tmp, "in.npz"), Path(tmp, "out.npz"), Path(tmp, "reference_side.py")
        np.savez(src, max_disp=max_disp, **pair)
        script.write_text(REFERENCE_SIDE)
        subprocess.run([python, str(script), str(rsgm), str(vpp), str(src), str(dst)], check=True)
        return dict(np.load(dst))


def aggregated(cost: np.ndarray, gray: np.ndarray, p: SGMParams) -> np.ndarray:
    p2 = p2_maps(gray, gray.shape, p.p2_min, p.P2, p.p2_gamma, np.uint16, p.p2_rounding)
    return aggregate(cost, int(p.P1), p2, p.paths)


def compare(pair: dict, ref: dict, max_disp: int) -> None:
    L, R = pair["left"], pair["right"]
    H, W = L.shape
    inner = (slice(8, H - 8), slice(8, W - 8))
    rows = slice(3, H - 3)  # the reference's census stream starts 2 px late and ends 16 px early on rows 2 and H - 3
    print(f"pair {H}x{W}, D = {max_disp}; rSGM ignores the penalties it is passed: {bool(ref['params_ignored'])}")
    hint = dict(hints=pair["hints"].astype(np.float32), hint_mask=pair["valid"].astype(bool))
    settings = {"rsgm": preset_params("rsgm", protect_hints=False),
                "banz-noiseless": preset_params("banz-noiseless", protect_hints=False), "before": BEFORE}
    print(f"{'stage':<54}" + "".join(f"{n:>16}" for n in settings))
    table = {}
    for name, p in settings.items():
        gray, cost = census_cost(L, R, max_disp, p.census, invalid_cost=p.invalid_cost, border=p.census_border)
        own = aggregated(ref["dsi"], L, p)
        mine = aggregated(cost, gray, p)
        left, right = winner_takes_all(ref["agg"], False, None, p.subpixel_fit, p.uniqueness, p.wta_visible)
        sub, _ = winner_takes_all(ref["agg"], True, None, p.subpixel_fit, p.uniqueness, p.wta_visible, p.wta_drop_zero)
        ok = ref["sub"] > 0
        ok[:, [0, W - 1]] = False  # the reference refines columns 1 .. W - 2 only
        final = {g: sgm(L, R, max_disp, params=p, **(hint if g == "guided" else {})) for g in ("plain", "guided")}
        table[name] = [
            (cost[rows] == ref["dsi"][rows]).mean(),
            (own[2:-2, 2:-2] == ref["agg"][2:-2, 2:-2]).mean(),
            (mine[inner] == ref["agg"][inner]).mean(),
            (np.nan_to_num(left, nan=-10) == ref["wta"]).mean(),
            (right == ref["wta_right"]).mean(),
            float(np.abs(sub - ref["sub"])[ok & np.isfinite(sub)].max()),
        ] + [v for g in ("plain", "guided") for v in ((np.abs(final[g] - ref[g])[inner] < 2e-3).mean(),
                                                      (np.abs(final[g] - ref[g])[inner] <= 1).mean())]
    labels = ["Hamming cost, rows 3 .. H-4: cells equal", "aggregation of rSGM's own cost (2 px in): cells equal",
              "aggregation from the images (8 px in): cells equal", "left WTA (integer): pixels equal",
              "right WTA from the same volume: pixels equal", "sub-pixel |diff| max where rSGM refines (px)"] + [
        f"final {g} (8 px in): {w}" for g in ("plain", "guided") for w in ("equal to 2e-3 px", "within 1 px")]
    for i, label in enumerate(labels):
        print(f"{label:<54}" + "".join(f"{table[n][i]:>16.4f}" for n in settings))
    if "plain_rgb" in ref:
        d = np.abs(ref["plain_rgb"] - ref["plain"])[inner]
        print(f"vppstereo's callers pass RGB images: rSGM's aggregation reads the first H x W bytes of the interleaved "
              f"buffer as the P2 image; its output differs from the gray-input run by > 1 px at {100 * (d > 1).mean():.1f}% "
              f"of the pixels (gstereo reads the gray image, rSGM's documented input)")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--python", required=True, help="the interpreter that imports the pyrSGM scratch build")
    ap.add_argument("--rsgm", type=Path, required=True, help="stereo-vision/reconstruction/base/rSGM (built)")
    ap.add_argument("--vpp", type=Path, required=True, help="a vppstereo checkout (for models/rsgm/rsgm.py)")
    ap.add_argument("--pair", nargs=2, type=Path, help="left and right images (width a multiple of 16)")
    ap.add_argument("--synthetic", action="store_true", help="a procedural 48x96 pair instead of KITTI")
    ap.add_argument("--data", type=Path, default=Path(__file__).resolve().parents[1].parent / "shared" / "data")
    ap.add_argument("--max-disp", type=int, default=64)
    ap.add_argument("--write", type=Path, help="store the input and the reference's stages here (.npz)")
    a = ap.parse_args()
    if a.pair:
        import cv2

        gray = [cv2.imread(str(p), cv2.IMREAD_GRAYSCALE) for p in a.pair]
        pair = dict(left=gray[0], right=gray[1], hints=np.zeros(gray[0].shape, np.float32),
                    valid=np.zeros(gray[0].shape, bool))
    elif a.synthetic:
        pair = synthetic_pair()
    else:
        pair = kitti_pair(a.data)
    if pair["left"].shape[1] % 16 or a.max_disp % 8:
        sys.exit("error: rSGM needs a width that is a multiple of 16 and a disparity range that is a multiple of 8")
    ref = run_reference(a.python, a.rsgm, a.vpp, pair, a.max_disp)
    compare(pair, ref, a.max_disp)
    if a.write:
        keep = {k: ref[k] for k in ("dsi", "agg", "wta", "wta_right", "plain", "guided")}
        np.savez_compressed(a.write, max_disp=a.max_disp, **{k: pair[k] for k in ("left", "right", "hints", "valid")},
                            **keep)
        print(f"wrote {a.write}")


if __name__ == "__main__":
    main()
