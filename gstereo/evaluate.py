"""One run: a pipeline over every pair of a dataset split, with or without hints -> one record.

``run_split(RunConfig(...))`` is what ``gstereo run`` and the experiment runner call. The record
(see :func:`run_split`) says everything needed to redo the run and what it cost.
"""

from __future__ import annotations

import contextlib
import dataclasses
import hashlib
import itertools
import json
import numbers
import platform
import re
import resource
import sys
import time
import warnings
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple

import numpy as np

from . import hints as H
from . import interrupt
from . import metrics as M
from .datasets import StereoSample, create_dataset, default_split
from .datasets.ahead import read_ahead
from .atomic import require_writable_dir
from .errors import GStereoError
from .networks import shipped
from .pipelines import create_pipeline, takes
from .records import code_version, write_record

# Defaults per dataset: paper's thresholds and hint protocol (PROTOCOLS.md).
_KITTI_LIKE = {"kitti12", "kitti15", "kitti-raw", "kitti-velodyne", "sceneflow", "synthetic"}


def default_thresholds(dataset: str) -> Tuple[float, ...]:
    """KITTI tables: >2..>5 px; Middlebury / ETH3D tables: >0.5, >1, >2, >4 px."""
    return M.KITTI_THRESHOLDS if dataset in _KITTI_LIKE else M.MIDDLEBURY_THRESHOLDS


@dataclass
class RunConfig:
    """Everything that defines a run; its hash is the run id.

    ``guide``: ``"none"`` (baseline) or ``"test"`` (hints at test time). ``hints``: the hint
    protocol (``gt``: ``density`` of GT pixels; ``image``: of all pixels; ``kitti``: the paper's
    15%-then-GT; ``lidar``: the sample's Velodyne scan; ``lidar-sim``: 64-beam pattern from GT;
    ``file``: the user's own hints, ``hint_kwargs["dir"]/<pair name>.png|.pfm|.npy``);
    ``None`` picks the dataset's paper default. ``density`` ``None`` = the protocol's default.
    ``k``; ``c`` in full-resolution pixels (divided by the volume's stride; RAFT-Stereo's default
    ``c_units=volume`` takes it at the volume's resolution, as its reference). ``noise`` (px std) and ``outliers`` (fraction)
    perturb the hints. ``max_disp`` ``None`` = the dataset's. ``limit``: first N pairs only.
    ``guidance``: how hints guide (``modulation``: the paper's, on the cost volume; ``vpp``: virtual
    pattern projection into the images, :mod:`gstereo.vpp`, with ``vpp`` its options).
    ``weights_id``: what determines the weights (``weights``, or ``model_kwargs["weights"]`` of a
    fusion baseline) when a known training made them (the experiment runner's ``train:<training
    id>``): the run id then hashes it instead of where the file sits.
    """

    dataset: str = "synthetic"
    data_root: Optional[str] = None
    split: Optional[str] = None
    scenes: Optional[List[str]] = None
    dataset_kwargs: Dict[str, Any] = field(default_factory=dict)
    model: str = "sgm"
    weights: Optional[str] = None
    weights_id: Optional[str] = None
    model_kwargs: Dict[str, Any] = field(default_factory=dict)
    guide: str = "none"
    guidance: str = "modulation"
    vpp: Dict[str, Any] = field(default_factory=dict)
    k: float = 10.0
    c: float = 1.0
    hints: Optional[str] = None
    density: Optional[float] = None
    noise: float = 0.0
    outliers: float = 0.0
    hint_kwargs: Dict[str, Any] = field(default_factory=dict)
    seed: int = 0
    max_disp: Optional[int] = None
    thresholds: Optional[List[float]] = None
    device: str = "cpu"
    limit: Optional[int] = None
    tag: str = ""

    def resolved(self) -> "RunConfig":
        """A copy with every default made explicit (what the id hashes)."""
        cfg = dataclasses.replace(self)
        if cfg.guide not in ("none", "test"):
            raise GStereoError(f"guide must be 'none' or 'test', got {cfg.guide!r}")
        from . import vpp

        vpp.check_guidance(cfg.guidance)
        if cfg.guidance == "vpp":
            cfg.vpp = vpp.VPPParams.from_dict(cfg.vpp).to_dict()
        elif cfg.vpp:
            raise GStereoError(f"VPP options {sorted(cfg.vpp)} given with --guidance modulation")
        if cfg.guide == "none":  # nothing guides: one baseline run whatever the guidance family
            cfg.guidance, cfg.vpp = "modulation", {}
        cfg.hints = cfg.hints or H.paper_protocol(cfg.dataset)
        if cfg.hints not in H.PROTOCOLS:
            raise GStereoError(f"unknown hint protocol {cfg.hints!r}; known: {', '.join(H.PROTOCOLS)}")
        if cfg.density is None:
            cfg.density = H.DEFAULT_DENSITY[cfg.hints]
        if cfg.density is not None and not (0.0 <= cfg.density <= 1.0):
            raise GStereoError(f"--density must be in [0, 1], got {cfg.density}")
        _check_numbers(cfg)
        check_device(cfg.device)
        cfg.thresholds = [float(t) for t in (cfg.thresholds or default_thresholds(cfg.dataset))]
        if cfg.data_root is not None:
            cfg.data_root = str(Path(cfg.data_root).expanduser().resolve())
        if cfg.weights is not None and cfg.weights.startswith(shipped.PREFIX):
            cfg.weights, wid = shipped.resolve(cfg.weights)
            cfg.weights_id = cfg.weights_id or wid
        if cfg.weights is not None:
            cfg.weights = str(Path(cfg.weights).expanduser().resolve())
        return cfg

    def to_dict(self) -> Dict[str, Any]:
        return dataclasses.asdict(self)


_DEVICE = re.compile(r"cpu|cuda(:\d+)?|mps")


def check_device(device: str, here: bool = False) -> str:
    """``device`` when it is ``cpu``, ``cuda[:N]`` or ``mps`` (and, with ``here``, present on this
    machine); else a GStereoError."""
    if not isinstance(device, str) or not _DEVICE.fullmatch(device):
        raise GStereoError(f"--device must be cpu, cuda, cuda:N or mps, got {device!r}")
    if here and device != "cpu":
        import torch

        ok = torch.cuda.is_available() and (":" not in device or int(device.split(":")[1]) < torch.cuda.device_count()) \
            if device.startswith("cuda") else torch.backends.mps.is_available()
        if not ok:
            raise GStereoError(f"--device {device}: no such device on this machine (torch sees "
                               f"{torch.cuda.device_count()} CUDA device(s)); use --device cpu")
    return device


def _check_numbers(cfg: RunConfig) -> None:
    """Refuse meaningless numbers: k, c > 0 (the paper's k >= 1), --limit / --max-disp >= 1,
    thresholds > 0, noise >= 0, outliers in [0, 1]."""
    def bad(what: str, rule: str, got: Any) -> GStereoError:
        return GStereoError(f"{what} must be {rule}, got {got}")

    def positive(x: Any) -> bool:
        return isinstance(x, numbers.Real) and not isinstance(x, bool) and bool(np.isfinite(x)) and x > 0

    if not positive(cfg.k):
        raise bad("--k (the modulation's peak gain)", "a finite number > 0 (the paper uses k >= 1)", cfg.k)
    if not positive(cfg.c):
        raise bad("--c (the modulation's width, px)", "a finite number > 0", cfg.c)
    for name, v in (("--max-disp", cfg.max_disp), ("--limit", cfg.limit)):
        if v is not None and not (isinstance(v, numbers.Integral) and v >= 1):
            raise bad(name, "an integer >= 1", v)
    if cfg.thresholds is not None and not all(positive(t) for t in cfg.thresholds):
        raise bad("--thresholds", "numbers > 0 (bad-N counts errors above N px)", list(cfg.thresholds))
    if not (isinstance(cfg.noise, numbers.Real) and cfg.noise >= 0 and np.isfinite(cfg.noise)):
        raise bad("--noise (hint noise, px std)", ">= 0", cfg.noise)
    if not (isinstance(cfg.outliers, numbers.Real) and 0 <= cfg.outliers <= 1):
        raise bad("--outliers (fraction of hints)", "in [0, 1]", cfg.outliers)


def run_id(cfg: RunConfig) -> str:
    """Stable 12-hex id of the resolved config.

    ``device`` and ``data_root`` are left out (the same run on any device, from any copy of the
    data); with a ``weights_id`` the weights path is left out too (the same experiment in two results
    folders has one id), else ``weights`` is hashed relative to the working directory when it lies
    below it, so shards on machines with the same project layout agree on ids.
    """
    d = cfg.resolved().to_dict()
    d.pop("device")
    d.pop("data_root")
    if d["guidance"] == "modulation":  # the paper's guidance: ids from before VPP existed stay valid
        d.pop("guidance")
        d.pop("vpp")
    if d["weights_id"] is not None:  # also the weights a fusion baseline passes to the network it wraps
        d["weights"] = None
        d["model_kwargs"] = {k: v for k, v in d["model_kwargs"].items() if k != "weights"}
    elif d["weights"] is not None:
        w = Path(d["weights"])
        try:
            d["weights"] = str(w.relative_to(Path.cwd().resolve()))
        except ValueError:
            pass
    blob = json.dumps(d, sort_keys=True, default=str)
    return hashlib.sha256(blob.encode()).hexdigest()[:12]


def make_hints(sample: StereoSample, cfg: RunConfig) -> Tuple[np.ndarray, np.ndarray]:
    """Hints of one sample under the config's protocol, seeded by ``cfg.seed``, the dataset and the
    pair's name (:func:`gstereo.hints.pair_seed`: the same hints in any subset, shard or order)."""
    seed = H.pair_seed(cfg.seed, cfg.dataset, sample.name)
    if cfg.hints == "lidar" or cfg.hints == "lidar-sim":
        from . import lidar

        opts = dict(cfg.hint_kwargs)
        if cfg.hints == "lidar-sim" and cfg.density is not None:
            opts.setdefault("density", cfg.density)
        g, m = lidar.hints_for_sample(sample, cfg.hints, seed=seed, **opts)
    elif cfg.hints == "file":
        g, m = read_hint_file(cfg.hint_kwargs.get("dir"), sample.name)
        H.check_hints(g, m, sample.disp.shape)
        g, m = _drop_out_of_range(g, m, _max_disp(sample, cfg, None), sample.name)
    elif cfg.hints == "kitti":
        g, m = H.sample_from_gt(sample.disp, sample.valid, cfg.density, seed, of="image")
    else:
        g, m = H.sample_from_gt(sample.disp, sample.valid, cfg.density, seed, of=cfg.hints)
    if cfg.noise or cfg.outliers:
        g, m = H.perturb(g, m, cfg.noise, cfg.outliers, _max_disp(sample, cfg, None), seed)
    H.check_hints(g, m, sample.disp.shape)
    return g, m


def _drop_out_of_range(g: np.ndarray, m: np.ndarray, max_disp: int, name: str) -> Tuple[np.ndarray, np.ndarray]:
    """User hints at or above the search range ``max_disp`` (px) guide nothing but the volume's
    edge: drop them, with a warning that counts them."""
    out = m & (g >= max_disp)
    n = int(out.sum())
    if n:
        warnings.warn(f"{name}: {n} of {int(m.sum())} hints are >= the disparity range {max_disp} px "
                      f"(max {float(g[out].max()):.4g}); they were dropped")
        m = m & ~out
        g = np.where(m, g, 0).astype(np.float32)
    return g, m


def read_hint_file(folder: Optional[str], name: str) -> Tuple[np.ndarray, np.ndarray]:
    """User hints for pair ``name`` (:func:`gstereo.io.read_pair_map`; 0 / inf = no hint).

    NaN stays in the mask and negatives as stored, so that ``check_hints`` rejects them.
    """
    from .io import read_pair_map

    if not folder:
        raise GStereoError("hint protocol 'file' needs a hint folder (--hints-dir)")
    g = read_pair_map(folder, name, "hint file")
    m = (g != 0) & ~np.isinf(g)
    return np.where(m, g, 0).astype(np.float32), m


def _max_disp(sample: StereoSample, cfg: RunConfig, dataset: Any) -> int:
    if cfg.max_disp is not None:
        return int(cfg.max_disp)
    if sample.max_disp is not None:
        return int(sample.max_disp)
    return int(getattr(dataset, "default_max_disp", 192))


def _peak_rss_mb() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return r / (1024.0 * 1024.0) if sys.platform == "darwin" else r / 1024.0


def check_pair_memory(cfg: RunConfig, pipeline: Any, sample: StereoSample, max_disp: int, batch: int = 1) -> None:
    """Stop before a pair whose cost volume would not fit in free memory (:mod:`gstereo.memory`, with the
    pipeline's declared ``bytes_per_voxel`` and ``volume_disparities``)."""
    from .memory import check_memory

    per_voxel = pipeline.bytes_per_voxel
    H, W = sample.disp.shape
    check_memory(f"{cfg.model} ({sample.name})", H, W, pipeline.volume_disparities(max_disp),
                 per_voxel and per_voxel * batch, cfg.device, pipeline.memory_hint)


def build_dataset(cfg: RunConfig):
    kw = dict(cfg.dataset_kwargs)
    if cfg.data_root is not None:
        kw["root"] = cfg.data_root
    if cfg.split is not None:
        kw["split"] = cfg.split
    if cfg.scenes:
        import inspect

        from .datasets import DATASETS, list_datasets

        list_datasets()
        if "scenes" not in inspect.signature(DATASETS.get(cfg.dataset)).parameters:
            raise GStereoError(f"--scenes: dataset {cfg.dataset!r} has no named scenes to pick from "
                               "(--limit N keeps its first N pairs)")
        kw["scenes"] = list(cfg.scenes)
    ds = create_dataset(cfg.dataset, **kw)
    if len(ds) == 0:
        raise GStereoError(f"dataset {cfg.dataset!r} at {cfg.data_root} has no pairs")
    return ds


def build_pipeline(cfg: RunConfig):
    kw = dict(cfg.model_kwargs)
    if cfg.weights is not None:
        kw["weights"] = cfg.weights
    if takes(cfg.model, "device"):
        kw.setdefault("device", cfg.device)
    if cfg.max_disp is not None and takes(cfg.model, "search_range"):
        kw.setdefault("search_range", cfg.max_disp)  # a network whose range is free of its weights (PSMNet)
    return create_pipeline(cfg.model, **kw)


Chunk = List[Tuple[StereoSample, np.ndarray, np.ndarray, int]]  # (sample, hints, mask, max_disp) per pair


def predict_chunk(pipeline: Any, cfg: RunConfig, chunk: Chunk) -> List[np.ndarray]:
    """The disparities (H, W, px) of a chunk of pairs under a resolved ``cfg``: guided where ``cfg.guide`` is
    ``test`` and a pair has hints, through the cost volume (modulation) or the images (VPP); batched where the
    pipeline can. The one per-pair prediction of ``run``, ``show`` and ``predict``."""
    guided = [(g, m) if cfg.guide == "test" and m.any() else (None, None) for _, g, m, _ in chunk]
    if cfg.guidance == "vpp":
        from . import vpp

        params = vpp.VPPParams.from_dict(cfg.vpp)
        return [
            pipeline.predict_vpp(s.left, s.right, *vpp.paint(s.left, s.right, g, gm, params,
                                                             [H.pair_seed(cfg.seed, cfg.dataset, s.name), 1]), md)
            if g is not None else pipeline.predict(s.left, s.right, None, None, cfg.k, cfg.c, md)
            for (s, _, _, md), (g, gm) in zip(chunk, guided)
        ]
    if len(chunk) > 1:
        pairs = [(s.left, s.right, g, m) for (s, *_), (g, m) in zip(chunk, guided)]
        return pipeline.predict_batch(pairs, cfg.k, cfg.c, [md for *_, md in chunk])
    return [pipeline.predict(s.left, s.right, g, m, cfg.k, cfg.c, md) for (s, _, _, md), (g, m) in zip(chunk, guided)]


def predict_pair(cfg: RunConfig, index: int) -> Tuple[StereoSample, np.ndarray, np.ndarray, np.ndarray, Dict[str, float]]:
    """Pair ``index`` of ``cfg``'s split: (sample, disparity (H, W) px, hints, hint mask, All-region metrics)."""
    cfg = cfg.resolved()
    check_device(cfg.device, here=True)
    ds = build_dataset(cfg)
    if not 0 <= index < len(ds):
        raise GStereoError(f"--index {index} out of range: {cfg.dataset} has {len(ds)} pairs")
    sample = ds[index]
    g, m = make_hints(sample, cfg)
    md = _max_disp(sample, cfg, ds)
    pipeline = build_pipeline(cfg)
    check_pair_memory(cfg, pipeline, sample, md)
    pipeline.prepare(sample)
    [pred] = predict_chunk(pipeline, cfg, [(sample, g, m, md)])
    met = M.counts_to_metrics(M.error_counts(pred, sample.disp, sample.valid, cfg.thresholds), cfg.thresholds)
    return sample, pred, g, m, met


def run_split(
    cfg: RunConfig,
    results_dir: Optional[Path] = Path("results"),
    progress: bool = True,
    on_pair: Optional[Callable[[Dict[str, Any], np.ndarray, StereoSample, np.ndarray, np.ndarray], None]] = None,
    score: bool = True,
) -> Dict[str, Any]:
    """Run ``cfg`` over its split and return the record (also written to ``results_dir/<id>.json``).

    A pair without a valid GT pixel is left out of the metrics and named (``dataset.no_gt``, a
    warning); a split where no pair has GT is an error, unless ``score`` is False (``gstereo predict``:
    every pair is predicted, nothing is scored).

    Record keys: ``id``, ``config`` (resolved), ``pipeline`` (its describe()), ``dataset``
    (name, pairs, skipped), ``metrics`` (All region, per-image mean: ``bad2``..., ``avg``,
    ``d1``), ``regions`` ({all, nog, noc, occ}: per-image mean), ``pooled`` (same, pixels
    pooled over images), ``per_image`` (name, metrics per region, hint density, seconds),
    ``hint_density`` (mean over images: of the image and of GT pixels), ``seconds``,
    ``seconds_per_image``, ``peak_rss_mb``, ``convention``, ``code_version``, ``created``,
    ``host``. ``on_pair(entry, pred, sample, hints, mask)`` is called after each pair.
    """
    cfg = cfg.resolved()
    rid = run_id(cfg)
    check_device(cfg.device, here=True)
    if results_dir is not None:
        require_writable_dir(results_dir, "results folder (--results)")
    dataset = build_dataset(cfg)
    pipeline = build_pipeline(cfg)
    if str(pipeline.describe().get("init", "")).startswith("random"):
        warnings.warn(f"no --weights: {cfg.model} is randomly initialised, its disparities mean nothing")
    n = len(dataset) if cfg.limit is None else min(cfg.limit, len(dataset))
    thresholds = cfg.thresholds
    per_image: List[Dict[str, Any]] = []
    counts: List[Dict[str, Dict[str, float]]] = []
    no_gt: List[str] = []  # pairs without a valid GT pixel
    t_start = time.perf_counter()

    batch = pipeline.batch_size

    def read(i: int) -> Tuple[StereoSample, np.ndarray, np.ndarray]:
        sample = dataset[i]
        return (sample, *make_hints(sample, cfg))

    def body(advance: Callable[[], None]) -> None:
        with contextlib.closing(read_ahead(read, n)) as pairs:
            for start in range(0, n, batch):
                chunk = []
                for sample, g, m in itertools.islice(pairs, batch):
                    md = _max_disp(sample, cfg, dataset)
                    check_pair_memory(cfg, pipeline, sample, md, batch)
                    pipeline.prepare(sample)
                    chunk.append((sample, g, m, md))
                t0 = time.perf_counter()
                with interrupt.critical():  # Ctrl-C / SIGTERM wait for the pair: never inside a compiled kernel
                    preds = predict_chunk(pipeline, cfg, chunk)
                dt = (time.perf_counter() - t0) / len(chunk)
                for (sample, g, m, _), pred in zip(chunk, preds):
                    if pred.shape != sample.disp.shape:
                        raise GStereoError(
                            f"{cfg.model} returned {pred.shape} for a {sample.disp.shape} pair {sample.name}"
                        )
                    c = M.evaluate_image(pred, sample.disp, sample.valid, thresholds, sample.noc, m)
                    scored = c["all"]["n"] > 0
                    if scored:
                        counts.append(c)
                    else:  # nothing to score: named and counted, never averaged in as a result
                        no_gt.append(sample.name)
                        if score:
                            warnings.warn(f"{sample.name}: no valid GT pixel, the pair is left out of the metrics")
                    entry = {
                        "name": sample.name,
                        "regions": {r: M.counts_to_metrics(v, thresholds) for r, v in c.items()},
                        "hint_density": H.density(m),
                        "hint_density_gt": H.density(m, sample.valid),
                        "hints": int(m.sum()),
                        "seconds": dt,
                    }
                    if scored or not score:
                        per_image.append(entry)
                    if on_pair is not None:
                        on_pair(entry, pred, sample, g, m)
                    advance()

    if progress:
        from rich.console import Console

        console = Console(stderr=True, highlight=False)
        title = f"{cfg.model} {cfg.dataset} guide={cfg.guide}"
        if console.is_terminal:
            from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

            with Progress(TextColumn(f"[bold]{title}[/]"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                          console=console, transient=True) as bar:
                task = bar.add_task("pairs", total=n)
                body(lambda: bar.advance(task))
        else:  # a log file, SLURM: a plain line after the first pair, then at least every PLAIN_LINE_S
            from .training.loop import PLAIN_LINE_S

            state = {"done": 0, "last": time.monotonic()}

            def advance() -> None:
                state["done"] += 1
                if (state["done"] == 1 or time.monotonic() - state["last"] >= PLAIN_LINE_S) and state["done"] < n:
                    console.print(f"{title}: pairs {state['done']}/{n} ({time.perf_counter() - t_start:.0f} s)")
                    state["last"] = time.monotonic()

            body(advance)
    else:
        body(lambda: None)

    if score and not counts:
        raise GStereoError(f"{cfg.dataset}: none of the {n} pair(s) has a valid GT pixel ({', '.join(no_gt[:3])}"
                           f"{' ...' if len(no_gt) > 3 else ''}): nothing to score (`gstereo predict` needs no GT)")
    regions = M.aggregate(counts, thresholds, "mean")
    record = {
        "id": rid,
        "config": cfg.to_dict(),
        "pipeline": dict(pipeline.describe(), **({"vpp_inputs": pipeline.vpp_inputs} if cfg.guidance == "vpp" else {})),
        "dataset": {"name": cfg.dataset, "split": cfg.split or default_split(cfg.dataset), "pairs": len(per_image),
                    "skipped": int(getattr(dataset, "skipped", 0)),
                    "no_gt": no_gt},
        "metrics": regions.get("all", {}),
        "regions": regions,
        "pooled": M.aggregate(counts, thresholds, "pooled"),
        "per_image": per_image,
        "hint_density": {
            "image": float(np.mean([e["hint_density"] for e in per_image])),
            "gt": float(np.mean([e["hint_density_gt"] for e in per_image])),
        },
        "seconds": time.perf_counter() - t_start,
        "seconds_per_image": float(np.mean([e["seconds"] for e in per_image])),
        "peak_rss_mb": _peak_rss_mb(),
        "convention": dict(M.CONVENTION, thresholds=thresholds),
        "code_version": code_version(),
        "created": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "host": {"python": platform.python_version(), "machine": platform.machine(), "device": cfg.device},
    }
    if results_dir is not None:
        write_record(Path(results_dir) / f"{rid}.json", record)
    return record
