"""Robustness sweeps: configs per point, resumable runs, PNG curve, CLI; the KITTI 2015 density sweep."""

from __future__ import annotations

import numpy as np
import pytest

from gstereo import sweeps
from gstereo.errors import GStereoError
from gstereo.evaluate import RunConfig
from gstereo.pipelines import PIPELINES
from gstereo.pipelines.base import Pipeline
from tests.datasets.test_kitti_raw import write_drive


class HintEcho(Pipeline):
    """Test pipeline: predicts the hints where given and 0 elsewhere (error falls with density)."""

    name = "test-hint-echo"

    def predict(self, left, right, hints=None, hint_mask=None, k=10.0, c=1.0, max_disp=192):
        out = np.zeros(left.shape[:2], np.float32)
        if hints is not None:
            out[hint_mask] = hints[hint_mask]
        return out


if "test-hint-echo" not in PIPELINES:
    PIPELINES.register("test-hint-echo")(HintEcho)


@pytest.fixture
def base_cfg(tmp_path):
    write_drive(tmp_path / "raw")
    return RunConfig(dataset="kitti-raw", data_root=str(tmp_path / "raw"), model="test-hint-echo", hints="gt")


class TestPointConfig:
    def test_feature(self, base_cfg):
        assert sweeps.point_config("density", base_cfg, 0.02).density == 0.02
        n = sweeps.point_config("noise", base_cfg, 2.0)
        assert n.noise == 2.0 and n.guide == "test" and n.tag == "sweep"
        assert sweeps.point_config("outliers", base_cfg, 0.1).outliers == 0.1
        ls = sweeps.point_config("lidar-sim", base_cfg, 32)
        assert ls.hints == "lidar-sim" and ls.hint_kwargs == {"beams": 32} and base_cfg.hint_kwargs == {}
        ld = sweeps.point_config("density", RunConfig(hints="lidar-sim"), 0.1)
        assert ld.hint_kwargs == {"density": 0.1}
        b = sweeps.baseline_config("noise", n)
        assert b.guide == "none" and b.noise == 0.0

    def test_exception(self, base_cfg):
        with pytest.raises(GStereoError, match="unknown sweep"):
            sweeps.point_config("blur", base_cfg, 1.0)
        with pytest.raises(GStereoError, match="unknown sweep"):
            sweeps.run_sweep("blur", base_cfg)


class TestRunSweep:
    def test_density_resume_and_plot(self, base_cfg, tmp_path, monkeypatch):
        res = sweeps.run_sweep("density", base_cfg, [0.05, 0.2, 0.6], results_dir=tmp_path / "res", progress=False)
        assert res["metric"] == "bad2" and [r["value"] for r in res["rows"]] == [0.05, 0.2, 0.6]
        avg = [r["all_avg"] for r in res["rows"]]
        assert avg[0] > avg[1] > avg[2] > 0 and res["baseline"]["all_avg"] > avg[0]
        # NoG pixels never get a hint, so they keep the pipeline's fill value
        assert all(r["nog_bad2"] == pytest.approx(100.0) for r in res["rows"])
        assert len(list((tmp_path / "res").glob("*.json"))) == 4

        def no_run(*a, **k):
            raise AssertionError("a finished point was run again")

        monkeypatch.setattr(sweeps, "run_split", no_run)
        again = sweeps.run_sweep("density", base_cfg, [0.05, 0.2, 0.6], results_dir=tmp_path / "res", progress=False)
        assert [r["id"] for r in again["rows"]] == [r["id"] for r in res["rows"]]
        png = sweeps.plot_sweep(res, tmp_path / "curve.png")
        import cv2

        img = cv2.imread(str(png))
        assert img is not None and img.shape[1] > img.shape[0]

    def test_noise_raises_error(self, base_cfg, tmp_path):
        res = sweeps.run_sweep("noise", dataclass_replace(base_cfg, density=0.5), [0.0, 3.0], results_dir=None, progress=False)
        assert res["rows"][0]["all_avg"] < res["rows"][1]["all_avg"]


def dataclass_replace(cfg, **kw):
    import dataclasses

    return dataclasses.replace(cfg, **kw)


class TestSweepCli:
    def test_smoke(self, base_cfg, tmp_path):
        from typer.testing import CliRunner

        from gstereo.cli import app

        out = tmp_path / "o.png"
        r = CliRunner().invoke(app, ["sweep", "outliers", "kitti-raw", "--model", "test-hint-echo", "--data-root",
                                     base_cfg.data_root, "--hints", "gt", "--density", "0.3", "--values", "0,0.2",
                                     "--results", str(tmp_path / "res"), "--out", str(out)])
        assert r.exit_code == 0, r.output
        assert out.is_file() and "outliers sweep" in r.output and "no guide" in r.output
        import json

        summary = json.loads(out.with_suffix(".json").read_text())
        assert summary["kind"] == "outliers" and [r["value"] for r in summary["rows"]] == [0.0, 0.2]
        r = CliRunner().invoke(app, ["sweep", "blur", "kitti-raw"])
        assert r.exit_code != 0


@pytest.fixture(scope="module")
def kitti_lidar_sim(shared_data, tmp_path_factory):
    """SGM on the two shared KITTI 2015 frames with LiDAR-like hints from GT: a density sweep
    (its 4% point is the table's SGM-gd row, its baseline the SGM row) and the Marin fusion run."""
    from gstereo.evaluate import run_split
    from tests.conftest import need

    cfg = RunConfig(dataset="kitti15", data_root=str(need(shared_data, "kitti2015")), model="sgm",
                    hints="lidar-sim", max_disp=128)  # GT max is 78 px on these frames
    res = sweeps.run_sweep("density", cfg, [0.005, 0.01, 0.02, 0.04], results_dir=tmp_path_factory.mktemp("res"),
                           progress=False)
    marin = run_split(dataclass_replace(cfg, model="marin", guide="test"), results_dir=None, progress=False)
    return res, marin


@pytest.mark.slow
class TestKitti2015LidarTable:
    def test_guided_beats_sgm(self, kitti_lidar_sim):
        res, _ = kitti_lidar_sim
        gd, sgm = res["rows"][-1], res["baseline"]
        assert 0.035 < gd["hint_density"] < 0.045
        for key in ("all_bad2", "all_avg", "nog_bad2", "nog_avg"):
            assert gd[key] < 0.8 * sgm[key], (key, gd[key], sgm[key])

    def test_marin_improves_all_not_nog(self, kitti_lidar_sim):
        res, marin = kitti_lidar_sim
        sgm = res["baseline"]
        assert marin["hint_density"]["image"] == pytest.approx(res["rows"][-1]["hint_density"])
        assert marin["regions"]["all"]["bad2"] < sgm["all_bad2"] and marin["regions"]["all"]["avg"] < sgm["all_avg"]
        assert marin["regions"]["nog"]["bad2"] == pytest.approx(sgm["nog_bad2"], rel=1e-12)
        assert marin["regions"]["nog"]["avg"] == pytest.approx(sgm["nog_avg"], rel=1e-12)
        gd = res["rows"][-1]
        assert gd["all_bad2"] < marin["regions"]["all"]["bad2"]  # guiding beats ideal fusion, as in the paper

    def test_density_sweep_monotone(self, kitti_lidar_sim):
        res, _ = kitti_lidar_sim
        dens = [r["hint_density"] for r in res["rows"]]
        assert all(a < b for a, b in zip(dens, dens[1:]))
        for key in ("all_bad2", "all_avg", "nog_bad2", "nog_avg"):
            ys = [r[key] for r in res["rows"]]
            assert all(b <= a * 1.03 for a, b in zip(ys, ys[1:])), (key, ys)  # monotone within 3% noise
            assert ys[-1] < ys[0] < res["baseline"][key], (key, ys, res["baseline"][key])
