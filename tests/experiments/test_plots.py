"""k/c heat maps and the hint-density curve (with the paper's points) are written from records."""

from __future__ import annotations

import cv2

from gstereo.experiments.plots import paper_points, save_plots


def test_smoke(tmp_path, make_matrix):
    m = make_matrix("full")
    recs = {}
    for g in m.tables["ablation"].groups:
        for i, line in enumerate(g.runs["main"]):
            for j, rid in enumerate(line):
                recs[rid] = {"id": rid, "metrics": {"avg": g.ref[i][j]}, "regions": {}}
    for s, series in enumerate(m.figures["density"].series):
        for x, rid in enumerate(series.runs["main"]):
            recs.setdefault(rid, {"id": rid, "metrics": {"avg": 3.0 - 0.3 * x + 0.1 * s}, "regions": {}})
    paths = save_plots(m, recs, tmp_path / "plots")
    assert sorted(p.name for p in paths) == ["density_main.png", "kc_ablation_main_iresnet.png",
                                             "kc_ablation_main_psmnet.png"]
    img = cv2.imread(str(paths[0]))
    assert img is not None and img.shape[0] > 100 and img.std() > 10
    svg = save_plots(m, recs, tmp_path / "svg", "svg")
    assert sorted(p.suffix for p in svg) == [".svg"] * 3 and b"<svg" in svg[0].read_bytes()


def test_paper_points(make_matrix):
    m = make_matrix("full")
    pts = paper_points(m, m.figures["density"], "main")
    # the KITTI 2015 table's avg. column for the rows of the same name, at the paper's 5% density
    assert pts["iResNet-gd"] == ([5.0], [1.431]) and pts["PSMNet-gd"] == ([5.0], [3.900])
    assert set(pts) <= {s.name for s in m.figures["density"].series}


def test_no_records_no_plots(tmp_path, make_matrix):
    assert save_plots(make_matrix("full"), {}, tmp_path / "plots") == []


def test_readme_figures_config_expands(tmp_path, no_data):
    """docs/figures/experiments.yaml (the README's figures) stays a valid matrix: grid, table, density figure."""
    from pathlib import Path

    from gstereo.experiments import load_matrix

    cfg = Path(__file__).resolve().parents[2] / "docs" / "figures" / "experiments.yaml"
    m = load_matrix(str(cfg), None, tmp_path / "results", str(no_data), check=True)
    assert set(m.tables) == {"sgm_kitti15", "ablation"} and set(m.figures) == {"density"}
    assert len(m.runs) == 15 and paper_points(m, m.figures["density"], "main") == {"SGM-gd": ([5.0], [1.68])}
