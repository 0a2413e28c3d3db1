"""Run records on read: a damaged one (wrong shape, binary, truncated) is listed as damaged, the report is
made from the rest, and the runner runs it again."""

from __future__ import annotations

import json
import subprocess

import pytest

from gstereo.experiments.runner import record_done
from gstereo.records import check_record, load_records

GOOD = {"id": "0123456789ab", "config": {"dataset": "synthetic", "model": "sgm", "guide": "none"},
        "metrics": {"bad2": 10.0, "avg": 1.5}, "regions": {"nog": {"bad2": 11.0, "avg": 1.6}},
        "dataset": {"pairs": 1}, "per_image": [], "hint_density": {"image": 0.0, "gt": 0.0}}
DAMAGED = {
    "metrics": ({"metrics": "10"}, "metrics: Input should be a valid dictionary"),
    "regions": ({"regions": [1, 2]}, "regions: Input should be a valid dictionary"),
    "config": ({"config": ["x"]}, "config: Input should be a valid dictionary"),
    "metric": ({"metrics": {"avg": "1.5x"}}, "metrics.avg: Input should be a valid number"),
    "id": ({"id": 5}, "id: Input should be a valid string"),
}


@pytest.mark.parametrize("kind", sorted(DAMAGED))
def test_shape_is_checked(kind):
    change, why = DAMAGED[kind]
    assert check_record(GOOD) is None
    assert why in check_record(dict(GOOD, **change))


def test_damaged_records_are_listed_and_rerun(tmp_path):
    (tmp_path / "0123456789ab.json").write_text(json.dumps(GOOD))
    for i, kind in enumerate(sorted(DAMAGED)):
        rec = dict(GOOD, **DAMAGED[kind][0])
        rid = rec["id"] if isinstance(rec["id"], str) else f"{i:012d}"
        (tmp_path / f"{i:012d}.json").write_text(json.dumps(dict(rec, id=rid if kind != "id" else rec["id"])))
    (tmp_path / "ffffffffffff.json").write_bytes(b"\xff\xfe binary \x00")
    (tmp_path / "eeeeeeeeeeee.json").write_text('{"id": "eeeeeeeeeeee", "metr')
    damaged = []
    recs = load_records(tmp_path, damaged)
    assert [r["id"] for r in recs] == ["0123456789ab"]
    assert len(damaged) == len(DAMAGED) + 2
    assert any("codec can't decode" in why for _, why in damaged)
    assert record_done(tmp_path, "0123456789ab")
    assert not record_done(tmp_path, "000000000000")  # wrong shape: runs again
    assert not record_done(tmp_path, "ffffffffffff")


@pytest.mark.parametrize("fmt", ["markdown", "latex", "csv", "json"])
def test_report_survives_damaged_records(tmp_path, fmt):
    res = tmp_path / "results"
    res.mkdir()
    (res / "0123456789ab.json").write_text(json.dumps(GOOD))
    (res / "000000000000.json").write_text(json.dumps(dict(GOOD, id="000000000000", metrics="oops")))
    (res / "000000000001.json").write_text(json.dumps(dict(GOOD, id="000000000001", regions=[1])))
    (res / "000000000002.json").write_text(json.dumps(dict(GOOD, id="000000000002", config=[1])))
    (res / "ffffffffffff.json").write_bytes(b"\xff\x00\x01")
    p = subprocess.run(["gstereo", "report", "--results", str(res), "--format", fmt, "--plots", str(tmp_path / "p")],
                       capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert "Traceback" not in p.stderr
    warned = [ln for ln in p.stderr.splitlines() if ln.startswith("warning: damaged record")]
    assert len(warned) == 4
    assert "0123456789ab" in p.stdout
