"""TorchRL transforms that put goals on top of the world: goal coordination, then goal conditioning."""

from .coordinator import GoalCoordinator, goal_env
from .goal_conditioning import GoalConditioning
from .members import FixedMembers

__all__ = ["FixedMembers", "GoalConditioning", "GoalCoordinator", "goal_env"]
