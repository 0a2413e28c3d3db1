"""Training data: random crops of a gstereo dataset with hints sampled from GT on the fly.

Every random choice of a sample (crop corner, hint pixels) comes from a generator seeded by
``(seed, dataset, pair name, epoch)`` (:func:`gstereo.hints.pair_seed`), so a pair looks the same
whatever the worker, the rank, a resume or its position in a subset, and differs from epoch to epoch. The sampler is PyTorch's ``DistributedSampler`` (one replica
when not distributed) that can skip the batches an interrupted epoch already used.
"""

from __future__ import annotations

from typing import Any, Dict, Iterator, Optional, Tuple

import numpy as np
import torch
from torch.utils.data import Dataset, DistributedSampler

from ..datasets.base import StereoDataset, StereoSample
from ..errors import GStereoError
from ..hints import DENSITY, KITTI_DENSITY, pair_seed, sample_from_gt


def default_density(dataset: str) -> float:
    """Training hints are drawn from the image, then the pixels without GT dropped (:mod:`gstereo.hints`'s
    KITTI rule) at the paper's density: 15% of the image for KITTI, else 5%."""
    return KITTI_DENSITY if dataset.lower().startswith("kitti") else DENSITY


def _pad_to(a: np.ndarray, h: int, w: int) -> np.ndarray:
    ph, pw = max(0, h - a.shape[0]), max(0, w - a.shape[1])
    if not ph and not pw:
        return a
    return np.pad(a, ((0, ph), (0, pw)) + ((0, 0),) * (a.ndim - 2))


def photometric(left: np.ndarray, right: np.ndarray, rng: np.random.Generator) -> Tuple[np.ndarray, np.ndarray]:
    """Caffe iResNet/DispNet ``DataAugmentation`` colour changes (means and spreads of its
    train prototxt), the same for both views except the sensor noise.

    Gamma ``exp(U(-0.6, 0.2))`` (lmult_pow), gain ``exp(U(-0.4, 0.4))`` (lmult_mult), offset
    ``U(-0.03, 0.03)`` (lmult_add), per-channel gain ``exp(N(0, 0.2))`` (col_mult), Gaussian
    noise of std ``U(0, 0.06)`` per view (noise). (h, w, 3) float [0, 1] -> same, clipped.
    """
    gamma = float(np.exp(rng.uniform(-0.6, 0.2)))
    gain = float(np.exp(rng.uniform(-0.4, 0.4))) * np.exp(rng.normal(0.0, 0.2, 3)).astype(np.float32)
    offset = float(rng.uniform(-0.03, 0.03))
    out = []
    for im in (left, right):
        im = np.power(im, gamma) * gain + offset
        im = im + rng.normal(0.0, rng.uniform(0.0, 0.06), im.shape).astype(np.float32)
        out.append(np.clip(im, 0.0, 1.0).astype(np.float32))
    return out[0], out[1]


class TrainPairs(Dataset):
    """Random ``crop`` windows of ``dataset`` as float tensors, with GT-sampled hints.

    Args:
        dataset: any :class:`~gstereo.datasets.base.StereoDataset` with GT.
        crop: (height, width) px; images smaller than that are padded bottom/right with
            zeros (padding has no GT and no hints).
        density: hint probability per image pixel (``sample_from_gt(of="image")``: pixels without
            GT are dropped); ``None`` or 0 gives no hints (all-zero ``hint_mask``).
        seed: base seed of crops and hints.
        augment: apply :func:`photometric` (colour changes and noise) to every pair.
        vpp: :class:`gstereo.vpp.VPPParams` to paint the hints into the crops (VPP training); items
            then also hold ``context``, the unpainted left crop (same augmentation as ``left``).
        cache: keep every pair in memory after its first read (small or procedural datasets,
            whose pairs are slow to render; one copy per DataLoader worker).

    Items are dicts of tensors: ``left``/``right`` (3, h, w) float in [0, 1], ``disp`` (1, h, w)
    px, ``valid`` (1, h, w) bool, ``hints`` (1, h, w) px, ``hint_mask`` (1, h, w) bool, and
    ``index`` (the dataset index).
    """

    def __init__(
        self,
        dataset: StereoDataset,
        crop: Tuple[int, int],
        density: Optional[float] = None,
        seed: int = 0,
        cache: bool = False,
        augment: bool = False,
        vpp: Optional[Any] = None,
    ) -> None:
        if len(dataset) == 0:
            raise GStereoError(f"dataset {getattr(dataset, 'name', '?')} has no pairs to train on")
        if len(crop) != 2 or min(crop) <= 0:
            raise GStereoError(f"crop must be (height, width) > 0, got {crop}")
        self.dataset = dataset
        self.crop = (int(crop[0]), int(crop[1]))
        self.density = density or 0.0
        self.seed = int(seed)
        self.augment = bool(augment)
        self.vpp = vpp
        self.epoch = 0
        self._cache: Optional[Dict[int, StereoSample]] = {} if cache else None

    def set_epoch(self, epoch: int) -> None:
        """Draw new crops and hints for ``epoch`` (call before creating the epoch's iterator)."""
        self.epoch = int(epoch)

    def __len__(self) -> int:
        return len(self.dataset)

    def __getitem__(self, i: int) -> Dict[str, torch.Tensor]:
        if self._cache is None:
            s = self.dataset[i]
        else:
            s = self._cache.get(i) or self._cache.setdefault(i, self.dataset[i])
        rng = np.random.default_rng(
            [pair_seed(self.seed, str(getattr(self.dataset, 'name', '')), s.name), self.epoch])
        ch, cw = self.crop
        left, right = _pad_to(s.left, ch, cw), _pad_to(s.right, ch, cw)
        disp = _pad_to(s.disp.astype(np.float32), ch, cw)
        valid = _pad_to(s.valid.astype(bool), ch, cw)
        H, W = disp.shape
        y0 = int(rng.integers(0, H - ch + 1))
        x0 = int(rng.integers(0, W - cw + 1))
        win = (slice(y0, y0 + ch), slice(x0, x0 + cw))
        left, right, disp, valid = left[win], right[win], disp[win], valid[win] & (disp[win] > 0)
        if self.density > 0:
            hints, mask = sample_from_gt(disp, valid, self.density, seed=int(rng.integers(2**31)), of="image")
        else:
            hints, mask = np.zeros_like(disp), np.zeros_like(valid)

        def img(a: np.ndarray) -> torch.Tensor:  # HxWx3 float [0, 1] -> 3xHxW
            return torch.from_numpy(np.ascontiguousarray(a.transpose(2, 0, 1))).float()

        context = None
        if self.vpp is not None:
            from ..vpp import paint

            context = left.astype(np.float32) / 255.0
            left, right = paint(np.ascontiguousarray(left), np.ascontiguousarray(right), hints, mask, self.vpp,
                                seed=int(rng.integers(2**63)))
        left, right = left.astype(np.float32) / 255.0, right.astype(np.float32) / 255.0
        if self.augment:  # drawn after the crop and the hints: those stay as without augmentation
            state = rng.bit_generator.state
            left, right = photometric(left, right, rng)
            if context is not None:  # the same draws: the context gets the left view's transform
                twin = np.random.default_rng()
                twin.bit_generator.state = state
                context = photometric(context, context, twin)[0]

        def plane(a: np.ndarray) -> torch.Tensor:  # HxW -> 1xHxW
            return torch.from_numpy(np.ascontiguousarray(a))[None]

        return {
            "left": img(left), "right": img(right),
            "disp": plane(disp), "valid": plane(valid),
            "hints": plane(hints.astype(np.float32)), "hint_mask": plane(mask.astype(bool)),
            "index": torch.tensor(int(i)),
            **({"context": img(context)} if context is not None else {}),
        }


class ResumableSampler(DistributedSampler):
    """``DistributedSampler`` that can start an epoch after the first ``skip`` indices of its
    rank's share (the batches an interrupted run already consumed). ``skip`` lasts one epoch."""

    def __init__(self, dataset: Dataset, num_replicas: int, rank: int, seed: int, shuffle: bool = True):
        super().__init__(dataset, num_replicas=num_replicas, rank=rank, shuffle=shuffle, seed=seed, drop_last=False)
        self.skip = 0

    def set_position(self, epoch: int, skip: int) -> None:
        self.set_epoch(epoch)
        self.skip = int(skip)

    def __iter__(self) -> Iterator[int]:
        idx = list(super().__iter__())[self.skip:]
        self.skip = 0
        return iter(idx)

    def __len__(self) -> int:
        return max(0, self.num_samples - self.skip)
