"""Malformed experiments files fail with one line naming the file, the entry and the field."""

from __future__ import annotations

import pytest

from gstereo.errors import GStereoError
from gstereo.experiments.config import PACKAGED, find_config, load_config, with_profile
from gstereo.experiments.expansion import check_names, expand


def _expand(path, data_root, profile="cpu", check=False):
    cfg, name = with_profile(load_config(path), profile)
    m = expand(cfg, name, path.parent / "results", str(data_root))
    if check:
        check_names(cfg, m)
    return m


def _write(tmp_path, text, name="exp.yaml"):
    p = tmp_path / name
    p.write_text(f"include: {PACKAGED}\n" + text)
    return p


MINI = """
tables:
  mini:
    eval: kitti15
    columns: [bad2, avg]
    blocks:
      - rows:
          - {name: SGM, model: sgm}
          - {name: SGM-gd, model: %s, guide: test}
"""


class TestException:
    def test_unknown_model_alias(self, tmp_path, no_data):
        p = _write(tmp_path, MINI % "sgmm")
        with pytest.raises(GStereoError) as e:
            _expand(p, no_data)
        msg = str(e.value)
        assert msg.startswith("exp.yaml: tables.mini.blocks[0].rows[1].model: unknown model 'sgmm'")
        assert "did you mean 'sgm'" in msg and "\n" not in msg

    def test_missing_field(self, tmp_path, no_data):
        p = _write(tmp_path, MINI.replace("{name: SGM, model: sgm}", "{name: SGM}") % "sgm")
        with pytest.raises(GStereoError, match=r"^exp\.yaml: tables\.mini\.blocks\[0\]\.rows\[0\]: missing field 'model'$"):
            _expand(p, no_data)

    def test_unknown_row_field(self, tmp_path, no_data):
        p = _write(tmp_path, MINI.replace("guide: test", "guidee: test") % "sgm")
        with pytest.raises(GStereoError, match=r"rows\[1\]: unknown field 'guidee' in a row \(did you mean 'guide'\?\)"):
            _expand(p, no_data)

    def test_unknown_dataset_alias(self, tmp_path, no_data):
        p = _write(tmp_path, (MINI % "sgm").replace("eval: kitti15", "eval: kiti15"))
        with pytest.raises(GStereoError, match=r"^exp\.yaml: tables\.mini\.eval: unknown dataset 'kiti15' \(did you mean 'kitti15'\?\)"):
            _expand(p, no_data)

    def test_unregistered_dataset_in_profile(self, tmp_path, no_data):
        p = _write(tmp_path, "profiles:\n  cpu:\n    datasets:\n      sceneflow: {dataset: synthetc, split: train}\n")
        with pytest.raises(GStereoError) as e:
            _expand(p, no_data, check=True)
        assert str(e.value).startswith("exp.yaml: profiles.cpu.datasets.sceneflow.dataset: unknown dataset 'synthetc'")
        assert "did you mean 'synthetic'" in str(e.value)

    def test_unregistered_pipeline(self, tmp_path, no_data):
        p = _write(tmp_path, "networks:\n  sgm: {pipeline: sgmx}\n")
        with pytest.raises(GStereoError, match=r"^exp\.yaml: networks\.sgm\.pipeline: unknown model 'sgmx' \(did you mean 'sgm'\?\)"):
            _expand(p, no_data, check=True)

    def test_error_in_packaged_file_names_it(self, tmp_path, no_data):
        # an override that breaks a packaged row: the message names where the row came from
        p = _write(tmp_path, "models:\n  sgm: {nett: sgm}\n")
        with pytest.raises(GStereoError, match=r"^exp\.yaml: models\.sgm: unknown field 'nett'"):
            _expand(p, no_data)

    def test_ref_length(self, tmp_path, no_data):
        p = _write(tmp_path, (MINI % "sgm").replace("{name: SGM, model: sgm}", "{name: SGM, model: sgm, ref: [1, 2, 3]}"))
        with pytest.raises(GStereoError, match=r"rows\[0\]\.ref: has 3 values for 2 columns"):
            _expand(p, no_data)

    def test_grid_table_needs_its_groups(self, tmp_path, no_data):
        # a table is complete only once merged: the schema checks what the expansion needs there
        p = _write(tmp_path, "tables:\n  mygrid: {kind: grid, eval: kitti15, rows: {param: c, values: [1]}, "
                             "cols: {param: k, values: [10]}}\n")
        with pytest.raises(GStereoError, match=r"^exp\.yaml: tables\.mygrid: missing field 'groups'$"):
            _expand(p, no_data)

    def test_grid_param_is_a_run_field(self, tmp_path, no_data):
        p = _write(tmp_path, "tables:\n  ablation:\n    rows: {param: cc, values: [1]}\n")
        with pytest.raises(GStereoError, match=r"^exp\.yaml: tables\.ablation\.rows\.param: unknown run field 'cc' "
                                               r"\(did you mean 'c'\?\)"):
            _expand(p, no_data)

    def test_row_guide(self, tmp_path, no_data):
        p = _write(tmp_path, MINI.replace("guide: test", "guide: train") % "sgm")
        with pytest.raises(GStereoError, match=r"rows\[1\]\.guide: Input should be 'none' or 'test', got 'train'$"):
            _expand(p, no_data)

    def test_unknown_run_field(self, tmp_path, no_data):
        p = _write(tmp_path, "defaults: {kk: 3}\n")
        with pytest.raises(GStereoError, match=r"^exp\.yaml: defaults\.kk: unknown field 'kk'"):
            _expand(p, no_data)

    def test_invalid_yaml(self, tmp_path):
        p = tmp_path / "bad.yaml"
        p.write_text("tables:\n  a: [1, 2\n  b: 3\n")
        with pytest.raises(GStereoError, match=r"bad\.yaml: invalid YAML at line \d+"):
            load_config(p)

    def test_unknown_profile(self, tmp_path):
        with pytest.raises(GStereoError, match=r"unknown profile 'gpu'; known: full, cpu"):
            with_profile(load_config(PACKAGED), "gpu")

    def test_missing_file_and_include(self, tmp_path):
        with pytest.raises(GStereoError, match="not found"):
            find_config(tmp_path / "nope.yaml")
        p = tmp_path / "x.yaml"
        p.write_text("include: nowhere.yaml\n")
        with pytest.raises(GStereoError, match=r"x\.yaml: include: nowhere\.yaml not found"):
            load_config(p)


class TestFeature:
    def test_top_level_file_includes_packaged(self):
        from pathlib import Path

        top = Path(__file__).resolve().parents[2] / "experiments.yaml"
        a, b = load_config(top), load_config(PACKAGED)
        assert a.data == b.data

    def test_override_merges(self, tmp_path, no_data):
        p = _write(tmp_path, "data_root: /elsewhere\ntables:\n  kitti15: {title: My KITTI}\n")
        cfg = load_config(p)
        assert cfg.data["data_root"] == "/elsewhere"
        assert cfg.data["tables"]["kitti15"]["title"] == "My KITTI"
        assert len(cfg.data["tables"]["kitti15"]["blocks"]) == 4  # the rest of the table is kept

    def test_profile_replaces_dataset_specs_whole(self):
        cfg, _ = with_profile(load_config(PACKAGED), "cpu")
        assert "root" not in cfg.data["datasets"]["sceneflow"]  # the full profile's root did not leak in
