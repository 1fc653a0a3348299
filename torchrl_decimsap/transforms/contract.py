"""The achievement contract: what the goal layer reads from a multi-agent env (docs/YOUR_ENV.md).

The goal stack (:class:`~.coordinator.GoalCoordinator`, :class:`~.goal_conditioning.GoalConditioning`) needs
from the env only:

- a group of N agents (``group``, default ``"agents"``) with ``observation``, ``action`` and ``reward``;
- a boolean achievement signal ``achievement_key`` ``[*batch, N, L]`` (default ``(group, "touches")``): which
  agent is on which of L targets at this step;
- a root ``done`` (``terminated`` and ``truncated`` are optional).

Sizes come from the specs: N from the group, L from the signal, the worlds from the batch (any shape, flattened
inside the transforms). :meth:`GoalContract.read` checks all this once, when the transform joins the env, and
says what is missing and what is needed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torchrl.data import Composite

from .. import keys


@dataclass(frozen=True)
class EnvLayout:
    """What the contract read from an env's specs."""

    batch_shape: torch.Size
    n_agents: int
    n_targets: int
    device: torch.device
    reward_shape: torch.Size
    reward_dtype: torch.dtype
    agent_ends: bool
    """The env declares its own per-agent done entries (kept, the goal ends OR-ed into them)."""
    env_mask: bool
    """The env declares its own ``(group, "mask")`` (kept, AND-ed with the goal layer's)."""
    root_terminated: bool

    @property
    def group_shape(self) -> torch.Size:
        return torch.Size((*self.batch_shape, self.n_agents))

    @property
    def num_worlds(self) -> int:
        """The worlds of the batch, flattened (1 for an unbatched env)."""
        return math.prod(self.batch_shape)


class GoalContract:
    """The keys of one group and its achievement signal; ``env_reward``: where the env's own reward is kept."""

    def __init__(self, group: str = keys.AGENTS, achievement_key=None, env_reward_key: str | None = "env_reward"):
        if not isinstance(group, str) or not group:
            raise ValueError(f"group must be the name of the env's agent group (a string), got {group!r}")
        self.group = group
        self.achievement = (group, "touches") if achievement_key is None else _as_key(achievement_key)
        for name in ("observation", "action", "reward", "done", "terminated", "truncated", "mask", "goal",
                     "goal_index", "message", "is_leader", "member", "episode_reward"):
            setattr(self, name, (group, name))
        self.env_reward = None if env_reward_key is None else (group, env_reward_key)

    def __repr__(self) -> str:
        return f"GoalContract(group={self.group!r}, achievement_key={self.achievement!r})"

    def read(self, observation_spec: Composite, action_spec: Composite, reward_spec: Composite,
             done_spec: Composite) -> EnvLayout:
        """The env's layout from its specs; ``ValueError`` naming what is wrong and what the contract needs."""
        groups = [k for k, v in observation_spec.items() if isinstance(v, Composite)]
        if self.group not in groups:
            raise ValueError(f"the env has no agent group {self.group!r} in its observation spec (its groups: "
                             f"{groups}); the goal layer needs a group of N agents (pass group=<name>, or rename "
                             f"the env's group with TorchRL's RenameTransform)")
        group = observation_spec[self.group]
        if len(group.shape) < 1:
            raise ValueError(f"the env's group {self.group!r} has no agent dimension (shape {tuple(group.shape)})")
        present = sorted(str(k) for k in observation_spec.keys(True, True))
        if self.achievement not in observation_spec.keys(True, True):
            raise ValueError(f"the env has no achievement key {self.achievement} in its observation spec; the goal "
                             f"layer needs a boolean [*batch, N, L] signal (agent n is on target l at this step): "
                             f"pass achievement_key=<its key>, or put a PositionsToAchievement transform before the "
                             f"goal layer. The env's observation keys: {present}")
        signal = observation_spec[self.achievement]
        batch = group.shape[:-1]
        n_agents = group.shape[-1]
        if signal.dtype != torch.bool or len(signal.shape) != len(group.shape) + 1 \
                or signal.shape[:-1] != group.shape:
            raise ValueError(f"the achievement key {self.achievement} has shape {tuple(signal.shape)} and dtype "
                             f"{signal.dtype}; the contract needs dtype torch.bool and shape [*batch, N, L] = "
                             f"[{', '.join(str(d) for d in group.shape)}, L] (the group's shape, then the targets)")
        for key, spec in (("observation", observation_spec), ("action", action_spec), ("reward", reward_spec)):
            if getattr(self, key) not in spec.keys(True, True):
                raise ValueError(f"the env's group {self.group!r} has no {key!r} (key {getattr(self, key)}); the "
                                 f"goal layer reads (group, 'observation'), (group, 'action') and (group, 'reward')")
        if keys.DONE not in done_spec.keys():
            raise ValueError(f"the env has no root 'done' (done keys: {list(done_spec.keys(True, True))}); the goal "
                             f"layer needs one per world, shape [*batch, 1]")
        reward = reward_spec[self.reward]
        agent_ends = self.group in done_spec.keys() and self.done in done_spec.keys(True, True)
        return EnvLayout(batch, n_agents, signal.shape[-1], signal.device or torch.device("cpu"), reward.shape,
                         reward.dtype, agent_ends, self.mask in observation_spec.keys(True, True),
                         keys.TERMINATED in done_spec.keys())

    def check_goal_space(self, goal_space, layout: EnvLayout) -> None:
        if goal_space.n_targets != layout.n_targets:
            raise ValueError(f"the goal space has {goal_space.n_targets} targets but the env's achievement key "
                             f"{self.achievement} has L={layout.n_targets}; they must be equal")


def _as_key(key):
    if isinstance(key, str):
        return key
    if isinstance(key, (tuple, list)) and key and all(isinstance(k, str) for k in key):
        return tuple(key)
    raise ValueError(f"achievement_key must be a key (a string or a tuple of strings), got {key!r}")
