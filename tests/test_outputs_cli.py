"""The installed `gstereo` console script, in a subprocess: report --format csv|json, --plot-format,
run --save-disp / --save-disp-format, predict; bad values are one line and exit 2."""

from __future__ import annotations

import shutil
from io import StringIO

import numpy as np
import pandas as pd
import pytest

from gstereo import io
from tests.conftest import gstereo, one_error
from tests.datasets.test_kitti import _write_kitti15

SYNTH = ["synthetic", "--data-opt", "n=2", "--data-opt", "height=32", "--data-opt", "width=64", "--data-opt",
         "max_disp=16", "--max-disp", "16"]


@pytest.fixture(scope="module")
def results(tmp_path_factory):
    """Two synthetic runs (baseline and guided), one with --save-disp."""
    root = tmp_path_factory.mktemp("outputs")
    res = root / "results"
    for guide in ("none", "test"):
        p = gstereo("run", *SYNTH, "--guide", guide, "--results", res, "--save-disp", root / f"disp-{guide}")
        assert p.returncode == 0, p.stderr
    return res


class TestReport:
    def test_csv_one_row_per_run_and_region(self, results, tmp_path):
        p = gstereo("report", "--results", results, "--format", "csv", "--out", tmp_path / "r.csv",
                    "--plots", tmp_path / "plots")
        assert p.returncode == 0, p.stderr
        df = pd.read_csv(tmp_path / "r.csv")
        assert df["run_id"].nunique() == 2 and not df.duplicated(["run_id", "region"]).any()
        assert set(df["region"]) == {"all", "nog", "noc", "occ"} and len(df) == 2 * 4
        assert set(df["guide"]) == {"none", "test"} and df["bad2"].notna().all()

    def test_json_and_stdout(self, results):
        p = gstereo("report", "--results", results, "--format", "json")
        assert p.returncode == 0, p.stderr
        rows = pd.read_json(StringIO(p.stdout))
        assert len(rows) == 8 and set(rows["dataset"]) == {"synthetic"}

    def test_damaged_record_listed(self, results, tmp_path):
        copy = tmp_path / "res"
        shutil.copytree(results, copy)
        victim = sorted(copy.glob("*.json"))[0]
        victim.write_text(victim.read_text()[:100])
        p = gstereo("report", "--results", copy, "--format", "csv", "--plots", tmp_path / "plots")
        assert p.returncode == 0 and f"damaged record {victim}" in p.stderr
        assert len(pd.read_csv(StringIO(p.stdout))) == 4

    @pytest.mark.parametrize("args, words", [
        (["--format", "html"], ["--format must be one of csv, json, markdown, latex", "'html'"]),
        (["--plot-format", "gif"], ["--plot-format must be one of png, pdf, svg", "'gif'"]),
    ])
    def test_unknown_format(self, results, args, words):
        one_error(gstereo("report", "--results", results, *args), *words)

    def test_missing_results_folder(self, tmp_path):
        one_error(gstereo("report", "--results", tmp_path / "nowhere"), "results folder not found")


class TestSaveDisp:
    def test_saved_pfm(self, results):
        files = sorted((results.parent / "disp-test").glob("*.pfm"))
        assert len(files) == 2 and io.read_pfm(files[0]).shape == (32, 64)

    def test_unknown_format(self, tmp_path):
        one_error(gstereo("run", *SYNTH, "--results", tmp_path, "--save-disp", tmp_path / "d",
                               "--save-disp-format", "tiff"), "--save-disp-format must be one of npy, pfm, png16")

    def test_not_writable_fails_before_work(self, tmp_path):
        (tmp_path / "file").write_text("x")
        p = gstereo("run", *SYNTH, "--results", tmp_path / "res", "--save-disp", tmp_path / "file" / "d")
        one_error(p, "--save-disp", "not a writable folder")
        assert not (tmp_path / "res").exists() or not list((tmp_path / "res").glob("*.json"))  # nothing ran

    def test_predict_kitti_testing(self, tmp_path):
        _write_kitti15(tmp_path / "k")
        (tmp_path / "k" / "training").rename(tmp_path / "k" / "testing")
        hints = tmp_path / "h"
        hints.mkdir()
        for f in ("000000_10", "000001_10"):
            np.save(hints / f"{f}.npy", np.where(np.eye(4, 10, dtype=bool), 3.0, 0.0).astype(np.float32))
        p = gstereo("predict", "kitti15", "--data-root", tmp_path / "k", "--split", "testing", "--hints-dir", hints,
                    "--max-disp", "8", "--save-disp", tmp_path / "sub")
        assert p.returncode == 0, p.stderr
        assert sorted(x.name for x in (tmp_path / "sub" / "disp_0").iterdir()) == ["000000_10.png", "000001_10.png"]
        one_error(gstereo("predict", "kitti15", "--data-root", tmp_path / "k", "--split", "testing",
                               "--save-disp-format", "bmp"), "npy, pfm, png16")
