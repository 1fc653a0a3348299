"""TorchRL transforms that put goals on top of the world: goal coordination, then goal conditioning."""

from .coordinator import GoalCoordinator, goal_env
from .goal_conditioning import GoalConditioning

__all__ = ["GoalConditioning", "GoalCoordinator", "goal_env"]
