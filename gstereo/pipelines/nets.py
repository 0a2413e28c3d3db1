"""Network pipelines: one per registered network (``psmnet``, ``psmnet-tiny``, ``iresnet``, ...).

``create_pipeline("psmnet", weights="pretrained_sceneflow.tar", device="cuda")`` wraps
``gstereo.networks.create_model("psmnet")`` with its checkpoint: numpy uint8 RGB in, (H, W)
float32 disparity out, under ``torch.inference_mode``, guided when hints are given. Without
weights the network is randomly initialised (seed 0) and :meth:`NetworkPipeline.describe` says so.

Settings the paper's numbers depend on are model options (``--model-opt KEY=VALUE``) and are named in
the run record: ``guide_mode`` (``nearest``, the paper's default, or ``average``; PSMNet and iResNet)
and ``align_corners`` (``demo``, the default of ``psmnet``, ``true`` or ``false``; PSMNet).
"""

from __future__ import annotations

import warnings
from typing import Any, Dict, List, Optional, Sequence, Tuple

import numpy as np
import torch

from ..errors import GStereoError
from ..networks import create_model, list_models
from ..networks.base import count_parameters
from ..networks.checkpoints import load_checkpoint
from ..precision import bf16_native
from . import PIPELINES
from .base import Pipeline

Pair = Tuple[np.ndarray, np.ndarray, Optional[np.ndarray], Optional[np.ndarray]]
INIT_SEED = 0
SETTINGS = ("guide_mode", "align_corners")  # change what trained weights compute: named in the record


def _device(name: str) -> torch.device:
    if name not in ("cpu", "cuda") and not name.startswith("cuda:"):
        raise GStereoError(f"--device must be cpu or cuda, got {name!r}")
    if name.startswith("cuda") and not torch.cuda.is_available():
        raise GStereoError("--device cuda asked but torch sees no CUDA GPU; use --device cpu")
    return torch.device(name)


def _image(x: np.ndarray, name: str) -> torch.Tensor:
    """(H, W, 3) uint8 RGB -> (3, H, W) float32 in [0, 1]."""
    if x.ndim != 3 or x.shape[2] != 3:
        raise GStereoError(f"{name} must be (H, W, 3) RGB, got shape {x.shape}")
    t = torch.from_numpy(np.ascontiguousarray(x)).permute(2, 0, 1).float()
    return t / 255.0 if x.dtype == np.uint8 else t


class NetworkPipeline(Pipeline):
    """A registered network behind the :class:`Pipeline` interface.

    Args:
        model_name: a name from :func:`gstereo.networks.list_models`.
        weights: checkpoint path (official or gstereo format); None = random initialisation.
        device: ``"cpu"`` or ``"cuda"``.
        batch_size: pairs per forward in :meth:`predict_batch`.
        search_range: the run's disparity range (px) for a network whose range is free of its weights
            (``MAXDISP_STEP``, PSMNet): it becomes ``maxdisp``, rounded up to that step, unless
            ``maxdisp`` is given (not None); other networks keep their own range.
        amp: bf16 autocast where bf16 is native (CUDA, CPUs with AMX / AVX512-BF16: see
            :func:`gstereo.precision.bf16_native`; float32 elsewhere); the guide runs in float32.
        **model_kwargs: overrides of the model's cfg (e.g. ``guide_mode="nearest"``, ``maxdisp=256``).
    """

    def __init__(
        self,
        model_name: str,
        weights: Optional[str] = None,
        device: str = "cpu",
        batch_size: int = 1,
        amp: bool = False,
        search_range: Optional[int] = None,
        **model_kwargs: Any,
    ):
        if batch_size < 1:
            raise GStereoError(f"batch_size must be >= 1, got {batch_size}")
        self.name = model_name
        self.device = _device(device)
        self.batch_size = int(batch_size)
        # bf16 where it is native; a CPU that emulates it would run many times slower than float32
        self.amp = bool(amp) and bf16_native(str(self.device))
        self.model = self._create(model_name, model_kwargs)
        step = getattr(self.model, "MAXDISP_STEP", None)
        if search_range is not None and step and model_kwargs.get("maxdisp") is None:
            want = -(-int(search_range) // step) * step
            if want != self.cfg["maxdisp"]:
                self.model = self._create(model_name, dict(model_kwargs, maxdisp=want))
        self.weights_info: Optional[Dict[str, Any]] = None
        if weights is not None:
            self.weights_info = load_checkpoint(self.model, weights)
            self._warn_if_trained_otherwise(self.weights_info.get("cfg"), model_kwargs)
        self.model.eval().to(self.device)

    @staticmethod
    def _create(model_name: str, model_kwargs: Dict[str, Any]) -> torch.nn.Module:
        with torch.random.fork_rng(devices=[]):
            torch.manual_seed(INIT_SEED)
            return create_model(model_name, **model_kwargs)

    def _warn_if_trained_otherwise(self, saved: Optional[Dict[str, Any]], given: Dict[str, Any]) -> None:
        """A gstereo checkpoint records the settings it was trained with: say when this run's
        default differs (a setting the caller gave, e.g. the resampling table's, is deliberate)."""
        for key in SETTINGS:
            if saved and key in saved and key in self.cfg and key not in given and saved[key] != self.cfg[key]:
                warnings.warn(f"{self.weights_info['path']} was trained with {key}={saved[key]!r}, this run "
                              f"uses {self.cfg[key]!r} (--model-opt {key}={saved[key]} to match)")

    @property
    def cfg(self) -> Dict[str, Any]:
        return self.model.cfg

    def _forward(self, batch: Sequence[Pair], k: float, c: float,
                 context: Optional[Sequence[np.ndarray]] = None) -> List[np.ndarray]:
        """Same-size pairs -> list of (H, W) float32; pairs without hints get an all-zero mask
        (bit-identical to no guide), so guided and unguided pairs share a batch. ``context``: the
        images a network's context encoder reads instead of the left ones (VPP, RAFT-Stereo)."""
        left = torch.stack([_image(p[0], "left") for p in batch]).to(self.device)
        right = torch.stack([_image(p[1], "right") for p in batch]).to(self.device)
        if left.shape != right.shape:
            raise GStereoError(f"left {tuple(left.shape)} and right {tuple(right.shape)} differ in size")
        guided = any(p[2] is not None and p[3] is not None for p in batch)
        hints = valid = None
        if guided:
            B, _, H, W = left.shape
            hints = torch.zeros(B, 1, H, W)
            valid = torch.zeros(B, 1, H, W)
            for i, (_, _, g, m) in enumerate(batch):
                if g is None or m is None:
                    continue
                if g.shape != (H, W) or m.shape != (H, W):
                    raise GStereoError(f"hints {g.shape} / mask {m.shape} must be (H, W) = {(H, W)}")
                m = np.asarray(m, bool)
                hints[i, 0] = torch.from_numpy(np.where(m, g, 0).astype(np.float32))
                valid[i, 0] = torch.from_numpy(m.astype(np.float32))
            hints, valid = hints.to(self.device), valid.to(self.device)
        with torch.inference_mode(), torch.autocast(self.device.type, dtype=torch.bfloat16, enabled=self.amp):
            ctx = {} if context is None else {"context": torch.stack([_image(x, "left") for x in context]).to(self.device)}
            out = self.model(left, right, hints, valid, k=k, c=c, **ctx)
        return [o[0].float().cpu().numpy() for o in out]

    @property
    def vpp_inputs(self) -> Dict[str, str]:
        return self.model.vpp_inputs

    @property
    def bytes_per_voxel(self) -> Optional[float]:
        return self.model.bytes_per_voxel

    def volume_disparities(self, max_disp: int) -> int:
        return int(self.model.cfg.get("maxdisp", max_disp))

    memory_hint = "lower --model-opt maxdisp or --batch-size, or use smaller images"

    def predict_vpp(self, left, right, vpp_left, vpp_right, max_disp=192) -> np.ndarray:
        """The painted pair through the network; a network with ``context_from_original`` (RAFT-Stereo)
        reads the original left image in its context encoder."""
        ctx = [left] if self.model.context_from_original else None
        return self._forward([(vpp_left, vpp_right, None, None)], 10.0, 1.0, ctx)[0]

    def predict(self, left, right, hints=None, hint_mask=None, k=10.0, c=1.0, max_disp=192) -> np.ndarray:
        """(H, W, 3) uint8 RGB pair (+ (H, W) hints and bool mask) -> (H, W) float32 disparity.

        The search range is the model's ``cfg["maxdisp"]``, fixed when the pipeline is created
        (``search_range`` / ``maxdisp``); ``max_disp`` here is not used.
        """
        return self._forward([(left, right, hints, hint_mask)], k, c)[0]

    def predict_batch(self, pairs: Sequence[Pair], k: float = 10.0, c: float = 1.0,
                      max_disps: Sequence[int] = ()) -> List[np.ndarray]:
        """Predict a list of ``(left, right, hints, mask)`` (hints/mask may be None), ``batch_size``
        at a time; pairs of different sizes go in separate forwards. Returns (H, W) float32 each. The
        search range is the model's (see :meth:`predict`)."""
        out: List[Optional[np.ndarray]] = [None] * len(pairs)
        by_size: Dict[Tuple[int, ...], List[int]] = {}
        for i, p in enumerate(pairs):
            by_size.setdefault(tuple(p[0].shape), []).append(i)
        for idx in by_size.values():
            for s in range(0, len(idx), self.batch_size):
                chunk = idx[s : s + self.batch_size]
                for i, d in zip(chunk, self._forward([pairs[i] for i in chunk], k, c)):
                    out[i] = d
        return out  # type: ignore[return-value]

    def describe(self) -> Dict[str, Any]:
        w = self.weights_info
        return {
            "name": self.name,
            "weights": w["path"] if w else None,
            "weights_sha256": w["sha256"] if w else None,
            "weights_format": w["format"] if w else None,
            "init": "checkpoint" if w else f"random (seed {INIT_SEED}): no --weights given",
            "cfg": {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.model.cfg.items()},
            **{key: self.cfg[key] for key in SETTINGS if key in self.cfg},
            "parameters": count_parameters(self.model),
            "device": str(self.device),
            "batch_size": self.batch_size,
            "amp": "bf16" if self.amp else None,
        }


def _register(model_name: str) -> None:
    def make(weights=None, device="cpu", batch_size=1, amp=False, search_range=None, **model_kwargs) -> NetworkPipeline:
        return NetworkPipeline(model_name, weights, device, batch_size, amp, search_range, **model_kwargs)

    make.__doc__ = f"{model_name} network (gstereo.networks) as a pipeline."
    PIPELINES.register(model_name)(make)


for _name in list_models():
    if _name not in PIPELINES:
        _register(_name)
