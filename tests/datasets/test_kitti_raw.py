"""kitti-raw (official drive layout + depth-completion GT) and kitti-velodyne (object layout) datasets."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from gstereo import lidar
from gstereo.datasets import create_dataset
from gstereo.errors import GStereoError
from tests.conftest import need
from tests.test_lidar import SHAPE, synthetic_calib, velo_point, write_raw_calib, write_scan

DATE, DRIVE = "2011_09_26", "2011_09_26_drive_0011"
FRAMES = [f"{i:010d}" for i in range(4)]


def write_drive(root: Path, gt_frames=FRAMES[1:3], gt_base: Path | None = None, date_calib: Path | None = None,
                depths=(7.0, 14.0)) -> Path:
    """A tiny drive in the official raw layout; GT (uint16 depth*256) only for ``gt_frames``.

    GT: ``depths[0]`` on rows 30+, ``depths[1]`` on rows 40+, columns 50+. The right image is the
    left shifted by the disparity of ``depths[0]`` (a consistent pair when both depths are equal);
    the scan has points on a grid of that region (and one at 14 m in the calibration tests)."""
    date = root / DATE
    if date_calib is None:
        write_raw_calib(date, synthetic_calib())
    else:
        date.mkdir(parents=True, exist_ok=True)
        for f in ("calib_cam_to_cam.txt", "calib_velo_to_cam.txt"):
            (date / f).write_bytes((date_calib / f).read_bytes())
    drive = date / f"{DRIVE}_sync"
    H, W = SHAPE
    rng = np.random.default_rng(0)
    gt_dir = (gt_base or drive) / "proj_depth" / "groundtruth" / "image_02"
    gt_dir.mkdir(parents=True, exist_ok=True)
    shift = int(round(700.0 * 0.5 / depths[0]))
    for fr in FRAMES:
        left = cv2.GaussianBlur(rng.integers(0, 255, (H, W + shift, 3), dtype=np.uint8), (3, 3), 0)
        for cam, img in (("image_02", left[:, :W]), ("image_03", left[:, shift:])):  # left(x) = right(x - d)
            (drive / cam / "data").mkdir(parents=True, exist_ok=True)
            cv2.imwrite(str(drive / cam / "data" / f"{fr}.png"), np.ascontiguousarray(img))
        pts = [velo_point(10, 30, depths[0]), velo_point(60, 40, depths[1])]
        if depths[0] == depths[1]:
            pts += [velo_point(u, v, depths[0]) for v in range(32, H, 4) for u in range(2, W, 5)]
        write_scan(drive / "velodyne_points" / "data" / f"{fr}.bin", np.array(pts))
        if fr in gt_frames:
            depth = np.zeros((H, W), np.uint16)
            depth[30:, :] = int(depths[0] * 256)
            depth[40:, 50:] = int(depths[1] * 256)
            cv2.imwrite(str(gt_dir / f"{fr}.png"), depth)
    return drive


class TestKittiRaw:
    def test_smoke(self, tmp_path):
        write_drive(tmp_path)
        ds = create_dataset("kitti-raw", root=tmp_path)
        assert len(ds) == 2 and ds.skipped == 2
        assert ds.names() == [f"{DRIVE}/{FRAMES[1]}", f"{DRIVE}/{FRAMES[2]}"]
        s = ds[0]
        assert s.left.shape == (*SHAPE, 3) and s.max_disp == 192
        assert isinstance(s.extra["calib"], lidar.Calib) and Path(s.extra["velodyne"]).is_file()
        # GT depth -> disparity with f b / z of the rectified calibration
        f_b = 700.0 * 0.5
        assert s.valid.sum() == 20 * 80 and not s.valid[:30].any()
        assert s.disp[35, 5] == pytest.approx(f_b / 7.0, rel=1e-5)
        assert s.disp[45, 60] == pytest.approx(f_b / 14.0, rel=1e-5)
        assert s.extra["depth_gt"][45, 60] == pytest.approx(14.0)
        assert s.calib["focal"] == pytest.approx(700.0) and s.calib["baseline"] == pytest.approx(0.5)

    def test_lidar_hints_match_gt(self, tmp_path):
        write_drive(tmp_path)
        s = create_dataset("kitti-raw", root=tmp_path)[0]
        g, m = lidar.hints_for_sample(s, "lidar")
        assert m.sum() == 2 and m[30, 10] and m[40, 60]
        np.testing.assert_allclose(g[m], s.disp[m], rtol=1e-5)

    def test_release_layout_gt_root_and_drives(self, tmp_path):
        gt_root = tmp_path / "data_depth_annotated"
        write_drive(tmp_path / "raw", gt_frames=FRAMES, gt_base=gt_root / "val" / f"{DRIVE}_sync")
        ds = create_dataset("kitti-raw", root=tmp_path / "raw", gt_root=gt_root, drives=[DRIVE])
        assert len(ds) == 4 and ds.skipped == 0
        assert len(create_dataset("kitti-raw", root=tmp_path / "raw")) == 0  # GT not beside the drive
        ds = create_dataset("kitti-raw", root=tmp_path / "raw", gt_root=gt_root, scenes=[f"{DRIVE}/{FRAMES[3]}"])
        assert ds.names() == [f"{DRIVE}/{FRAMES[3]}"]

    def test_exception(self, tmp_path):
        with pytest.raises(GStereoError, match="not found"):
            create_dataset("kitti-raw", root=tmp_path / "nope")
        with pytest.raises(GStereoError, match="no <date>"):
            create_dataset("kitti-raw", root=tmp_path)
        write_drive(tmp_path)
        with pytest.raises(GStereoError, match="drive_0005 not in"):
            create_dataset("kitti-raw", root=tmp_path, drives=["2011_09_26_drive_0005"])
        (tmp_path / DATE / "calib_cam_to_cam.txt").unlink()
        ds = create_dataset("kitti-raw", root=tmp_path)
        with pytest.raises(GStereoError, match="calib_cam_to_cam"):
            ds[0]

    def test_real_calibration(self, tmp_path, shared_data):
        cal = need(shared_data, "kitti_raw/2011_09_26")
        write_drive(tmp_path, date_calib=cal)
        s = create_dataset("kitti-raw", root=tmp_path)[0]
        assert s.calib["focal"] == pytest.approx(721.5377)
        assert s.disp[35, 5] == pytest.approx(721.5377 * 0.5327254 / 7.0, rel=1e-5)


class TestKittiVelodyne:
    def test_shared_frame(self, shared_data):
        ds = create_dataset("kitti-velodyne", root=need(shared_data, "kitti_velodyne"))
        assert len(ds) == 1
        s = ds[0]
        assert s.left.shape == (375, 1242, 3) and not s.valid.any()
        assert s.calib["baseline"] == pytest.approx(0.5327, abs=1e-4)
        g, m = lidar.hints_for_sample(s, "lidar")
        assert 0.035 < m.mean() < 0.047


class TestRunCli:
    def test_sgm_lidar_guided_run(self, tmp_path):
        """gstereo run kitti-raw --model sgm --guide test --hints lidar: bad-2/avg on All and NoG."""
        from typer.testing import CliRunner

        from gstereo.cli import app

        write_drive(tmp_path / "raw", depths=(35.0, 35.0))  # a 10 px plane
        args = ["run", "kitti-raw", "--data-root", str(tmp_path / "raw"), "--model", "sgm", "--max-disp", "24",
                "--results", str(tmp_path / "res")]
        r = CliRunner().invoke(app, args + ["--guide", "test", "--hints", "lidar", "--json"])
        assert r.exit_code == 0, r.output
        import json

        rec = json.loads(r.output.strip().splitlines()[-1])
        assert rec["config"]["hints"] == "lidar" and rec["dataset"]["pairs"] == 2 and rec["dataset"]["skipped"] == 2
        assert 0.015 < rec["hint_density"]["image"] < 0.03  # 82 points on 50x80
        for region in ("all", "nog"):
            assert {"bad2", "avg"} <= set(rec["regions"][region])
            assert rec["regions"][region]["avg"] < 0.5  # a textured 10 px plane
        assert rec["regions"]["nog"]["n"] < rec["regions"]["all"]["n"]
        r = CliRunner().invoke(app, args + ["--guide", "test", "--hints", "lidar"])
        assert r.exit_code == 0 and "nog" in r.output and "all" in r.output
