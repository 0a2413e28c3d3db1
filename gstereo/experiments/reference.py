"""The paper's published numbers: read them from the paper's LaTeX, compare them with experiments.yaml.

The YAML carries the numbers (``ref``) so gstereo works without the paper's source; this module
checks the transcription cell by cell against the ``.tex`` (``tests/experiments/test_reference.py``).
"""

from __future__ import annotations

import re
from typing import Any, Dict, List, Mapping, Tuple

from ..errors import GStereoError

_NUM = re.compile(r"^-?\d+(?:\.\d+)?$")


def _clean(cell: str) -> str:
    cell = re.sub(r"\\(?:textbf|emph|multicolumn\{\d+\}\{[^}]*\})\{([^{}]*)\}", r"\1", cell)
    cell = re.sub(r"\\cite\{[^}]*\}", "", cell)
    return cell.replace("\\etal", "et al.").replace("$", "").strip()


def tex_rows(tex: str, label: str) -> List[Tuple[str, List[float]]]:
    """Numeric rows of the table labelled ``label``: ``[(row name, [numbers...]), ...]`` in order.

    A row is kept when every cell after the first that is not empty or a check mark is a number.
    """
    at = tex.find(f"\\label{{{label}}}")
    if at < 0:
        raise GStereoError(f"no \\label{{{label}}} in the paper's source")
    start = max(tex.rfind("\\begin{table}", 0, at), tex.rfind("\\begin{table*}", 0, at))
    body = tex[start:at]
    body = body[body.find("\\begin{tabular}"): body.find("\\end{tabular}")]
    rows = []
    for line in body.split("\\\\"):
        line = re.sub(r"\\(?:hline|cline\{[^}]*\})", "", line)
        cells = [_clean(c) for c in line.split("&")]
        if len(cells) < 2:
            continue
        vals = [c for c in cells[1:] if c and c != "\\checkmark"]
        if vals and all(_NUM.match(v) for v in vals):
            rows.append((cells[0], [float(v) for v in vals]))
    return rows


def yaml_rows(table: Mapping[str, Any]) -> List[List[float]]:
    """A YAML table's ``ref`` numbers laid out as the paper's rows (grid groups side by side)."""
    if table.get("kind") == "grid":
        groups = table["groups"]
        return [sum((list(g["ref"][i]) for g in groups), []) for i in range(len(groups[0]["ref"]))]
    return [list(r.get("ref") or []) for b in table["blocks"] for r in b["rows"]]


def compare(tables: Mapping[str, Mapping[str, Any]], tex: str) -> List[str]:
    """Every cell where a YAML table's ``ref`` differs from the paper (empty list = all equal).

    Tables marked ``paper: false`` (beyond the paper) are not compared."""
    problems: List[str] = []
    for name, t in tables.items():
        if t.get("paper", True) is False:
            continue
        paper = [vals for _, vals in tex_rows(tex, t["label"])]
        ours = yaml_rows(t)
        if len(paper) != len(ours):
            problems.append(f"{name}: {len(ours)} rows, the paper's {t['label']} has {len(paper)}")
            continue
        for i, (p, o) in enumerate(zip(paper, ours)):
            if p != [float(v) for v in o]:
                problems.append(f"{name} row {i}: yaml {o} != paper {p}")
    return problems


def baselines(tex: str) -> Dict[str, float]:
    """The ablation caption's errors without modulation (iResNet, PSMNet)."""
    m = re.search(r"average errors without modulation: ([\d.]+) and ([\d.]+)", tex)
    if not m:
        raise GStereoError("the ablation caption with the unmodulated errors was not found")
    return {"iResNet": float(m.group(1)), "PSMNet": float(m.group(2))}
