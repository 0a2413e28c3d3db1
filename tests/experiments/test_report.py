"""Report rendering against golden files (Markdown and LaTeX) from fixed records."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from gstereo.metrics import split_key
from gstereo.experiments.report import generic_table, kc_grid_text, lookup, markdown_table, render, table_frame

GOLDEN = Path(__file__).with_name("golden")
UPDATE = os.environ.get("GSTEREO_UPDATE_GOLDEN") == "1"


def _check(name: str, text: str) -> None:
    path = GOLDEN / name
    if UPDATE:
        path.write_text(text, encoding="utf-8")
    assert path.is_file(), f"golden file {path} missing: run with GSTEREO_UPDATE_GOLDEN=1"
    assert text == path.read_text(encoding="utf-8")


def _rec(rid, metrics, nog=None, config=None):
    return {"id": rid, "config": config or {}, "metrics": metrics,
            "regions": {"all": metrics, "nog": nog or metrics}, "dataset": {"pairs": 2}}


def fixed_records(m):
    """Records for every cell: ours = the paper's value scaled by a fixed per-row factor; a few left out."""
    recs = {}
    tables = sorted(m.tables.values(), key=lambda t: t.kind == "grid")  # rows tables first: full metrics
    for t in tables:
        for i, row in enumerate(t.rows):
            f = 0.8 + 0.1 * (i % 5)
            for rid in row.runs.values():
                if i == 2 and t.name == "eth3d":
                    continue  # a missing record renders as a dash
                vals = {key: round(ref * f, 4) for (key, _), ref in zip(t.columns, row.ref) if ref is not None}
                all_m = {split_key(k)[1]: v for k, v in vals.items() if not split_key(k)[0]}
                nog = {split_key(k)[1]: v for k, v in vals.items() if split_key(k)[0] == "nog"}
                recs.setdefault(rid, _rec(rid, all_m, nog))
        for g in t.groups:
            for variant, grid in g.runs.items():
                for r, line in enumerate(grid):
                    for c, rid in enumerate(line):
                        recs.setdefault(rid, _rec(rid, {"avg": round(g.ref[r][c] * (1.2 - 0.1 * ((r + c) % 3)), 4)}))
                recs.setdefault(g.baseline[variant], _rec(g.baseline[variant], {"avg": g.baseline_ref * 1.1}))
    return recs


@pytest.fixture
def full(make_matrix, no_data):
    m = make_matrix("full")
    return m, fixed_records(m), lambda text: text.replace(str(no_data), "<data_root>")


class TestGolden:
    def test_markdown(self, full):
        m, recs, here = full
        _check("tables_full.md", here(render(m, recs, "markdown")))

    def test_latex(self, full):
        m, recs, here = full
        _check("tables_full.tex", here(render(m, recs, "latex")))

    def test_generic(self):
        recs = [
            _rec("b0", {"bad2": 10.0, "bad3": 5.5, "avg": 1.25, "d1": 4.0},
                 config={"dataset": "kitti15", "split": "training", "model": "sgm", "guide": "test", "k": 10,
                         "c": 1, "density": 0.15, "hints": "kitti"}),
            _rec("a1", {"bad0.5": 50.0, "bad1": 30.0, "avg": 2.0},
                 config={"dataset": "eth3d", "split": "test", "model": "psmnet", "guide": "none", "k": 10,
                         "c": 1, "density": 0.05, "hints": "gt"}),
        ]
        _check("records.md", generic_table(recs, "markdown"))
        _check("records.tex", generic_table(recs, "latex"))


class TestFeature:
    def test_side_by_side_and_bold(self, full):
        m, recs, _ = full
        text = markdown_table(m.tables["kitti15"], recs, "main", "full")
        # iResNet row: paper 21.157, ours x0.8 = 16.926 (rounded), difference -4.231
        assert "| iResNet | ✓ |  |  |  | 21.157 | 16.926 | -4.231 |" in text
        # best per column within each network's rows, as the paper bolds
        assert "**4.577**" in text and "**2.738**" in text and text.count("**") == 2 * 2 * 2 * 5

    def test_latex_booktabs(self, full):
        m, recs, _ = full
        text = render(m, recs, "latex", ["lidar"])
        assert "\\toprule" in text and "\\midrule" in text and "\\bottomrule" in text and "\\hline" not in text
        assert "\\textbf{0.67}" in text and "$<$2\\% All" in text

    def test_missing(self, full):
        m, recs, _ = full
        assert "| iResNet-gd-tr | ✓ |  | ✓ | ✓ | 26.815 | — | — |" in markdown_table(m.tables["eth3d"], recs, "main")

    def test_kc_grid_marks_best(self, full):
        m, recs, _ = full
        text = kc_grid_text(m.tables["ablation"], recs, "main")
        lines = text.splitlines()
        assert sum("*" in ln for ln in lines if not ln.startswith(("avg", "iResNet", "PSMNet"))) == 2
        assert "[k=10, c=1]" in text

    def test_lookup(self):
        value = lookup({"x": _rec("x", {"bad2": 1.0, "avg": float("nan")}, nog={"bad2": 2.0})})
        assert value("x", "bad2") == 1.0 and value("x", "nog.bad2") == 2.0
        assert value("x", "avg") is None and value(None, "avg") is None and value("x", "bad9") is None
        assert value("y", "bad2") is None and value("x", "noc.bad2") is None

    def test_table_frame(self, full):
        m, recs, _ = full
        df = table_frame(m.tables["kitti15"], recs, "main")
        assert df.shape[0] == len(m.tables["kitti15"].rows)
        first = df.iloc[0]
        assert first[("bad2", "paper")] == 21.157 and first[("bad2", "ours")] == 16.9256
        assert first[("bad2", "delta")] == first[("bad2", "ours")] - first[("bad2", "paper")]
        # best per block: the minimum of the block's rows where the paper bolds the block (not block 0)
        assert df.xs(0, level="block")[("bad2", "best_ours")].isna().all()
        blk = df.xs(1, level="block")
        assert (blk[("bad2", "best_ours")] == blk[("bad2", "ours")].min()).all()


class TestException:
    def test_unknown_table_and_format(self, full):
        from gstereo.errors import GStereoError

        m, recs, _ = full
        with pytest.raises(GStereoError, match="unknown table 'kiti'; known: ablation, kitti15"):
            render(m, recs, "markdown", ["kiti"])
        with pytest.raises(GStereoError, match="format must be one of markdown, latex; got 'html'"):
            render(m, recs, "html")
        assert render(m, recs, "markdown", ["density"]) == ""  # a figure: plotted, not tabulated


def test_caption_counts_the_pairs_the_records_evaluated(full):
    """A caption says how many pairs its records evaluated, whatever the labels say (a user's 200 frames)."""
    m, recs, _ = full
    tab = m.tables["kitti15"]
    ids = [r.runs["main"] for r in tab.rows if "main" in r.runs]
    for i, rid in enumerate(ids):
        recs[rid] = dict(recs[rid], dataset={"pairs": 200 if i else 1})
    assert "; 1-200 pairs per run)" in markdown_table(tab, recs, "main", "full").splitlines()[0]
    for rid in ids:
        recs[rid] = dict(recs[rid], dataset={"pairs": 200})
    assert "; 200 pairs per run)" in markdown_table(tab, recs, "main", "full").splitlines()[0]
    assert "pairs per run" not in markdown_table(tab, {}, "main", "full").splitlines()[0]  # nothing measured


def test_each_table_says_what_it_leaves_out_and_why(make_matrix, no_data):
    """Without the real samples the report says, under each table, which evaluation sets it left out and the
    path it looked for (the guidance table, all real, is not a wall of dashes without a reason)."""
    m = make_matrix("cpu")
    text = render(m, {}, "markdown", ["kitti15", "guidance", "sgm_kitti"])
    notes = [line for line in text.splitlines() if line.startswith("Left out here")]
    assert len(notes) == 3
    assert f"real (KITTI 2015 training, real): {no_data / 'kitti2015'} not found" in notes[0]
    assert "kitti2012" in notes[2] and "kitti2015" in notes[2]
    assert "% Left out here" in render(m, {}, "latex", ["kitti15"])
