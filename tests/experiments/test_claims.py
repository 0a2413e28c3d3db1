"""The paper's claims as data: the paper's own numbers satisfy them, records are judged, bad claims fail at load."""

from __future__ import annotations

import subprocess
import textwrap

import pandas as pd
import pytest

from gstereo.errors import GStereoError
from gstereo.experiments import claims as C
from gstereo.experiments.config import PACKAGED
from gstereo.experiments.report import claims_section


def _records(m, scale):
    """A record for every row cell of every claimed table: the paper's value times ``scale(row name)``."""
    recs = {}
    for t in m.tables.values():
        for row in t.rows:
            for rid in row.runs.values():
                vals = {k: ref * scale(row.name) for (k, _), ref in zip(t.columns, row.ref) if ref is not None}
                all_m = {k: v for k, v in vals.items() if "." not in k or k[:4] == "bad0"}
                nog = {k.split(".", 1)[1]: v for k, v in vals.items() if k.startswith("nog.")}
                recs[rid] = {"id": rid, "config": {}, "metrics": all_m, "regions": {"nog": nog or all_m},
                             "dataset": {"pairs": 1}}
        for g in t.groups:
            for variant, grid in g.runs.items():
                for line, refs in zip(grid, g.ref):
                    for rid, ref in zip(line, refs):
                        recs[rid] = {"id": rid, "config": {}, "metrics": {"avg": ref * scale(g.name)}}
                recs[g.baseline[variant]] = {"id": g.baseline[variant], "config": {}, "metrics": {"avg": g.baseline_ref}}
    return recs


@pytest.mark.parametrize("profile", ["full", "cpu"])
def test_the_paper_satisfies_every_claim(make_matrix, profile):
    m = make_matrix(profile)
    assert len(m.claims) == 109 and len({c.id for c in m.claims}) == 109
    for c in m.claims:
        got = C.outcome(c, m.tables[c.table], C.paper_values, "synthetic", margin=0.0)
        assert got.status == C.HELD, (c.id, got)
        assert c.source.startswith("Sec. ")


def test_claims_cover_the_issue_list(make_matrix):
    m = make_matrix("cpu")
    by_entry = pd.Series([c.entry for c in m.claims]).value_counts()
    for table in ("kitti15", "middlebury", "eth3d"):
        for net in ("iResNet", "PSMNet"):
            for step in ("gd", "gd-tr", "ft", "ft-gd", "ft-gd-tr"):
                assert by_entry[f"{table}.{net}.{step}"] == 2  # the headline bad-N and avg
    heads = {c.table: c.metric for c in m.claims if c.entry == "kitti15.PSMNet.gd" or c.entry.endswith("PSMNet.gd")}
    assert {"kitti15", "middlebury", "eth3d"} <= set(heads)
    assert by_entry["sgm_more.all"] == 15 and by_entry["sgm_kitti.all"] == 10 and by_entry["sgm_kitti.halved"] == 2
    assert sum(v for k, v in by_entry.items() if k.startswith("lidar.")) == 18


def test_records_are_judged_with_the_margin(make_matrix):
    m = make_matrix("cpu")
    # every row 1.0x the paper, except -ft rows 1.5x: "-ft < baseline" then fails where the paper's gain
    # is under a third, and "-ft-gd < -ft" holds by more
    recs = _records(m, lambda name: 1.5 if name.endswith("-ft") else 1.0)
    df = C.claims_frame(m, recs)
    syn = df[df.variant == "synthetic"].set_index("claim")
    assert syn.loc["kitti15.PSMNet.gd.avg", "status"] == C.HELD
    assert syn.loc["kitti15.PSMNet.gd.avg", "margin"] == pytest.approx((4.716 - 3.900) / 4.716)
    # PSMNet-ft 1.8 vs PSMNet 4.716: still held; iResNet-ft on Middlebury (2.682 * 1.5 > 2.816): reversed
    assert syn.loc["kitti15.PSMNet.ft.avg", "status"] == C.HELD
    row = syn.loc["middlebury.iResNet.ft.avg"]
    assert row["status"] == C.NOT_HELD and row["why"] == "reversed"
    # a relation that holds by less than 2%: PSMNet-ft-gd vs -ft on KITTI bad3 at 1.0x is +0.8%
    recs = _records(m, lambda name: 1.0)
    syn = C.claims_frame(m, recs).set_index("claim")
    r = syn[syn.variant == "synthetic"].loc["kitti15.PSMNet.ft-gd.bad3"]
    assert r["status"] == C.NOT_HELD and r["why"] == "below the 2% margin" and r["paper_status"] == C.HELD
    # the real variant has no data here: not measured, and why
    real = df[df.variant == "real"]
    assert (real["status"] == C.NOT_MEASURED).all()
    why = real.set_index("claim")["why"]
    assert why["kitti15.PSMNet.gd.avg"].startswith("data absent: ")
    # each block names its own dataset (Table 5's KITTI 2012 block, Table 6's ETH3D block)
    assert why["sgm_kitti.all.KITTI-2012.bad2"].endswith("kitti2012 not found")
    assert why["sgm_more.all.ETH3D.avg"].endswith("eth3d not found")


def test_missing_records_and_failures_are_named(make_matrix):
    m = make_matrix("cpu")
    recs = _records(m, lambda name: 1.0)
    t = m.tables["kitti15"]
    rid = next(r.runs["synthetic"] for r in t.rows if r.name == "PSMNet-gd")
    del recs[rid]
    df = C.claims_frame(m, recs, failed={rid: "out of memory"}).set_index("claim")
    row = df[df.variant == "synthetic"].loc["kitti15.PSMNet.gd.avg"]
    assert row["status"] == C.NOT_MEASURED and row["why"] == f"run {rid} failed: out of memory"
    row = C.claims_frame(m, recs).set_index("claim").loc["kitti15.PSMNet.gd.avg"]
    assert row[row.variant == "synthetic"]["why"].iloc[0] == f"no record of run {rid} (not run yet)"


def test_best_cell_within(make_matrix):
    m = make_matrix("cpu")
    c = next(c for c in m.claims if c.id == "ablation.PSMNet.best")
    t = m.tables["ablation"]

    def grid(values):
        def value(table, cell, metric, variant):
            return (values[cell.at] if cell.at is not None else 9.0), ""
        return value

    base = {(i, j): 5.0 for i in range(3) for j in range(3)}
    assert C.outcome(c, t, grid({**base, (1, 1): 4.0}), "synthetic").status == C.HELD
    assert C.outcome(c, t, grid({**base, (1, 1): 5.2}), "synthetic").status == C.HELD  # within 5% of 5.0
    assert C.outcome(c, t, grid({**base, (1, 1): 5.3}), "synthetic").status == C.NOT_HELD


def test_section_formats(make_matrix):
    m = make_matrix("cpu")
    recs = _records(m, lambda name: 1.0)
    md = claims_section(m, recs, "markdown")
    assert md.startswith("## The paper's claims, checked")
    assert "- synthetic: " in md and "- real (" not in md
    assert "| kitti15.PSMNet.gd.bad3 | PSMNet-gd | < | PSMNet | bad3 |" in md
    assert "\\begin{longtable}" in claims_section(m, recs, "latex")
    csv = claims_section(m, recs, "csv").splitlines()
    assert csv[0].split(",")[:6] == ["claim", "variant", "table", "a", "b", "metric"] and len(csv) == 1 + 2 * 109
    assert claims_section(m, recs, "markdown", tables=["sgm_kitti"]).count("| sgm_kitti.") == 2 * 12
    assert claims_section(m, recs, "markdown", tables=["density"]) == ""


BAD = [
    ("{id: x, table: kitti15, a: PSMNet-gdx, b: PSMNet, metrics: [avg], source: s}",
     "claims[0].a: unknown row of table 'kitti15' 'PSMNet-gdx' (did you mean 'PSMNet-gd'?)"),
    ("{id: x, table: kitti15, a: PSMNet-gd, b: PSMNet, metrics: [bad7], source: s}",
     "claims[0].metrics: unknown metric of table 'kitti15' 'bad7'"),
    ("{id: x, table: kitti16, a: PSMNet-gd, b: PSMNet, source: s}", "claims[0].table: unknown table 'kitti16' (did you mean 'kitti15'?)"),
    ("{id: x, table: sgm_kitti, a: SGM-gd, b: SGM, source: s}", "claims[0].a: row 'SGM-gd' is in several blocks"),
    ("{id: x, table: ablation, a: 'PSMNet[k=10,c=2]', b: 'PSMNet[none]', source: s}", "claims[0].a: cell 'PSMNet[k=10,c=2]': c=2 is not in the grid"),
    ("{id: x, table: kitti15, a: PSMNet-gd, relation: best, source: s}", "claims[0].relation: 'best' compares a cell"),
    ("{id: x, table: kitti15, a: PSMNet-gd, b: PSMNet, relation: '>', source: s}", "claims[0].relation"),
    ("{id: '{t}.x', for: {t: [kitti15, kitti15]}, table: '{t}', a: PSMNet-gd, b: PSMNet, metrics: [avg], source: s}",
     "claims[0].id: claim 'kitti15.x.avg' is also made by claims[0]"),
]


@pytest.mark.parametrize("claim,message", BAD)
def test_bad_claims_fail_at_load(tmp_path, make_matrix, claim, message):
    path = tmp_path / "experiments.yaml"
    path.write_text(f"include: {PACKAGED}\nclaims:\n  - {claim}\n")
    with pytest.raises(GStereoError) as e:
        make_matrix("cpu", path=path)
    assert str(e.value).startswith("experiments.yaml: claims[0]"), str(e.value)
    assert message in str(e.value)


def test_bad_claim_through_the_cli(tmp_path, no_data):
    path = tmp_path / "experiments.yaml"
    path.write_text(textwrap.dedent(f"""\
        include: {PACKAGED}
        claims:
          - {{id: x, table: kitti15, a: PSMNet-gd, b: PSMNet, metrics: [avg2], source: s}}
        """))
    for cmd in (["report", "--claims"], ["reproduce", "--dry-run"]):
        p = subprocess.run(["gstereo", *cmd, "--config", str(path), "--results", str(tmp_path / "r")],
                           capture_output=True, text=True, cwd=tmp_path)
        assert p.returncode == 2, p.stderr
        lines = p.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: experiments.yaml: claims[0].metrics: unknown metric")


def test_report_claims_only(tmp_path, no_data, make_matrix):
    from gstereo.records import write_record

    m = make_matrix("cpu", results=tmp_path / "r")
    for rid, rec in _records(m, lambda name: 1.0).items():
        write_record(tmp_path / "r" / f"{rid}.json", rec)
    p = subprocess.run(["gstereo", "report", "--claims", "--results", str(tmp_path / "r"), "--data-root", str(no_data)],
                       capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    assert p.stdout.startswith("## The paper's claims, checked") and "### Experimental results" not in p.stdout
    p = subprocess.run(["gstereo", "report", "--format", "csv", "--out", str(tmp_path / "all.csv"),
                        "--results", str(tmp_path / "r"), "--data-root", str(no_data)],
                       capture_output=True, text=True, cwd=tmp_path)
    assert p.returncode == 0, p.stderr
    claims = pd.read_csv(tmp_path / "all.claims.csv")
    assert len(claims) == 2 * 109 and set(claims["status"]) <= {C.HELD, C.NOT_HELD, C.NOT_MEASURED}
