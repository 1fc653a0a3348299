"""TorchRL transforms that put goals on top of a multi-agent env: goal coordination, then goal conditioning,
with the achievement contract they read (:mod:`.contract`) and the positions -> achievement transform."""

from .achievement import PositionsToAchievement
from .contract import GoalContract
from .coordinator import GoalCoordinator, goal_env, goal_layer
from .goal_conditioning import GoalConditioning
from .members import FixedMembers
from .null_action import NullAction

__all__ = ["FixedMembers", "GoalConditioning", "GoalContract", "GoalCoordinator", "NullAction",
           "PositionsToAchievement", "goal_env", "goal_layer"]
