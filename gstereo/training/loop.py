"""The train loop: ``train(TrainConfig(...)) -> checkpoint path``, what ``gstereo train`` calls.

One process or many (``torchrun``: DistributedDataParallel + DistributedSampler). The checkpoint
``<out>/checkpoint.pt`` holds the weights (``state_dict``, loadable like any gstereo checkpoint)
with the model name and cfg, the guide mode, the recipe, the data, the metrics, and everything a
resume needs: optimizer, scheduler, grad scaler, epoch / step / position inside the epoch, and the
RNG states. Crops and hints depend only on ``(seed, dataset, pair name, epoch)``, so N steps straight
and N/2 + resume N/2 give the same weights. A batch without a pixel of valid GT is skipped (counted
in the metrics); a whole epoch of them stops the run with an error. Scalars go to
``<out>/train_log.csv`` (and TensorBoard when installed) every ``log_every`` steps.
"""

from __future__ import annotations

import contextlib
import math
import random
import time
from dataclasses import asdict, dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple, Union

import numpy as np
import torch
from torch.utils.data import DataLoader

from .. import __version__, interrupt
from ..atomic import atomic_write_bytes
from ..errors import GStereoError
from ..networks import shipped
from ..networks.checkpoints import load_checkpoint, load_state, save_checkpoint, to_bytes
from ..records import code_version
from ..precision import bf16_native
from . import distributed as D
from .data import ResumableSampler, TrainPairs, default_density
from .logs import ScalarLog
from .losses import disparity_loss, epe, loss_mask
from .recipes import Recipe, get_recipe

GUIDES = ("none", "train")
CHECKPOINT = "checkpoint.pt"
PLAIN_LINE_S = 30.0  # off a terminal, a progress line at least this often
FIRST_STEPS = 10  # the loss of each of the first steps is kept in the checkpoint (a reproducibility check)
# on_step(step, total_steps, loss, epe px, pairs/s): a caller's progress display (the experiment runner)
StepFn = Callable[[int, int, float, float, float], None]
# Keys of TrainConfig that must match to resume a run (the rest may change: length, time cap...).
_RESUME_KEYS = ("model", "model_kwargs", "dataset", "data_root", "split", "dataset_kwargs", "recipe",
                "guide", "density", "k", "c", "init", "batch_size", "lr", "crop", "seed", "guidance", "vpp")
# Values of resume keys added later, for checkpoints saved before them.
_RESUME_DEFAULTS: Dict[str, Any] = {"guidance": "modulation", "vpp": {}}


@dataclass
class TrainConfig:
    """Everything that defines a training run.

    ``guide``: ``"none"`` (plain network) or ``"train"`` (hints sampled from GT on the fly at
    ``density`` of the image, pixels without GT dropped; ``None`` = the paper's 5%, KITTI 15%),
    modulating with ``k``, ``c`` (full-resolution px). ``init``: checkpoint whose weights start the
    run (fine-tuning). ``epochs`` / ``steps`` / ``batch_size`` / ``lr`` / ``crop`` override the
    recipe (``crop``: (H, W) or ``"HxW"``); ``max_minutes`` stops (and saves) early. ``amp`` ``None`` = the recipe's default, where
    bf16 is native (:func:`gstereo.precision.bf16_native`; float32 on CPUs that emulate it).
    ``resume``: continue ``<out>/checkpoint.pt`` when it exists (a finished run returns at once).
    ``save_every``: steps between checkpoints (0: only at the end). ``threads``: torch CPU threads.
    ``guidance``: ``modulation`` (the hints modulate the network's volume, -gd-tr) or ``vpp`` (they
    are painted into the crops, :mod:`gstereo.vpp` with the ``vpp`` options, -vpp-tr; needs ``guide``
    ``train``).
    ``log_every``: steps between scalar rows (CSV, TensorBoard, plain lines off a terminal; ``None``:
    about 20 per run, at most every 10 steps). ``progress``: the trainer's own bar / lines.
    ``cache``: keep pairs in memory after their first read (``None``: only for ``synthetic``,
    whose pairs are rendered, not read).
    """

    model: str = "psmnet-tiny"
    dataset: str = "synthetic"
    data_root: Optional[str] = None
    split: Optional[str] = None
    dataset_kwargs: Dict[str, Any] = field(default_factory=dict)
    model_kwargs: Dict[str, Any] = field(default_factory=dict)
    recipe: str = "cpu-tiny"
    guide: str = "none"
    density: Optional[float] = None
    k: float = 10.0
    c: float = 1.0
    guidance: str = "modulation"
    vpp: Dict[str, Any] = field(default_factory=dict)
    init: Optional[str] = None
    out: str = "runs/train"
    epochs: Optional[int] = None
    steps: Optional[int] = None
    max_minutes: Optional[float] = None
    batch_size: Optional[int] = None
    lr: Optional[float] = None
    crop: Union[Tuple[int, int], str, None] = None
    seed: int = 0
    device: str = "cpu"
    amp: Optional[bool] = None
    resume: bool = False
    num_workers: int = 0
    cache: Optional[bool] = None
    save_every: int = 100
    threads: Optional[int] = None
    log_every: Optional[int] = None
    progress: bool = True

    def __post_init__(self) -> None:
        """Every rule of a training's options, for the CLI, the experiments file and Python alike."""
        if self.guide not in GUIDES:
            raise GStereoError(f"--guide must be one of {', '.join(GUIDES)} for training, got {self.guide!r}")
        if self.density is not None and not 0.0 < self.density <= 1.0:
            raise GStereoError(f"hint density must be in (0, 1], got {self.density}")
        from ..vpp import check_guidance

        check_guidance(self.guidance)
        if self.guidance == "vpp" and self.guide != "train":
            raise GStereoError("--guidance vpp in training paints hints into the crops: it needs --guide train")
        if self.guidance != "vpp" and self.vpp:
            raise GStereoError(f"VPP options {sorted(self.vpp)} given with --guidance modulation")
        for key in ("epochs", "steps", "batch_size", "log_every", "lr", "max_minutes", "k", "c"):
            v = getattr(self, key)
            if v is not None and not (isinstance(v, (int, float)) and not isinstance(v, bool) and v > 0):
                raise GStereoError(f"--{key.replace('_', '-')} must be > 0, got {v}")
        if isinstance(self.crop, str):
            h, sep, w = self.crop.lower().partition("x")
            if not sep or not h.isdigit() or not w.isdigit():
                raise GStereoError(f"--crop takes HxW with positive sizes, e.g. 256x512, got {self.crop!r}")
            self.crop = (int(h), int(w))
        if self.crop is not None and (len(self.crop) != 2 or min(self.crop) < 1):
            raise GStereoError(f"--crop takes HxW with positive sizes, e.g. 256x512, got {self.crop!r}")

    def to_dict(self) -> Dict[str, Any]:
        d = asdict(self)
        d["crop"] = list(self.crop) if self.crop is not None else None
        return d


def train(cfg: TrainConfig, on_step: Optional[StepFn] = None) -> Path:
    """Train (or resume, or return a finished run) and return the path of its checkpoint.

    ``on_step`` is called after every optimiser step (rank 0), for a caller's own progress display.
    """
    trainer = Trainer(cfg)
    try:
        return trainer.fit(on_step)
    except ValueError as e:  # BatchNorm in train mode on a single value per channel
        if "Expected more than 1 value per channel" not in str(e):
            raise
        raise GStereoError(f"--batch-size {cfg.batch_size or 'of the recipe'} is too small for {cfg.model} at this "
                           "crop: one of its BatchNorm layers sees a single value per channel; use --batch-size 2 or "
                           "more, or a larger --crop") from None
    finally:
        D.cleanup(trainer.info)


def summary(path: Path) -> str:
    """One line on a training's checkpoint: step, loss, train EPE, time, speed, whether it finished."""
    from ..networks.checkpoints import load_state

    st = load_state(path)
    m = st["metrics"]
    return (f"{path}: step {st['step']}/{st['total_steps']} (epoch {st['epoch']}), loss {m['loss']:.4f}, "
            f"train EPE {m['epe']:.3f} px, {m['seconds']:.0f} s, {m['pairs_per_s']:.2f} pairs/s"
            + ("" if st["finished"] else " -- stopped early: --resume continues it"))


TRAINING_STATE = ("optimizer", "scheduler", "scaler", "rng")  # what only continuing a training needs


def drop_training_state(path: Path) -> Path:
    """Rewrite a finished checkpoint without :data:`TRAINING_STATE` (Adam's moments are two thirds of the
    file): it is still evaluated, fine-tuned from and returned at once by a resume, but a longer run can no
    longer continue it. The experiment runner does this once a training is done: a matrix training's
    length is in its id, so it is never continued. An unfinished checkpoint is left as it is."""
    st = load_state(path)
    if st.get("finished") and any(k in st for k in TRAINING_STATE):
        atomic_write_bytes(Path(path), to_bytes({k: v for k, v in st.items() if k not in TRAINING_STATE}))
    return Path(path)


def model_maxdisp(model: torch.nn.Module, name: str) -> int:
    """The search range of a network: ``cfg["maxdisp"]`` (or ``cfg["max_disp"]``), px."""
    mcfg = getattr(model, "cfg", None)
    if isinstance(mcfg, dict):
        for key in ("maxdisp", "max_disp"):
            if mcfg.get(key):
                return int(mcfg[key])
    raise GStereoError(f"model {name} has no cfg['maxdisp']")


def _rng_state() -> Dict[str, Any]:
    st = {"torch": torch.get_rng_state(), "numpy": np.random.get_state(), "python": random.getstate()}
    if torch.cuda.is_available():
        st["cuda"] = torch.cuda.get_rng_state_all()
    return st


def _set_rng_state(st: Dict[str, Any]) -> None:
    torch.set_rng_state(st["torch"])
    np.random.set_state(st["numpy"])
    random.setstate(st["python"])
    if "cuda" in st and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(st["cuda"])


class Trainer:
    """Builds model, data, optimiser and schedule from a :class:`TrainConfig`; :meth:`fit` trains.

    ``model`` and ``dataset`` may be passed in (tests, custom data); otherwise they are created
    by name (``gstereo.networks.create_model``, ``gstereo.datasets.create_dataset``).
    """

    def __init__(self, cfg: TrainConfig, model: Optional[torch.nn.Module] = None, dataset: Any = None) -> None:
        from ..vpp import VPPParams

        vpp = VPPParams.from_dict(cfg.vpp) if cfg.guidance == "vpp" else None
        self.cfg = cfg
        self.recipe: Recipe = get_recipe(cfg.recipe)
        if cfg.threads:
            torch.set_num_threads(cfg.threads)
        self.info = D.setup(cfg.device)
        self.out = Path(cfg.out)
        self.ckpt_path = self.out / CHECKPOINT
        self._seed_all(cfg.seed)

        if model is None:
            from ..networks import create_model

            model = create_model(cfg.model, **cfg.model_kwargs)
        self.net = model
        self.maxdisp = float(model_maxdisp(model, cfg.model))
        self.init_info: Optional[Dict[str, Any]] = None
        if cfg.init:
            self._load_init(cfg.init)
        self.net.to(self.info.device)

        if dataset is None:
            from ..datasets import create_dataset

            dataset = create_dataset(cfg.dataset, root=cfg.data_root, split=cfg.split, **cfg.dataset_kwargs)
        self.dataset = dataset
        self.density = (cfg.density or default_density(cfg.dataset)) if cfg.guide == "train" else None
        self.crop = tuple(cfg.crop) if cfg.crop else tuple(self.recipe.crop)
        cache = cfg.dataset == "synthetic" if cfg.cache is None else cfg.cache
        self.pairs = TrainPairs(dataset, self.crop, self.density, seed=cfg.seed, cache=cache,
                                augment=self.recipe.augment, vpp=vpp)
        self.sampler = ResumableSampler(self.pairs, self.info.world_size, self.info.rank, seed=cfg.seed)
        self.batch = cfg.batch_size or self.recipe.batch_size
        self.steps_per_epoch = self.sampler.num_samples // self.batch
        if self.steps_per_epoch == 0:
            raise GStereoError(
                f"{len(dataset)} pairs over {self.info.world_size} process(es) give fewer than one batch "
                f"of {self.batch}: lower --batch-size"
            )
        self.total_steps = self._total_steps()

        lr = cfg.lr or self.recipe.lr
        self.opt = torch.optim.Adam(self.net.parameters(), lr=lr, betas=self.recipe.betas, eps=self.recipe.eps,
                                    weight_decay=self.recipe.weight_decay)
        spe = self.steps_per_epoch
        self.sched = torch.optim.lr_scheduler.LambdaLR(self.opt, lambda s: self.recipe.lr_factor(s, spe))
        self.amp = self.recipe.amp if cfg.amp is None else cfg.amp
        self.amp_dtype = self._amp_dtype()
        self.scaler = torch.amp.GradScaler("cuda", enabled=self.amp and self.amp_dtype == torch.float16)
        self.model = self.net
        if self.info.distributed:
            from torch.nn.parallel import DistributedDataParallel as DDP

            ids = [self.info.device.index] if self.info.device.type == "cuda" else None
            self.model = DDP(self.net, device_ids=ids)

        self.step = self.epoch = self.pos = 0
        self.skipped = 0  # batches without valid GT, over the whole run
        self.seconds = 0.0
        self.history: List[Dict[str, float]] = []
        self.first_losses: List[float] = []  # the loss of each of the first FIRST_STEPS steps
        self.metrics: Dict[str, float] = {}
        if self.ckpt_path.exists():
            if not cfg.resume:
                raise GStereoError(f"{self.ckpt_path} exists: leave out --no-resume to continue it, or give another --out")
            self._resume()

    # -- setup helpers -------------------------------------------------------------------------
    @staticmethod
    def _seed_all(seed: int) -> None:
        random.seed(seed)
        np.random.seed(seed % 2**32)
        torch.manual_seed(seed)

    def _total_steps(self) -> int:
        c, r = self.cfg, self.recipe
        if c.steps:
            return c.steps
        if c.epochs:
            return c.epochs * self.steps_per_epoch
        return r.steps if r.steps else r.epochs * self.steps_per_epoch

    def _amp_dtype(self) -> Optional[torch.dtype]:
        if self.amp and self.cfg.amp is None and not bf16_native(str(self.info.device)):
            self.amp = False  # the recipe's bf16 default, on a CPU that only emulates bf16 (much slower)
        if not self.amp:
            return None
        if self.info.device.type == "cuda" and not torch.cuda.is_bf16_supported():
            return torch.float16
        return torch.bfloat16

    def _load_init(self, path: str) -> None:
        self.init_info = load_checkpoint(self.net, shipped.resolve(path)[0])

    def _resume(self) -> None:
        st = load_state(self.ckpt_path)
        saved = st.get("train_config", {})
        mine = self.cfg.to_dict()
        diff = [k for k in _RESUME_KEYS if saved.get(k, _RESUME_DEFAULTS.get(k)) != mine.get(k)]
        if diff:
            raise GStereoError(
                f"cannot resume {self.ckpt_path}: it was trained with different "
                + ", ".join(f"{k} ({saved.get(k)!r} != {mine.get(k)!r})" for k in diff)
            )
        self.net.load_state_dict(st["state_dict"])
        kept = "optimizer" in st  # see drop_training_state
        if not kept and not (st.get("finished") and st["step"] >= self.total_steps):
            raise GStereoError(f"cannot continue {self.ckpt_path} past step {st['step']}: it was kept without its "
                               "optimizer state once finished (a matrix training); give another --out to train again")
        if kept:
            self.opt.load_state_dict(st["optimizer"])
            self.sched.load_state_dict(st["scheduler"])
            self.scaler.load_state_dict(st["scaler"])
        self.step, self.epoch, self.pos = st["step"], st["epoch"], st["position"]
        self.seconds = st["metrics"].get("seconds", 0.0)
        self.skipped = int(st["metrics"].get("skipped_batches", 0))
        self.history = list(st["metrics"].get("history", []))
        self.first_losses = list(st["metrics"].get("first_losses", []))
        self.metrics = dict(st["metrics"])
        if kept:
            _set_rng_state(st["rng"])

    # -- training --------------------------------------------------------------------------------
    def train_step(self, batch: Dict[str, torch.Tensor]) -> Optional[Tuple[float, float]]:
        """One optimiser step on a batch; returns (loss, EPE px of the final output), or None (no
        step) when no pixel of the batch has valid GT on any rank."""
        dev = self.info.device
        b = {k: v.to(dev, non_blocking=True) for k, v in batch.items()}
        if not D.any_rank(bool(loss_mask(b["disp"], b["valid"], self.maxdisp).any()), self.info):
            return None
        kw = {}
        if self.cfg.guide == "train" and self.cfg.guidance == "vpp":  # hints are in the painted crops
            kw = {"context": b["context"]} if getattr(self.net, "context_from_original", False) else {}
        elif self.cfg.guide == "train":
            kw = dict(hints=b["hints"], valid=b["hint_mask"].float(), k=self.cfg.k, c=self.cfg.c)
        self.model.train()
        with torch.autocast(dev.type, dtype=self.amp_dtype or torch.float32, enabled=self.amp):
            preds = self.model(b["left"], b["right"], **kw)
        preds = list(preds) if isinstance(preds, (list, tuple)) else [preds]
        weights = self.net.cfg.get("loss_weights") or [1.0] * len(preds)
        loss, _ = disparity_loss(preds, b["disp"], b["valid"], weights, self.maxdisp, self.recipe.loss)
        value = float(loss.detach())
        if not math.isfinite(value):
            raise GStereoError(f"loss became {value} at step {self.step}: lower --lr or disable --amp")
        self.opt.zero_grad(set_to_none=True)
        self.scaler.scale(loss).backward()
        self.scaler.step(self.opt)
        self.scaler.update()
        self.sched.step()
        return value, epe(preds[-1], b["disp"], b["valid"], self.maxdisp)

    def _time_up(self, t0: float) -> bool:
        if self.cfg.max_minutes is None:
            return False
        return D.any_rank(time.monotonic() - t0 >= 60.0 * self.cfg.max_minutes, self.info)

    def fit(self, on_step: Optional[StepFn] = None) -> Path:
        """Train until ``total_steps`` or the time cap; checkpoint on the way; return its path."""
        if self.info.is_main:
            self.out.mkdir(parents=True, exist_ok=True)
        if self.step >= self.total_steps:
            return self.ckpt_path
        t0, start = time.monotonic(), self.step
        log_every = self.cfg.log_every or max(1, min(10, self.total_steps // 20))
        window: List[Tuple[float, float]] = []
        bar = _Bar(self.info.is_main and self.cfg.progress, self.total_steps, self.step, self._title())
        log = ScalarLog(self.out, self.step) if self.info.is_main else None
        stopped, empty_run = False, 0  # empty_run: batches in a row without valid GT
        # DDP: an interrupt (SIGTERM, SLURM's USR2) reaches each rank at its own moment; raised there, one rank
        # would wait in a collective the others never enter. Held for the whole loop instead, and the ranks
        # stop together at the first step boundary where any of them has one.
        together = interrupt.critical() if self.info.distributed else contextlib.nullcontext()
        try:
            with bar, together:
                while self.step < self.total_steps and not stopped:
                    self.sampler.set_position(self.epoch, self.pos * self.batch)
                    self.pairs.set_epoch(self.epoch)
                    loader = DataLoader(self.pairs, batch_size=self.batch, sampler=self.sampler, drop_last=True,
                                        num_workers=self.cfg.num_workers,
                                        pin_memory=self.info.device.type == "cuda")
                    for batch in loader:
                        with interrupt.critical():  # an interrupt lands between steps: the state saved is one step's end
                            out = self.train_step(batch)
                            self.pos += 1
                            if self.pos >= self.steps_per_epoch:
                                self.epoch, self.pos = self.epoch + 1, 0
                            if out is not None:
                                self.step += 1
                                if self.step <= FIRST_STEPS:
                                    self.first_losses.append(out[0])
                        if self.info.distributed and D.any_rank(interrupt.pending(), self.info):
                            raise KeyboardInterrupt
                        if out is None:
                            self.skipped += 1
                            empty_run += 1
                            if empty_run >= self.steps_per_epoch:
                                raise GStereoError(
                                    f"{self.cfg.dataset}: no batch of a whole epoch ({empty_run} batches) has a pixel "
                                    f"of valid GT in (0, {self.maxdisp:g}) px: nothing to train on (check the GT "
                                    f"files, --data-opt and the network's max disparity)")
                            continue
                        empty_run = 0
                        loss, err = out
                        window.append((loss, err))
                        now = time.monotonic()
                        rate = (self.step - start) * self.batch * self.info.world_size / max(now - t0, 1e-9)
                        bar.update(self.step, loss, err, rate)
                        if on_step is not None and self.info.is_main:
                            on_step(self.step, self.total_steps, loss, err, rate)
                        if self.step % log_every == 0 or self.step == self.total_steps:
                            self._log(window, now - t0, start, log)
                            bar.line(self.step, self.history[-1])
                            window = []
                        if self.cfg.save_every and self.step % self.cfg.save_every == 0:
                            self.save(now - t0, finished=False)
                        if self.step >= self.total_steps or self._time_up(t0):
                            stopped = True
                            break
            if window:
                self._log(window, time.monotonic() - t0, start, log)
        except KeyboardInterrupt:
            self.save(time.monotonic() - t0, finished=False)
            raise
        finally:
            if log is not None:
                log.close()
        self.save(time.monotonic() - t0, finished=self.step >= self.total_steps)
        return self.ckpt_path

    def _title(self) -> str:
        g = f"guided {self.density:.0%}" if self.density else "unguided"
        return f"{self.cfg.model} {self.cfg.dataset} {self.cfg.recipe} ({g})"

    def _log(self, window: List[Tuple[float, float]], elapsed: float, start: int, log: Optional[ScalarLog]) -> None:
        """Mean loss / EPE of the steps since the last row -> ``history`` and the scalar log."""
        loss = float(np.mean([w[0] for w in window]))
        err = float(np.mean([w[1] for w in window]))
        t = D.all_reduce_mean(torch.tensor([loss, err], dtype=torch.float64), self.info)
        self.history.append({"step": self.step, "loss": float(t[0]), "epe": float(t[1]),
                             "seconds": round(self.seconds + elapsed, 2)})
        if log is not None:
            sps = (self.step - start) / elapsed if elapsed > 0 else None
            log.write(dict(self.history[-1], epoch=self.epoch, lr=self.opt.param_groups[0]["lr"], steps_per_s=sps,
                           pairs_per_s=sps * self.batch * self.info.world_size if sps else None,
                           skipped_batches=self.skipped))

    def save(self, elapsed: float, finished: bool) -> None:
        """Write ``<out>/checkpoint.pt`` atomically (rank 0 only; other ranks wait)."""
        if self.info.is_main:
            seconds = self.seconds + elapsed
            last = self.history[-1] if self.history else {}
            self.metrics = {
                "loss": last.get("loss"), "epe": last.get("epe"), "seconds": seconds,
                "steps_per_s": self.step / seconds if seconds > 0 else None,
                "pairs_per_s": self.step * self.batch * self.info.world_size / seconds if seconds > 0 else None,
                "skipped_batches": self.skipped,
                "history": self.history,
                "first_losses": self.first_losses,
            }
            state = {
                "model_name": self.cfg.model,
                "guide": self.cfg.guide,
                "hints": {"density": self.density, "of": "image", "k": self.cfg.k, "c": self.cfg.c}
                if self.density else None,
                "recipe": self.recipe.to_dict(),
                "init": {k: self.init_info[k] for k in ("path", "sha256", "format")} if self.init_info else None,
                "data": {"dataset": self.cfg.dataset, "root": self.cfg.data_root, "split": self.cfg.split,
                         "kwargs": self.cfg.dataset_kwargs, "pairs": len(self.dataset), "crop": list(self.crop),
                         "batch_size": self.batch, "world_size": self.info.world_size},
                "train_config": self.cfg.to_dict(),
                "step": self.step, "epoch": self.epoch, "position": self.pos,
                "total_steps": self.total_steps, "steps_per_epoch": self.steps_per_epoch,
                "finished": finished,
                "amp": str(self.amp_dtype) if self.amp else None,
                "device": str(self.info.device),
                "metrics": self.metrics,
                "scheduler": self.sched.state_dict(),
                "scaler": self.scaler.state_dict(),
                "rng": _rng_state(),
                "gstereo_version": __version__, "code_version": code_version(), "torch_version": str(torch.__version__),
                "saved_at": datetime.now(timezone.utc).isoformat(timespec="seconds"),
            }
            save_checkpoint(self.ckpt_path, self.net, self.opt, **state)
        D.barrier(self.info)


class _Bar:
    """A rich progress bar with loss, EPE and throughput (rank 0); plain log lines off a terminal."""

    def __init__(self, enabled: bool, total: int, done: int, title: str) -> None:
        self.enabled, self.total, self.last = enabled, total, time.monotonic()
        self.progress = None
        if not enabled:
            return
        from rich.console import Console
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn,
                                   TimeRemainingColumn)

        self.console = Console(stderr=True)
        self.live = self.console.is_terminal
        if self.live:
            self.progress = Progress(
                TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(),
                TextColumn("loss {task.fields[loss]:.3f}  epe {task.fields[epe]:.2f}px  {task.fields[rate]:.1f} pairs/s"),
                TimeElapsedColumn(), TimeRemainingColumn(), console=self.console,
            )
            self.task = self.progress.add_task(title, total=total, completed=done, loss=float("nan"),
                                               epe=float("nan"), rate=0.0)
        else:
            self.console.print(f"training {title}: steps {done}/{total}")

    def __enter__(self) -> "_Bar":
        if self.progress is not None:
            self.progress.start()
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.progress is not None:
            self.progress.stop()

    def update(self, step: int, loss: float, err: float, rate: float) -> None:
        if self.progress is not None:
            self.progress.update(self.task, completed=step, loss=loss, epe=err, rate=rate)
        elif self.enabled and time.monotonic() - self.last >= PLAIN_LINE_S:
            self._print(f"step {step}/{self.total}: loss {loss:.4f} epe {err:.3f}px {rate:.2f} pairs/s")

    def line(self, step: int, rec: Dict[str, float]) -> None:
        """Off a terminal: one plain line per scalar row (``log_every`` steps)."""
        if self.enabled and not self.live:
            self._print(f"step {step}/{self.total}: loss {rec['loss']:.4f} epe {rec['epe']:.3f}px "
                        f"({rec['seconds']:.0f} s)")

    def _print(self, text: str) -> None:
        self.console.print(text, highlight=False)
        self.last = time.monotonic()
