"""The paper's tables as an experiment matrix: experiments.yaml -> runs -> records -> tables.

- :mod:`.config`: read the YAML (``include:``, profiles, error locations).
- :mod:`.expansion`: expand tables into runs (stable ids) and the trainings they need (:mod:`.matrix`).
- :mod:`.runner`: execute with resume and ``--shard i/n``.
- :mod:`.report`: records (as DataFrames) -> Markdown / LaTeX, the paper's value beside ours; CSV / JSON.
- :mod:`.plots`: k/c heat maps and the hint-density curve (matplotlib: PNG, PDF, SVG).
- :mod:`.reference`: the paper's numbers read back from its LaTeX (transcription check).
"""

from .expansion import expand, load_matrix
from .matrix import Matrix
from .runner import execute, parse_shard, shard_runs

__all__ = ["Matrix", "expand", "load_matrix", "execute", "parse_shard", "shard_runs"]
