"""Middlebury loaders: MiddEval3 trainingQ sample, a full-size 2014 scene written here, v2, 2005/2006."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from gstereo.datasets import create_dataset
from gstereo.datasets.middlebury import downscale_disparity
from gstereo.errors import GStereoError
from gstereo.io import write_pfm
from tests.conftest import need

CALIB = ("cam0=[4000 0 1000; 0 4000 600; 0 0 1]\ncam1=[4000 0 1100; 0 4000 600; 0 0 1]\n"
         "doffs=100\nbaseline=176.25\nwidth=13\nheight=9\nndisp=290\nisint=0\nvmin=40\nvmax=250\n")


def _write_perfect(root, scene="Backpack", mask=True):
    d = root / f"{scene}-perfect"
    d.mkdir(parents=True)
    rng = np.random.default_rng(0)
    for im in ("im0", "im1"):
        cv2.imwrite(str(d / f"{im}.png"), rng.integers(0, 255, (9, 13, 3), dtype=np.uint8))
    disp = np.arange(9 * 13, dtype=np.float32).reshape(9, 13) + 40
    disp[5, 6] = np.inf  # no GT in block (1, 1)
    write_pfm(d / "disp0.pfm", disp)
    if mask:
        m = np.full((9, 13), 255, np.uint8)
        m[:, 4:8] = 128
        cv2.imwrite(str(d / "mask0nocc.png"), m)
    (d / "calib.txt").write_text(CALIB)
    return disp


class TestDownscale:
    def test_feature_blocks(self):
        disp = np.arange(36, dtype=np.float32).reshape(6, 6)
        valid = np.ones((6, 6), bool)
        valid[0, 0] = False
        d, v = downscale_disparity(np.where(valid, disp, 0), valid, 2)
        assert d.shape == (3, 3) and not v[0, 0] and d[0, 0] == 0 and v.sum() == 8
        assert d[0, 1] == pytest.approx((2 + 3 + 8 + 9) / 4 / 2)

    def test_feature_partial_edge_blocks(self):
        d, v = downscale_disparity(np.full((5, 3), 8, np.float32), np.ones((5, 3), bool), 2)
        assert d.shape == (3, 2) and v.all() and (d == 4).all()

    def test_exception(self):
        with pytest.raises(GStereoError, match=r"\(2, 2\).*\(2, 3\)"):
            downscale_disparity(np.zeros((2, 2)), np.zeros((2, 3), bool), 2)


class TestMiddEval3:
    def test_trainingQ_sample(self, shared_data):
        ds = create_dataset("middlebury", root=need(shared_data, "middlebury2014/trainingQ/Motorcycle").parents[1])
        assert ds.names() == ["Motorcycle"]
        s = ds[0]
        assert s.left.shape == s.right.shape == (497, 741, 3) and s.disp.dtype == np.float32
        assert s.valid.mean() == pytest.approx(0.979, abs=0.002) and s.noc.mean() == pytest.approx(0.866, abs=0.002)
        assert not (s.noc & ~s.valid).any() and (s.disp[~s.valid] == 0).all()
        assert 7 <= s.disp[s.valid].min() and s.disp.max() <= 70  # calib vmin 7, ndisp 70
        assert s.max_disp == 70 and s.calib["focal"] == 999.421 and s.calib["scale"] == 1

    @pytest.mark.parametrize("res,shape,ndisp", [("Q", (3, 4), 73), ("H", (5, 7), 145), ("F", (9, 13), 290)])
    def test_additional_full_size_downscaled(self, tmp_path, res, shape, ndisp):
        full = _write_perfect(tmp_path)
        (s,) = create_dataset("middlebury", root=tmp_path, split=f"additional{res}")
        f = {"Q": 4, "H": 2, "F": 1}[res]
        assert s.name == "Backpack" and s.left.shape == (*shape, 3) and s.disp.shape == shape
        assert s.max_disp == ndisp and s.calib["ndisp"] == ndisp and s.calib["focal"] == 4000 / f
        assert s.calib["doffs"] == 100 / f and s.calib["baseline"] == 176.25 and s.calib["width"] == shape[1]
        assert np.isfinite(s.disp).all() and s.valid.sum() == s.valid.size - 1
        if f > 1:
            assert not s.valid[5 // f, 6 // f]  # the block holding the inf pixel
            assert s.disp[0, 0] == pytest.approx(full[:f, :f].mean() / f)
        # mask nearest: 255 / 128 only, non-occluded a subset of valid
        assert s.noc.any() and not s.noc.all() and not (s.noc & ~s.valid).any()

    def test_additional_split_forms_and_scenes(self, tmp_path):
        _write_perfect(tmp_path, "Sticks", mask=False)
        _write_perfect(tmp_path, "Bicycle1")
        _write_perfect(tmp_path, "Motorcycle")  # a training scene: not "additional"
        ds = create_dataset("middlebury", root=tmp_path, split="additional", resolution="H")
        assert ds.names() == ["Bicycle1", "Sticks"] and ds[1].noc is None and ds[1].disp.shape == (5, 7)
        assert create_dataset("middlebury", root=tmp_path, split="additional-Q", scenes=["Sticks"]).names() == ["Sticks"]

    def test_exception(self, tmp_path):
        with pytest.raises(GStereoError, match="MiddEval3-data-Q.zip.*vision.middlebury.edu"):
            create_dataset("middlebury", root=tmp_path)
        with pytest.raises(GStereoError, match="Backpack-perfect.*scenes2014"):
            create_dataset("middlebury", root=tmp_path, split="additionalQ")
        with pytest.raises(GStereoError, match="split must be training\\|additional\\|test"):
            create_dataset("middlebury", root=tmp_path, split="evalQ")
        with pytest.raises(GStereoError, match="disagree"):
            create_dataset("middlebury", root=tmp_path, split="trainingQ", resolution="H")
        (tmp_path / "trainingH" / "Pipes").mkdir(parents=True)
        cv2.imwrite(str(tmp_path / "trainingH/Pipes/im0.png"), np.zeros((2, 2, 3), np.uint8))
        with pytest.raises(GStereoError, match="scene Pipes has no GT.*GT0-H"):
            create_dataset("middlebury", root=tmp_path, split="trainingH")


class TestMiddleburyV2:
    def test_samples(self, shared_data):
        ds = create_dataset("middlebury-v2", root=need(shared_data, "middlebury_v2"))
        assert ds.names() == ["tsukuba", "venus"]
        ts, ve = ds
        assert ts.left.shape == (288, 384, 3) and ts.disp.dtype == np.float32 and ts.calib["scale"] == 16
        assert ts.disp.max() == 14 and ts.disp[ts.valid].min() == 5 and ts.max_disp == 16
        assert ts.valid.mean() == pytest.approx(0.793, abs=0.002) and ts.noc.mean() == pytest.approx(0.773, abs=0.002)
        assert ve.calib["scale"] == 8 and ve.disp.max() == 19.75 and ve.max_disp == 20 and ve.valid.all()
        assert not (ve.noc & ~ve.valid).any()

    def test_exception(self, tmp_path):
        with pytest.raises(GStereoError, match="Middlebury v2.*imL.png"):
            create_dataset("middlebury-v2", root=tmp_path)
        (tmp_path / "cones").mkdir()
        cv2.imwrite(str(tmp_path / "cones/imL.png"), np.zeros((2, 2, 3), np.uint8))
        with pytest.raises(GStereoError, match="scene cones has no GT"):
            create_dataset("middlebury-v2", root=tmp_path)
        cv2.imwrite(str(tmp_path / "cones/imR.png"), np.zeros((2, 2, 3), np.uint8))
        cv2.imwrite(str(tmp_path / "cones/groundtruth.png"), np.zeros((2, 2), np.uint8))
        (tmp_path / "cones/info.txt").write_text("four\n")
        with pytest.raises(GStereoError, match="info.txt: expected the disparity scale"):
            create_dataset("middlebury-v2", root=tmp_path)[0]


class TestMiddlebury2006:
    def test_samples(self, shared_data):
        ds = create_dataset("middlebury-2006", root=need(shared_data, "middlebury2005_2006"))
        assert ds.names() == ["Cloth3", "Wood2"]
        for s, top in zip(ds, (83.0, 108.5)):
            assert s.left.shape[2] == 3 and s.disp.max() == top and s.noc is None
            assert s.valid.mean() > 0.97 and s.max_disp == 128 and s.calib["scale"] == 2
            assert (s.disp[s.valid] * 2 == np.round(s.disp[s.valid] * 2)).all()  # value / 2

    def test_exception(self, tmp_path):
        with pytest.raises(GStereoError, match="HalfSize.*scenes2006"):
            create_dataset("middlebury-2006", root=tmp_path)
        with pytest.raises(GStereoError, match="FullSize, HalfSize, ThirdSize"):
            create_dataset("middlebury-2006", root=tmp_path, split="Half")
