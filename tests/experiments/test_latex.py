"""The LaTeX report compiles with pdflatex, and its layouts fit the pages papers use (scripts/latex-local.sh
installs pdflatex; .ci/run does, and sets GSTEREO_REQUIRE_PDFLATEX=1 so that a missing one fails)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess

import pytest

from gstereo.experiments.report import LatexLayout, render, report
from gstereo.results import frame

from .test_report import fixed_records

TWO_COLUMN = "\\documentclass[twocolumn]{article}\n\\usepackage[a4paper,margin=1.5cm]{geometry}"
LANDSCAPE = "\\documentclass{article}\n\\usepackage[a4paper,landscape,margin=1cm]{geometry}"


@pytest.fixture(scope="module")
def pdflatex():
    if shutil.which("pdflatex") is None:
        if os.environ.get("GSTEREO_REQUIRE_PDFLATEX") == "1":
            pytest.fail("GSTEREO_REQUIRE_PDFLATEX=1 but pdflatex is not installed")
        pytest.skip("pdflatex not installed: scripts/latex-local.sh installs it (root, Debian)")


def compile_overfull(tmp_path, preamble: str, body: str) -> list:
    """Compile ``body`` in a document with ``preamble``; return how far (pt) each overfull line runs over."""
    (tmp_path / "doc.tex").write_text(f"{preamble}\n\\usepackage{{booktabs,amssymb,graphicx,longtable}}\n"
                                      f"\\begin{{document}}\n{body}\n\\end{{document}}\n")
    p = subprocess.run(["pdflatex", "-interaction=nonstopmode", "-halt-on-error", "doc.tex"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=300)
    log = (tmp_path / "doc.log").read_text(errors="replace")
    assert p.returncode == 0, log[-2000:]
    return [float(x) for x in re.findall(r"Overfull \\hbox \(([0-9.]+)pt too wide", log)]


@pytest.fixture(scope="module")
def full(tmp_path_factory):
    from gstereo.experiments.config import PACKAGED, load_config, with_profile
    from gstereo.experiments.expansion import expand

    root = tmp_path_factory.mktemp("data")
    cfg, name = with_profile(load_config(PACKAGED), "full")
    m = expand(cfg, name, root / "results", str(root / "none"), retrain=True)
    return m, fixed_records(m)


def test_the_whole_report_compiles(pdflatex, full, tmp_path):
    m, recs = full
    text = report(m, frame(recs.values()), "latex")
    compile_overfull(tmp_path, LANDSCAPE, text)


def test_resized_tables_fit_a_column_of_a_two_column_paper(pdflatex, full, tmp_path):
    m, recs = full
    body = "\n".join(render(m, recs, "latex", None, LatexLayout(columns, "resize")) for columns in ("full", "compact", "ours"))
    assert compile_overfull(tmp_path, TWO_COLUMN, body) == []


def test_our_numbers_in_a_table_star_fit_a_two_column_page_unscaled(pdflatex, full, tmp_path):
    m, recs = full
    body = render(m, recs, "latex", None, LatexLayout("ours", "wide"))
    assert "\\begin{table*}" in body and "$\\Delta$" not in body and "resizebox" not in body
    assert compile_overfull(tmp_path, TWO_COLUMN, body) == []


def test_paper_beside_ours_fits_a_landscape_page_unscaled(pdflatex, full, tmp_path):
    m, recs = full
    assert compile_overfull(tmp_path, LANDSCAPE, render(m, recs, "latex", None, LatexLayout("compact"))) == []
    # the default (paper, ours, difference) is the widest: it is what --latex-fit resize is for
    assert max(compile_overfull(tmp_path, LANDSCAPE, render(m, recs, "latex")), default=0) > 0


def test_layouts_from_the_command_line(tmp_path):
    def gst(*args):
        return subprocess.run(["gstereo", "report", "--format", "latex", "--results", str(tmp_path), "--claims", *args],
                              capture_output=True, text=True, timeout=300)

    p = subprocess.run(["gstereo", "report", "--format", "latex", "--results", str(tmp_path), "-t", "kitti15",
                        "--latex-columns", "compact", "--latex-fit", "resize"], capture_output=True, text=True,
                       timeout=300)
    assert p.returncode == 0, p.stderr
    assert "\\resizebox{\\linewidth}" in p.stdout and "$\\Delta$" not in p.stdout and "graphicx" in p.stdout
    bad = gst("--latex-fit", "squeeze")
    assert bad.returncode == 2 and bad.stderr.strip().splitlines() == [bad.stderr.strip()]
    assert "--latex-fit" in bad.stderr and "resize" in bad.stderr
