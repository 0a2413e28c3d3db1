"""Checkpoints: gstereo round trip, every official layout, and one-line errors for bad files."""

from __future__ import annotations

import itertools

import pytest
import torch

from gstereo.errors import GStereoError
from gstereo.networks import create_model
from gstereo.networks.checkpoints import load_checkpoint, load_state, save_checkpoint, sha256_file


def _model(seed: int, name: str = "psmnet-tiny"):
    torch.manual_seed(seed)
    return create_model(name, maxdisp=64)


def _same_weights(a, b) -> bool:
    sa, sb = a.state_dict(), b.state_dict()
    return sa.keys() == sb.keys() and all(torch.equal(sa[k], sb[k]) for k in sa)


def test_gstereo_round_trip(tmp_path):
    src, dst = _model(0), _model(1)
    src.feature_extraction.firstconv[0][1].running_mean.fill_(0.25)  # buffers travel too
    opt = torch.optim.Adam(src.parameters())
    path = tmp_path / "run" / "ckpt.pt"
    sha = save_checkpoint(path, src, optimizer=opt, extra={"note": "x"}, epoch=3, step=120)
    assert sorted(p.name for p in path.parent.iterdir()) == ["ckpt.pt"]  # no temp file left
    assert not _same_weights(src, dst)
    info = load_checkpoint(dst, path)
    assert _same_weights(src, dst)
    assert info["sha256"] == sha == sha256_file(path) and len(sha) == 64
    assert info["format"].startswith("gstereo") and info["cfg"]["name"] == "psmnet-tiny"
    state = load_state(path)
    assert state["epoch"] == 3 and state["step"] == 120 and state["extra"] == {"note": "x"}
    assert "state" in state["optimizer"]
    src.eval(), dst.eval()
    x = torch.rand(1, 3, 32, 48)
    with torch.no_grad():
        assert torch.equal(src(x, x), dst(x, x))


@pytest.mark.parametrize("wrapped,prefix,tracked", list(itertools.product([True, False], repeat=3)))
def test_official_layouts(tmp_path, wrapped, prefix, tracked):
    src = _model(0)
    sd = {(f"module.{k}" if prefix else k): v for k, v in src.state_dict().items()
          if tracked or not k.endswith("num_batches_tracked")}
    obj = {"epoch": 10, "state_dict": sd, "train_loss": 0.5} if wrapped else sd
    path = tmp_path / "official.tar"
    torch.save(obj, path)
    dst = _model(1)
    info = load_checkpoint(dst, path)
    assert _same_weights(src, dst) and info["format"] == "official"


def test_full_psmnet_official_file(tmp_path):
    """The official layout of the full network (DataParallel keys, no num_batches_tracked)."""
    src = create_model("psmnet")
    sd = {f"module.{k}": v for k, v in src.state_dict().items() if not k.endswith("num_batches_tracked")}
    assert len(sd) == 514 - 85
    path = tmp_path / "pretrained_sceneflow.tar"
    torch.save({"state_dict": sd}, path)
    dst = create_model("psmnet")
    load_checkpoint(dst, path)
    assert _same_weights(src, dst)


def test_missing_file_says_where_weights_come_from(tmp_path):
    with pytest.raises(GStereoError, match="pretrained_sceneflow.tar.*JiaRenChang/PSMNet"):
        load_checkpoint(create_model("psmnet"), tmp_path / "nope.tar")


def test_wrong_keys_are_listed(tmp_path):
    sd = _model(0).state_dict()
    sd["extra.weight"] = torch.zeros(1)
    del sd["classif1.2.weight"]
    path = tmp_path / "bad.pt"
    torch.save({"state_dict": sd}, path)
    with pytest.raises(GStereoError, match=r"1 missing keys \[classif1.2.weight\], 1 unexpected keys \[extra.weight\]"):
        load_checkpoint(_model(1), path)
    load_checkpoint(_model(1), path, strict=False)  # non-strict skips them


def test_shape_mismatch_names_the_key(tmp_path):
    path = tmp_path / "tiny.pt"
    save_checkpoint(path, _model(0))
    with pytest.raises(GStereoError, match=r"shape mismatches, e.g. .*saved from 'psmnet-tiny'|saved from 'psmnet-tiny'.*shape"):
        load_checkpoint(create_model("psmnet"), path, strict=False)


def test_unreadable_files(tmp_path):
    junk = tmp_path / "junk.pt"
    junk.write_bytes(b"not a checkpoint")
    with pytest.raises(GStereoError, match="cannot read checkpoint"):
        load_checkpoint(_model(0), junk)
    lst = tmp_path / "list.pt"
    torch.save([1, 2], lst)
    with pytest.raises(GStereoError, match="not a dict"):
        load_checkpoint(_model(0), lst)
    empty = tmp_path / "empty.pt"
    torch.save({"epoch": 1}, empty)
    with pytest.raises(GStereoError, match="no tensors"):
        load_checkpoint(_model(0), empty)


def test_old_psmnet_tar_loads_weights_only(tmp_path):
    """Legacy (non-zip) serialisation, a numpy loss and numpy RNG state: allow-listed, no full unpickle."""
    import numpy as np

    src = _model(0)
    path = tmp_path / "pretrained_sceneflow.tar"
    torch.save({"epoch": 10, "state_dict": src.state_dict(), "train_loss": np.float64(0.71),
                "rng": np.random.get_state()}, path, _use_new_zipfile_serialization=False)
    dst = _model(1)
    load_checkpoint(dst, path)
    assert _same_weights(src, dst) and load_state(path)["train_loss"] == 0.71


class _Payload:
    def __init__(self, marker):
        self.marker = str(marker)

    def __reduce__(self):
        return (open, (self.marker, "w"))


def test_crafted_checkpoint_never_runs_unless_trusted(tmp_path):
    from gstereo.networks.checkpoints import trust_weights

    path = tmp_path / "evil.pt"
    torch.save({"state_dict": _model(0).state_dict(), "x": _Payload(tmp_path / "MARKER")}, path)
    with pytest.raises(GStereoError, match="--trust-weights"):
        load_checkpoint(_model(1), path)
    assert not (tmp_path / "MARKER").exists()
    with pytest.warns(UserWarning, match="fully unpickling"), trust_weights():
        load_checkpoint(_model(1), path)
    assert (tmp_path / "MARKER").exists()
