"""torchrl_decimsap: TorchRL components for autotelic agents in multi-agent worlds.

Implements *Autotelic Reinforcement Learning in Multi-Agent Environments* (Nisioti et al., CoLLAs 2023):
the Cooperative Landmarks world (:mod:`torchrl_decimsap.envs`), its goal space (:mod:`torchrl_decimsap.goals`)
goal-conditioned and goal-coordination transforms (:mod:`torchrl_decimsap.transforms`), the coordination
strategies and the Goal-coordination game (:mod:`torchrl_decimsap.coordination`), goal samplers
(:mod:`torchrl_decimsap.samplers`) and the training-time measures (:mod:`torchrl_decimsap.measures`).
"""

from .envs import LandmarksEnv, Layout, Landmark, get_layout, parallel_env, register_layout
from .goals import GoalSpace
from .transforms import GoalConditioning, GoalCoordinator, goal_env

__version__ = "0.1.0"

__all__ = [
    "GoalConditioning",
    "GoalCoordinator",
    "GoalSpace",
    "Landmark",
    "LandmarksEnv",
    "Layout",
    "get_layout",
    "parallel_env",
    "goal_env",
    "register_layout",
]
