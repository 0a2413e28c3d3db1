"""Saved predictions: every layout and format written by `run --save-disp`, read back and re-scored
to the run record's metrics; `predict` on test splits without GT; a non-writable folder fails first."""

from __future__ import annotations

import os

import cv2
import numpy as np
import pytest

from gstereo import io
from gstereo import metrics as M
from gstereo.datasets import create_dataset
from gstereo.errors import GStereoError
from gstereo.evaluate import RunConfig, build_dataset, make_hints, run_split
from gstereo.pipelines import PIPELINES
from gstereo.pipelines.base import Pipeline
from gstereo.datasets import default_split
from gstereo.submission import DisparityWriter, layout_of, method_name, predict_split, read_disparity
from tests.datasets.test_eth3d import CALIB, _write_scene
from tests.datasets.test_kitti import _write_kitti15

TINY = 0.001  # a positive prediction below 1/256 px


class NoisyOracle(Pipeline):
    """Test pipeline: GT + seeded noise (float, sub-pixel), 0.5 px where there is no GT, a few tiny positives."""

    name = "test-noisy-oracle"

    def prepare(self, sample):
        self.gt, self.valid = sample.disp, sample.valid

    def predict(self, left, right, hints=None, hint_mask=None, k=10.0, c=1.0, max_disp=192):
        rng = np.random.default_rng(int(self.gt.sum()) % 1000)
        out = np.where(self.valid, self.gt + rng.normal(0, 1.5, self.gt.shape), 0.5).astype(np.float32)
        out = np.maximum(out, 0.0)
        out[-1, :3] = TINY
        out[-1, 3] = 0.0  # a prediction of 0 px: a value, not "no value"
        return out


if "test-noisy-oracle" not in PIPELINES:
    PIPELINES.register("test-noisy-oracle")(NoisyOracle)


def _write_middeval3(root, subset="trainingQ", scene="Toy", gt=True):
    d = root / subset / scene
    d.mkdir(parents=True)
    rng = np.random.default_rng(1)
    for im in ("im0", "im1"):
        cv2.imwrite(str(d / f"{im}.png"), rng.integers(0, 255, (6, 10, 3), dtype=np.uint8))
    (d / "calib.txt").write_text(CALIB.replace("ndisp=10", "ndisp=16"))
    if gt:
        g = np.linspace(2, 9, 60, dtype=np.float32).reshape(6, 10)
        g[0, 0] = np.inf
        io.write_pfm(d / "disp0GT.pfm", g)


def _rescore(cfg, paths, h=0.0):
    """Metrics of the saved maps ``{pair name: path}`` against the dataset's GT (per region, image
    mean), also at every threshold -h and +h (``bad<tau>-`` / ``bad<tau>+``)."""
    cfg = cfg.resolved()
    ds = build_dataset(cfg)
    taus = sorted({t + d for t in cfg.thresholds for d in (-h, 0.0, h)})
    counts = []
    for i in range(len(ds)):
        s = ds[i]
        _, m = make_hints(s, cfg)
        counts.append(M.evaluate_image(read_disparity(paths[s.name]), s.disp, s.valid, taus, s.noc, m))
    out = M.aggregate(counts, taus, "mean")
    for region in out.values():
        for t in cfg.thresholds:
            region[f"{M.bad_key(t)}-"], region[f"{M.bad_key(t)}+"] = region[M.bad_key(t - h)], region[M.bad_key(t + h)]
    return out


def _assert_same(record, cfg, paths, quantum=0.0):
    """Re-scored metrics equal the record's; with a quantised format (values within ``quantum / 2``
    of the prediction) avg within quantum / 2 and bad-N between the counts at N +- quantum / 2."""
    h = quantum / 2
    rescored = _rescore(cfg, paths, h)
    assert set(rescored) == set(record["regions"])
    for region, ours in record["regions"].items():
        got = rescored[region]
        for key in cfg.resolved().thresholds:
            k = M.bad_key(key)
            assert got[f"{k}+"] - 1e-9 <= ours[k] <= got[f"{k}-"] + 1e-9, (region, k, ours[k], got[f"{k}+"], got[f"{k}-"])
            if not quantum:
                assert got[k] == pytest.approx(ours[k], abs=1e-9)
        assert got["avg"] == pytest.approx(ours["avg"], abs=h + 1e-6), region
        if not quantum:
            assert got["d1"] == pytest.approx(ours["d1"], abs=1e-9)


class TestLayouts:
    def test_kitti_png_named_like_input_and_rescored(self, tmp_path):
        _write_kitti15(tmp_path / "k")
        cfg = RunConfig(dataset="kitti15", data_root=str(tmp_path / "k"), model="test-noisy-oracle")
        w = DisparityWriter(tmp_path / "out", "kitti15", "training")
        rec = run_split(cfg, results_dir=None, progress=False, on_pair=w.on_pair)
        assert sorted(p.relative_to(tmp_path / "out").as_posix() for p in w.written) == \
            ["disp_0/000000_10.png", "disp_0/000001_10.png"]
        raw = cv2.imread(str(w.written[0]), cv2.IMREAD_UNCHANGED)
        assert raw.dtype == np.uint16 and (raw[-1, :4] == 1).all()  # 0 and tiny positives stored as 1, not 0 (no value)
        paths = {p.stem: p for p in w.written}
        _assert_same(rec, cfg, paths, quantum=1 / 256)
        pred = NoisyOracle()
        s = create_dataset("kitti15", root=tmp_path / "k")[0]
        pred.prepare(s)
        d = pred.predict(s.left, s.right)
        err = np.abs(read_disparity(paths[s.name]) - d)
        assert err[d >= 1 / 256].max() <= 1 / 512 + 1e-6 and err.max() <= 1 / 256  # rounding; tiny ones -> 1/256

    def test_middeval3_layout_and_time(self, tmp_path):
        _write_middeval3(tmp_path / "mb")
        cfg = RunConfig(dataset="middlebury", data_root=str(tmp_path / "mb"), model="test-noisy-oracle", guide="test")
        w = DisparityWriter(tmp_path / "out", "middlebury", default_split("middlebury"), method=method_name("sgm", True))
        rec = run_split(cfg, results_dir=None, progress=False, on_pair=w.on_pair)
        d = tmp_path / "out" / "trainingQ" / "Toy"
        assert sorted(os.listdir(d)) == ["disp0sgmgd.pfm", "timesgmgd.txt"]
        assert float((d / "timesgmgd.txt").read_text()) == pytest.approx(rec["per_image"][0]["seconds"], rel=1e-5)
        _assert_same(rec, cfg, {"Toy": d / "disp0sgmgd.pfm"})

    def test_eth3d_layout_and_runtime(self, tmp_path):
        _write_scene(tmp_path / "eth", "delivery_area_1l")
        cfg = RunConfig(dataset="eth3d", data_root=str(tmp_path / "eth"), model="test-noisy-oracle")
        w = DisparityWriter(tmp_path / "out", "eth3d", "all")
        rec = run_split(cfg, results_dir=None, progress=False, on_pair=w.on_pair)
        d = tmp_path / "out" / "low_res_two_view"
        assert sorted(os.listdir(d)) == ["delivery_area_1l.pfm", "delivery_area_1l.txt"]
        key, value = (d / "delivery_area_1l.txt").read_text().split()
        assert key == "runtime" and float(value) >= 0
        _assert_same(rec, cfg, {"delivery_area_1l": d / "delivery_area_1l.pfm"})

    @pytest.mark.parametrize("fmt, suffix, tol", [("npy", ".npy", 0.0), ("pfm", ".pfm", 0.0), ("png16", ".png", 1 / 256)])
    def test_format_override(self, tmp_path, fmt, suffix, tol):
        cfg = RunConfig(dataset="synthetic", model="test-noisy-oracle", max_disp=16,
                        dataset_kwargs=dict(n=2, height=24, width=40, max_disp=16))
        w = DisparityWriter(tmp_path / "out", "synthetic", fmt=fmt)
        rec = run_split(cfg, results_dir=None, progress=False, on_pair=w.on_pair)
        assert [p.suffix for p in w.written] == [suffix] * 2 and all(p.parent == tmp_path / "out" for p in w.written)
        _assert_same(rec, cfg, {p.stem: p for p in w.written}, quantum=tol)

    def test_default_pfm(self, tmp_path):
        assert layout_of("sceneflow") == "pfm" and layout_of("kitti12") == "kitti"
        w = DisparityWriter(tmp_path, "tartanair")
        w.write("a/b", np.full((2, 3), 1.5, np.float32), 0.1)
        assert np.array_equal(read_disparity(tmp_path / "a" / "b.pfm"), np.full((2, 3), 1.5, np.float32))


class TestException:
    def test_unknown_format(self, tmp_path):
        with pytest.raises(GStereoError, match="--save-disp-format must be one of npy, pfm, png16; got 'tiff'"):
            DisparityWriter(tmp_path, "kitti15", fmt="tiff")
        with pytest.raises(GStereoError, match="unknown disparity file type"):
            read_disparity(tmp_path / "x.bmp")

    def test_not_writable_before_work(self, tmp_path):
        blocker = tmp_path / "file"
        blocker.write_text("not a folder")
        with pytest.raises(GStereoError, match="--save-disp .* is not a writable folder"):
            DisparityWriter(blocker / "sub", "kitti15")
        if os.geteuid() != 0:  # root writes anywhere
            ro = tmp_path / "ro"
            ro.mkdir(0o500)
            with pytest.raises(GStereoError, match="not a writable folder"):
                DisparityWriter(ro, "kitti15")


class TestPredict:
    def test_kitti_testing_with_hint_files(self, tmp_path):
        _write_kitti15(tmp_path / "k")
        (tmp_path / "k" / "training").rename(tmp_path / "k" / "testing")  # same folders; GT ignored there
        ds = create_dataset("kitti15", root=tmp_path / "k", split="testing")
        assert len(ds) == 2 and not ds[0].valid.any() and ds[0].noc is None
        hints = tmp_path / "hints"
        hints.mkdir()
        g = np.zeros((4, 10), np.float32)
        g[2, 5] = 7.0
        for f in ("000000_10", "000001_10"):
            io.write_kitti_png(hints / f"{f}.png", g)
        cfg = RunConfig(dataset="kitti15", data_root=str(tmp_path / "k"), split="testing", model="sgm", guide="test",
                        hints="file", hint_kwargs={"dir": str(hints)}, max_disp=8)
        out = predict_split(cfg, DisparityWriter(tmp_path / "sub", "kitti15", "testing"), progress=False)
        assert out["pairs"] == 2 and sorted(p.name for p in out["files"]) == ["000000_10.png", "000001_10.png"]
        assert read_disparity(out["files"][0]).shape == (4, 10)

    def test_hints_only_from_files_or_lidar(self, tmp_path):
        cfg = RunConfig(dataset="kitti15", data_root=str(tmp_path), split="testing", guide="test")
        with pytest.raises(GStereoError, match="only from files .* or LiDAR"):
            predict_split(cfg, DisparityWriter(tmp_path / "sub", "kitti15"), progress=False)

    def test_test_splits_of_middeval3_and_eth3d(self, tmp_path):
        _write_middeval3(tmp_path / "mb", "testQ", "Australia", gt=False)
        s = create_dataset("middlebury", root=tmp_path / "mb", split="testQ")[0]
        assert s.name == "Australia" and not s.valid.any() and s.max_disp == 16
        d = tmp_path / "eth" / "two_view_test" / "lakeside_1l"
        d.mkdir(parents=True)
        for im in ("im0", "im1"):
            cv2.imwrite(str(d / f"{im}.png"), np.full((6, 10), 90, np.uint8))
        (d / "calib.txt").write_text(CALIB)
        e = create_dataset("eth3d", root=tmp_path / "eth", split="testing")
        assert e.names() == ["lakeside_1l"] and not e[0].valid.any()
