"""gstereo.lidar: KITTI calibration, Velodyne scans, z-buffered projection, LiDAR-like sampling."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from gstereo import lidar
from gstereo.errors import GStereoError
from gstereo.io import read_kitti_png
from tests.conftest import need

F, CX, CY, B = 700.0, 40.0, 25.0, 0.5  # synthetic rectified camera: f px, principal point, baseline m
SHAPE = (50, 80)
# Velodyne axes (x forward, y left, z up) -> camera axes (x right, y down, z forward)
VELO_TO_CAM = np.array([[0.0, -1.0, 0.0], [0.0, 0.0, -1.0], [1.0, 0.0, 0.0]])
T_VELO = np.array([0.1, -0.2, 0.3])  # metres


def synthetic_calib() -> lidar.Calib:
    P2 = np.array([[F, 0, CX, 0.0], [0, F, CY, 0.0], [0, 0, 1, 0.0]])
    P3 = P2.copy()
    P3[0, 3] = -F * B
    return lidar.Calib(P2, P3, np.eye(3), np.hstack([VELO_TO_CAM, T_VELO[:, None]]), SHAPE)


def velo_point(u: float, v: float, z: float) -> np.ndarray:
    """The Velodyne point that lands on pixel (u, v) at depth z in the synthetic camera (inverse model)."""
    cam = np.array([(u - CX) * z / F, (v - CY) * z / F, z])
    return VELO_TO_CAM.T @ (cam - T_VELO)


def write_raw_calib(date_dir: Path, calib: lidar.Calib) -> None:
    date_dir.mkdir(parents=True, exist_ok=True)
    fmt = lambda a: " ".join(f"{x:.12e}" for x in np.ravel(a))  # noqa: E731
    H, W = calib.shape
    (date_dir / "calib_cam_to_cam.txt").write_text(
        "calib_time: 09-Jan-2012 13:57:47\ncorner_dist: 9.950000e-02\n"
        f"S_rect_02: {W:.6e} {H:.6e}\nR_rect_00: {fmt(calib.R_rect_00)}\n"
        f"P_rect_02: {fmt(calib.P_rect_02)}\nP_rect_03: {fmt(calib.P_rect_03)}\n"
    )
    (date_dir / "calib_velo_to_cam.txt").write_text(
        f"calib_time: 15-Mar-2012 11:37:16\nR: {fmt(calib.Tr_velo_to_cam[:, :3])}\nT: {fmt(calib.Tr_velo_to_cam[:, 3])}\n"
        "delta_f: 0 0\ndelta_c: 0 0\n"
    )


def write_scan(path: Path, pts: np.ndarray) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    scan = np.hstack([pts, np.full((len(pts), 1), 0.5)]).astype(np.float32)
    scan.tofile(path)


def independent_hints(points: np.ndarray, c2c: Path, v2c: Path, shape):
    """Reference projection written from the devkit's formulas, step by step, with a dict z-buffer."""
    vals = {}
    for line in list(c2c.read_text().splitlines()) + list(v2c.read_text().splitlines()):
        k, _, v = line.partition(":")
        try:
            vals[k.strip()] = np.array(v.split(), float)
        except ValueError:
            pass
    R, T = vals["R"].reshape(3, 3), vals["T"]
    Rr, P2, P3 = vals["R_rect_00"].reshape(3, 3), vals["P_rect_02"].reshape(3, 4), vals["P_rect_03"].reshape(3, 4)
    cam0 = (R @ points[:, :3].T.astype(float)).T + T  # velodyne -> unrectified cam 0
    rect = (Rr @ cam0.T).T  # rectified cam 0
    img = (P2[:, :3] @ rect.T).T + P2[:, 3]  # cam 2 image
    f, b = P2[0, 0], -(P3[0, 3] - P2[0, 3]) / P2[0, 0]
    best = {}
    for (x, y, z) in img:
        if z <= 0:
            continue
        u, v = int(np.floor(x / z + 0.5)), int(np.floor(y / z + 0.5))
        if 0 <= u < shape[1] and 0 <= v < shape[0] and (best.get((v, u), np.inf) > z):
            best[(v, u)] = z
    disp = np.zeros(shape, np.float32)
    for (v, u), z in best.items():
        disp[v, u] = f * b / z
    return disp, disp > 0


# ------------------------------------------------------------------------------ calibration
class TestCalib:
    def test_shared_raw_and_object_agree(self, shared_data):
        raw = lidar.read_raw_calib(need(shared_data, "kitti_raw/2011_09_26"))
        obj_file = next(need(shared_data, "kitti_velodyne").glob("*/calib/*.txt"))
        obj = lidar.read_object_calib(obj_file)
        assert raw.shape == (375, 1242) and obj.shape is None
        np.testing.assert_allclose(raw.velo_to_image(), obj.velo_to_image(), rtol=1e-9, atol=1e-9)
        assert raw.focal == pytest.approx(721.5377)
        # cam 2 sits 6 cm left of cam 0, cam 3 47 cm right: 53.3 cm between them
        assert raw.baseline == pytest.approx((44.85728 + 339.5242) / 721.5377, rel=1e-6)
        assert 0.53 < raw.baseline < 0.54

    def test_synthetic_round_trip(self, tmp_path):
        c = synthetic_calib()
        write_raw_calib(tmp_path, c)
        r = lidar.read_raw_calib(tmp_path)
        assert r.shape == SHAPE and r.focal == pytest.approx(F) and r.baseline == pytest.approx(B)
        np.testing.assert_allclose(r.velo_to_image(), c.velo_to_image(), atol=1e-9)

    def test_exception(self, tmp_path):
        with pytest.raises(GStereoError, match="not found"):
            lidar.read_raw_calib(tmp_path)
        write_raw_calib(tmp_path, synthetic_calib())
        (tmp_path / "calib_velo_to_cam.txt").write_text("R: 1 0 0 0 1 0 0 0 1\n")
        with pytest.raises(GStereoError, match="'T'"):
            lidar.read_raw_calib(tmp_path)
        bad = tmp_path / "obj.txt"
        bad.write_text("P2: 1 2 3\n")
        with pytest.raises(GStereoError, match="P2 has 3 values"):
            lidar.read_object_calib(bad)


class TestReadVelodyne:
    def test_smoke(self, tmp_path):
        pts = np.arange(12, dtype=np.float32).reshape(4, 3)
        write_scan(tmp_path / "a.bin", pts)
        out = lidar.read_velodyne(tmp_path / "a.bin")
        assert out.shape == (4, 4) and out.dtype == np.float32
        np.testing.assert_array_equal(out[:, :3], pts)

    def test_exception(self, tmp_path):
        (tmp_path / "c.bin").write_bytes(b"\0" * 17)
        with pytest.raises(GStereoError, match="multiple of 16"):
            lidar.read_velodyne(tmp_path / "c.bin")
        with pytest.raises(GStereoError, match="not found"):
            lidar.read_velodyne(tmp_path / "missing.bin")


# ------------------------------------------------------------------------------- projection
class TestProject:
    def test_known_pixels(self):
        c = synthetic_calib()
        targets = [(10, 5, 4.0), (70, 40, 25.0), (0, 0, 7.5), (79, 49, 60.0)]
        pts = np.array([velo_point(u, v, z) for u, v, z in targets])
        depth, mask = lidar.project(pts, c, SHAPE)
        assert mask.sum() == len(targets)
        for u, v, z in targets:
            assert mask[v, u] and depth[v, u] == pytest.approx(z, rel=1e-5)
        disp, m2 = lidar.lidar_hints(pts, c, SHAPE)
        np.testing.assert_array_equal(m2, mask)
        for u, v, z in targets:
            assert disp[v, u] == pytest.approx(F * B / z, rel=1e-5)

    def test_zbuffer_nearest_wins(self):
        c = synthetic_calib()
        pts = np.array([velo_point(30, 20, 20.0), velo_point(30.2, 19.9, 5.0), velo_point(29.8, 20.1, 12.0)])
        for order in ([0, 1, 2], [1, 2, 0], [2, 0, 1]):
            depth, mask = lidar.project(pts[order], c, SHAPE)
            assert mask.sum() == 1 and depth[20, 30] == pytest.approx(5.0, rel=1e-5)

    def test_behind_and_outside_dropped(self):
        c = synthetic_calib()
        front = velo_point(30, 20, 10.0)
        cam = VELO_TO_CAM @ front + T_VELO
        behind = VELO_TO_CAM.T @ (-cam - T_VELO)  # mirrored through the camera centre: same ray, z < 0
        outside = [velo_point(-3, 20, 10.0), velo_point(30, 55, 10.0), velo_point(80.6, 10, 10.0)]
        depth, mask = lidar.project(np.array([behind, *outside]), c, SHAPE)
        assert not mask.any() and not depth.any()
        depth, mask = lidar.project(np.array([behind, front]), c, SHAPE)
        assert mask.sum() == 1 and depth[20, 30] == pytest.approx(10.0, rel=1e-5)

    def test_consistency_filter(self):
        c = synthetic_calib()
        fg = [velo_point(u, v, 5.0) for u in range(20, 30, 2) for v in range(10, 20, 3)]  # 70 px disparity
        bg_hidden = velo_point(25, 14, 50.0)  # background seen through the foreground (7 px)
        bg_far = velo_point(70, 40, 50.0)  # isolated background point: kept
        pts = np.array(fg + [bg_hidden, bg_far])
        _, raw = lidar.project(pts, c, SHAPE)
        _, filt = lidar.project(pts, c, SHAPE, filter="consistency")
        assert raw[14, 25] and not filt[14, 25]
        assert filt[40, 70] and filt.sum() == raw.sum() - 1
        with pytest.raises(GStereoError, match="filter"):
            lidar.project(pts, c, SHAPE, filter="median")

    def test_exception(self):
        with pytest.raises(GStereoError, match=r"\(N, 3\)"):
            lidar.project(np.zeros((5, 2)), synthetic_calib(), SHAPE)


class TestSharedVelodyneFrame:
    def test_density_and_range(self, shared_data):
        root = need(shared_data, "kitti_velodyne")
        scan = lidar.read_velodyne(next(root.glob("*/velodyne/*.bin")))
        calib = lidar.read_object_calib(next(root.glob("*/calib/*.txt")))
        disp, mask = lidar.lidar_hints(scan, calib, (375, 1242))
        assert 0.035 < mask.mean() < 0.047  # about 4% of the image
        vals = disp[mask]
        assert 4.5 < vals.min() and vals.max() < 70.0 and np.percentile(vals, 1) > 5.0
        _, fmask = lidar.lidar_hints(scan, calib, (375, 1242), filter="consistency")
        assert fmask.sum() < mask.sum() and (fmask <= mask).all()

    def test_against_independent_projection(self, shared_data):
        cal = need(shared_data, "kitti_raw/2011_09_26")
        scan = lidar.read_velodyne(next(need(shared_data, "kitti_velodyne").glob("*/velodyne/*.bin")))
        ref, ref_mask = independent_hints(scan, cal / "calib_cam_to_cam.txt", cal / "calib_velo_to_cam.txt", (375, 1242))
        disp, mask = lidar.lidar_hints(scan, lidar.read_raw_calib(cal), (375, 1242))
        assert (mask != ref_mask).sum() <= 2  # rounding ties at exactly .5 px
        both = mask & ref_mask
        np.testing.assert_allclose(disp[both], ref[both], rtol=1e-5)


# ------------------------------------------------------------------------- simulated LiDAR
class TestLidarLikeSampling:
    def test_kitti_density_and_rows(self, shared_data):
        disp, valid = read_kitti_png(need(shared_data, "kitti2015/training/disp_occ_0/000000_10.png"))
        hints, mask = lidar.lidar_like_sampling(disp, valid, seed=3)
        assert 0.03 < mask.mean() < 0.05
        assert (mask <= valid).all() and np.array_equal(hints[mask], disp[mask]) and not hints[~mask].any()
        rows = np.flatnonzero(mask.any(1))
        assert len(rows) <= 64
        gaps = np.diff(rows)
        upper = gaps[rows[1:] < 0.46 * 375 + 60]
        lower = gaps[rows[1:] > 0.46 * 375 + 120]
        assert upper.mean() < lower.mean()  # beams denser near the horizon

    def test_seed_and_beams(self):
        rng = np.random.default_rng(0)
        disp = rng.uniform(1, 50, (375, 1242)).astype(np.float32)
        valid = np.ones_like(disp, bool)
        a = lidar.lidar_like_sampling(disp, valid, seed=1)[1]
        b = lidar.lidar_like_sampling(disp, valid, seed=1)[1]
        c = lidar.lidar_like_sampling(disp, valid, seed=2)[1]
        assert np.array_equal(a, b) and not np.array_equal(a, c)
        assert abs(a.mean() - 0.04) < 0.004
        few = lidar.lidar_like_sampling(disp, valid, beams=32)[1]
        assert few.any(1).sum() < a.any(1).sum() and abs(few.mean() - 0.04) < 0.004
        capped = lidar.lidar_like_sampling(disp, valid, beams=16)[1]  # 12 rows in view < 4%: all taken
        assert capped.mean() == pytest.approx(capped.any(1).sum() / 375) and capped.mean() < 0.04
        phys = lidar.lidar_like_sampling(disp, valid, density=None)[1]
        assert 0.02 < phys.mean() < 0.06  # one return per 0.19 deg on ~46 rows

    def test_exception(self):
        z = np.zeros((4, 4), np.float32)
        with pytest.raises(GStereoError, match="even beams"):
            lidar.lidar_like_sampling(z, z > 0, beams=63)
        with pytest.raises(GStereoError, match="same"):
            lidar.lidar_like_sampling(z, np.zeros((4, 5), bool))


class TestHintsForSample:
    def test_protocols(self, shared_data):
        from gstereo.datasets import create_dataset

        ds = create_dataset("kitti-velodyne", root=need(shared_data, "kitti_velodyne"))
        s = ds[0]
        g, m = lidar.hints_for_sample(s, "lidar")
        assert 0.035 < m.mean() < 0.047 and g.dtype == np.float32
        s.disp[200:] = 20.0
        s.valid[200:] = True
        g, m = lidar.hints_for_sample(s, "lidar-sim", seed=0, beams=32)
        assert m.any() and np.all(g[m] == 20.0)
        with pytest.raises(GStereoError, match="unknown LiDAR"):
            lidar.hints_for_sample(s, "radar")
        s.extra.clear()
        with pytest.raises(GStereoError, match="needs a Velodyne scan"):
            lidar.hints_for_sample(s, "lidar")


class TestAgainstStereo:
    def test_hints_agree_with_sgm(self, shared_data):
        """On the real frame the projected scan agrees with SGM (a scale error in f*b would not),
        and the consistency filter removes mostly points that disagree."""
        from gstereo.datasets import create_dataset
        from gstereo.pipelines import create_pipeline

        s = create_dataset("kitti-velodyne", root=need(shared_data, "kitti_velodyne"))[0]
        pred = create_pipeline("sgm").predict(s.left, s.right, max_disp=128)
        scan, calib = lidar.read_velodyne(s.extra["velodyne"]), s.extra["calib"]
        g, m = lidar.lidar_hints(scan, calib, (375, 1242))
        gf, mf = lidar.lidar_hints(scan, calib, (375, 1242), filter="consistency")
        agree = lambda d, k: float((np.abs(pred[k] - d[k]) < 2).mean())  # noqa: E731
        assert agree(g, m) > 0.7  # measured 0.80
        assert agree(gf, mf) > agree(g, m)  # measured 0.83
        assert agree(g * 1.1, m) < 0.4  # a 10% baseline error: measured 0.19
