"""torchrl_decimsap: TorchRL components for autotelic agents in multi-agent worlds.

Implements *Autotelic Reinforcement Learning in Multi-Agent Environments* (Nisioti et al., CoLLAs 2023):
the Cooperative Landmarks world (:mod:`torchrl_decimsap.envs`), its goal space (:mod:`torchrl_decimsap.goals`)
goal-conditioned and goal-coordination transforms (:mod:`torchrl_decimsap.transforms`), the coordination
strategies and the Goal-coordination game (:mod:`torchrl_decimsap.coordination`), goal samplers
(:mod:`torchrl_decimsap.samplers`) and the training-time measures (:mod:`torchrl_decimsap.measures`).

The names below are imported lazily, on first use: ``import torchrl_decimsap`` and the goal layer
(transforms, coordination, learners) import neither pymunk nor pettingzoo nor gymnasium; only the world
(:mod:`torchrl_decimsap.envs`) needs them.
"""

from __future__ import annotations

from .lazy import lazy_exports

__version__ = "0.1.0"

_EXPORTS = {
    "GoalConditioning": "transforms", "GoalCoordinator": "transforms", "PositionsToAchievement": "transforms",
    "goal_env": "transforms", "goal_layer": "transforms", "GoalSpace": "goals",
    "Landmark": "envs", "LandmarksEnv": "envs", "Layout": "envs", "get_layout": "envs", "parallel_env": "envs",
    "register_layout": "envs",
}

__all__ = sorted(_EXPORTS)


__getattr__, __dir__ = lazy_exports(__name__, _EXPORTS, globals())
