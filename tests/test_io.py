"""gstereo.io: PFM, KITTI PNG, scaled PNG, images and calib files (round trips and one-line errors)."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from gstereo.errors import GStereoError
from gstereo.io import (read_gray, read_image, read_kitti_calib, read_kitti_png, read_middlebury_calib,
                        read_pair, read_pfm, read_scaled_png, write_kitti_png, write_pfm)
from tests.conftest import need


class TestPFM:
    @pytest.mark.parametrize("little", [True, False])
    @pytest.mark.parametrize("shape", [(5, 7), (4, 6, 3)])
    def test_round_trip(self, tmp_path, little, shape):
        a = np.random.default_rng(0).normal(size=shape).astype(np.float32) * 100
        a[0, 0] = np.inf
        write_pfm(tmp_path / "a.pfm", a, little_endian=little)
        b = read_pfm(tmp_path / "a.pfm")
        assert b.dtype == np.float32 and b.shape == shape
        np.testing.assert_array_equal(a, b)
        assert (tmp_path / "a.pfm").read_bytes()[:2] == (b"PF" if len(shape) == 3 else b"Pf")

    @pytest.mark.parametrize("scale,fmt", [("-1.0", "<f4"), ("1.0", ">f4"), ("-0.003922", "<f4"), ("+2.5", ">f4")])
    def test_feature_bottom_up_and_scale_sign(self, tmp_path, scale, fmt):
        # file rows are bottom-up: the first stored row is the image's last row
        rows = np.array([[1, 2, 3], [4, 5, 6]], np.float32)
        (tmp_path / "h.pfm").write_bytes(f"Pf\n3 2\n{scale}\n".encode() + rows.astype(fmt).tobytes())
        np.testing.assert_array_equal(read_pfm(tmp_path / "h.pfm"), rows[::-1])

    def test_feature_sceneflow_header_spaces(self, shared_data):
        # FlyingThings3D writes "Pf \n960 540 \n-1.0\n"
        d = read_pfm(need(shared_data, "sceneflow/flyingthings3d/disparity/TEST/A/0000/left/0006.pfm"))
        assert d.shape == (540, 960) and np.isfinite(d).all() and 0 < d.min() < d.max() < 192

    @pytest.mark.parametrize("content", [b"", b"P6\n3 2\n255\n", b"Pf\n3 2\n-1.0\n" + b"\0" * 20,
                                         b"Pf\n0 2\n-1.0\n", b"Pf\n3 2\n0\n" + b"\0" * 24, b"Pfx3 2 1\n"])
    def test_exception_corrupt(self, tmp_path, content):
        p = tmp_path / "bad.pfm"
        p.write_bytes(content)
        with pytest.raises(GStereoError) as e:
            read_pfm(p)
        assert str(p) in str(e.value) and "\n" not in str(e.value)

    def test_exception_missing_and_bad_shape(self, tmp_path):
        with pytest.raises(GStereoError, match="not found"):
            read_pfm(tmp_path / "none.pfm")
        with pytest.raises(GStereoError, match=r"\(2, 3, 2\)"):
            write_pfm(tmp_path / "x.pfm", np.zeros((2, 3, 2)))


class TestKittiPNG:
    def test_round_trip(self, tmp_path):
        rng = np.random.default_rng(1)
        d = np.round(rng.uniform(0.5, 200, size=(6, 9)) * 256) / 256
        d[2, :4] = 0
        write_kitti_png(tmp_path / "d.png", d)
        raw = cv2.imread(str(tmp_path / "d.png"), cv2.IMREAD_UNCHANGED)
        assert raw.dtype == np.uint16 and raw[2, 0] == 0 and raw[0, 0] == round(d[0, 0] * 256)
        disp, valid = read_kitti_png(tmp_path / "d.png")
        assert disp.dtype == np.float32 and valid.dtype == bool
        np.testing.assert_array_equal(valid, d > 0)
        np.testing.assert_allclose(disp, d, atol=1e-6)

    def test_feature_explicit_valid_keeps_tiny_values(self, tmp_path):
        d = np.array([[0.001, 5.0], [7.0, 300.0]])
        valid = np.array([[True, False], [True, True]])
        write_kitti_png(tmp_path / "d.png", d, valid)
        disp, v = read_kitti_png(tmp_path / "d.png")
        np.testing.assert_array_equal(v, valid)
        assert disp[0, 0] == 1 / 256 and disp[1, 1] == 65535 / 256  # clipped into the format's range

    def test_exception(self, tmp_path):
        cv2.imwrite(str(tmp_path / "u8.png"), np.zeros((3, 3), np.uint8))
        with pytest.raises(GStereoError, match="16-bit"):
            read_kitti_png(tmp_path / "u8.png")
        with pytest.raises(GStereoError, match=r"\(2, 2, 2\)"):
            write_kitti_png(tmp_path / "x.png", np.zeros((2, 2, 2)))
        with pytest.raises(GStereoError, match="does not match"):
            write_kitti_png(tmp_path / "x.png", np.zeros((2, 2)), np.zeros((3, 2), bool))
        (tmp_path / "junk.png").write_bytes(b"not a png")
        with pytest.raises(GStereoError, match="unreadable"):
            read_kitti_png(tmp_path / "junk.png")

    def test_scaled_png(self, tmp_path):
        cv2.imwrite(str(tmp_path / "g.png"), np.array([[0, 16], [32, 255]], np.uint8))
        d, v = read_scaled_png(tmp_path / "g.png", 16)
        np.testing.assert_array_equal(d, np.array([[0, 1], [2, 255 / 16]], np.float32))
        np.testing.assert_array_equal(v, [[False, True], [True, True]])
        with pytest.raises(GStereoError, match="scale"):
            read_scaled_png(tmp_path / "g.png", 0)


class TestImage:
    def test_smoke_rgb_order_and_gray(self, tmp_path):
        bgr = np.zeros((2, 3, 3), np.uint8)
        bgr[..., 2] = 200  # red in OpenCV's BGR
        cv2.imwrite(str(tmp_path / "c.png"), bgr)
        rgb = read_image(tmp_path / "c.png")
        assert rgb.shape == (2, 3, 3) and rgb.dtype == np.uint8 and (rgb[..., 0] == 200).all() and rgb[..., 2].max() == 0
        cv2.imwrite(str(tmp_path / "g.png"), np.full((4, 5), 77, np.uint8))
        g = read_image(tmp_path / "g.png")
        assert g.shape == (4, 5, 3) and (g == 77).all()
        assert read_gray(tmp_path / "c.png").shape == (2, 3)

    def test_exception(self, tmp_path):
        with pytest.raises(GStereoError, match="not found.*none.png"):
            read_image(tmp_path / "none.png")
        (tmp_path / "junk.png").write_bytes(b"\x89PNG garbage")
        with pytest.raises(GStereoError, match="unreadable image"):
            read_image(tmp_path / "junk.png")

    def test_pair_equals_two_reads_and_names_the_bad_file(self, tmp_path):
        rng = np.random.default_rng(0)
        for name in ("l.png", "r.png"):
            cv2.imwrite(str(tmp_path / name), rng.integers(0, 256, (5, 9, 3)).astype(np.uint8))
        left, right = read_pair(tmp_path / "l.png", tmp_path / "r.png")
        np.testing.assert_array_equal(left, read_image(tmp_path / "l.png"))
        np.testing.assert_array_equal(right, read_image(tmp_path / "r.png"))
        with pytest.raises(GStereoError, match="not found.*none.png"):
            read_pair(tmp_path / "l.png", tmp_path / "none.png")  # raised from the reader thread
        with pytest.raises(GStereoError, match="not found.*none.png"):
            read_pair(tmp_path / "none.png", tmp_path / "r.png")


class TestCalib:
    def test_middlebury_sample(self, shared_data):
        c = read_middlebury_calib(need(shared_data, "middlebury2014/trainingQ/Motorcycle/calib.txt"))
        assert c["focal"] == 999.421 and c["cx0"] == 294.182 and c["cx1"] == 326.96 and c["cy"] == 252.932
        assert c["doffs"] == 32.778 and c["baseline"] == 193.001 and c["ndisp"] == 70 and c["width"] == 741

    def test_exception(self, tmp_path):
        (tmp_path / "calib.txt").write_text("cam0=[1 0 2; 0 1]\n")
        with pytest.raises(GStereoError, match="cannot parse"):
            read_middlebury_calib(tmp_path / "calib.txt")
        (tmp_path / "calib.txt").write_text("baseline=3\n")
        with pytest.raises(GStereoError, match="no cam0"):
            read_middlebury_calib(tmp_path / "calib.txt")

    def test_kitti(self, shared_data):
        c = read_kitti_calib(need(shared_data, "kitti_raw/2011_09_26/calib_cam_to_cam.txt"))
        assert c["P_rect_02"].shape == (12,) and c["P_rect_02"][0] == pytest.approx(721.5377)
        assert "calib_time" not in c
