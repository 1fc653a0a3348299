"""Training (SPEC.md sections 5-7): the loop, the coordinated evaluation, logging, checkpoints, run directories."""

from .components import build, load_policy, load_run
from .evaluation import CoordinatedEvaluator
from .trainer import train

__all__ = ["CoordinatedEvaluator", "build", "load_policy", "load_run", "train"]
