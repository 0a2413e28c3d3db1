"""Training scalars for other tools: a CSV beside the checkpoint and, when installed, TensorBoard.

``<out>/train_log.csv`` gets one row every ``--log-every`` steps (a resume keeps the rows up to the
step it continues from and appends; it loads with ``pandas.read_csv``); with the optional ``tensorboard`` extra (``pip install
gstereo[tensorboard]``) the same scalars go to ``<out>/tensorboard`` as ``train/<name>``.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any, Dict, Optional

from ..atomic import atomic_write_text
from ..errors import GStereoError

LOG_CSV = "train_log.csv"
TB_DIR = "tensorboard"
COLUMNS = ("step", "epoch", "loss", "epe", "lr", "steps_per_s", "pairs_per_s", "seconds", "skipped_batches")


def tensorboard_writer(folder: Path) -> Optional[Any]:
    """A ``SummaryWriter`` writing to ``folder``, or None when tensorboard is not installed."""
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # the optional extra is absent: CSV only
        return None
    return SummaryWriter(log_dir=str(folder))


class ScalarLog:
    """Rows of :data:`COLUMNS` (loss in the recipe's unit, EPE px, lr, throughput, seconds)."""

    def __init__(self, out: Path, step: int = 0, tensorboard: bool = True) -> None:
        """Open ``<out>/train_log.csv`` for a run that starts (or resumes) at optimiser step ``step``."""
        self.path = Path(out) / LOG_CSV
        self.path.parent.mkdir(parents=True, exist_ok=True)
        kept = []
        if self.path.is_file():  # rows a killed run wrote after its last checkpoint are redone
            with self.path.open(newline="", encoding="utf-8") as f:
                kept = [r for r in csv.DictReader(f) if r.get("step", "").isdigit() and int(r["step"]) <= step]
        head = io.StringIO()  # the kept rows replace the file at once: a full disk never leaves it empty
        w = csv.DictWriter(head, fieldnames=COLUMNS, extrasaction="ignore", lineterminator="\r\n")
        w.writeheader()
        w.writerows(kept)
        atomic_write_text(self.path, head.getvalue())
        self._file = self.path.open("a", newline="", encoding="utf-8")
        self._csv = csv.DictWriter(self._file, fieldnames=COLUMNS, extrasaction="ignore")
        self.tb = tensorboard_writer(Path(out) / TB_DIR) if tensorboard else None

    def write(self, row: Dict[str, float]) -> None:
        try:
            self._csv.writerow({k: row.get(k) for k in COLUMNS})
            self._file.flush()
        except OSError as e:
            raise GStereoError(f"cannot write {self.path}: {e.strerror or e}") from None
        if self.tb is not None:
            for k in COLUMNS[2:]:
                if row.get(k) is not None:
                    self.tb.add_scalar(f"train/{k}", row[k], int(row["step"]))
            self.tb.flush()

    def close(self) -> None:
        self._file.close()
        if self.tb is not None:
            self.tb.close()
