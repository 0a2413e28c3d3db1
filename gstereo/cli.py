"""The ``gstereo`` command line: parses options, calls one library function, renders with rich.

No logic lives here: options are declared once in :mod:`gstereo.options`. Heavy modules (torch, numba) are
imported inside commands, so ``gstereo --help`` is instant (a command's help imports the registries it lists). Every :class:`~gstereo.errors.GStereoError` (and bad-input OSError / ValueError
raised while reading data) ends as one line on stderr and exit code 2, never a traceback.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Annotated, Optional

import typer

from .errors import EXIT_FAILED
from .options import (Account, Amp, BatchSize, C, ClaimsOnly, Command, Config, Constraint, Crop, DataOpt, DataRoot,
                      Dataset, Density, Device, Dpi, DryRun, Epochs, Figure, Format, GpusPerNode, Guidance, Guide,
                      Index, Init, Jobs, Json, K, LatexColumns, LatexFit, Launcher, LogEvery, Lr, MaxMinutes,
                      ModelOpt, Network, Partition, PlotFormat, Plots, Profile, Qos, Recipe, ReportFormat, ReportOut,
                      ReportTable, Results, Resume, Retrain, RunOptions, SaveDisp, SaveDispFormat, SaveEvery, Seed,
                      Shard, SlurmOpt, Split, Steps, SweepFigure, SweepKind, SweepValues, Table, Threads,
                      TrainDataset, TrainGuide, TrainOut, TrustWeights, VppOpt, Wait, Workers, key_values, numbers,
                      path, takes_run, trusted)

app = typer.Typer(
    add_completion=False,
    no_args_is_help=True,
    help="Guided Stereo Matching (Poggi et al., CVPR 2019): run, train, reproduce and report.",
)


def _fail(msg: str, code: int = 2) -> None:
    typer.echo(f"error: {msg}", err=True)
    raise typer.Exit(code)


def main() -> None:
    """Console entry point; exit codes as in :mod:`gstereo.errors` (0 done, 1 some runs failed,
    2 bad input or usage with one ``error: ...`` line, 130 interrupted)."""
    import warnings

    from . import interrupt
    from .errors import EXIT_INTERRUPTED, exit_code, show_warning

    warnings.showwarning = show_warning
    interrupt.install()  # SIGTERM (SLURM's time limit, scancel) is Ctrl-C: work is saved, exit 130
    try:
        rv = app(standalone_mode=False)
        code = rv if isinstance(rv, int) and not isinstance(rv, bool) else 0
    except typer.Exit as e:  # click < 8.2 re-raises Exit in non-standalone mode
        code = e.exit_code
    except (Exception, KeyboardInterrupt) as e:
        interrupt.hold()
        code = exit_code(e)
        if code < 0:  # a bug: keep its traceback
            raise
    if interrupt.hold() and code == 0:  # Ctrl-C as the command ended: its work is saved all the same
        code = EXIT_INTERRUPTED
    if code == EXIT_INTERRUPTED:  # typer turns Ctrl-C into Exit(130)
        typer.echo("interrupted: finished work is saved; run the same command again to resume", err=True)
    sys.exit(code)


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

        from .render import metrics_table

        Console().print(metrics_table(record))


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
def show(dataset: Dataset, opts: RunOptions, guide: Guide = "test", out: Figure = Path("results/show.png"),
         dpi: Dpi = 120, index: Index = 0) -> None:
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
    model: Network = "psmnet-tiny", dataset: TrainDataset = "synthetic", data_root: DataRoot = None,
    split: Split = None, data_opt: DataOpt = [], model_opt: ModelOpt = [], recipe: Recipe = "cpu-tiny",
    guide: TrainGuide = "none", guidance: Guidance = "modulation", vpp_opt: VppOpt = [], density: Density = None,
    k: K = 10.0, c: C = 1.0, init: Init = None, out: TrainOut = Path("runs/train"), epochs: Epochs = None,
    steps: Steps = None, max_minutes: MaxMinutes = None, batch_size: BatchSize = None, lr: Lr = None,
    crop: Crop = None, seed: Seed = 0, device: Device = "cpu", amp: Amp = None, resume: Resume = True,
    workers: Workers = 0, save_every: SaveEvery = 100, threads: Threads = None, log_every: LogEvery = None,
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
    kind: SweepKind, dataset: Dataset, opts: RunOptions, values: SweepValues = None, results: Results = Path("results"),
    out: SweepFigure = None,
) -> None:
    """Robustness sweep: one guided run per value (density, noise, outliers, LiDAR beams), a curve figure, a table."""
    from rich.console import Console

    from .render import sweep_table
    from .sweeps import SWEEPS, plot_sweep, run_sweep, save_sweep

    if kind not in SWEEPS:
        _fail(f"unknown sweep {kind!r}; known: {', '.join(SWEEPS)}")
    cfg = opts.config(dataset, "test")
    with opts.trusted():
        res = run_sweep(kind, cfg, numbers(values, "--values"), results_dir=results)
    how = "vpp" if cfg.guidance == "vpp" else "gd"
    png = plot_sweep(res, out or results / "sweeps" / f"{kind}-{cfg.model}{'-vpp' if how == 'vpp' else ''}-{dataset}.png")
    save_sweep(res, png.with_suffix(".json"))
    Console().print(sweep_table(res, f"{cfg.model}-{how} on {dataset}: {kind} sweep", png))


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
    format: ReportFormat = "markdown", table: ReportTable = [], profile: Profile = None, config: Config = None,
    results: Results = Path("results"), data_root: DataRoot = None, plots: Plots = None, plot_format: PlotFormat = "png",
    out: ReportOut = None, claims: ClaimsOnly = False, latex_columns: LatexColumns = "full", latex_fit: LatexFit = "none",
) -> None:
    """Collate the run records into the paper's tables (paper, ours, difference) and the paper's claims on
    them, or a CSV / JSON table; save the figures."""
    from .experiments import load_matrix
    from .experiments.plots import save_plots
    from .experiments.report import LatexLayout, check_format, documents
    from .records import atomic_write_text
    from .results import frame, read
    from .viz import FIGURE_FORMATS

    check_format(format)
    check_format(plot_format, FIGURE_FORMATS, "--plot-format")
    layout = LatexLayout(latex_columns, latex_fit)
    m = load_matrix(path(config), profile, results, path(data_root), False)
    recs, damaged = read(results)
    for bad, why in damaged:
        typer.echo(f"warning: damaged record {bad}: {why} (`gstereo reproduce` runs it again)", err=True)
    df = frame(recs, m)
    text, beside = documents(m, df, format, table or None, layout, claims)
    if not out:
        typer.echo(text, nl=not text.endswith("\n"))
    for where, what in ((out, text), (out and out.with_name(f"{out.stem}.claims{out.suffix}"), beside)):
        if where and what:  # csv / json: the claims beside the results table
            atomic_write_text(where, what)
            typer.echo(f"wrote {where}", err=True)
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

    from .experiments.launch import slurm
    from .render import status_table

    if not slurm.load_ledger(results)["jobs"]:
        typer.echo(f"no SLURM jobs recorded under {results} (`gstereo reproduce --launcher slurm` submits them)")
        return
    why = slurm.available()
    if why:
        _fail(f"status: {why}")
    rows = slurm.status(results)
    Console(width=None if sys.stdout.isatty() else 250, soft_wrap=not sys.stdout.isatty()).print(status_table(rows))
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
