"""Training data: seeded crops, hints on the fly at the paper's density, resumable sampler."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from gstereo.datasets.base import StereoDataset, StereoSample
from gstereo.errors import GStereoError
from gstereo.hints import KITTI_DENSITY
from gstereo.training.data import ResumableSampler, TrainPairs, default_density


class Ramp(StereoDataset):
    """Pairs whose GT disparity encodes the pixel position (so a crop's origin can be read back)."""

    name = "ramp"

    def __init__(self, n=4, h=40, w=80, holes=False):
        super().__init__()
        self.h, self.w, self.holes = h, w, holes
        self.items = [{"name": f"r{i}"} for i in range(n)]

    def load(self, item):
        y, x = np.mgrid[0 : self.h, 0 : self.w]
        disp = (1 + y * 1000 + x).astype(np.float32)
        valid = np.ones_like(disp, bool)
        if self.holes:
            valid[: self.h // 2] = False  # KITTI-like: no GT on the upper half
            disp[~valid] = 0
        img = np.zeros((self.h, self.w, 3), np.uint8)
        return StereoSample(item["name"], img, img.copy(), disp, valid)


def test_cardinality_shapes_and_types():
    s = TrainPairs(Ramp(), crop=(16, 32), density=0.05)[0]
    assert s["left"].shape == (3, 16, 32) and s["left"].dtype == torch.float32
    assert s["disp"].shape == s["valid"].shape == s["hints"].shape == s["hint_mask"].shape == (1, 16, 32)
    assert s["valid"].dtype == torch.bool and s["hint_mask"].dtype == torch.bool


def test_feature_seeded_per_epoch_and_index():
    a, b = TrainPairs(Ramp(), (16, 32), 0.1, seed=1), TrainPairs(Ramp(), (16, 32), 0.1, seed=1)
    assert torch.equal(a[2]["disp"], b[2]["disp"]) and torch.equal(a[2]["hint_mask"], b[2]["hint_mask"])
    first = a[2]["disp"][0, 0, 0].item()
    a.set_epoch(1)
    assert a[2]["disp"][0, 0, 0].item() != first or not torch.equal(a[2]["hint_mask"], b[2]["hint_mask"])


def test_feature_a_pair_gets_its_crop_and_hints_by_name_not_position():
    full, sub = Ramp(n=4), Ramp(n=4)
    sub.items = list(reversed(sub.items))[:2]  # r3, r2: another subset and order of the same pairs
    a, b = TrainPairs(full, (16, 32), 0.1, seed=1), TrainPairs(sub, (16, 32), 0.1, seed=1)
    for i_full, i_sub in ((3, 0), (2, 1)):
        assert torch.equal(a[i_full]["disp"], b[i_sub]["disp"])
        assert torch.equal(a[i_full]["hint_mask"], b[i_sub]["hint_mask"]) and a[i_full]["hint_mask"].any()
    assert not torch.equal(a[3]["disp"], a[2]["disp"])


def test_feature_hints_are_gt_at_the_paper_density():
    ds = TrainPairs(Ramp(n=1, h=200, w=400), (200, 400), density=0.05)
    s = ds[0]
    m = s["hint_mask"]
    assert 0.04 < m.float().mean().item() < 0.06
    assert torch.equal(s["hints"][m], s["disp"][m]) and not s["hints"][~m].any()


def test_feature_kitti_density_drops_pixels_without_gt():
    assert default_density("kitti15") == KITTI_DENSITY == 0.15 and default_density("sceneflow") == 0.05
    s = TrainPairs(Ramp(n=1, h=200, w=400, holes=True), (200, 400), density=0.15)[0]
    assert not (s["hint_mask"] & ~s["valid"]).any()
    assert 0.06 < s["hint_mask"].float().mean().item() < 0.09  # 15% of the lower half


def test_feature_small_images_are_padded_without_gt():
    s = TrainPairs(Ramp(n=1, h=10, w=20), (16, 32), density=0.5)[0]
    assert s["left"].shape == (3, 16, 32)
    assert not s["valid"][0, 10:].any() and not s["valid"][0, :, 20:].any() and not s["hint_mask"][0, 10:].any()


def test_feature_no_guide_gives_no_hints():
    s = TrainPairs(Ramp(), (16, 32), density=None)[0]
    assert not s["hint_mask"].any()


def test_feature_cache_reads_once():
    class Counting(Ramp):
        reads = 0

        def load(self, item):
            Counting.reads += 1
            return super().load(item)

    ds = TrainPairs(Counting(n=2), (16, 32), cache=True)
    for _ in range(3):
        ds[0], ds[1]
    assert Counting.reads == 2


def test_feature_sampler_skips_consumed_indices():
    data = list(range(10))
    full = ResumableSampler(data, num_replicas=2, rank=1, seed=5)
    full.set_epoch(3)
    order = list(full)
    s = ResumableSampler(data, num_replicas=2, rank=1, seed=5)
    s.set_position(3, 2)
    assert len(s) == len(order) - 2 and list(s) == order[2:]
    assert len(list(s)) == len(order)  # the skip lasts one epoch


def test_exception_bad_inputs():
    with pytest.raises(GStereoError, match="crop"):
        TrainPairs(Ramp(), (0, 32))
    with pytest.raises(GStereoError, match="no pairs"):
        TrainPairs(Ramp(n=0), (16, 32))


def test_feature_photometric_augmentation_keeps_crop_and_hints():
    """Augmentation changes colours only: crops, hints and GT equal the un-augmented pairs."""
    from gstereo.datasets import create_dataset
    from gstereo.training.data import TrainPairs

    ds = create_dataset("synthetic", n=2, height=64, width=128)
    plain = TrainPairs(ds, (32, 64), 0.05, seed=3)[1]
    aug = TrainPairs(ds, (32, 64), 0.05, seed=3, augment=True)[1]
    assert set(plain) == set(aug)
    for key in plain:
        if key in ("left", "right"):
            assert plain[key].shape == aug[key].shape and not torch.equal(plain[key], aug[key])
            assert 0.0 <= float(aug[key].min()) and float(aug[key].max()) <= 1.0
        else:
            assert torch.equal(plain[key], aug[key]), key


def test_feature_vpp_paints_the_crops_and_keeps_the_original_left_as_context():
    from gstereo.vpp import VPPParams

    plain = TrainPairs(Ramp(), (16, 32), 0.1, seed=1)[2]
    s = TrainPairs(Ramp(), (16, 32), 0.1, seed=1, vpp=VPPParams(occlusion=False))[2]
    assert torch.equal(s["hint_mask"], plain["hint_mask"]) and s["hint_mask"].any()
    assert torch.equal(s["context"], plain["left"])  # the unpainted left crop
    assert not torch.equal(s["left"], plain["left"])  # Ramp's disparities (>= 1000 px) match off the right image
    assert torch.equal(s["right"], plain["right"])
    assert torch.equal(TrainPairs(Ramp(), (16, 32), 0.1, seed=1, vpp=VPPParams(occlusion=False))[2]["left"], s["left"])
    assert "context" not in plain
