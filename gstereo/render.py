"""Rich tables of what the commands print: a run record's metrics, a robustness sweep, SLURM job states."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Dict, Sequence

from rich.table import Table


def metrics_table(record: Dict[str, Any]) -> Table:
    """A run record's metrics per region (per-image mean, then pooled), its hints and cost in the caption."""
    cfg = record["config"]
    keys = [f"bad{t:g}" for t in cfg["thresholds"]] + ["avg", "d1"]
    share = f"{record['hint_density']['image'] * 100:.2f}% of image ({cfg['hints']})"
    hints = (f"guide=none: no hints used (the NoG region leaves out the {share} a guided run would get)"
             if cfg["guide"] == "none" else f"guide={cfg['guide']} k={cfg['k']:g} c={cfg['c']:g}, hints {share}")
    split = record["dataset"].get("split") or ""
    t = Table(
        title=f"{cfg['model']} on {cfg['dataset']} {split} ({record['dataset']['pairs']} pairs), {hints}",
        caption=f"record {record['id']} | {record['seconds_per_image']:.2f} s/pair | bad in %, avg in px",
    )
    t.add_column("region")
    for k in keys:
        t.add_column(k.replace("bad", ">"), justify="right")
    for how, group in (("", record["regions"]), (" pooled", record["pooled"])):
        for region, m in group.items():
            t.add_row(region + how, *(f"{m[k]:.3f}" if m.get(k) is not None else "-" for k in keys))
    return t


def sweep_table(res: Dict[str, Any], title: str, curve: Path) -> Table:
    """One row per sweep value (the unguided baseline first): hint share, All / NoG headline metric and avg."""
    m = res["metric"]
    t = Table(title=title, caption=f"curve: {curve} (+ .json) | bad in %, avg in px")
    for col in (res["param"], "hints %", f"All {m}", "All avg", f"NoG {m}", "NoG avg", "record"):
        t.add_column(col, justify="right")

    def fmt(v: Any) -> str:
        return "-" if v is None else f"{v:.3f}"

    for r in [dict(res["baseline"], value="no guide")] + res["rows"]:
        t.add_row(str(r["value"]), f"{100 * r['hint_density']:.2f}", fmt(r[f"all_{m}"]), fmt(r["all_avg"]),
                  fmt(r[f"nog_{m}"]), fmt(r["nog_avg"]), r["id"])
    return t


def status_table(rows: Sequence[Any]) -> Table:
    """``gstereo status``: state, job id, what it runs, its log and a failure's cause, one row per job."""
    tab = Table(box=None, show_edge=False, pad_edge=False)
    for col in ("state", "job", "what", "log", "cause"):
        tab.add_column(col, overflow="fold")
    for r in rows:
        tab.add_row(r.state, r.job, f"{r.kind} {r.name}", r.log, r.cause)
    return tab
