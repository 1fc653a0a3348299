"""The Cooperative Landmarks world: layouts, the batched pymunk world, the TorchRL and PettingZoo envs."""

from .landmarks import LandmarksEnv
from .layouts import LAYOUTS, Landmark, Layout, get_layout, register_layout
from .pettingzoo import LandmarksParallelEnv, parallel_env
from .world import NULL_ACTION, LandmarksWorld, decode_action, encode_action

__all__ = [
    "LAYOUTS",
    "Landmark",
    "LandmarksEnv",
    "LandmarksParallelEnv",
    "LandmarksWorld",
    "Layout",
    "NULL_ACTION",
    "decode_action",
    "encode_action",
    "get_layout",
    "parallel_env",
    "register_layout",
]
