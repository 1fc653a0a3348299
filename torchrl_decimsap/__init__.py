"""torchrl_decimsap: TorchRL components for autotelic agents in multi-agent worlds.

Implements *Autotelic Reinforcement Learning in Multi-Agent Environments* (Nisioti et al., CoLLAs 2023):
the Cooperative Landmarks world (:mod:`torchrl_decimsap.envs`), its goal space (:mod:`torchrl_decimsap.goals`)
and goal-conditioned transforms (:mod:`torchrl_decimsap.transforms`).
"""

from .envs import LandmarksEnv, Layout, Landmark, get_layout, parallel_env, register_layout
from .goals import GoalSpace
from .transforms import GoalConditioning

__version__ = "0.1.0"

__all__ = [
    "GoalConditioning",
    "GoalSpace",
    "Landmark",
    "LandmarksEnv",
    "Layout",
    "get_layout",
    "parallel_env",
    "register_layout",
]
