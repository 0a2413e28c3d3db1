"""Named training recipes: the paper's schedules for PSMNet and iResNet, and small CPU presets.

A recipe fixes the optimiser, the learning-rate schedule, the loss, the crop and the batch;
:class:`~gstereo.training.loop.TrainConfig` names one and may override its length, batch or lr.
Every number of the paper recipes comes with the sentence (or the official code) it is taken from:
the paper is Poggi et al., CVPR 2019 (``shared/paper/guided_stereo_matching.tex``), PSMNet is
JiaRenChang/PSMNet (``main.py``, ``finetune.py``), iResNet is leonzfa/iResNet (Caffe solvers under
``models/ROB_training``); ``shared/reference/PROTOCOLS.md`` collects them.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Any, Dict, Optional, Tuple

from ..errors import GStereoError
from ..registry import Registry

RECIPES = Registry("recipe")


@dataclass(frozen=True)
class Recipe:
    """One training schedule.

    Attributes:
        lr: base learning rate of Adam; ``betas``, ``eps`` and ``weight_decay`` as in ``torch.optim.Adam``.
        epochs / steps: default length (one of them; ``steps`` wins when both are set).
        milestones: ``((at, factor), ...)``: from ``at`` on the lr is multiplied by ``factor``
            (factors compound), counted in ``unit`` (``"epoch"`` or ``"step"``).
        crop: (height, width) of the random training crops (px).
        batch_size: pairs per optimiser step (per process under DDP).
        loss: ``"smooth_l1"`` (PSMNet) or ``"l1"`` (iResNet), on every output the model returns,
            weighted by the model's ``cfg["loss_weights"]``.
        amp: mixed precision by default (bf16 autocast; CUDA fp16 with a grad scaler when
            bf16 is unsupported).
        augment: photometric augmentation of the training pairs
            (:func:`~gstereo.training.data.photometric`; the iResNet Caffe recipe's).
    """

    name: str
    description: str
    lr: float
    betas: Tuple[float, float] = (0.9, 0.999)
    eps: float = 1e-8
    weight_decay: float = 0.0
    epochs: Optional[int] = None
    steps: Optional[int] = None
    milestones: Tuple[Tuple[int, float], ...] = ()
    unit: str = "epoch"
    crop: Tuple[int, int] = (256, 512)
    batch_size: int = 3
    loss: str = "smooth_l1"
    amp: bool = False
    augment: bool = False

    def __post_init__(self) -> None:
        if self.unit not in ("epoch", "step"):
            raise GStereoError(f"recipe {self.name}: milestone unit must be 'epoch' or 'step', got {self.unit!r}")
        if self.loss not in ("smooth_l1", "l1"):
            raise GStereoError(f"recipe {self.name}: loss must be 'smooth_l1' or 'l1', got {self.loss!r}")
        if self.epochs is None and self.steps is None:
            raise GStereoError(f"recipe {self.name}: give epochs or steps")

    def lr_factor(self, step: int, steps_per_epoch: int) -> float:
        """Multiplier of the base lr at optimiser step ``step`` (0-based)."""
        pos = step if self.unit == "step" else step // max(1, steps_per_epoch)
        f = 1.0
        for at, factor in self.milestones:
            if pos >= at:
                f *= factor
        return f

    def to_dict(self) -> Dict[str, Any]:
        return asdict(self)


def _add(recipe: Recipe) -> None:
    RECIPES.register(recipe.name, recipe.description)(lambda: recipe)


# Paper Sec. 4.1: "Both networks were pre-trained on synthetic data following authors' instructions:
# 10 epochs for PSMNet and 650k iterations for iResNet. The only difference was the batch size of 3 used
# for PSMNet since it is the largest fitting in a single Titan Xp GPU". PSMNet main.py: Adam lr 0.001,
# betas (0.9, 0.999), --epochs 10, random crops 256x512, smooth-L1 0.5/0.7/1.0 (official batch 12).
_add(Recipe(
    "psmnet-sceneflow",
    "PSMNet on SceneFlow: Adam 1e-3 (0.9, 0.999), 10 epochs, crop 256x512, smooth-L1 0.5/0.7/1.0, batch 3",
    lr=1e-3, epochs=10, crop=(256, 512), batch_size=3, loss="smooth_l1",
))
# Paper Sec. 4.1: "Fine-tuning on realistic datasets was carried out following the guidelines from the
# original works". PSMNet finetune.py: --epochs 300, "if epoch <= 200: lr = 0.001 else: lr = 0.0001"
# (1-based epochs: 1e-4 from the 201st on), crops 256x512; batch 3 as in the paper's pre-training.
_add(Recipe(
    "psmnet-kitti-ft",
    "PSMNet KITTI fine-tune: Adam 1e-3 for 200 epochs then 1e-4, 300 epochs, crop 256x512, batch 3",
    lr=1e-3, epochs=300, milestones=((200, 0.1),), unit="epoch", crop=(256, 512), batch_size=3,
))
# iResNet solver_rob_stage_one.prototxt (the published solver; the CVPR one is not public): ADAM,
# base_lr 4e-5, multistep gamma 0.5 at stepvalue 80000 and 130000, momentum 0.9, momentum2 0.999,
# delta (Adam's eps) 1e-4, weight_decay 0.0004; RandomCrop 350x694 (README); L1 losses. Length: the
# paper's "650k iterations for iResNet". Batch: not stated by the paper for iResNet; 3 as for PSMNet.
_add(Recipe(
    "iresnet-sceneflow",
    "iResNet (Caffe schedule): Adam 4e-5 halved at 80k and 130k iterations, wd 4e-4, L1, crop 350x694, 650k iterations",
    lr=4e-5, eps=1e-4, weight_decay=4e-4, steps=650_000, milestones=((80_000, 0.5), (130_000, 0.5)), unit="step",
    crop=(350, 694), batch_size=3, loss="l1", augment=True,
))
# iResNet's KITTI fine-tuning schedule is not in its repository; its real-data fine-tuning solver
# solver_rob_stage_two.prototxt gives base_lr 2e-5, gamma 0.5 at stepvalue 20000 and 80000, the same
# Adam settings and crops. Length: the paper's fine-tuning of the baselines, "about 300 epochs" (Sec. 4.3).
_add(Recipe(
    "iresnet-kitti-ft",
    "iResNet fine-tune (Caffe stage-two solver): Adam 2e-5 halved at 20k and 80k iterations, wd 4e-4, L1, crop 350x694, 300 epochs",
    lr=2e-5, eps=1e-4, weight_decay=4e-4, epochs=300, milestones=((20_000, 0.5), (80_000, 0.5)), unit="step",
    crop=(350, 694), batch_size=3, loss="l1", augment=True,
))
# RAFT-Stereo README (SceneFlow): --batch_size 8 --num_steps 200000 --mixed_precision; train_stereo.py:
# lr 2e-4, wdecay 1e-5, image_size 320x720, L1 on every iteration weighted gamma^(n-1-i) (the model's
# loss_weights). Its AdamW + one-cycle schedule is approximated by Adam with weight decay, constant lr.
_add(Recipe(
    "raft-sceneflow",
    "RAFT-Stereo on SceneFlow (approx.): Adam 2e-4, wd 1e-5, 200k steps, crop 320x720, batch 8, L1 sequence loss, amp",
    lr=2e-4, weight_decay=1e-5, steps=200_000, crop=(320, 720), batch_size=8, loss="l1", amp=True,
))
_add(Recipe(
    "cpu-tiny",
    "CPU preset for -tiny PSMNet: Adam 1e-3, smooth-L1, crop 128x256, batch 4, 400 steps, bf16",
    lr=1e-3, steps=400, crop=(128, 256), batch_size=4, loss="smooth_l1", amp=True,
))
_add(Recipe(
    "cpu-tiny-iresnet",
    "CPU preset for -tiny iResNet: Adam 1e-3, L1, crop 128x256, batch 4, 400 steps, bf16, photometric augmentation",
    lr=1e-3, steps=400, crop=(128, 256), batch_size=4, loss="l1", amp=True, augment=True,
))
_add(Recipe(
    "cpu-tiny-ft",
    "CPU fine-tune preset: Adam 1e-4, smooth-L1, crop 128x256, batch 4, 200 steps, bf16",
    lr=1e-4, steps=200, crop=(128, 256), batch_size=4, loss="smooth_l1", amp=True,
))


def get_recipe(name: str) -> Recipe:
    """The recipe registered under ``name`` ("did you mean" on a typo)."""
    return RECIPES.create(name)


def list_recipes() -> list:
    return RECIPES.names()
