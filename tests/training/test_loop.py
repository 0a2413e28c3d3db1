"""The train loop on a tiny stand-in network: checkpoint contents, resume = straight run, DDP (gloo)."""

from __future__ import annotations

import json
import os
import socket
import time
from pathlib import Path

import numpy as np
import pytest
import torch
import torch.multiprocessing as mp
import torch.nn as nn
import torch.nn.functional as F

from gstereo.datasets.base import StereoDataset, StereoSample
from gstereo.errors import GStereoError
from gstereo.guidance import guide
from gstereo.training import TrainConfig, Trainer


class TinyNet(nn.Module):
    """A real (very small) stereo network with the gstereo interface: correlation volume at
    1/2 resolution, guided with :func:`gstereo.guidance.guide`, soft-argmin; [aux, final] in train."""

    def __init__(self, maxdisp: int = 16):
        super().__init__()
        self.cfg = {"maxdisp": maxdisp, "loss_weights": (0.5, 1.0)}
        self.feat = nn.Sequential(nn.Conv2d(3, 8, 3, 2, 1), nn.ReLU(), nn.Conv2d(8, 8, 3, 1, 1))
        self.agg = nn.Conv2d(maxdisp // 2, maxdisp // 2, 3, 1, 1)

    def forward(self, left, right, hints=None, valid=None, k=10.0, c=1.0):
        fl, fr = self.feat(left), self.feat(right)
        D = self.cfg["maxdisp"] // 2
        vol = torch.stack([F.pad((fl[..., d:] * fr[..., : fr.shape[-1] - d]).mean(1), (d, 0))
                           for d in range(D)], 1)  # B x D x H/2 x W/2
        if hints is not None and valid is not None:
            vol = guide(vol, hints, valid, stride=2, k=k, c=c)
        outs = []
        for v in (vol, self.agg(vol) + vol):
            d = (F.softmax(v.float(), 1) * torch.arange(D, dtype=torch.float32).view(1, D, 1, 1)).sum(1, keepdim=True)
            outs.append(2.0 * F.interpolate(d, size=left.shape[-2:], mode="bilinear", align_corners=False))
        return outs if self.training else outs[-1]


class ShiftPairs(StereoDataset):
    """Random textures shifted by a constant disparity per pair (exact GT, no occlusion handling)."""

    name = "shift"

    def __init__(self, n: int = 8, h: int = 24, w: int = 48, seed: int = 0):
        super().__init__()
        self.h, self.w = h, w
        self.items = [{"name": f"p{i}", "seed": seed * 1000 + i} for i in range(n)]

    def load(self, item):
        rng = np.random.default_rng(item["seed"])
        d = int(rng.integers(2, 12))
        big = rng.integers(0, 256, (self.h, self.w + d, 3), dtype=np.uint8)
        left, right = big[:, : self.w], big[:, d:]  # right[x - d] = left[x]
        disp = np.full((self.h, self.w), float(d), np.float32)
        return StereoSample(item["name"], np.ascontiguousarray(left), np.ascontiguousarray(right), disp,
                            np.ones((self.h, self.w), bool))


def _cfg(tmp: Path, **kw) -> TrainConfig:
    base = dict(model="tiny-standin", dataset="shift", recipe="cpu-tiny", crop=(16, 32), batch_size=2,
                steps=4, out=str(tmp), progress=False, amp=False, save_every=0, seed=3)
    base.update(kw)
    return TrainConfig(**base)


def _fit(cfg: TrainConfig) -> Trainer:
    torch.manual_seed(cfg.seed)  # the stand-in is built outside the Trainer (which seeds before create_model)
    t = Trainer(cfg, model=TinyNet(), dataset=ShiftPairs())
    t.fit()
    return t


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_smoke_checkpoint_records_the_run(tmp_path):
    t = _fit(_cfg(tmp_path, guide="train", density=0.2))
    st = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert st["model_name"] == "tiny-standin" and st["guide"] == "train" and st["finished"]
    assert st["step"] == 4 and st["epoch"] == 1 and st["position"] == 0  # 8 pairs / batch 2 = 4 steps/epoch
    assert st["recipe"]["name"] == "cpu-tiny" and st["data"]["dataset"] == "shift" and st["data"]["crop"] == [16, 32]
    assert st["hints"]["density"] == 0.2 and st["cfg"]["maxdisp"] == 16
    assert np.isfinite(st["metrics"]["loss"]) and st["metrics"]["history"]
    assert {"optimizer", "scheduler", "rng", "scaler"} <= st.keys()
    assert _same(st["state_dict"], t.net.state_dict())


def test_feature_training_lowers_the_loss(tmp_path):
    """Two whole pairs as one batch every step: the loss must fall."""
    torch.manual_seed(0)
    t = Trainer(_cfg(tmp_path, steps=12, lr=1e-2), model=TinyNet(), dataset=ShiftPairs(n=2, h=16, w=32))
    t.fit()
    assert t.history[-1]["loss"] < 0.95 * t.history[0]["loss"]


def test_feature_resume_equals_straight_run(tmp_path):
    straight = _fit(_cfg(tmp_path / "a", steps=6, guide="train"))  # crosses an epoch boundary (4 steps/epoch)
    _fit(_cfg(tmp_path / "b", steps=3, guide="train"))
    st = torch.load(tmp_path / "b" / "checkpoint.pt", weights_only=False)
    assert st["step"] == 3 and st["position"] == 3 and st["finished"]  # finished its 3 steps; --steps 6 extends it
    resumed = _fit(_cfg(tmp_path / "b", steps=6, guide="train", resume=True))
    assert resumed.step == 6
    assert _same(straight.net.state_dict(), resumed.net.state_dict())
    assert _same(straight.opt.state_dict()["state"][0], resumed.opt.state_dict()["state"][0])


def test_feature_init_fine_tunes_from_a_checkpoint(tmp_path):
    _fit(_cfg(tmp_path / "pre", steps=2))
    pre = torch.load(tmp_path / "pre" / "checkpoint.pt", weights_only=False)
    torch.manual_seed(99)
    t = Trainer(_cfg(tmp_path / "ft", steps=1, guide="train", init=str(tmp_path / "pre" / "checkpoint.pt")),
                model=TinyNet(), dataset=ShiftPairs())
    assert _same(t.net.state_dict(), pre["state_dict"])
    t.fit()
    st = torch.load(tmp_path / "ft" / "checkpoint.pt", weights_only=False)
    assert st["init"]["path"].endswith("checkpoint.pt") and len(st["init"]["sha256"]) == 64


def test_exception_existing_run_needs_resume(tmp_path):
    _fit(_cfg(tmp_path, steps=1))
    with pytest.raises(GStereoError, match="--no-resume"):
        _fit(_cfg(tmp_path, steps=1))
    with pytest.raises(GStereoError, match="guide"):
        _fit(_cfg(tmp_path, steps=2, resume=True, guide="train"))


def test_exception_bad_options(tmp_path):
    with pytest.raises(GStereoError, match="guide"):
        Trainer(_cfg(tmp_path, guide="test"), model=TinyNet(), dataset=ShiftPairs())
    with pytest.raises(GStereoError, match="batch"):
        Trainer(_cfg(tmp_path, batch_size=16), model=TinyNet(), dataset=ShiftPairs())
    with pytest.raises(GStereoError, match="recipe"):
        Trainer(_cfg(tmp_path, recipe="psmnet-scenefow"), model=TinyNet(), dataset=ShiftPairs())


def test_feature_time_cap_stops_and_saves(tmp_path):
    t = _fit(_cfg(tmp_path, steps=100, max_minutes=1e-9))
    st = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert t.step == 1 and st["step"] == 1 and not st["finished"]


def test_feature_finished_run_returns_at_once(tmp_path):
    _fit(_cfg(tmp_path, steps=2))
    t = _fit(_cfg(tmp_path, steps=2, resume=True))
    assert t.step == 2


def test_feature_finished_checkpoint_without_training_state(tmp_path):
    """drop_training_state (the runner's, once a matrix training is done): the file shrinks, the weights
    and metrics stay, a resume of the same length returns them at once, a longer one is refused."""
    from gstereo.errors import GStereoError
    from gstereo.training.loop import TRAINING_STATE, drop_training_state

    t = _fit(_cfg(tmp_path, steps=2))
    path = tmp_path / "checkpoint.pt"
    size = path.stat().st_size
    drop_training_state(path)
    st = torch.load(path, weights_only=False)
    assert not set(TRAINING_STATE) & st.keys() and st["finished"] and st["metrics"] == t.metrics
    assert path.stat().st_size < 0.8 * size and _same(st["state_dict"], t.net.state_dict())
    again = _fit(_cfg(tmp_path, steps=2, resume=True))
    assert again.step == 2 and _same(again.net.state_dict(), t.net.state_dict())
    with pytest.raises(GStereoError, match="cannot continue .* past step 2: it was kept without its optimizer state"):
        _fit(_cfg(tmp_path, steps=4, resume=True))
    _fit(_cfg(tmp_path / "part", steps=2, max_minutes=1e-9))  # stopped by its time cap: left as it is
    assert "optimizer" in torch.load(tmp_path / "part" / "checkpoint.pt", weights_only=False)


# ---------------------------------------------------------------------------------------- DDP
def _ddp_worker(rank: int, world: int, port: int, out: str) -> None:
    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world),
                      LOCAL_RANK=str(rank))
    torch.set_num_threads(1)
    torch.manual_seed(100 + rank)  # different init per rank: DDP must broadcast rank 0's weights
    t = Trainer(_cfg(Path(out), steps=2, guide="train"), model=TinyNet(), dataset=ShiftPairs())
    try:
        t.fit()
        torch.save(t.net.state_dict(), Path(out) / f"rank{rank}.pt")
    finally:
        import torch.distributed as dist

        dist.destroy_process_group()


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_feature_ddp_two_ranks_hold_identical_weights(tmp_path):
    mp.spawn(_ddp_worker, args=(2, _free_port(), str(tmp_path)), nprocs=2, join=True)
    w0 = torch.load(tmp_path / "rank0.pt")
    w1 = torch.load(tmp_path / "rank1.pt")
    assert _same(w0, w1)
    st = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert st["data"]["world_size"] == 2 and st["step"] == 2
    assert _same(st["state_dict"], w0)


def _ddp_interrupted_worker(rank: int, world: int, port: int, out: str) -> None:
    """Rank 1 alone gets an interrupt (a signal that reaches one rank first) during its third step."""
    from gstereo import interrupt

    os.environ.update(MASTER_ADDR="127.0.0.1", MASTER_PORT=str(port), RANK=str(rank), WORLD_SIZE=str(world),
                      LOCAL_RANK=str(rank))
    torch.set_num_threads(1)
    t = Trainer(_cfg(Path(out), steps=8), model=TinyNet(), dataset=ShiftPairs())
    step = t.train_step

    def train_step(batch):
        result = step(batch)
        if rank == 1 and t.step == 2:  # inside the third step's critical section
            interrupt.request()
        return result

    t.train_step = train_step
    try:
        try:
            t.fit()
            stopped = False
        except KeyboardInterrupt:
            stopped = True
        (Path(out) / f"rank{rank}.json").write_text(json.dumps({"stopped": stopped, "step": t.step}))
    finally:
        import torch.distributed as dist

        dist.destroy_process_group()


def test_ddp_ranks_stop_together_when_one_is_interrupted(tmp_path):
    """An interrupt that reaches one rank stops every rank at the same step boundary, checkpoint saved,
    instead of leaving the others waiting in a collective."""
    ctx = mp.spawn(_ddp_interrupted_worker, args=(2, _free_port(), str(tmp_path)), nprocs=2, join=False)
    end = time.monotonic() + 120
    while not ctx.join(timeout=max(0.0, end - time.monotonic())):
        if time.monotonic() >= end:
            for p in ctx.processes:
                p.kill()
            pytest.fail("the ranks did not finish within 120 s: one waits in a collective")
    ranks = [json.loads((tmp_path / f"rank{r}.json").read_text()) for r in range(2)]
    assert ranks == [{"stopped": True, "step": 3}] * 2
    st = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert st["step"] == 3 and not st["finished"]


class HolePairs(ShiftPairs):
    """ShiftPairs whose pairs listed in ``empty`` have no valid GT at all."""

    def __init__(self, empty, **kw):
        super().__init__(**kw)
        self.empty = set(empty)

    def load(self, item):
        s = super().load(item)
        if item["name"] in self.empty:
            s.valid[:] = False
            s.disp[:] = 0
        return s


def test_feature_batches_without_gt_are_skipped_and_counted(tmp_path):
    torch.manual_seed(3)
    ds = HolePairs({"p0", "p1", "p2", "p3"})
    t = Trainer(_cfg(tmp_path, steps=8, batch_size=1), model=TinyNet(), dataset=ds)
    t.fit()
    st = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert st["step"] == 8 and st["finished"]
    # 8 optimiser steps need the 4 pairs with GT of two epochs (8 batches each): every batch consumed
    # beyond those 8 was a pair without GT, skipped and counted (at least the 4 of the first epoch)
    consumed = st["epoch"] * 8 + st["position"]
    assert st["metrics"]["skipped_batches"] == consumed - 8 and 4 <= consumed - 8 <= 8
    assert all(h["loss"] > 0 and h["epe"] > 0 for h in st["metrics"]["history"])


def test_exception_training_without_any_gt_stops(tmp_path):
    torch.manual_seed(3)
    t = Trainer(_cfg(tmp_path, steps=4), model=TinyNet(), dataset=HolePairs({f"p{i}" for i in range(8)}))
    with pytest.raises(GStereoError, match="no batch of a whole epoch .* valid GT"):
        t.fit()
    assert not (tmp_path / "checkpoint.pt").exists()


def test_feature_scalars_csv_every_n_steps_and_kept_on_resume(tmp_path):
    import csv

    from gstereo.training.logs import COLUMNS, LOG_CSV

    _fit(_cfg(tmp_path, steps=4, log_every=2))
    rows = list(csv.DictReader((tmp_path / LOG_CSV).open()))
    assert [int(r["step"]) for r in rows] == [2, 4] and tuple(rows[0]) == COLUMNS
    assert all(float(r["loss"]) > 0 and float(r["lr"]) == 1e-3 and float(r["steps_per_s"]) > 0 for r in rows)
    _fit(_cfg(tmp_path, steps=6, log_every=2, resume=True))
    assert [int(r["step"]) for r in csv.DictReader((tmp_path / LOG_CSV).open())] == [2, 4, 6]


def test_feature_tensorboard_when_installed_skipped_when_absent(tmp_path, monkeypatch):
    import sys
    import types

    from gstereo.training import logs

    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", None)  # the extra is absent
    assert logs.tensorboard_writer(tmp_path) is None
    _fit(_cfg(tmp_path / "plain", steps=2, log_every=1))
    assert (tmp_path / "plain" / logs.LOG_CSV).is_file() and not (tmp_path / "plain" / logs.TB_DIR).exists()

    scalars = []

    class Writer:  # stands in for torch.utils.tensorboard.SummaryWriter
        def __init__(self, log_dir):
            self.log_dir = log_dir

        def add_scalar(self, tag, value, step):
            scalars.append((self.log_dir, tag, value, step))

        def flush(self):
            pass

        def close(self):
            pass

    monkeypatch.setitem(sys.modules, "torch.utils.tensorboard", types.SimpleNamespace(SummaryWriter=Writer))
    _fit(_cfg(tmp_path / "tb", steps=2, log_every=1))
    assert {(tag, step) for _, tag, _, step in scalars} >= {("train/loss", 1), ("train/epe", 2), ("train/lr", 2)}
    assert all(d == str(tmp_path / "tb" / logs.TB_DIR) for d, *_ in scalars)


def test_feature_plain_lines_off_a_terminal(tmp_path, capsys, monkeypatch):
    from gstereo.training import loop

    _fit(_cfg(tmp_path / "a", steps=4, log_every=2, progress=True))
    err = capsys.readouterr().err
    assert "steps 0/4" in err and "step 2/4: loss" in err and "step 4/4: loss" in err and "step 3/4" not in err
    monkeypatch.setattr(loop, "PLAIN_LINE_S", 0.0)  # the every-30-s line between rows
    _fit(_cfg(tmp_path / "b", steps=4, log_every=100, progress=True))
    err = capsys.readouterr().err
    assert all(f"step {i}/4: loss" in err for i in (1, 2, 3, 4))


def test_vpp_training_runs_and_needs_guided_hints(tmp_path):
    t = _fit(_cfg(tmp_path / "vpp", guide="train", guidance="vpp", steps=2))
    assert t.step == 2 and t.cfg.guidance == "vpp"
    with pytest.raises(GStereoError, match="needs --guide train"):
        Trainer(_cfg(tmp_path / "x", guidance="vpp"), model=TinyNet(), dataset=ShiftPairs())
    with pytest.raises(GStereoError, match="--guidance"):
        Trainer(_cfg(tmp_path / "y", guide="train", guidance="paint"), model=TinyNet(), dataset=ShiftPairs())
