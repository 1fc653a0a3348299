"""TorchRL transforms that put goals on top of the world: goal conditioning (and, next, goal coordination)."""

from .goal_conditioning import GoalConditioning

__all__ = ["GoalConditioning"]
