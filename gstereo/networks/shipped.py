"""Weights shipped with the package: the cpu profile's tiny networks pretrained on the source domain.

As the paper starts from SceneFlow checkpoints, the main job starts from these instead of training
them for an hour. ``gstereo/networks/weights/<name>.pt`` are gstereo checkpoints (float16 state dict,
read with ``weights_only``) of the cpu profile's own trainings; ``manifest.json`` beside them records
for each: the model alias and training id it stands for, the training config (recipe, seed, data), the
commands that made it, the code version, its seconds, its loss history and the losses of its first
steps (a test re-runs those), and its sha256.

- ``--weights shipped:<name>`` (and ``weights:`` in experiments.yaml) names one: :func:`resolve`.
- The experiment matrix uses one for a model only while the model's training config still hashes to
  the manifest's ``train_id`` (change the recipe and the runner trains it instead).
- ``gstereo reproduce --profile cpu --retrain`` trains them from scratch;
  ``python -m gstereo.networks.shipped --results DIR`` writes them from that run's checkpoints.
"""

from __future__ import annotations

import functools
import json
import os
from pathlib import Path
from typing import Any, Dict, List, Mapping, Optional, Tuple

from ..atomic import atomic_write_text
from ..errors import GStereoError, did_you_mean

WEIGHTS_DIR = Path(__file__).with_name("weights")
ENV = "GSTEREO_SHIPPED_DIR"  # another folder of shipped weights (with its manifest) instead of the package's
MANIFEST = "manifest.json"
PREFIX = "shipped:"
RETRAIN = "gstereo reproduce --profile cpu --retrain"


def folder() -> Path:
    """Where shipped weights are read: ``$GSTEREO_SHIPPED_DIR``, else the package's own folder."""
    return Path(os.environ.get(ENV) or WEIGHTS_DIR)


def manifest(where: Optional[Path] = None) -> Dict[str, Dict[str, Any]]:
    """name -> manifest entry of the shipped weights in ``where`` (default :func:`folder`; empty when none)."""
    return _manifest(Path(where or folder()))


@functools.lru_cache(maxsize=4)
def _manifest(where: Path) -> Dict[str, Dict[str, Any]]:
    p = where / MANIFEST
    if not p.is_file():
        return {}
    try:
        return json.loads(p.read_text(encoding="utf-8"))["weights"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise GStereoError(f"{p}: not a shipped-weights manifest ({e})") from None


def entry(name: str) -> Dict[str, Any]:
    """The manifest entry of ``name``; GStereoError with "did you mean" when there is none."""
    known = manifest()
    if name not in known:
        raise GStereoError(f"no shipped weights {name!r}{did_you_mean(name, known)}; shipped: {', '.join(known) or 'none'}")
    return known[name]


def path(name: str) -> Path:
    """The file of shipped weights ``name`` (checked to exist)."""
    p = folder() / entry(name)["file"]
    if not p.is_file():
        raise GStereoError(f"shipped weights {name}: {p} is missing from this installation (reinstall gstereo, "
                           f"or make them with `{RETRAIN}`)")
    return p


def weights_id(name: str) -> str:
    """What identifies shipped weights in run and training ids: ``shipped:<name>@<sha256[:12]>``."""
    return f"{PREFIX}{name}@{entry(name)['sha256'][:12]}"


def resolve(spec: Optional[str]) -> Tuple[Optional[str], Optional[str]]:
    """A weights argument -> (file path, weights id): ``shipped:<name>`` -> the packaged file and
    :func:`weights_id`; anything else is returned as it is, with no id."""
    if not spec or not str(spec).startswith(PREFIX):
        return spec, None
    name = str(spec)[len(PREFIX):]
    return str(path(name)), weights_id(name)


# ----------------------------------------------------------------------------- making them


def train_command(config: Mapping[str, Any]) -> str:
    """The ``gstereo train`` command line of a TrainConfig dict (what the runner's training runs)."""
    parts = ["gstereo train", f"--model {config['model']}", f"--dataset {config['dataset']}"]
    for k, v in (config.get("dataset_kwargs") or {}).items():
        parts.append(f"--data-opt {k}={v}")
    for k, v in (config.get("model_kwargs") or {}).items():
        parts.append(f"--model-opt {k}={'null' if v is None else v}")
    for flag in ("recipe", "guide", "density", "k", "c", "steps", "epochs", "batch_size", "lr", "seed"):
        v = config.get(flag)
        if v is not None:
            parts.append(f"--{flag.replace('_', '-')} {v:g}" if isinstance(v, float) else f"--{flag.replace('_', '-')} {v}")
    if config.get("crop"):
        parts.append(f"--crop {config['crop'][0]}x{config['crop'][1]}")
    if config.get("guidance", "modulation") != "modulation":
        parts.append(f"--guidance {config['guidance']}")
    return " ".join(parts) + " --threads 1 --out <folder>"


def export(matrix: Any, out: Path = WEIGHTS_DIR) -> List[Path]:
    """Write the shipped weights of ``matrix.shipped`` (alias -> name) from the finished checkpoints of
    the matrix's trainings (``--retrain``), as float16 gstereo checkpoints, and the manifest."""
    from ..atomic import atomic_write_bytes
    from ..records import code_version
    from .checkpoints import FORMAT, load_state, sha256_file, to_bytes

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    entries: Dict[str, Dict[str, Any]] = {}
    written = []
    for alias, name in matrix.shipped.items():
        tid = matrix.shipped_trains.get(alias)
        if tid is None:
            raise GStereoError(f"model {alias!r} is not trained by this matrix: load it with --retrain")
        job = matrix.trains[tid]
        st = load_state(job.checkpoint)
        if not st.get("finished"):
            raise GStereoError(f"training {tid} ({alias}) is not finished: run `{RETRAIN}` to the end first")
        sd = {k: (v.half() if v.is_floating_point() else v) for k, v in st["state_dict"].items()}
        metrics = dict(st.get("metrics") or {})
        info = {
            "model": alias, "train_id": tid, "train_config": {k: v for k, v in job.config.items() if k != "out"},
            "recipe": st.get("recipe"), "seed": job.config.get("seed"),
            "commands": [f"{RETRAIN} --results <results>", "python -m gstereo.networks.shipped --results <results>"],
            "train_command": train_command(job.config),
            "code_version": st.get("code_version") or code_version(), "torch_version": st.get("torch_version"),
            "seconds": metrics.get("seconds"), "steps": st.get("step"), "loss": metrics.get("loss"),
            "epe": metrics.get("epe"), "first_losses": metrics.get("first_losses"), "history": metrics.get("history"),
        }
        obj = {"format": FORMAT, "state_dict": sd, "cfg": st.get("cfg"), "shipped": info}
        f = atomic_write_bytes(out / f"{name}.pt", to_bytes(obj))
        entries[name] = dict(info, file=f.name, sha256=sha256_file(f), dtype="float16")
        written.append(f)
    doc = {"about": __doc__.splitlines()[0], "weights": entries}
    written.append(atomic_write_text(out / MANIFEST, json.dumps(doc, indent=1) + "\n"))
    _manifest.cache_clear()
    return written


if __name__ == "__main__":  # pragma: no cover  (the command the manifest records; it reads a matrix)
    from ..experiments.ship import main

    main()
