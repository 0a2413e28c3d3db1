"""The command line's options, each declared once (typer ``Annotated`` types) and shared by every command.

:func:`takes_run` gives a command the options of a run (pipeline, data, hints, guidance, numbers) and hands
it a :class:`RunOptions`, whose :meth:`RunOptions.config` builds the :class:`~gstereo.evaluate.RunConfig`
that checks them: ``run``, ``predict``, ``show`` and ``sweep`` take the same ones. Lists of names in the help
(``{datasets}``, ``{pipelines}``, ``{networks}``, ``{recipes}``, ``{tables}``, ``{hints}``, ``{sweeps}``) are
filled from the registries when a command's help is shown (``gstereo --help`` stays instant), so they never
go stale.
"""

from __future__ import annotations

import contextlib
import functools
import inspect
import re
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Annotated, Any, Callable, Dict, List, Optional, get_type_hints

import typer
import typer.core

from .errors import GStereoError

# ----------------------------------------------------------------------------- help filled from the registries


def _names(kind: str) -> str:
    if kind == "datasets":
        from .datasets import list_datasets as names
    elif kind == "pipelines":
        from .pipelines import list_pipelines as names
    elif kind == "networks":
        from .networks import list_models as names
    elif kind == "recipes":
        from .training.recipes import RECIPES

        names = RECIPES.names
    elif kind == "tables":
        import yaml

        from .experiments.config import PACKAGED

        data = yaml.safe_load(PACKAGED.read_text())
        return ", ".join([*data["tables"], *data.get("figures", {})])
    elif kind == "hints":
        from .hints import PROTOCOLS

        return " | ".join(PROTOCOLS)
    else:
        from .sweeps import SWEEPS

        return " | ".join(SWEEPS)
    return ", ".join(names())


_LIST = re.compile(r"\{(datasets|pipelines|networks|recipes|tables|hints|sweeps)\}")


class Command(typer.core.TyperCommand):
    """A command whose help fills ``{datasets}``-style placeholders when it is shown."""

    def format_help(self, ctx, formatter) -> None:
        fill = functools.lru_cache(None)(_names)
        for obj in [self, *self.params]:
            if getattr(obj, "help", None):
                obj.help = _LIST.sub(lambda m: fill(m.group(1)), obj.help)
        super().format_help(ctx, formatter)


def _flags_take_no_value() -> None:
    """typer's rich help shows a flag's type (``--json <bool>``) as if it took a value: flags show none."""
    show = getattr(typer.core.TyperOption, "display_type_rich", None)
    if show is None or getattr(show, "_flags", False):  # older typer: click's own help is right already
        return

    def display(self, ctx):
        return None if self.is_flag else show(self, ctx)

    display._flags = True
    typer.core.TyperOption.display_type_rich = display


_flags_take_no_value()

# ----------------------------------------------------------------------------- parsing helpers


def key_values(pairs: List[str], what: str) -> Dict[str, Any]:
    """``["n=200", "domain=source"]`` -> ``{"n": 200, "domain": "source"}`` (values parsed as YAML)."""
    import yaml

    out = {}
    for kv in pairs:
        key, sep, value = kv.partition("=")
        if not sep or not key:
            raise GStereoError(f"{what} takes KEY=VALUE, got {kv!r}")
        out[key.strip().replace("-", "_")] = yaml.safe_load(value)
    return out


def numbers(text: Optional[str], option: str) -> Optional[List[float]]:
    """``"2,3.5"`` -> ``[2.0, 3.5]``; None stays None; anything else is an error naming ``option``."""
    if text is None:
        return None
    try:
        vals = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        vals = []
    if not vals:
        raise GStereoError(f"{option} takes comma-separated numbers, e.g. 2,3,4, got {text!r}")
    return vals


def trusted(flag: bool):
    """Context in which checkpoints are unpickled fully (``--trust-weights``); torch only when given."""
    if not flag:
        return contextlib.nullcontext()
    from .networks.checkpoints import trust_weights

    return trust_weights()


def path(p: Optional[Path]) -> Optional[str]:
    return str(p) if p is not None else None


# ----------------------------------------------------------------------------- the options

Dataset = Annotated[str, typer.Argument(help="dataset: {datasets}", show_default=False)]
Model = Annotated[str, typer.Option(help="pipeline: {pipelines}")]
Network = Annotated[str, typer.Option("--model", help="network: {networks}")]
Guide = Annotated[str, typer.Option(help="none (baseline) | test (hints at test time)")]
Guidance = Annotated[str, typer.Option(help="modulation (the paper's, on the cost volume) | vpp (virtual pattern projection into the images)")]
VppOpt = Annotated[List[str], typer.Option("--vpp-opt", help="VPP option KEY=VALUE (repeatable): wsize=3, alpha=0.4, pattern=random|uniform|histogram, occlusion=true, ...")]
DataRoot = Annotated[Optional[Path], typer.Option(help="folder holding the dataset's official layout (default: the dataset's, or the profile's data_root)")]
Split = Annotated[Optional[str], typer.Option(help="dataset split / subset (dataset-specific; default: the dataset's training split, with GT; `predict`: its test split)")]
Scenes = Annotated[Optional[str], typer.Option(help="comma-separated pair names to keep")]
Limit = Annotated[Optional[int], typer.Option(help="only the first N pairs (N >= 1)")]
Weights = Annotated[Optional[Path], typer.Option(help="network checkpoint (official or gstereo format; shipped:NAME for the package's)")]
K = Annotated[float, typer.Option(help="modulation peak gain")]
C = Annotated[float, typer.Option(help="modulation width, full-resolution px")]
Hints = Annotated[Optional[str], typer.Option(help="hint protocol: {hints} (default: the paper's for the dataset)")]
HintsDir = Annotated[Optional[Path], typer.Option(help="your own hints: <dir>/<pair>.png (KITTI 16-bit) | .pfm | .npy; implies --hints file")]
Density = Annotated[Optional[float], typer.Option(help="hint density, fraction (default 0.05; KITTI 0.15, then pixels without GT dropped)")]
Noise = Annotated[float, typer.Option(help="Gaussian noise on hints, px std")]
Outliers = Annotated[float, typer.Option(help="fraction of hints replaced by uniform outliers")]
Seed = Annotated[int, typer.Option(help="seed of hints, crops and initialisation")]
MaxDisp = Annotated[Optional[int], typer.Option(help="disparity range, px (default: the dataset's); PSMNet's maxdisp follows it")]
Thresholds = Annotated[Optional[str], typer.Option(help="comma-separated bad-N thresholds (default: the paper's for the dataset)")]
ModelOpt = Annotated[List[str], typer.Option("--model-opt", help="pipeline / network option KEY=VALUE (repeatable), e.g. P2=120, mono_dir=DIR, base=sgm, maxdisp=192")]
DataOpt = Annotated[List[str], typer.Option("--data-opt", help="dataset option KEY=VALUE (repeatable), e.g. gt_root=DIR, n=16")]
Device = Annotated[str, typer.Option(help="cpu | cuda | cuda:N | mps")]
BatchSize = Annotated[Optional[int], typer.Option(min=1, help="pairs per forward (networks: same-size pairs are batched) or per training step")]
TrustWeights = Annotated[bool, typer.Option("--trust-weights", help="read --weights / --init even when they hold Python objects beyond weights (full unpickling: any code in the file runs; only for files you trust)")]
Results = Annotated[Path, typer.Option(help="folder of run records (and checkpoints)")]
Json = Annotated[bool, typer.Option("--json", help="print the run record as one JSON object on stdout")]
SaveDisp = Annotated[Optional[Path], typer.Option("--save-disp", help="save every predicted map here in the benchmark's submission layout (KITTI disp_0/*.png, MiddEval3 <split>/<scene>/disp0<NAME>.pfm + time, ETH3D low_res_two_view/<scene>.pfm + .txt; else PFM)")]
SaveDispFormat = Annotated[Optional[str], typer.Option("--save-disp-format", help="npy | pfm | png16: one file <pair>.<ext> per pair instead of the benchmark's layout")]
Threads = Annotated[Optional[int], typer.Option(min=1, help="torch CPU threads (1 on a machine shared with other jobs)")]
Figure = Annotated[Path, typer.Option("--out", help="figure to write (.png | .pdf | .svg)")]
Dpi = Annotated[int, typer.Option(min=20, max=600, help="PNG resolution (dots per inch of the 8-inch-wide figure)")]
Index = Annotated[int, typer.Option(min=0, help="which pair of the split")]
SweepKind = Annotated[str, typer.Argument(help="{sweeps}", show_default=False)]
SweepValues = Annotated[Optional[str], typer.Option("--values", help="comma-separated values (default: the sweep's own)")]
SweepFigure = Annotated[Optional[Path], typer.Option("--out", help="curve figure, .png | .pdf | .svg (default results/sweeps/<kind>-<model>-<dataset>.png; points already under --results are reused)")]
# training
TrainDataset = Annotated[str, typer.Option(help="training dataset: {datasets}")]
Recipe = Annotated[str, typer.Option(help="recipe: {recipes}")]
TrainGuide = Annotated[str, typer.Option("--guide", help="none | train (hints sampled from GT on the fly)")]
Init = Annotated[Optional[Path], typer.Option(help="checkpoint to start from (fine-tuning)")]
TrainOut = Annotated[Path, typer.Option("--out", help="run folder: checkpoint.pt is written there")]
Epochs = Annotated[Optional[int], typer.Option(help="override the recipe's length in epochs")]
Steps = Annotated[Optional[int], typer.Option(help="override the recipe's length in optimiser steps")]
MaxMinutes = Annotated[Optional[float], typer.Option(help="stop (and save) after this many minutes")]
Lr = Annotated[Optional[float], typer.Option(help="override the recipe's base learning rate")]
Crop = Annotated[Optional[str], typer.Option(help="crop HxW, e.g. 256x512 (default: the recipe's)")]
Amp = Annotated[Optional[bool], typer.Option("--amp/--no-amp", help="mixed precision (bf16 autocast; default: the recipe's)")]
Resume = Annotated[bool, typer.Option("--resume/--no-resume", help="continue <out>/checkpoint.pt if it exists (an interrupted run: the same command resumes it); --no-resume refuses an existing one")]
Workers = Annotated[int, typer.Option(min=0, help="DataLoader worker processes")]
SaveEvery = Annotated[int, typer.Option(min=0, help="steps between checkpoints (0: only at the end)")]
LogEvery = Annotated[Optional[int], typer.Option(help="steps between scalar rows in <out>/train_log.csv (+ TensorBoard with the tensorboard extra) and plain lines off a terminal (default: ~20 per run)")]
# experiments (paper tables)
Table = Annotated[List[str], typer.Option("--table", "-t", help="table or figure of experiments.yaml ({tables}) or all; repeatable")]
Profile = Annotated[Optional[str], typer.Option(help="cpu (default: small scale, synthetic + real samples) | full (the paper's protocol, GPU)")]
Config = Annotated[Optional[Path], typer.Option(help="experiments file (default ./experiments.yaml, else the packaged copy)")]
Shard = Annotated[Optional[str], typer.Option(help="i/n: run only this share of the matrix (array tasks of a scheduler)")]
DryRun = Annotated[bool, typer.Option("--dry-run", help="print the plan (every training and run, its inputs and whether they exist) and exit")]
Jobs = Annotated[Optional[int], typer.Option(min=1, help="worker processes (default: 2 for a CPU job on 2+ cores, else 1); --threads is per worker")]
Retrain = Annotated[bool, typer.Option("--retrain", help="train the networks the profile takes from the package's shipped weights, from scratch (cpu: about an hour)")]
Format = Annotated[str, typer.Option("--format", help="markdown | latex")]
LatexColumns = Annotated[str, typer.Option("--latex-columns", help="latex: per metric full (paper, ours, difference) | compact (paper, ours) | ours")]
LatexFit = Annotated[str, typer.Option("--latex-fit", help="latex: none | resize (to the line width; needs graphicx) | wide (table* over both columns)")]
ReportFormat = Annotated[str, typer.Option("--format", help="csv | json (one row per run and region) | markdown | latex (the paper's tables)")]
ReportTable = Annotated[List[str], typer.Option("--table", "-t", help="table or figure of experiments.yaml ({tables}); repeatable (default: all, plus every record)")]
Plots = Annotated[Optional[Path], typer.Option(help="folder for the figures (default results/report/<profile>)")]
PlotFormat = Annotated[str, typer.Option("--plot-format", help="png | pdf | svg (vector formats for LaTeX)")]
ReportOut = Annotated[Optional[Path], typer.Option("--out", help="write the report to this file instead of stdout (csv / json: the claims go to <name>.claims.<ext> beside it)")]
ClaimsOnly = Annotated[bool, typer.Option("--claims", help="only the paper's claims: held / not held / not measured (csv / json: one row per claim and variant)")]
Launcher = Annotated[str, typer.Option("--launcher", help="local (this machine, the default) | slurm (submit the work as SLURM jobs through submitit)")]
Partition = Annotated[Optional[str], typer.Option(help="SLURM partition (--launcher slurm; default: the experiments file's slurm: block, else the cluster's)")]
Account = Annotated[Optional[str], typer.Option(help="SLURM account")]
Qos = Annotated[Optional[str], typer.Option(help="SLURM quality of service")]
Constraint = Annotated[Optional[str], typer.Option(help="SLURM node constraint (features)")]
GpusPerNode = Annotated[Optional[int], typer.Option(min=0, help="GPUs of a training job (default 1 for CUDA work); > 1 trains with DDP inside the job")]
SlurmOpt = Annotated[List[str], typer.Option("--slurm-opt", help="KEY=VALUE: a cluster setting (runs_per_task, time_factor, max_hours, mem_gb, ...; `gstereo schema`) or any other sbatch option (--KEY=VALUE); repeatable")]
Wait = Annotated[bool, typer.Option("--wait", help="--launcher slurm: wait for the jobs, then print the tables as a local run does")]


@dataclass
class RunOptions:
    """The options every run-taking command shares (see :func:`takes_run`)."""

    model: Model = "sgm"
    weights: Weights = None
    data_root: DataRoot = None
    split: Split = None
    scenes: Scenes = None
    limit: Limit = None
    data_opt: DataOpt = ()
    model_opt: ModelOpt = ()
    guidance: Guidance = "modulation"
    vpp_opt: VppOpt = ()
    k: K = 10.0
    c: C = 1.0
    hints: Hints = None
    hints_dir: HintsDir = None
    density: Density = None
    noise: Noise = 0.0
    outliers: Outliers = 0.0
    seed: Seed = 0
    max_disp: MaxDisp = None
    thresholds: Thresholds = None
    device: Device = "cpu"
    batch_size: BatchSize = None
    trust_weights: TrustWeights = False

    def config(self, dataset: str, guide: str):
        """The checked :class:`~gstereo.evaluate.RunConfig` (bad numbers and names fail here, before torch)."""
        from .evaluate import RunConfig

        cfg = RunConfig(
            dataset=dataset, model=self.model, guide=guide, guidance=self.guidance,
            vpp=key_values(self.vpp_opt, "--vpp-opt"), data_root=path(self.data_root), split=self.split,
            scenes=[s for s in self.scenes.split(",") if s] if self.scenes else None, weights=path(self.weights),
            k=self.k, c=self.c, hints="file" if self.hints_dir else self.hints, density=self.density,
            noise=self.noise, outliers=self.outliers, seed=self.seed, max_disp=self.max_disp,
            thresholds=numbers(self.thresholds, "--thresholds"), limit=self.limit, device=self.device,
            hint_kwargs={"dir": str(self.hints_dir)} if self.hints_dir else {},
            model_kwargs=dict(key_values(self.model_opt, "--model-opt"),
                              **({"batch_size": self.batch_size} if self.batch_size else {})),
            dataset_kwargs=key_values(self.data_opt, "--data-opt"),
        )
        cfg.resolved()
        return cfg

    def trusted(self):
        return trusted(self.trust_weights)


def takes_run(fn: Callable) -> Callable:
    """Give command ``fn`` every :class:`RunOptions` option; it receives them as ``opts``."""
    types = {**get_type_hints(fn, include_extras=True), **get_type_hints(RunOptions, include_extras=True)}
    own = [p for name, p in inspect.signature(fn).parameters.items() if name != "opts"]
    shared = [inspect.Parameter(f.name, inspect.Parameter.KEYWORD_ONLY,
                                default=list(f.default) if isinstance(f.default, tuple) else f.default)
              for f in fields(RunOptions)]
    params = [p.replace(annotation=types[p.name]) for p in own + shared]

    @functools.wraps(fn)
    def command(**kw: Any) -> Any:
        return fn(opts=RunOptions(**{f.name: kw.pop(f.name) for f in fields(RunOptions)}), **kw)

    command.__signature__ = inspect.Signature(params)
    command.__annotations__ = {p.name: p.annotation for p in params}
    del command.__wrapped__  # typer reads the signature above, not fn's
    return command
