"""RAFT-Stereo against the official code: the same random weights, an input whose sides are not multiples of 32.

The reference (princeton-vl/RAFT-Stereo, a checkout outside this tree) is run as its ``demo.py`` runs it:
``InputPadder(divis_by=32)`` (centred, replicating the border), ``model(image1, image2, iters, test_mode=True)``,
``padder.unpad(flow_up)``, disparity = -flow. gstereo's ``raft-stereo`` loads the same weights in the
released layout and is run with each of its padding modes; the script prints the largest and mean
disparity difference of each against the reference.

    python benchmarks/bench_raft_reference.py --ref /path/to/RAFT-Stereo [--size 120x250] [--iters 4]
    python benchmarks/bench_raft_reference.py --ref ... --size 40x72 --iters 2 --write tests/data/raft_reference_40x72.npz

``--write`` stores the input and the reference's output for ``tests/networks/test_raft_stereo.py``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

from gstereo.networks import create_model
from gstereo.networks.checkpoints import load_checkpoint


def released_weights(model: torch.nn.Module, seed: int = 1) -> dict:
    """Seeded random weights in the released files' layout (``module.`` keys; aliases keep one value)."""
    torch.manual_seed(seed)
    sd, by_storage = {}, {}
    for k, v in model.state_dict().items():
        if v.data_ptr() not in by_storage:
            if not v.is_floating_point():
                w = v.clone()
            elif k.endswith("running_var"):
                w = 1.0 + torch.rand_like(v)
            else:
                w = 0.05 * torch.randn_like(v)
            by_storage[v.data_ptr()] = w
        sd["module." + k] = by_storage[v.data_ptr()]
    return sd


def reference_disparity(ref: Path, weights: dict, left: np.ndarray, right: np.ndarray, iters: int) -> np.ndarray:
    """(H, W, 3) uint8 images -> (H, W) disparity of the official demo pipeline."""
    sys.path[:0] = [str(ref), str(ref / "core")]
    try:
        import opt_einsum  # noqa: F401  (the reference's dependency)
    except ImportError:  # its contract() of two operands is an einsum
        import types

        sys.modules["opt_einsum"] = types.SimpleNamespace(contract=torch.einsum)
    from core.raft_stereo import RAFTStereo  # noqa: E402  (the reference checkout)
    from core.utils.utils import InputPadder  # noqa: E402

    args = argparse.Namespace(hidden_dims=[128] * 3, corr_implementation="reg", shared_backbone=False, corr_levels=4,
                              corr_radius=4, n_downsample=2, context_norm="batch", slow_fast_gru=False,
                              n_gru_layers=3, mixed_precision=False)
    net = torch.nn.DataParallel(RAFTStereo(args))
    net.load_state_dict(weights)
    net = net.module.eval()
    im1 = torch.from_numpy(left).permute(2, 0, 1).float()[None]
    im2 = torch.from_numpy(right).permute(2, 0, 1).float()[None]
    padder = InputPadder(im1.shape, divis_by=32)
    im1, im2 = padder.pad(im1, im2)
    with torch.no_grad():
        _, flow = net(im1, im2, iters=iters, test_mode=True)
    return -padder.unpad(flow)[0, 0].numpy()


def gstereo_disparity(weights: dict, left: np.ndarray, right: np.ndarray, iters: int, pad: str, tmp: Path) -> np.ndarray:
    net = create_model("raft-stereo", iters=iters, pad=pad)
    torch.save(weights, tmp)
    load_checkpoint(net, tmp)
    net.eval()
    to = lambda a: torch.from_numpy(a).permute(2, 0, 1).float()[None] / 255.0  # noqa: E731
    with torch.no_grad():
        return net(to(left), to(right))[0, 0].numpy()


def inputs(size, noise: bool = False, seed: int = 0):
    """A centred KITTI 2015 crop when ../shared/data has one (and not ``noise``), else seeded noise;
    (H, W, 3) uint8 left, right and what it is."""
    h, w = size
    root = Path(__file__).resolve().parents[2] / "shared" / "data" / "kitti2015" / "training"
    left_p = sorted((root / "image_2").glob("*_10.png"))
    if left_p and not noise:
        import cv2

        l_img = cv2.imread(str(left_p[0]))[..., ::-1]
        r_img = cv2.imread(str(root / "image_3" / left_p[0].name))[..., ::-1]
        y0, x0 = (l_img.shape[0] - h) // 2, (l_img.shape[1] - w) // 2
        return np.ascontiguousarray(l_img[y0:y0 + h, x0:x0 + w]), np.ascontiguousarray(r_img[y0:y0 + h, x0:x0 + w]), left_p[0].name
    rng = np.random.default_rng(seed)
    left = rng.integers(0, 256, (h, w, 3), dtype=np.uint8)
    return left, np.roll(left, -3, axis=1), "noise"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--ref", type=Path, required=True, help="a checkout of princeton-vl/RAFT-Stereo")
    ap.add_argument("--size", default="120x250", help="HxW of the input (not multiples of 32)")
    ap.add_argument("--iters", type=int, default=4)
    ap.add_argument("--noise", action="store_true", help="seeded noise instead of a KITTI crop")
    ap.add_argument("--write", type=Path, help="store input and reference output (.npz) for the test")
    a = ap.parse_args()
    size = tuple(int(x) for x in a.size.lower().split("x"))
    left, right, what = inputs(size, noise=a.noise)
    weights = released_weights(create_model("raft-stereo"))
    ref = reference_disparity(a.ref, weights, left, right, a.iters)
    tmp = Path("/tmp/gstereo_bench_raft.pth")
    print(f"input {what} {size[0]}x{size[1]}, iters {a.iters}; disparity difference to the reference (px):")
    for pad in ("centred", "bottom_right"):
        d = np.abs(gstereo_disparity(weights, left, right, a.iters, pad, tmp) - ref)
        print(f"  pad={pad:12s} max {d.max():.3g}  mean {d.mean():.3g}  >1 px {100 * (d > 1).mean():.2f}%")
    tmp.unlink(missing_ok=True)
    if a.write:
        np.savez_compressed(a.write, left=left, right=right, disparity=ref.astype(np.float32), iters=a.iters)
        print(f"wrote {a.write}")


if __name__ == "__main__":
    main()
