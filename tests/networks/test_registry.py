"""The network registry: every registered model builds, shares the forward interface, and has a pipeline."""

from __future__ import annotations

import sys
import warnings

import numpy as np
import pytest
import torch

from gstereo import cli
from gstereo.errors import GStereoError
from gstereo.networks import MODELS, create_model, list_models
from gstereo.networks.checkpoints import save_checkpoint
from gstereo.pipelines import create_pipeline, list_pipelines

# What pipelines and training read from every cfg (the search range is "maxdisp" or "max_disp").
CFG_KEYS = ("name", "mean", "std", "multiple", "pad", "loss_weights")
TINY = list_models("*-tiny")


def test_names_and_patterns():
    names = list_models()
    assert {"psmnet", "psmnet-tiny"} <= set(names)
    assert list_models("psmnet*") == ["psmnet", "psmnet-tiny"]
    assert all(n.endswith("-tiny") for n in TINY) and "psmnet-tiny" in TINY
    assert "psmnet" in MODELS


def test_unknown_name_suggests():
    with pytest.raises(GStereoError, match="did you mean 'psmnet-tiny'"):
        create_model("psmnet-tinny")


@pytest.mark.parametrize("name", list_models())
def test_cfg_beside_every_model(name):
    m = create_model(name)
    assert m.cfg["name"] == name
    missing = [k for k in CFG_KEYS if k not in m.cfg]
    assert missing == []
    assert len(m.cfg["mean"] or ()) == len(m.cfg["std"] or ())
    assert m.cfg["multiple"] >= 1 and m.cfg.get("maxdisp", m.cfg.get("max_disp", 0)) > 0


@pytest.mark.parametrize("name", TINY)
def test_forward_backward_tiny(name):
    torch.manual_seed(0)
    m = create_model(name)
    B, H, W = 2, 64, 96
    left = torch.rand(B, 3, H, W)
    right = torch.roll(left, -2, dims=-1)
    hints = torch.full((B, 1, H, W), 2.0)
    valid = (torch.rand(B, 1, H, W) < 0.1).float()
    m.train()
    outs = m(left, right, hints, valid)
    assert isinstance(outs, list) and len(outs) == len(m.cfg["loss_weights"])
    assert all(o.shape == (B, 1, H, W) for o in outs)
    sum(w * o.mean() for w, o in zip(m.cfg["loss_weights"], outs)).backward()
    grads = [p.grad for p in m.parameters() if p.requires_grad]
    assert all(g is not None and torch.isfinite(g).all() for g in grads)
    m.eval()
    with torch.no_grad():
        a = m(left, right)
        b = m(left, right, hints, torch.zeros_like(valid))
    assert a.shape == (B, 1, H, W) and torch.equal(a, b)


def test_every_model_has_a_pipeline():
    assert set(list_models()) <= set(list_pipelines())


def test_pipeline_predict_and_batch():
    rng = np.random.default_rng(0)
    left = rng.integers(0, 256, (37, 53, 3), dtype=np.uint8)
    right = np.roll(left, -2, axis=1)
    hints = np.full((37, 53), 2.0, np.float32)
    mask = rng.random((37, 53)) < 0.1
    p = create_pipeline("psmnet-tiny", maxdisp=64, batch_size=2)
    d = p.predict(left, right)
    assert d.shape == (37, 53) and d.dtype == np.float32
    dg = p.predict(left, right, hints, mask)
    assert np.array_equal(p.predict(left, right, hints, np.zeros_like(mask)), d)
    small = (left[:32], right[:32], None, None)
    outs = p.predict_batch([(left, right, None, None), (left, right, hints, mask), small])
    assert [o.shape for o in outs] == [(37, 53), (37, 53), (32, 53)]
    # batch 2 may pick other oneDNN kernels than batch 1: equal up to float32 rounding
    np.testing.assert_allclose(outs[0], d, atol=2e-3)
    np.testing.assert_allclose(outs[1], dg, atol=2e-3)
    info = p.describe()
    assert info["name"] == "psmnet-tiny" and info["weights"] is None and info["init"].startswith("random")
    assert info["cfg"]["maxdisp"] == 64 and info["parameters"] > 0


def test_pipeline_exceptions():
    with pytest.raises(GStereoError, match="--device"):
        create_pipeline("psmnet-tiny", device="tpu")
    p = create_pipeline("psmnet-tiny", maxdisp=64)
    with pytest.raises(GStereoError, match=r"\(H, W, 3\)"):
        p.predict(np.zeros((32, 48), np.uint8), np.zeros((32, 48), np.uint8))
    with pytest.raises(GStereoError, match="differ in size"):
        p.predict(np.zeros((32, 48, 3), np.uint8), np.zeros((32, 40, 3), np.uint8))
    with pytest.raises(GStereoError, match="hints"):
        p.predict(np.zeros((32, 48, 3), np.uint8), np.zeros((32, 48, 3), np.uint8),
                  np.zeros((16, 48), np.float32), np.zeros((16, 48), bool))


def test_pipeline_names_its_settings_and_warns_on_a_trained_mismatch(tmp_path):
    p = create_pipeline("psmnet", maxdisp=64)
    assert (p.describe()["guide_mode"], p.describe()["align_corners"]) == ("nearest", "demo")
    info = create_pipeline("iresnet-tiny", guide_mode="average").describe()
    assert info["guide_mode"] == "average" and "align_corners" not in info
    path = tmp_path / "avg.pt"
    save_checkpoint(path, create_model("psmnet-tiny", maxdisp=64, guide_mode="average"))
    with pytest.warns(UserWarning, match="trained with guide_mode='average', this run uses 'nearest'"):
        create_pipeline("psmnet-tiny", weights=str(path), maxdisp=64)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        create_pipeline("psmnet-tiny", weights=str(path), maxdisp=64, guide_mode="average")
        create_pipeline("psmnet-tiny", weights=str(path), maxdisp=64, guide_mode="nearest")  # asked for


def test_search_range_sets_psmnet_maxdisp_only():
    """A run's disparity range becomes PSMNet's maxdisp (rounded up to 16) unless maxdisp is given;
    iResNet's range is fixed by its architecture and stays; the weights load either way."""
    assert create_pipeline("psmnet-tiny", search_range=100).cfg["maxdisp"] == 112
    assert create_pipeline("psmnet-tiny", search_range=48).cfg["maxdisp"] == 48
    assert create_pipeline("psmnet-tiny", search_range=100, maxdisp=64).cfg["maxdisp"] == 64
    assert create_pipeline("psmnet-tiny", search_range=100, maxdisp=None).cfg["maxdisp"] == 112
    assert create_pipeline("iresnet-tiny", search_range=48).cfg["max_disp"] == 192
    a = create_pipeline("psmnet-tiny", search_range=48).model.state_dict()
    b = create_pipeline("psmnet-tiny").model.state_dict()
    assert all(torch.equal(a[k], b[k]) for k in b)  # the same seeded initialisation


@pytest.mark.parametrize("opt, allowed", [("guide_mode=bilinear", "nearest, average"),
                                          ("align_corners=maybe", "'demo', True, False")])
def test_cli_bad_setting_is_one_line_exit_2(opt, allowed, tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(sys, "argv", ["gstereo", "run", "synthetic", "--data-opt", "n=1", "--model", "psmnet",
                                      "--model-opt", opt, "--results", str(tmp_path)])
    with pytest.raises(SystemExit) as e:
        cli.main()
    err = capsys.readouterr().err.strip().splitlines()
    assert e.value.code == 2 and err[-1].startswith("error: ") and allowed in err[-1]


def test_a_registry_module_that_does_not_import_fails_loudly():
    """A module named by a registry that is missing (renamed) is an error, never an emptier registry."""
    import pytest

    from gstereo.registry import import_modules

    with pytest.raises(ModuleNotFoundError, match="no_such_pipeline"):
        import_modules("gstereo.pipelines", ["sgm", "no_such_pipeline"])


def test_only_architecture_keys_are_options():
    """A network's --model-opt keys are its architecture; where it comes from (paper, code, official weight
    files) is ``pretrained_cfg``, never an option (so never part of a run's id)."""
    import pytest

    from gstereo.errors import GStereoError
    from gstereo.networks import create_model, list_models

    for name in list_models():
        m = create_model(name)
        assert {"paper", "source"} <= set(m.pretrained_cfg), name
        assert not {"paper", "source", "license", "weights", "sha256", "weights_sha256", "train"} & set(m.cfg), name
    with pytest.raises(GStereoError, match="unknown option 'paper' for psmnet"):
        create_model("psmnet", paper="x")
    assert "pretrained_sceneflow.tar" in create_model("psmnet").pretrained_cfg["weights"]["sceneflow"]
