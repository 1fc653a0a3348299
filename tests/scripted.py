"""Helpers for scripted episodes: agents placed at known poses at every reset, and fixed-action "policies".

Used by test_evaluation_values.py and test_game_values.py. Poses are for ``landmarks3`` (see conftest.py): an
agent at ``A[k]`` touches landmark k from step 1 on (gap 1 px < the 2.5 px margin) and, given the null action,
stays there; an agent at ``DRIVE0`` with heading pi (facing -x) that pushes forward touches landmark 0 first on
step 3 (its centre moves 0.863, 1.731, 2.512 px: gaps 3.6, 1.9 -> 3.9 px after step 2, 1.4 px after step 3).
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase

from torchrl_decimsap import keys
from torchrl_decimsap.envs.world import NULL_ACTION, encode_action

A = {0: (47.0, 350.0), 1: (200.0, 47.0), 2: (353.0, 350.0)}  # = conftest.AT_LANDMARK3
FREE, FREE2, FREE3 = (200.0, 200.0), (260.0, 200.0), (140.0, 200.0)
DRIVE0 = (52.5, 350.0)
PI = math.pi
FORWARD = int(encode_action(1, 0))  # force +1, no turn
NULL = NULL_ACTION


def base_of(env):
    return env.base_env if hasattr(env, "base_env") else env


def pin_spawn(monkeypatch, env, positions, headings=None) -> None:
    """Every (partial) reset of ``env`` puts the agents at ``positions`` (``[N, 2]``: the same in every world, or
    ``[B, N, 2]``: per world, for full resets) with ``headings`` (default 0) instead of random spawns."""
    world = base_of(env).world
    pos = torch.as_tensor(positions, dtype=torch.float64)
    head = torch.zeros(pos.shape[:-1], dtype=torch.float64) if headings is None else torch.as_tensor(
        headings, dtype=torch.float64)

    def spawn(count, generator=None):
        if pos.ndim == 2:
            return pos.expand(count, *pos.shape).clone(), head.expand(count, *head.shape).clone()
        assert count == pos.shape[0], "per-world poses need full resets"
        return pos.clone(), head.clone()

    monkeypatch.setattr(world, "sample_spawn", spawn)


class FixedActions:
    """A scripted policy: writes the same ``("agents", "action")`` ``[B, N]`` on every step."""

    def __init__(self, actions):
        self.actions = torch.as_tensor(actions, dtype=torch.long)

    def __call__(self, td: TensorDictBase) -> TensorDictBase:
        td.set(keys.ACTION, self.actions.clone())
        return td

