"""Recipes: the paper's schedules as named presets."""

from __future__ import annotations

import pytest

from gstereo.errors import GStereoError
from gstereo.training.recipes import Recipe, get_recipe, list_recipes


def test_smoke_every_recipe_is_complete():
    names = list_recipes()
    assert {"cpu-tiny", "psmnet-sceneflow", "psmnet-kitti-ft", "iresnet-sceneflow", "iresnet-kitti-ft"} <= set(names)
    for n in names:
        r = get_recipe(n)
        assert r.name == n and r.lr > 0 and min(r.crop) > 0 and r.batch_size > 0
        assert r.to_dict()["name"] == n


def test_feature_psmnet_recipes_match_the_paper():
    sf = get_recipe("psmnet-sceneflow")
    assert (sf.lr, sf.betas, sf.epochs, sf.crop, sf.loss, sf.batch_size) == (1e-3, (0.9, 0.999), 10, (256, 512), "smooth_l1", 3)
    ft = get_recipe("psmnet-kitti-ft")
    assert ft.epochs == 300
    assert ft.lr_factor(199 * 10 + 9, steps_per_epoch=10) == 1.0  # last step of epoch 199
    assert ft.lr_factor(200 * 10, steps_per_epoch=10) == pytest.approx(0.1)  # lr 1e-4 from epoch 200


def test_feature_iresnet_caffe_schedule():
    r = get_recipe("iresnet-sceneflow")
    assert (r.lr, r.eps, r.weight_decay, r.loss, r.crop, r.steps) == (4e-5, 1e-4, 4e-4, "l1", (350, 694), 650_000)
    assert r.lr_factor(79_999, 1) == 1.0
    assert r.lr_factor(80_000, 1) == 0.5
    assert r.lr_factor(130_000, 1) == 0.25
    ft = get_recipe("iresnet-kitti-ft")  # solver_rob_stage_two.prototxt, ~300 epochs (paper Sec. 4.3)
    assert (ft.lr, ft.eps, ft.epochs) == (2e-5, 1e-4, 300)
    assert ft.lr_factor(19_999, 100) == 1.0 and ft.lr_factor(20_000, 100) == 0.5


def test_feature_trainer_uses_the_recipe_adam_eps(tmp_path):
    from gstereo.training.loop import TrainConfig, Trainer

    t = Trainer(TrainConfig(model="iresnet-tiny", recipe="iresnet-sceneflow", steps=1, out=str(tmp_path / "a"),
                            dataset_kwargs={"n": 4, "height": 64, "width": 128, "max_disp": 32}, crop=(64, 128)))
    assert t.opt.param_groups[0]["eps"] == 1e-4  # Caffe's Adam delta, not torch's 1e-8 default


def test_exception_bad_recipes():
    with pytest.raises(GStereoError, match="did you mean"):
        get_recipe("psmnet-scenefow")
    with pytest.raises(GStereoError, match="unit"):
        Recipe("x", "", lr=1e-3, steps=1, unit="minute")
    with pytest.raises(GStereoError, match="loss"):
        Recipe("x", "", lr=1e-3, steps=1, loss="l2")
    with pytest.raises(GStereoError, match="epochs or steps"):
        Recipe("x", "", lr=1e-3)
