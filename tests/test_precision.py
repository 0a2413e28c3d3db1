"""bf16 autocast only where it is native: the recipes' and the profiles' amp defaults fall back to fp32."""

import torch

from gstereo import precision
from gstereo.training import loop
from gstereo.training.loop import TrainConfig, Trainer

SMALL = dict(model="psmnet-tiny", recipe="cpu-tiny", steps=1, crop=(64, 128), progress=False,
             dataset_kwargs={"n": 4, "height": 64, "width": 128, "max_disp": 32})


def test_bf16_native_matches_the_cpu_flags():
    native = torch.cpu._is_amx_tile_supported() or torch.cpu._is_avx512_bf16_supported()
    assert precision.bf16_native("cpu") == native and precision.bf16_native("cuda")


def test_recipe_amp_default_follows_the_cpu_but_an_explicit_amp_wins(tmp_path, monkeypatch):
    for native in (False, True):
        monkeypatch.setattr(loop, "bf16_native", lambda device, n=native: n)
        t = Trainer(TrainConfig(out=str(tmp_path / f"d{native}"), **SMALL))  # cpu-tiny: amp=True
        assert t.amp is native and t.amp_dtype == (torch.bfloat16 if native else None)
    monkeypatch.setattr(loop, "bf16_native", lambda device: False)
    assert Trainer(TrainConfig(out=str(tmp_path / "x"), amp=True, **SMALL)).amp_dtype == torch.bfloat16


def test_network_pipeline_amp_only_where_native(monkeypatch):
    from gstereo.pipelines import create_pipeline, nets

    for native in (False, True):
        monkeypatch.setattr(nets, "bf16_native", lambda device, n=native: n)
        pipe = create_pipeline("psmnet-tiny", amp=True)
        assert pipe.amp is native and pipe.describe()["amp"] == ("bf16" if native else None)
