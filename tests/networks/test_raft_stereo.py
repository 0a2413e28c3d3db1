"""RAFT-Stereo: the released checkpoint layout (keys, shapes, parameters), strict loading, variant
errors, the guided correlation volume and a guided forward end to end on a tiny input."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from gstereo.errors import GStereoError
from gstereo.networks import create_model
from gstereo.networks.base import count_parameters
from gstereo.networks.checkpoints import load_checkpoint

TSV = Path(__file__).resolve().parents[3] / "shared" / "reference" / "raftstereo_checkpoint_keys.tsv"


def _load_bench():
    """benchmarks/bench_raft_reference.py: its seeded weights made the stored reference output."""
    import importlib.util

    path = Path(__file__).resolve().parents[2] / "benchmarks" / "bench_raft_reference.py"
    spec = importlib.util.spec_from_file_location("bench_raft_reference", path)
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def _released_layout(model: torch.nn.Module) -> dict:
    """Random weights in the released files' layout: an nn.DataParallel state dict (``module.``)."""
    return _load_bench().released_weights(model)


class TestLayout:
    def test_keys_and_shapes_are_the_released_ones(self):
        if not TSV.is_file():
            pytest.skip(f"reference key list not found at {TSV}")
        rows = [line.rstrip("\n").split("\t") for line in TSV.read_text().splitlines()[1:]]
        ref = {k: s for k, s in rows}
        m = create_model("raft-stereo")
        mine = {"module." + k: str(tuple(v.shape)) for k, v in m.state_dict().items()}
        assert len(ref) == 337 and mine == ref

    def test_parameters_and_aliases(self):
        m = create_model("raft-stereo")
        assert count_parameters(m) == 11_116_176
        sd = m.state_dict()
        aliases = [k for k in sd if ".norm3." in k and k.startswith("cnet.layer")]
        assert len(aliases) == 20  # cnet.layer{2,3,4,5}.0.norm3.* == .downsample.1.*
        assert sd["cnet.layer2.0.norm3.weight"].data_ptr() == sd["cnet.layer2.0.downsample.1.weight"].data_ptr()

    @pytest.mark.parametrize("name,keys,params", [("raft-stereo-realtime", 309, 9_865_568),
                                                  ("raft-stereo-rvc", 152, 11_108_688)])
    def test_other_variants(self, name, keys, params):
        m = create_model(name)
        assert len(m.state_dict()) == keys and count_parameters(m) == params


class TestLoading:
    def test_strict_load_of_random_weights_in_the_released_layout(self, tmp_path):
        m = create_model("raft-stereo")
        sd = _released_layout(m)
        torch.save(sd, tmp_path / "raftstereo-sceneflow.pth")
        fresh = create_model("raft-stereo")
        info = load_checkpoint(fresh, tmp_path / "raftstereo-sceneflow.pth")
        assert info["format"] == "official"
        got = fresh.state_dict()
        assert all(torch.equal(got[k[len("module."):]], v) for k, v in sd.items())

    @pytest.mark.parametrize("saved,needs", [("raft-stereo-realtime", "--shared_backbone --n_downsample 3"),
                                             ("raft-stereo-rvc", "--context_norm instance")])
    def test_wrong_variant_says_which_arguments_it_needs(self, tmp_path, saved, needs):
        torch.save(_released_layout(create_model(saved)), tmp_path / "w.pth")
        with pytest.raises(GStereoError) as e:
            load_checkpoint(create_model("raft-stereo"), tmp_path / "w.pth")
        msg = str(e.value)
        assert f"--model {saved}" in msg and needs in msg and "\n" not in msg

    def test_unknown_option(self):
        with pytest.raises(GStereoError, match="unknown option .iterations. for raft-stereo"):
            create_model("raft-stereo", iterations=3)
        with pytest.raises(GStereoError, match="iters"):
            create_model("raft-stereo", iters=0)


class TestGuidance:
    def test_weight_peaks_at_the_hinted_hypothesis(self):
        m = create_model("raft-stereo-tiny", c_units="image")  # 1/8 resolution, c in full-resolution px
        g = torch.zeros(1, 1, 16, 64)
        v = torch.zeros_like(g)
        g[0, 0, 0, 40], v[0, 0, 0, 40] = 16.0, 1.0  # full-res pixel (0, 40): feature (0, 5), d/8 = 2
        w = m.modulation(g, v, W1=8, W2=8, k=10.0, c=8.0)  # c = 1 feature px
        assert w.shape == (1, 2, 8, 8)
        row = w[0, 0, 5]
        assert int(row.argmax()) == 3 and abs(float(row.max()) - 10.0) < 1e-5  # x' = x - d = 5 - 2
        assert float(row[2]) == pytest.approx(10 * np.exp(-0.5))
        assert torch.all(w[0, 1] == 1) and torch.all(w[0, 0, :5] == 1)  # unhinted pixels: x1

    def test_default_is_the_reference_guidance(self):
        """vppstereo's guided RAFT-Stereo: nearest sampling to 1/s and c = 1 in the volume's pixels."""
        ref, image = create_model("raft-stereo"), create_model("raft-stereo", c_units="image")
        assert ref.cfg["guide_mode"] == "nearest" and ref.cfg["c_units"] == "volume"
        g = torch.zeros(1, 1, 16, 64)
        v = torch.zeros_like(g)
        g[0, 0, 5, 41], v[0, 0, 5, 41] = 13.0, 1.0  # nearest to 1/4 keeps pixel (4, 40) only
        assert torch.all(ref.modulation(g, v, 16, 16, 10.0, 1.0) == 1)
        g[0, 0, 4, 40], v[0, 0, 4, 40] = 13.0, 1.0
        assert torch.equal(ref.modulation(g, v, 16, 16, 10.0, 1.0), image.modulation(g, v, 16, 16, 10.0, 4.0))
        with pytest.raises(GStereoError, match="c_units"):
            create_model("raft-stereo", c_units="px")

    def test_guided_forward_end_to_end(self, tmp_path):
        m = create_model("raft-stereo", iters=2)
        torch.save(_released_layout(m), tmp_path / "w.pth")
        load_checkpoint(m, tmp_path / "w.pth")
        m.eval()
        torch.manual_seed(0)
        left, right = torch.rand(1, 3, 40, 72), torch.rand(1, 3, 40, 72)  # padded to 64 x 96 inside
        hints = torch.full((1, 1, 40, 72), 6.0)
        valid = (torch.rand(1, 1, 40, 72) < 0.3).float()
        with torch.no_grad():
            plain = m(left, right)
            zero = m(left, right, hints, torch.zeros_like(valid))
            guided = m(left, right, hints, valid)
            ctx = m(left, right, context=left)
            other = m(left, right, context=right)
        assert plain.shape == guided.shape == (1, 1, 40, 72) and torch.isfinite(guided).all()
        assert torch.equal(plain, zero) and torch.equal(plain, ctx)
        assert not torch.allclose(plain, guided) and not torch.allclose(plain, other)

    def test_train_mode_gives_one_prediction_per_iteration(self):
        m = create_model("raft-stereo-tiny").train()
        out = m(torch.rand(2, 3, 32, 64), torch.rand(2, 3, 32, 64))
        assert len(out) == len(m.cfg["loss_weights"]) == m.cfg["train_iters"]
        sum(o.abs().mean() for o in out).backward()
        assert m.cnet.conv1.weight.grad is not None

    def test_vpp_pipeline_feeds_the_original_left_to_the_context(self):
        from gstereo.datasets import create_dataset
        from gstereo.pipelines import create_pipeline
        from gstereo.vpp import paint

        s = create_dataset("synthetic", n=1, height=32, width=64, max_disp=16)[0]
        pipe = create_pipeline("raft-stereo-tiny")
        assert pipe.vpp_inputs["context encoder"] == "original left"
        vl, vr = paint(s.left, s.right, s.disp, s.valid & (s.disp > 0), seed=0)
        a = pipe.predict_vpp(s.left, s.right, vl, vr)
        b = pipe.predict(vl, vr)  # context from the painted left instead
        assert a.shape == s.disp.shape and not np.array_equal(a, b)


REFERENCE = Path(__file__).resolve().parents[1] / "data" / "raft_reference_40x72.npz"


@pytest.mark.parametrize("pad, same", [("centred", True), ("bottom_right", False)])
def test_padding_of_the_official_demo(tmp_path, pad, same):
    """A 40x72 input (padded to 64x96): the official demo pipeline's disparity, stored by
    ``benchmarks/bench_raft_reference.py --noise --size 40x72 --iters 2 --write``, is reproduced with the
    default centred replicate padding (bit for bit with the benchmark's threads; to float32 rounding of
    another summation order here), and not with the bottom-right one (px apart)."""
    ref = np.load(REFERENCE)
    m = create_model("raft-stereo", iters=int(ref["iters"]), pad=pad)
    assert create_model("raft-stereo").cfg["pad"] == "centred"
    torch.save(_released_layout(m), tmp_path / "w.pth")
    load_checkpoint(m, tmp_path / "w.pth")
    m.eval()
    to = lambda a: torch.from_numpy(a).permute(2, 0, 1).float()[None] / 255.0  # noqa: E731
    with torch.no_grad():
        out = m(to(ref["left"]), to(ref["right"]))[0, 0].numpy()
    assert out.shape == ref["disparity"].shape
    diff = np.abs(out - ref["disparity"]).max()
    assert diff < 1e-4 if same else diff > 1.0
