"""PSMNet on CPU: gstereo against the official code (same weights), peak memory, the guide's share.

    python benchmarks/bench_psmnet.py [--official DIR] [--height 384 --width 1248] [--repeats 2]
                                      [--model psmnet] [--weights CKPT] [--pair LEFT RIGHT] [--amp]
                                      [--fp64] [--threads N] [--json F]

``--official DIR`` is a checkout of https://github.com/JiaRenChang/PSMNet (not vendored; without
it that side is skipped). Each measurement is one eval forward in a fresh child process (so peak
memory is not hidden by an earlier one), under ``torch.inference_mode``, on the same random
weights (the official initialisation, seed 0, BatchNorm statistics from one train-mode forward;
saved once, loaded strictly by both sides) and the same random images. The sides alternate
``--repeats`` times (gstereo, official, gstereo, ...) so load from other jobs hits both alike; the
ratio is of medians. ``--weights CKPT`` (the official ``pretrained_sceneflow.tar``, or a gstereo
checkpoint) replaces the random weights on both sides: float32 rounding moves a random network's
output far more than a trained one's (see ``--fp64``), so agreement to 1e-4 px is only
meaningful on trained weights; ``--pair LEFT RIGHT`` (e.g. a KITTI frame) replaces the random
images, and sets the size. gstereo runs with ``align_corners=False`` like the official code on PyTorch
>= 0.4.1, so their outputs can be compared. The official code runs unmodified except that ``Tensor.cuda`` is made a no-op (it calls ``.cuda()`` inside its forward).
Then, once each: gstereo with 5% hints (``guided``) and ``gstereo.guidance.guide`` alone on the
real (B, 2F, D/4, H/4, W/4) volume, in place as at inference (goal: modulation <= 1% of a forward).
``--amp`` adds a gstereo bf16-autocast forward and its largest difference from fp32 (px).
``--fp64`` adds a gstereo float64 forward, the reference that tells float32 rounding apart from a
difference in the computation: each fp32 output's distance to it (max, 99.9th percentile, mean)
says how far float32 alone takes this network, the official code included; with ``--official``
the official code runs in float64 too (its cost volume, allocated as ``torch.FloatTensor``, made
float64), and the two float64 outputs are compared: whether the two compute the same function.
It also runs the float64 network on the input as float32 normalises it (``fp64-input32``): how
far rounding the input to float32, and nothing else, moves the output.

Peak memory = the child's peak resident set (``getrusage`` maxrss) minus its resident set just
before the forward, i.e. what the forward adds. Times: wall and process CPU seconds (CPU seconds
are steadier on a shared machine; with N threads they are about N x wall). One pass per child,
no warm-up: at 384x1248 a forward takes tens of seconds, oneDNN kernel creation a small part.
"""

from __future__ import annotations

import argparse
import json
import multiprocessing as mp
import os
import queue
import resource
import statistics
import sys
import tempfile
import time
from typing import Any, Dict, List

import numpy as np


def _rss_mb() -> float:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # Linux: KiB


def _official_model(root: str, maxdisp: int):
    """The official stacked-hourglass PSMNet from a checkout at ``root``, runnable on CPU."""
    import torch

    torch.Tensor.cuda = lambda self, *a, **k: self  # the official forward calls .cuda()
    sys.path.insert(0, root)
    from models import stackhourglass  # noqa: PLC0415 -- the official package

    return stackhourglass(maxdisp)


def _gstereo_model(name: str):
    """gstereo's network with both upsamplings at ``align_corners=False``, as the official code runs
    on PyTorch >= 0.4.1 (``F.upsample``'s default); same cost as any other setting."""
    from gstereo.networks.psmnet import PSMNet, default_cfgs

    return PSMNet(dict(default_cfgs[name], align_corners=False, name=name))


def _calibrate(model) -> None:
    """BatchNorm running statistics from one train-mode forward (2 random 128x256 pairs), so that
    activations have a trained network's scale instead of growing through the residual stacks."""
    import torch

    for m in model.modules():
        if isinstance(m, torch.nn.modules.batchnorm._BatchNorm):
            m.momentum = 1.0
    with torch.no_grad():
        model.train()(torch.rand(2, 3, 128, 256), torch.rand(2, 3, 128, 256))
    model.eval()


def _case(args: Dict[str, Any], what: str, results) -> None:
    import torch

    from gstereo import guidance
    from gstereo.networks.base import InputPadder, normalize

    torch.set_num_threads(args["threads"])
    data = torch.load(args["inputs"])
    left, right, hints, valid = data["left"], data["right"], data["hints"], data["valid"]
    H, W = left.shape[-2:]
    model = _gstereo_model(args["model"])
    cfg = model.cfg
    if what.startswith("official"):
        model = _official_model(args["official"], cfg["maxdisp"])
    model.load_state_dict(torch.load(args["weights"]), strict=True)
    model.eval()
    pad = InputPadder(H, W, cfg["multiple"], cfg["pad"])
    xl, xr = (pad.pad(normalize(x, cfg["mean"], cfg["std"])) for x in (left, right))
    amp = torch.autocast("cpu", dtype=torch.bfloat16, enabled=what == "bf16")
    out: Dict[str, Any] = {"case": what, "threads": torch.get_num_threads()}
    disp = None
    with torch.inference_mode(), amp:
        if what == "guide-alone":
            vol = model.cost_volume(xl, xr)
            out["volume_shape"] = list(vol.shape)
            out["volume_mib"] = vol.numel() * vol.element_size() / 2**20
            gl, vl = pad.pad(hints), pad.pad(valid)
            before, t0, c0 = _rss_mb(), time.perf_counter(), time.process_time()
            guidance.guide(vol, gl, vl, stride=4, k=10.0, c=1.0, mode=cfg["guide_mode"], inplace=True)
        elif what.startswith("official"):
            if what == "official-fp64":
                torch.FloatTensor = torch.DoubleTensor  # the official forward allocates its volume as FloatTensor
                model.double()
                xl, xr = (pad.pad(normalize(x.double(), cfg["mean"], cfg["std"])) for x in (left, right))
            before, t0, c0 = _rss_mb(), time.perf_counter(), time.process_time()
            disp = pad.unpad(model(xl, xr).unsqueeze(1))
        elif what.startswith("fp64"):
            model.double()
            if what == "fp64-input32":  # the float32-normalised input, exactly, through the float64 network
                mean, std = (torch.tensor(cfg[key], dtype=torch.float64).view(1, 3, 1, 1) for key in ("mean", "std"))
                left, right = (normalize(x, cfg["mean"], cfg["std"]).double() * std + mean for x in (left, right))
            before, t0, c0 = _rss_mb(), time.perf_counter(), time.process_time()
            disp = model(left.double(), right.double())
        else:
            g, v = (hints, valid) if what == "guided" else (None, None)
            before, t0, c0 = _rss_mb(), time.perf_counter(), time.process_time()
            disp = model(left, right, g, v)
    out.update(wall_s=time.perf_counter() - t0, cpu_s=time.process_time() - c0,
               peak_mib=None if what == "guide-alone" else _peak_mb() - before)
    if disp is not None:
        out["disp"] = os.path.join(os.path.dirname(args["inputs"]), f"{what}.npy")
        np.save(out["disp"], disp.numpy() if disp.dtype == torch.float64 else disp.float().numpy())
    results.put(out)


def _child(args: Dict[str, Any], what: str) -> Dict[str, Any]:
    ctx = mp.get_context("spawn")
    q = ctx.Queue()
    p = ctx.Process(target=_case, args=(args, what, q))
    p.start()
    while True:
        try:
            out = q.get(timeout=1.0)
            break
        except queue.Empty:
            if not p.is_alive():
                raise SystemExit(f"error: the {what!r} case failed (exit code {p.exitcode}; traceback above)")
    p.join()
    return out


def _max_diff(a: Dict[str, Any], b: Dict[str, Any]) -> float:
    return float(np.abs(np.load(a["disp"]) - np.load(b["disp"])).max())


def _error(a: Dict[str, Any], ref: Dict[str, Any]) -> Dict[str, float]:
    """|a - ref| in px: max, 99.9th percentile, mean."""
    e = np.abs(np.load(a["disp"]).astype(np.float64) - np.load(ref["disp"]))
    return {"max": float(e.max()), "p99.9": float(np.percentile(e, 99.9)), "mean": float(e.mean())}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--official", default=None, help="checkout of JiaRenChang/PSMNet (omit: skip that side)")
    ap.add_argument("--height", type=int, default=384)
    ap.add_argument("--width", type=int, default=1248)
    ap.add_argument("--repeats", type=int, default=2, help="alternating gstereo / official forwards per side")
    ap.add_argument("--model", default="psmnet")
    ap.add_argument("--weights", dest="checkpoint", default=None,
                    help="trained checkpoint for both sides (official or gstereo format; omit: random weights)")
    ap.add_argument("--pair", nargs=2, metavar=("LEFT", "RIGHT"), default=None,
                    help="a real stereo pair instead of random images (its size replaces --height/--width)")
    ap.add_argument("--density", type=float, default=0.05, help="hint density of the guided run")
    ap.add_argument("--amp", action="store_true", help="also time a bf16-autocast gstereo forward")
    ap.add_argument("--fp64", action="store_true", help="also run gstereo in float64, the reference of both fp32 sides")
    ap.add_argument("--no-guide", action="store_true", help="skip the guided and guide-alone cases")
    ap.add_argument("--threads", type=int, default=os.cpu_count() or 1)
    ap.add_argument("--json", dest="json_out", default=None, help="also write the results to this JSON file")
    a = ap.parse_args()
    if a.official and not os.path.isfile(os.path.join(a.official, "models", "stackhourglass.py")):
        raise SystemExit(f"error: {a.official} is not a PSMNet checkout (no models/stackhourglass.py)")
    from gstereo.errors import GStereoError
    from gstereo.io import read_image

    images = None
    if a.pair:
        try:
            images = [read_image(p) for p in a.pair]
        except GStereoError as e:
            raise SystemExit(f"error: {e}") from None
        if images[0].shape != images[1].shape:
            raise SystemExit(f"error: the pair's images differ in size: {images[0].shape} vs {images[1].shape}")
        a.height, a.width = images[0].shape[:2]
    if a.official and min(a.height, a.width) < 256:
        raise SystemExit("error: the official code needs height and width >= 256 (its 64x64 SPP pooling at 1/4)")
    if a.official and a.model != "psmnet":
        raise SystemExit("error: --official compares the full model only (--model psmnet)")

    import torch

    from gstereo.networks.checkpoints import load_checkpoint
    from gstereo.precision import bf16_native

    with tempfile.TemporaryDirectory() as tmp:
        torch.manual_seed(0)
        model = _gstereo_model(a.model)
        if a.checkpoint:
            try:
                load_checkpoint(model, a.checkpoint)
            except GStereoError as e:
                raise SystemExit(f"error: {e}") from None
        else:
            _calibrate(model)
        B, H, W = 1, a.height, a.width
        left, right = ((torch.rand(B, 3, H, W) for _ in "lr") if images is None else
                       (torch.from_numpy(x).permute(2, 0, 1)[None].float() / 255 for x in images))
        inputs = {"left": left, "right": right,
                  "hints": torch.rand(B, 1, H, W) * (model.cfg["maxdisp"] - 1)}
        inputs["valid"] = (torch.rand(B, 1, H, W) < a.density).float()
        args = dict(vars(a), inputs=os.path.join(tmp, "inputs.pt"), weights=os.path.join(tmp, "weights.pt"))
        torch.save(inputs, args["inputs"])
        torch.save(model.state_dict(), args["weights"])
        del model, inputs

        sides = ["gstereo"] + (["official"] if a.official else [])
        extra = ([] if a.no_guide else ["guided", "guide-alone"]) + (["bf16"] if a.amp else []) + (["fp64", "fp64-input32"] if a.fp64 else [])
        extra += ["official-fp64"] if a.fp64 and a.official else []
        print(f"{a.model} {H}x{W} fp32, weights {a.checkpoint or 'random (calibrated BatchNorm)'}, "
              f"{a.threads} threads per side, {a.repeats} alternating repeats"
              f"{'; this CPU only emulates bf16 (slow)' if a.amp and not bf16_native() else ''}")
        print(f"{'case':<14} {'wall s':>8} {'cpu s':>8} {'peak +MiB':>10}")
        rows: List[Dict[str, Any]] = []
        for what in sides * a.repeats + extra:
            r = _child(args, what)
            rows.append(r)
            peak = "-" if r["peak_mib"] is None else f"{r['peak_mib']:.0f}"
            print(f"{r['case']:<14} {r['wall_s']:>8.3f} {r['cpu_s']:>8.3f} {peak:>10}", flush=True)

        by: Dict[str, List[Dict[str, Any]]] = {}
        for r in rows:
            by.setdefault(r["case"], []).append(r)
        med = {k: {m: statistics.median(r[m] for r in v) for m in ("wall_s", "cpu_s")} for k, v in by.items()}
        res: Dict[str, Any] = {"setup": {k: v for k, v in args.items() if k not in ("inputs", "weights")},
                               "rows": [{k: v for k, v in r.items() if k != "disp"} for r in rows]}
        g = by["gstereo"][0]
        if a.official:
            o = by["official"]
            res["time_ratio_wall"] = med["gstereo"]["wall_s"] / med["official"]["wall_s"]
            res["time_ratio_cpu"] = med["gstereo"]["cpu_s"] / med["official"]["cpu_s"]
            res["peak_ratio"] = by["gstereo"][0]["peak_mib"] / o[0]["peak_mib"]
            res["max_diff_px"] = _max_diff(g, o[0])
            per_pair = [x["wall_s"] / y["wall_s"] for x, y in zip(by["gstereo"], o)]
            print(f"gstereo / official: time {res['time_ratio_wall']:.3f} wall, {res['time_ratio_cpu']:.3f} CPU s "
                  f"(medians; per pair, wall: {', '.join(f'{x:.3f}' for x in per_pair)})  [goal <= 0.85]")
            print(f"  peak memory {res['peak_ratio']:.2f}x; outputs differ by at most {res['max_diff_px']:.2e} px"
                  "  [goal <= 1e-4]")
        if not a.no_guide:
            alone, guided = by["guide-alone"][0], by["guided"][0]
            res["share_guide_alone"] = alone["cpu_s"] / med["gstereo"]["cpu_s"]
            res["share_guided_minus_unguided"] = guided["cpu_s"] / med["gstereo"]["cpu_s"] - 1
            print(f"volume {alone['volume_shape']} ({alone['volume_mib']:.0f} MiB fp32); modulation share of a "
                  f"forward (CPU s): guide alone {100 * res['share_guide_alone']:.2f}%, guided - unguided "
                  f"{100 * res['share_guided_minus_unguided']:+.2f}% (noisy)  [goal <= 1%]")
        if a.amp:
            bf = by["bf16"][0]
            res["bf16_time_ratio_cpu"] = bf["cpu_s"] / med["gstereo"]["cpu_s"]
            res["bf16_max_diff_px"] = _max_diff(g, bf)
            print(f"bf16 autocast / fp32: time {res['bf16_time_ratio_cpu']:.3f} (CPU s); outputs differ by at most "
                  f"{res['bf16_max_diff_px']:.3f} px")
        if a.fp64:
            ref = by["fp64"][0]
            res["fp32_error_px"] = {side: _error(by[side][0], ref) for side in sides}
            for side, e in res["fp32_error_px"].items():
                print(f"{side} fp32 vs gstereo fp64: max {e['max']:.2e}, 99.9% {e['p99.9']:.2e}, mean {e['mean']:.2e} px")
            res["fp64_input32_error_px"] = _error(by["fp64-input32"][0], ref)
            e = res["fp64_input32_error_px"]
            print(f"gstereo fp64 on the float32-normalised input vs gstereo fp64 (rounding of the input alone): "
                  f"max {e['max']:.2e}, 99.9% {e['p99.9']:.2e}, mean {e['mean']:.2e} px")
            if a.official:
                res["fp64_max_diff_px"] = _max_diff(by["official-fp64"][0], ref)
                print(f"official fp64 vs gstereo fp64 (the computation itself, without float32 rounding): at most "
                      f"{res['fp64_max_diff_px']:.2e} px  [goal <= 1e-4]")
    if a.json_out:
        tmp_out = a.json_out + ".tmp"
        with open(tmp_out, "w") as f:
            json.dump(res, f, indent=1)
        os.replace(tmp_out, a.json_out)


if __name__ == "__main__":
    main()
