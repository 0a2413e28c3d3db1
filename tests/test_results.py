"""Run records as DataFrames: one row per run and region (and per image), cells of the matrix,
damaged files listed, a missing folder refused."""

from __future__ import annotations

import pandas as pd
import pytest

from gstereo import results as R
from gstereo.errors import GStereoError
from gstereo.records import write_record


def _record(rid="0123456789ab", dataset="kitti15", guide="test"):
    m_all = {"bad2": 10.0, "bad3": 5.0, "avg": 1.5, "d1": 4.0, "n": 100.0, "images": 2.0}
    m_nog = {"bad2": 12.0, "bad3": 6.0, "avg": 1.7, "d1": 5.0, "n": 90.0, "images": 2.0}
    return {
        "id": rid,
        "config": {"dataset": dataset, "split": "training", "model": "sgm", "weights": None, "guide": guide, "k": 10.0,
                   "c": 1.0, "hints": "kitti", "density": 0.15, "seed": 0},
        "dataset": {"pairs": 2}, "metrics": m_all, "regions": {"all": m_all, "nog": m_nog},
        "pooled": {"all": dict(m_all, bad2=11.0), "nog": m_nog},
        "per_image": [{"name": f"00000{i}_10", "regions": {"all": dict(m_all, bad2=9.0 + 2 * i), "nog": m_nog},
                       "hint_density": 0.05, "hints": 5, "seconds": 0.5 + i} for i in range(2)],
        "hint_density": {"image": 0.05, "gt": 0.3}, "seconds_per_image": 1.0, "peak_rss_mb": 300.0,
        "code_version": "0.1.0+abc", "created": "2026-12-16T10:00:00+00:00",
    }


class TestFrame:
    def test_cardinality_and_columns(self, tmp_path):
        write_record(tmp_path / "0123456789ab.json", _record())
        write_record(tmp_path / "sub" / "ba9876543210.json", _record("ba9876543210", "eth3d", "none"))
        df = R.load(tmp_path)
        assert len(df) == 4 and sorted(df["region"]) == ["all", "all", "nog", "nog"]  # runs x regions
        for col in ("run_id", "table", "row", "dataset", "split", "model", "weights", "guide", "k", "c", "hints",
                    "density", "seed", "bad2", "bad3", "avg", "d1", "pooled_bad2", "seconds_per_pair", "peak_rss_mb",
                    "code_version"):
            assert col in df.columns, col
        row = df[(df.run_id == "0123456789ab") & (df.region == "all")].iloc[0]
        assert row["bad2"] == 10.0 and row["pooled_bad2"] == 11.0 and row["seconds_per_pair"] == 1.0
        assert list(df.columns).index("bad2") < list(df.columns).index("bad3") < list(df.columns).index("avg")
        assert df.attrs["damaged"] == []

    def test_feature_groupby(self, tmp_path):
        write_record(tmp_path / "0123456789ab.json", _record())
        write_record(tmp_path / "ba9876543210.json", _record("ba9876543210", "eth3d", "none"))
        g = R.load(tmp_path).query("region == 'nog'").groupby("dataset")["avg"].mean()
        assert g.to_dict() == {"eth3d": 1.7, "kitti15": 1.7}

    def test_per_image(self, tmp_path):
        write_record(tmp_path / "0123456789ab.json", _record())
        df = R.load_per_image(tmp_path)
        assert len(df) == 4 and list(df.query("region == 'all'")["bad2"]) == [9.0, 11.0]
        assert list(df.query("region == 'all'")["seconds"]) == [0.5, 1.5] and set(df["image"]) == {"000000_10", "000001_10"}

    def test_cells_of_matrix(self, tmp_path, monkeypatch):
        from gstereo.experiments.config import PACKAGED, load_config, with_profile
        from gstereo.experiments.expansion import expand

        monkeypatch.delenv("GSTEREO_DATA_ROOT", raising=False)
        m = expand(*with_profile(load_config(PACKAGED), "full"), tmp_path / "results", str(tmp_path))
        row = m.tables["kitti15"].rows[0]
        rid = row.runs["main"]
        df = R.frame([_record(rid)], m)
        # the first cell in matrix order names the run (here the ablation's baseline); cells lists them all
        assert set(df["table"]) == {"ablation"} and set(df["row"]) == {"iResNet no modulation"}
        assert f"kitti15/{row.name} (main)" in df["cells"].iloc[0] and set(df["variant"]) == {"main"}
        g = m.tables["ablation"].groups[0]
        cell = R.cells(m)[g.runs["main"][1][1]]
        assert ("ablation", f"{g.name} c=1 k=10", "main") in cell and len(cell) >= 2  # shared with the kitti15 -gd row

    def test_empty(self, tmp_path):
        assert R.load(tmp_path).empty and "run_id" in R.load(tmp_path).columns


class TestException:
    def test_missing_folder(self, tmp_path):
        with pytest.raises(GStereoError, match="results folder not found: .*nowhere"):
            R.load(tmp_path / "nowhere")

    def test_damaged_listed(self, tmp_path):
        write_record(tmp_path / "0123456789ab.json", _record())
        text = (tmp_path / "0123456789ab.json").read_text()
        (tmp_path / "ba9876543210.json").write_text(text[: len(text) // 2])  # truncated
        (tmp_path / "cafecafecafe.json").write_text('{"config": {}}')  # not a whole record
        (tmp_path / "summary.json").write_text('{"kind": "density"}')  # a foreign file: ignored
        df = R.load(tmp_path)
        assert list(df["run_id"].unique()) == ["0123456789ab"]
        names = [p.rsplit("/", 1)[1] for p, _ in df.attrs["damaged"]]
        assert names == ["ba9876543210.json", "cafecafecafe.json"]
        assert isinstance(pd.DataFrame(df.attrs["damaged"]), pd.DataFrame)
