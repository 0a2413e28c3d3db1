"""Training: ``train(TrainConfig(...)) -> checkpoint path`` (``gstereo train``), recipes, losses, data.

Modules: :mod:`.recipes` (named schedules), :mod:`.losses`, :mod:`.data` (crops + hints on the
fly, resumable DistributedSampler), :mod:`.distributed` (torchrun / DDP), :mod:`.loop`.
"""

from .loop import CHECKPOINT, GUIDES, TrainConfig, Trainer, summary, train
from .recipes import RECIPES, Recipe, get_recipe, list_recipes

__all__ = ["CHECKPOINT", "GUIDES", "RECIPES", "Recipe", "TrainConfig", "Trainer", "get_recipe", "list_recipes",
           "summary", "train"]
