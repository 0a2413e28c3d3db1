"""The paper's numbers in experiments.yaml: a few cells by hand, and every cell against the paper's LaTeX."""

from __future__ import annotations

from pathlib import Path

import pytest
import yaml

from gstereo.experiments.config import PACKAGED
from gstereo.experiments.reference import baselines, compare, tex_rows, yaml_rows

TEX = Path(__file__).resolve().parents[3] / "shared" / "paper" / "guided_stereo_matching.tex"


@pytest.fixture(scope="module")
def tables():
    return yaml.safe_load(PACKAGED.read_text())["tables"]


def _row(tables, table, name):
    return next(r for b in tables[table]["blocks"] for r in b["rows"] if r["name"] == name)


class TestFeature:
    def test_cells_by_hand(self, tables):
        assert _row(tables, "kitti15", "PSMNet-ft-gd-tr")["ref"] == [2.738, 1.829, 1.513, 1.338, 0.763]
        assert _row(tables, "middlebury", "PSMNet-gd-tr")["ref"][0] == 83.433
        assert _row(tables, "eth3d", "iResNet")["ref"][-1] == 5.120
        assert _row(tables, "lidar", "SGM-gd")["ref"] == [2.79, 3.03, 0.99, 0.99]
        sgm_more = tables["sgm_more"]["blocks"][2]["rows"]
        assert sgm_more[0]["ref"][-1] == 1.433 and sgm_more[1]["ref"][2] == 4.169
        grid = {g["name"]: g for g in tables["ablation"]["groups"]}
        assert grid["iResNet"]["ref"][1][1] == 1.338 and grid["PSMNet"]["ref"][2][2] == 9.951
        assert (grid["iResNet"]["baseline_ref"], grid["PSMNet"]["baseline_ref"]) == (1.863, 4.716)

    def test_layout(self, tables):
        assert [len(yaml_rows(t)) for t in tables.values()] == [3, 12, 12, 12, 4, 6, 24, 16, 40]

    def test_resampling_nearest_rows_carry_the_kitti15_numbers(self, tables):
        """The paper used nearest sampling: those rows of the resampling table are the KITTI 2015 rows."""
        rows = [r for b in tables["resampling"]["blocks"] for r in b["rows"]]
        assert tables["resampling"]["paper"] is False and len(rows) == 16
        for r in rows:
            if r["name"].endswith("-avg"):
                assert "ref" not in r
            else:
                assert r["ref"] == _row(tables, "kitti15", r["name"])["ref"]

    def test_every_cell_matches_the_paper(self, tables):
        if not TEX.is_file():
            pytest.skip(f"paper source not found at {TEX}")
        tex = TEX.read_text(encoding="utf-8")
        assert compare(tables, tex) == []
        assert baselines(tex) == {"iResNet": 1.863, "PSMNet": 4.716}
        assert tex_rows(tex, "tab:kitti")[0] == ("iResNet", [21.157, 11.959, 7.881, 5.744, 1.863])

    def test_compare_finds_a_typo(self, tables):
        if not TEX.is_file():
            pytest.skip(f"paper source not found at {TEX}")
        bad = yaml.safe_load(PACKAGED.read_text())["tables"]
        bad["sgm_kitti"]["blocks"][1]["rows"][1]["ref"][0] = 6.754
        assert compare(bad, TEX.read_text(encoding="utf-8")) == [
            "sgm_kitti row 3: yaml [6.754, 4.294, 3.625, 3.282, 1.68] != paper [6.753, 4.294, 3.625, 3.282, 1.68]"]
