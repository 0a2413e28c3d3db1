"""KITTI 2012 / 2015 loaders on the shared frames and on a small layout written here."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from gstereo.datasets import create_dataset, list_datasets
from gstereo.errors import GStereoError
from gstereo.io import write_kitti_png
from tests.conftest import need


def _write_kitti15(root, frames=("000000_10", "000001_10"), noc=True, calib=True, gt=True):
    t = root / "training"
    for sub in ("image_2", "image_3", "disp_occ_0", "disp_noc_0", "calib_cam_to_cam"):
        (t / sub).mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(0)
    for f in frames:
        for sub in ("image_2", "image_3"):
            cv2.imwrite(str(t / sub / f"{f}.png"), rng.integers(0, 255, (4, 10, 3), dtype=np.uint8))
        d = np.full((4, 10), 12.5)
        d[0] = 0  # no GT in the top row
        if gt:
            write_kitti_png(t / "disp_occ_0" / f"{f}.png", d)
        if noc:
            d[:, :3] = 0  # occluded on the left
            write_kitti_png(t / "disp_noc_0" / f"{f}.png", d)
        if calib:
            (t / "calib_cam_to_cam" / f"{f[:6]}.txt").write_text(
                "calib_time: 09-Jan-2012 13:57:47\n"
                "P_rect_02: 700 0 600 45 0 700 170 0 0 0 1 0\n"
                "P_rect_03: 700 0 600 -332 0 700 170 0 0 0 1 0\n")


class TestKITTISamples:
    def test_kitti15(self, shared_data):
        ds = create_dataset("kitti15", root=need(shared_data, "kitti2015"))
        assert ds.names() == ["000000_10", "000001_10"]
        fractions = []
        for s in ds:
            assert s.left.shape == s.right.shape == (375, 1242, 3) and s.left.dtype == np.uint8
            assert s.disp.dtype == np.float32 and s.valid.dtype == bool and s.noc is None
            assert (s.disp[~s.valid] == 0).all() and 4 < s.disp[s.valid].min() < s.disp.max() < 100
            assert s.max_disp == 192 and s.calib["focal"] == pytest.approx(721.5377)
            assert s.calib["source"].startswith("default")
            fractions.append(s.valid.mean())
        np.testing.assert_allclose(fractions, [0.191, 0.230], atol=0.002)

    def test_kitti12(self, shared_data):
        (s,) = create_dataset("kitti12", root=need(shared_data, "kitti2012"), max_disp=228)
        assert s.name == "000000_10" and s.left.shape == (370, 1226, 3) and s.max_disp == 228
        assert s.noc is None and s.valid.mean() == pytest.approx(0.358, abs=0.002)
        assert 4 < s.disp[s.valid].min() < s.disp.max() < 80

    def test_scenes(self, shared_data):
        ds = create_dataset("kitti15", root=need(shared_data, "kitti2015"), scenes=["000001_10"])
        assert ds.names() == ["000001_10"]
        assert create_dataset("kitti15", root=shared_data / "kitti2015", scenes="000001_10,000000_10").names() == [
            "000000_10", "000001_10"]  # a comma-separated string, kept in dataset order
        with pytest.raises(GStereoError, match="did you mean '000001_10'"):
            create_dataset("kitti15", root=shared_data / "kitti2015", scenes=["000001_11"])


class TestKITTIWritten:
    def test_noc_and_calib(self, tmp_path):
        _write_kitti15(tmp_path)
        s = create_dataset("kitti15", root=tmp_path)[1]
        assert s.name == "000001_10" and s.valid.sum() == 30 and s.noc.sum() == 21
        assert not (s.noc & ~s.valid).any()
        np.testing.assert_allclose(s.disp[s.valid], 12.5)
        assert s.calib["focal"] == 700 and s.calib["baseline"] == pytest.approx(377 / 700)

    def test_optional_folders_absent(self, tmp_path):
        _write_kitti15(tmp_path, noc=False, calib=False)
        s = create_dataset("kitti15", root=tmp_path)[0]
        assert s.noc is None and s.calib["baseline"] == pytest.approx(0.5327)

    def test_exception(self, tmp_path):
        with pytest.raises(GStereoError, match="data_scene_flow.zip.*cvlibs.net"):
            create_dataset("kitti15", root=tmp_path)
        with pytest.raises(GStereoError, match="data_stereo_flow.zip"):
            create_dataset("kitti12", root=tmp_path / "nowhere")
        with pytest.raises(GStereoError, match="no data root"):
            create_dataset("kitti15")
        _write_kitti15(tmp_path, frames=("000007_10",), gt=False)
        with pytest.raises(GStereoError, match="frame 000007_10 has no GT"):
            create_dataset("kitti15", root=tmp_path)
        with pytest.raises(GStereoError, match="split must be 'training' \\(with GT\\) or 'testing' \\(no GT\\)"):
            create_dataset("kitti15", root=tmp_path, split="validation")

    def test_exception_bad_calib(self, tmp_path):
        _write_kitti15(tmp_path, frames=("000000_10",))
        (tmp_path / "training/calib_cam_to_cam/000000.txt").write_text("P_rect_02: 1 2 3\n")
        with pytest.raises(GStereoError, match="P_rect_03"):
            create_dataset("kitti15", root=tmp_path)[0]


def test_registry_names_and_did_you_mean():
    names = set(list_datasets())
    assert {"kitti12", "kitti15", "middlebury", "eth3d", "sceneflow", "middlebury-v2", "middlebury-2006",
            "tartanair"} <= names
    with pytest.raises(GStereoError, match="did you mean 'kitti15'"):
        create_dataset("kitti-15", root=".")
