"""The ``gstereo`` command line: parses options, calls one library function, renders with rich.

No logic lives here: options are declared once in :mod:`gstereo.options`. Heavy modules (torch, numba) are
imported inside commands, so ``gstereo --help`` is instant (a command's help imports the registries it lists). Every :class:`~gstereo.errors.GStereoError` (and bad-input OSError / ValueError
raised while reading data) ends as one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, List, Optional

import typer

from .errors import EXIT_FAILED
from .options import (C, K, Account, BatchSize, Command, Config, Constraint, DataOpt, DataRoot, Dataset, Density,
                      Device, DryRun, Format, GpusPerNode, LatexColumns, LatexFit, Guidance, Guide, Jobs, Json, Launcher, ModelOpt, Network,
                      Partition, Profile, Qos, Results, Retrain, RunOptions, SaveDisp, SaveDispFormat, Seed, Shard,
                      SlurmOpt, Split, Table, Threads, TrustWeights, VppOpt, Wait, key_values, numbers, path,
                      takes_run, trusted)

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Guided Stereo Matching (Poggi et al., CVPR 2019): run, train, reproduce and report.",
)


def _fail(msg: str, code: int = 2) -> None:
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(code)


def _usage_message(e: Exception) -> str:
    """One line for a click-style usage error (typer's bundled click or click itself)."""
    msg = " ".join(str(e.format_message()).split())
    ctx = getattr(e, "ctx", None)
    return f"{msg} (see `{ctx.command_path} --help`)" if ctx is not None else msg


def _exit_code(e: Exception) -> int:
    """The contract of :mod:`gstereo.errors` for an exception that left the app, or -1 (a bug)."""
    from .errors import EXIT_INTERRUPTED, EXIT_USAGE, GStereoError

    if isinstance(e, GStereoError):
        typer.echo(f"error: {e}".splitlines()[0], err=True)
        return EXIT_USAGE
    if isinstance(e, (KeyboardInterrupt, typer.Abort)):
        return EXIT_INTERRUPTED
    if hasattr(e, "format_message") and hasattr(e, "exit_code"):  # usage errors; never import click
        if type(e).__name__ == "NoArgsIsHelpError":
            typer.echo(e.format_message(), err=True)
        else:
            typer.echo(f"error: {_usage_message(e)}", err=True)
        return EXIT_USAGE
    if isinstance(e, (OSError, ValueError)):
        typer.echo(f"error: {e}".splitlines()[0], err=True)
        return EXIT_USAGE
    return -1


def _warning(message, category, filename, lineno, file=None, line=None) -> None:
    typer.echo(f"warning: {message}".splitlines()[0], err=True)


def main() -> None:
    """Console entry point; exit codes as in :mod:`gstereo.errors` (0 done, 1 some runs failed,
    2 bad input or usage with one ``error: ...`` line, 130 interrupted)."""
    import warnings

    from .errors import EXIT_INTERRUPTED

    from . import interrupt

    warnings.showwarning = _warning
    interrupt.install()  # SIGTERM (SLURM's time limit, scancel) is Ctrl-C: work is saved, exit 130
    try:
        rv = app(standalone_mode=False)
        code = rv if isinstance(rv, int) and not isinstance(rv, bool) else 0
    except typer.Exit as e:  # click < 8.2 re-raises Exit in non-standalone mode
        code = e.exit_code
    except (Exception, KeyboardInterrupt) as e:
        interrupt.hold()
        code = _exit_code(e)
        if code < 0:  # a bug: keep its traceback
            raise
    if interrupt.hold() and code == 0:  # Ctrl-C as the command ended: its work is saved all the same
        code = EXIT_INTERRUPTED
    if code == EXIT_INTERRUPTED:  # typer turns Ctrl-C into Exit(130)
        typer.echo("interrupted: finished work is saved; run the same command again to resume", err=True)
    sys.exit(code)


def _metrics_table(record: dict):
    from rich.table import Table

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


@app.command(cls=Command)
@takes_run
def run(dataset: Dataset, opts: RunOptions, guide: Guide = "none", results: Results = Path("results"),
        json_out: Json = False, save_disp: SaveDisp = None, save_disp_format: SaveDispFormat = None) -> None:
    """Run one pipeline over a dataset split, write its run record, print its metrics."""
    import json

    from .evaluate import run_split
    from .submission import writer_for

    cfg = opts.config(dataset, guide)
    if guide == "test" and opts.density == 0:
        typer.echo("warning: --density 0 gives no hints: the guided run equals the baseline", err=True)
    writer = writer_for(save_disp, save_disp_format, cfg)
    with opts.trusted():
        record = run_split(cfg, results_dir=results, progress=not json_out, on_pair=writer and writer.on_pair)
    if writer:
        typer.echo(f"wrote {len(writer.written)} files to {save_disp} ({writer.layout} layout)", err=True)
    if json_out:
        typer.echo(json.dumps(record))
    else:
        from rich.console import Console

        Console().print(_metrics_table(record))


@app.command(cls=Command)
@takes_run
def predict(dataset: Dataset, opts: RunOptions, save_disp: SaveDisp = Path("submission"),
            save_disp_format: SaveDispFormat = None) -> None:
    """Predict a split without GT (a benchmark's test set: testing for KITTI / ETH3D, testQ|H|F for MiddEval3)
    into its submission layout: no metrics; hints only from files (--hints-dir) or LiDAR (--hints lidar)."""
    from .submission import predict_split, writer_for

    cfg = opts.config(dataset, "test" if opts.hints_dir or opts.hints else "none")
    writer = writer_for(save_disp, save_disp_format, cfg)
    with opts.trusted():
        out = predict_split(cfg, writer)
    typer.echo(f"wrote {len(out['files'])} files for {out['pairs']} pairs to {save_disp} ({writer.layout} layout, "
               f"{out['seconds_per_pair']:.2f} s/pair)")


@app.command(cls=Command)
@takes_run
def show(dataset: Dataset, opts: RunOptions, guide: Guide = "test",
         out: Annotated[Path, typer.Option(help="figure to write (.png | .pdf | .svg)")] = Path("results/show.png"),
         dpi: Annotated[int, typer.Option(min=20, max=600, help="PNG resolution (dots per inch of the 8-inch-wide figure)")] = 120,
         index: Annotated[int, typer.Option(min=0, help="which pair of the split")] = 0) -> None:
    """Write a figure of one pair like the paper's: image, disparity with bad-N/avg, error (colour bars in px), hints."""
    from . import viz
    from .datasets import default_split
    from .evaluate import predict_pair

    cfg = opts.config(dataset, guide)
    with opts.trusted():
        sample, pred, g, m, met = predict_pair(cfg, index)
    how = {"none": "", "test": "-gd" if cfg.guidance == "modulation" else "-vpp"}[guide] if m.any() else ""
    title = f"{cfg.model}{how} {dataset}/{sample.name}"
    out = viz.save_figure(viz.panel(sample.left, pred, sample.disp, sample.valid, g, m, met, title), out, dpi=dpi)
    typer.echo(f"wrote {out}  ({title}, split {cfg.split or default_split(dataset)}: "
               + ", ".join(f"{k}={v:.2f}" for k, v in met.items() if k != "n") + ")")


@app.command(cls=Command)
def train(
    model: Network = "psmnet-tiny",
    dataset: Annotated[str, typer.Option(help="training dataset: {datasets}")] = "synthetic",
    data_root: DataRoot = None, split: Split = None, data_opt: DataOpt = [], model_opt: ModelOpt = [],
    recipe: Annotated[str, typer.Option(help="recipe: {recipes}")] = "cpu-tiny",
    guide: Annotated[str, typer.Option(help="none | train (hints sampled from GT on the fly)")] = "none",
    guidance: Guidance = "modulation", vpp_opt: VppOpt = [], density: Density = None, k: K = 10.0, c: C = 1.0,
    init: Annotated[Optional[Path], typer.Option(help="checkpoint to start from (fine-tuning)")] = None,
    out: Annotated[Path, typer.Option(help="run folder: checkpoint.pt is written there")] = Path("runs/train"),
    epochs: Annotated[Optional[int], typer.Option(help="override the recipe's length in epochs")] = None,
    steps: Annotated[Optional[int], typer.Option(help="override the recipe's length in optimiser steps")] = None,
    max_minutes: Annotated[Optional[float], typer.Option(help="stop (and save) after this many minutes")] = None,
    batch_size: BatchSize = None,
    lr: Annotated[Optional[float], typer.Option(help="override the recipe's base learning rate")] = None,
    crop: Annotated[Optional[str], typer.Option(help="crop HxW, e.g. 256x512 (default: the recipe's)")] = None,
    seed: Seed = 0, device: Device = "cpu",
    amp: Annotated[Optional[bool], typer.Option("--amp/--no-amp", help="mixed precision (bf16 autocast; default: the recipe's)")] = None,
    resume: Annotated[bool, typer.Option("--resume/--no-resume", help="continue <out>/checkpoint.pt if it exists (an interrupted run: the same command resumes it); --no-resume refuses an existing one")] = True,
    workers: Annotated[int, typer.Option(min=0, help="DataLoader worker processes")] = 0,
    save_every: Annotated[int, typer.Option(min=0, help="steps between checkpoints (0: only at the end)")] = 100,
    threads: Threads = None,
    log_every: Annotated[Optional[int], typer.Option(help="steps between scalar rows in <out>/train_log.csv (+ TensorBoard with the tensorboard extra) and plain lines off a terminal (default: ~20 per run)")] = None,
    trust_weights: TrustWeights = False,
) -> None:
    """Train a network, plain or guided (--guide train); multi-GPU / multi-node via torchrun."""
    import os

    from .atomic import require_writable_dir
    from .training import TrainConfig, summary, train as run_training

    cfg = TrainConfig(
        model=model, dataset=dataset, data_root=path(data_root), split=split, dataset_kwargs=key_values(data_opt, "--data-opt"),
        model_kwargs=key_values(model_opt, "--model-opt"), recipe=recipe, guide=guide, guidance=guidance,
        vpp=key_values(vpp_opt, "--vpp-opt"), density=density, k=k, c=c, init=path(init), out=str(out), epochs=epochs,
        steps=steps, max_minutes=max_minutes, batch_size=batch_size, lr=lr, crop=crop, seed=seed, device=device,
        amp=amp, resume=resume, num_workers=workers, save_every=save_every, threads=threads, log_every=log_every,
    )
    require_writable_dir(out, "--out (the run folder)")
    with trusted(trust_weights):
        done = run_training(cfg)
    if os.environ.get("RANK", "0") == "0":
        typer.echo(summary(done))


@app.command(cls=Command)
@takes_run
def sweep(
    kind: Annotated[str, typer.Argument(help="{sweeps}", show_default=False)], dataset: Dataset, opts: RunOptions,
    values: Annotated[Optional[str], typer.Option(help="comma-separated values (default: the sweep's own)")] = None,
    results: Annotated[Path, typer.Option(help="folder for run records (points already there are reused)")] = Path("results"),
    out: Annotated[Optional[Path], typer.Option(help="curve figure, .png | .pdf | .svg (default results/sweeps/<kind>-<model>-<dataset>.png)")] = None,
) -> None:
    """Robustness sweep: one guided run per value (density, noise, outliers, LiDAR beams), a curve figure, a table."""
    from rich.console import Console
    from rich.table import Table

    from .sweeps import SWEEPS, plot_sweep, run_sweep, save_sweep

    if kind not in SWEEPS:
        _fail(f"unknown sweep {kind!r}; known: {', '.join(SWEEPS)}")
    cfg = opts.config(dataset, "test")
    with opts.trusted():
        res = run_sweep(kind, cfg, numbers(values, "--values"), results_dir=results)
    how = "vpp" if cfg.guidance == "vpp" else "gd"
    png = plot_sweep(res, out or results / "sweeps" / f"{kind}-{cfg.model}{'-vpp' if how == 'vpp' else ''}-{dataset}.png")
    save_sweep(res, png.with_suffix(".json"))
    m = res["metric"]
    t = Table(title=f"{cfg.model}-{how} on {dataset}: {kind} sweep", caption=f"curve: {png} (+ .json) | bad in %, avg in px")
    for col in (res["param"], "hints %", f"All {m}", "All avg", f"NoG {m}", "NoG avg", "record"):
        t.add_column(col, justify="right")
    fmt = lambda v: "-" if v is None else f"{v:.3f}"  # noqa: E731
    for r in [dict(res["baseline"], value="no guide")] + res["rows"]:
        t.add_row(str(r["value"]), f"{100 * r['hint_density']:.2f}", fmt(r[f"all_{m}"]), fmt(r["all_avg"]),
                  fmt(r[f"nog_{m}"]), fmt(r["nog_avg"]), r["id"])
    Console().print(t)


# ----------------------------------------------------------------------------- experiments (paper tables)


def _launch(tables, profile, config, results, data_root, retrain, **how):
    """Load the matrix and run or submit its work (:func:`gstereo.experiments.launch.launch`); exit where
    nothing is left to print (a dry run, jobs submitted without waiting)."""
    from .experiments import load_matrix
    from .experiments.launch import launch

    m = load_matrix(path(config), profile, results, path(data_root), True, retrain)
    done = launch(m, tables, retrain=retrain, log=lambda s: typer.echo(s, err=True), **how)
    if done.plan is not None:
        typer.echo("\n".join(done.plan))
    if not done.report:
        raise typer.Exit(done.exit_code)
    from .records import load_records

    return m, done, {r["id"]: r for r in load_records(results)}


@app.command(cls=Command)
def reproduce(
    table: Table = ["all"], profile: Profile = None, config: Config = None, results: Results = Path("results"),
    data_root: DataRoot = None, shard: Shard = None, format: Format = "markdown", threads: Threads = None,
    dry_run: DryRun = False, jobs: Jobs = None, retrain: Retrain = False, launcher: Launcher = "local",
    partition: Partition = None, account: Account = None, qos: Qos = None, constraint: Constraint = None,
    gpus_per_node: GpusPerNode = None, slurm_opt: SlurmOpt = [], wait: Wait = False,
    latex_columns: LatexColumns = "full", latex_fit: LatexFit = "none",
) -> None:
    """Reproduce the paper's tables: train what they need, run what has no record yet, print them beside the
    paper, then the paper's claims on them: held, not held or not measured. With --launcher slurm the work
    goes to SLURM as jobs (trainings, fine-tunes after them, evaluation arrays after those); run it again to
    submit what is neither done nor queued, `gstereo status` to see where it stands."""
    from .experiments.report import LatexLayout, check_format, claims_section, render

    check_format(format, ("markdown", "latex"))
    layout = LatexLayout(latex_columns, latex_fit)
    m, done, records = _launch(table, profile, config, results, data_root, retrain, launcher=launcher, shard=shard,
                               jobs=jobs, threads=threads, dry_run=dry_run, partition=partition, account=account,
                               qos=qos, constraint=constraint, gpus_per_node=gpus_per_node,
                               slurm_opt=key_values(slurm_opt, "--slurm-opt"), wait=wait)
    typer.echo(render(m, records, format, table, layout))
    typer.echo(claims_section(m, records, format, done.summary.failed, table))
    raise typer.Exit(done.exit_code)  # 1: some runs or trainings failed (the summary named them)


@app.command("sweep-kc", cls=Command)
def sweep_kc(
    profile: Profile = None, config: Config = None, results: Results = Path("results"), data_root: DataRoot = None,
    shard: Shard = None, threads: Threads = None, dry_run: DryRun = False, jobs: Jobs = None, retrain: Retrain = False,
    launcher: Launcher = "local", partition: Partition = None, account: Account = None, qos: Qos = None,
    constraint: Constraint = None, gpus_per_node: GpusPerNode = None, slurm_opt: SlurmOpt = [], wait: Wait = False,
) -> None:
    """The k/c ablation (Table 1): run the grid, print it with the best cell marked, beside the paper.

    The grid evaluates networks trained on the source domain: those not trained yet under --results
    are trained first (it says so, with their length, before it starts)."""
    from .experiments.report import kc_grid_text, render

    m, done, records = _launch(["ablation"], profile, config, results, data_root, retrain, launcher=launcher,
                               shard=shard, jobs=jobs, threads=threads, dry_run=dry_run, partition=partition,
                               account=account, qos=qos, constraint=constraint, gpus_per_node=gpus_per_node,
                               slurm_opt=key_values(slurm_opt, "--slurm-opt"), wait=wait)
    for v in m.tables["ablation"].variants:
        typer.echo(kc_grid_text(m.tables["ablation"], records, v))
    typer.echo(render(m, records, "markdown", ["ablation"]))
    raise typer.Exit(done.exit_code)


@app.command(cls=Command)
def report(
    format: Annotated[str, typer.Option("--format", help="csv | json (one row per run and region) | markdown | latex (the paper's tables)")] = "markdown",
    table: Annotated[List[str], typer.Option("--table", "-t", help="table or figure of experiments.yaml ({tables}); repeatable (default: all, plus every record)")] = [],
    profile: Profile = None, config: Config = None, results: Results = Path("results"), data_root: DataRoot = None,
    plots: Annotated[Optional[Path], typer.Option(help="folder for the figures (default results/report/<profile>)")] = None,
    plot_format: Annotated[str, typer.Option("--plot-format", help="png | pdf | svg (vector formats for LaTeX)")] = "png",
    out: Annotated[Optional[Path], typer.Option(help="write the report to this file instead of stdout (csv / json: the claims go to <name>.claims.<ext> beside it)")] = None,
    claims: Annotated[bool, typer.Option("--claims", help="only the paper's claims: held / not held / not measured (csv / json: one row per claim and variant)")] = False,
    latex_columns: LatexColumns = "full", latex_fit: LatexFit = "none",
) -> None:
    """Collate the run records into the paper's tables (paper, ours, difference) and the paper's claims on
    them, or a CSV / JSON table; save the figures."""
    from .experiments.plots import save_plots
    from .experiments.report import LatexLayout, check_format, claims_section, report as render_report
    from .records import atomic_write_text
    from .results import frame, read
    from .viz import FIGURE_FORMATS

    check_format(format)
    check_format(plot_format, FIGURE_FORMATS, "--plot-format")
    layout = LatexLayout(latex_columns, latex_fit)
    from .experiments import load_matrix

    m = load_matrix(path(config), profile, results, path(data_root), False)
    recs, damaged = read(results)
    for bad, why in damaged:
        typer.echo(f"warning: damaged record {bad}: {why} (`gstereo reproduce` runs it again)", err=True)
    df = frame(recs, m)
    section = claims_section(m, df, format, tables=table or None)
    tabular = format in ("csv", "json")
    text = section if claims else render_report(m, df, format, table or None, layout)
    if not claims and not tabular and section:
        text += "\n" + section
    if out:
        atomic_write_text(out, text)
        typer.echo(f"wrote {out}", err=True)
        if tabular and not claims and section:
            side = out.with_name(f"{out.stem}.claims{out.suffix}")
            atomic_write_text(side, section)
            typer.echo(f"wrote {side}", err=True)
    else:
        typer.echo(text, nl=not text.endswith("\n"))
    if claims:
        return
    for p in save_plots(m, df, plots or results / "report" / m.profile, plot_format):
        typer.echo(f"wrote {p}", err=True)


@app.command(cls=Command)
def status(
    results: Annotated[Path, typer.Option(help="results folder of a `reproduce --launcher slurm`")] = Path("results"),
) -> None:
    """Where the SLURM jobs of a results folder stand: every training and array task as done, running,
    pending, failed or cancelled, with its job id, its log and the first line of a failure's cause.
    Exit code 1 when something failed or was cancelled (`reproduce` again submits it anew)."""
    from rich.console import Console
    from rich.table import Table

    from .experiments.launch import slurm

    if not slurm.load_ledger(results)["jobs"]:
        typer.echo(f"no SLURM jobs recorded under {results} (`gstereo reproduce --launcher slurm` submits them)")
        return
    why = slurm.available()
    if why:
        _fail(f"status: {why}")
    rows = slurm.status(results)
    tab = Table(box=None, show_edge=False, pad_edge=False)
    for col in ("state", "job", "what", "log", "cause"):
        tab.add_column(col, overflow="fold")
    for r in rows:
        tab.add_row(r.state, r.job, f"{r.kind} {r.name}", r.log, r.cause)
    Console(width=None if sys.stdout.isatty() else 250, soft_wrap=not sys.stdout.isatty()).print(tab)
    counts = slurm.counts(rows)
    typer.echo(", ".join(f"{n} {w}" for w, n in counts.items()))
    if counts["failed"] or counts["cancelled"]:
        raise typer.Exit(EXIT_FAILED)


@app.command(cls=Command)
def schema(
    out: Annotated[Optional[Path], typer.Option(help="write the JSON Schema to this file instead of stdout")] = None,
) -> None:
    """Print the JSON Schema of experiments.yaml (editors complete and check the file with it)."""
    import json

    from .experiments.schema import json_schema, write_json_schema

    if out:
        typer.echo(f"wrote {write_json_schema(out)}", err=True)
    else:
        typer.echo(json.dumps(json_schema(), indent=1, sort_keys=True))


if __name__ == "__main__":  # pragma: no cover
    main()
