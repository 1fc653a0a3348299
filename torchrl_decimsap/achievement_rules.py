"""Achievement rules: when a goal counts as achieved, given the env's achievement signal (SPEC.md section 3).

A rule is a function ``rule(signal, space) -> achieved``: ``signal`` is the boolean ``[..., N, L]`` the env
reports at a step (agent n is on target l: Cooperative Landmarks' touches, or what
:class:`~torchrl_decimsap.transforms.PositionsToAchievement` computes from positions), ``space`` the
:class:`~torchrl_decimsap.goals.GoalSpace` (its tables already on the signal's device; ``space.goals`` is the
multi-hot ``[G, L]``), and ``achieved`` is ``[..., G]`` bool, one column per goal. Give it as
``GoalSpace(L, rule=...)``; everything downstream (rewards, per-agent ends, strategies, measures) is unchanged.

- :func:`distinct_agents`: the paper's rule (the default): a goal of ``s`` targets is achieved when its ``s``
  targets are occupied by ``s`` distinct agents at the same step; an individual goal when any agent is on it.
- :func:`every_agent_on_goal`: an example beyond the paper: a goal is achieved when every agent of the group is
  on one of its targets and each of its targets holds an agent (an individual goal becomes "everyone gathers on
  this target", a pair "everyone on the pair, both occupied").
"""

from __future__ import annotations

import torch


def distinct_agents(signal: torch.Tensor, space) -> torch.Tensor:
    """The paper's rule (``GoalSpace``'s default): each target of the goal occupied by a different agent."""
    return space._distinct_agents(signal)


def every_agent_on_goal(signal: torch.Tensor, space) -> torch.Tensor:
    """Every agent on one of the goal's targets, and every target of the goal occupied."""
    on = signal.to(space.goals.dtype) @ space.goals.T  # [..., N, G]: how many of goal g's targets agent n is on
    everyone = (on > 0).all(-2)  # [..., G]
    occupied = ((signal.any(-2).to(space.goals.dtype) @ space.goals.T) == space.goals.sum(-1))  # [..., G]
    return everyone & occupied
