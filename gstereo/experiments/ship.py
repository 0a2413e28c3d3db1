"""``python -m gstereo.networks.shipped --results DIR``: write the shipped weights from the finished trainings
of a ``gstereo reproduce --profile cpu --retrain`` run (:func:`gstereo.networks.shipped.export`)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import List, Optional

from ..errors import GStereoError
from ..networks import shipped
from .expansion import load_matrix


def main(argv: Optional[List[str]] = None) -> None:
    ap = argparse.ArgumentParser(prog="python -m gstereo.networks.shipped", description=shipped.export.__doc__)
    ap.add_argument("--results", required=True, help=f"results folder of `{shipped.RETRAIN}`")
    ap.add_argument("--config", default=None, help="experiments file (default ./experiments.yaml, else the packaged copy)")
    ap.add_argument("--profile", default=None, help="profile that lists the shipped weights (default: the file's, cpu)")
    ap.add_argument("--out", default=str(shipped.WEIGHTS_DIR), help="folder to write (default: the package's)")
    args = ap.parse_args(argv)
    try:
        m = load_matrix(args.config, args.profile, Path(args.results), retrain=True)
        for p in shipped.export(m, Path(args.out)):
            print(f"wrote {p}")
    except GStereoError as e:
        print(f"error: {e}", file=sys.stderr)
        sys.exit(2)
