"""Training (SPEC.md sections 5-7): the loop, the coordinated evaluation, logging and checkpoints."""

from .evaluation import CoordinatedEvaluator
from .trainer import build, train

__all__ = ["CoordinatedEvaluator", "build", "train"]
