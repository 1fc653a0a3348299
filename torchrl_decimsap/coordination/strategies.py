"""Goal-coordination strategies without communication (SPEC.md section 4; paper section 5.2, appendix C).

Each strategy decides, before each training episode, which goal every agent pursues; it draws goals from the
agents' own samplers (:mod:`torchrl_decimsap.samplers`). A strategy returns an :class:`Assignment` for ``count``
episodes at once and may learn from finished episodes (:meth:`CoordinationStrategy.update`).

- ``independent`` (0 % aligned): every agent draws from its own sampler.
- ``centralized`` (100 %): one goal per episode, drawn from the sampler of an agent chosen uniformly, given to all.
- ``aligned``: with probability ``p`` the episode is centralized, otherwise independent. The measured alignment
  is not ``p`` (:func:`alignment_for_p`); ``target_alignment`` picks the ``p`` that gives it (:func:`p_for_alignment`).
- ``both_goals``: independent draws, and every agent also observes the other agents' goals.

With a population (``n_members`` > the ``n_agents`` slots, :mod:`torchrl_decimsap.population`) ``assign`` gets
the members playing each world's slots and draws every slot's goal from its member's sampler.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass
from typing import NamedTuple

import torch
from tensordict import TensorDictBase
from torch import nn

from ..goals import GoalSpace
from ..samplers import GoalSampler
from ..validation import ConfigError, setting


class Assignment(NamedTuple):
    """Goals, messages (-1: none) and leader flags of ``R`` episodes, each ``[R, N]``."""

    goal_index: torch.Tensor
    message: torch.Tensor
    is_leader: torch.Tensor


def no_messages(goal_index: torch.Tensor) -> Assignment:
    return Assignment(goal_index, torch.full_like(goal_index, -1), torch.zeros_like(goal_index, dtype=torch.bool))


class CoordinationStrategy(nn.Module, ABC):
    """How goals are handed out before each episode. Subclass it (and :func:`register_strategy`) to add one."""

    observe_other_goals: bool = False
    """Whether every agent's observation also carries the other agents' goals (both-goals)."""

    def __init__(self, goal_space: GoalSpace, n_agents: int, n_members: int | None = None):
        super().__init__()
        self.goal_space, self.n_agents = goal_space, n_agents
        self.n_members = n_agents if n_members is None else int(n_members)
        """Learners whose state the strategy holds (a population's members; by default the agents)."""
        self.population = n_members is not None
        """Built for a population: ``assign`` gets ``members`` and ``update``'s episodes carry ``member``."""

    @abstractmethod
    def assign(self, count: int, sampler: GoalSampler, generator: torch.Generator,
               members: torch.Tensor | None = None) -> Assignment:
        """Goals for ``count`` new episodes. ``members`` (``[count, N]``, for populations: which member plays each
        slot of each world; ``sampler`` then has one row per member) is None while the arena's slots are the
        members."""

    # Hooks the training loop calls (it never asks which strategy it runs). The acting state (what ``assign``
    # reads) lives in the module's buffers, so ``state_dict()`` carries it to a checkpoint or a collection worker.
    def update(self, episodes: TensorDictBase, generator: torch.Generator | None = None) -> None:
        """Learn from a batch's finished training episodes (``[E, N]``: goal_index, message, is_leader,
        episode_reward); ``generator`` is the coordinator's, for any draw the learning needs."""

    def measures(self) -> dict[str, float]:
        """Strategy-specific measures to log (the game's agreement, ...)."""
        return {}

    def snapshot(self) -> torch.Tensor | None:
        """State to keep at every evaluation for figures (the game's matrices), or None."""
        return None

    def figures(self, snapshots: list[torch.Tensor], run_dir, title: str) -> list:
        """Figures drawn into ``run_dir`` at the end of a run, from the snapshots kept; returns their paths."""
        return []

    def centralized(self, count: int, sampler: GoalSampler, generator: torch.Generator,
                    members: torch.Tensor | None = None) -> torch.Tensor:
        """``[count, N]``: one goal per episode from a uniformly chosen agent's sampler (with a population: the
        sampler of the member in a uniformly chosen slot), given to everyone."""
        chooser = torch.randint(self.n_agents, (count,), generator=generator, device=generator.device)
        if members is not None:
            chooser = members.gather(1, chooser.unsqueeze(-1)).squeeze(-1)
        return sampler.sample_for(chooser, generator).unsqueeze(-1).expand(count, self.n_agents).clone()

    @staticmethod
    def independent(count: int, sampler: GoalSampler, generator: torch.Generator,
                    members: torch.Tensor | None = None) -> torch.Tensor:
        """``[count, N]``: every agent's (member's) own draw."""
        return sampler.sample(count, generator) if members is None else sampler.sample_members(members, generator)


class Independent(CoordinationStrategy):
    """0 % aligned: autotelic agents sampling their goals independently."""

    def assign(self, count, sampler, generator, members=None):
        return no_messages(self.independent(count, sampler, generator, members))


class Centralized(CoordinationStrategy):
    """100 % aligned: a goal drawn for the episode and given to every agent."""

    def assign(self, count, sampler, generator, members=None):
        return no_messages(self.centralized(count, sampler, generator, members))


class BothGoals(Independent):
    """Independent draws; every agent observes the other agents' goals (policy and critic)."""

    observe_other_goals = True


class Aligned(CoordinationStrategy):
    """x %-aligned: centralized with probability ``p``, else independent.

    Give either ``p`` (a probability) or ``target_alignment`` (the measured alignment wanted; ``p`` follows
    from :func:`p_for_alignment`, e.g. 0.5 gives p = 0.53846 with 3 landmarks and 0.54347 with 6); with
    neither, the paper's 50 %-aligned baseline (``target_alignment=0.5``).
    """

    DEFAULT_TARGET = 0.5

    def __init__(self, goal_space, n_agents, p: float | None = None, target_alignment: float | None = None,
                 n_members: int | None = None):
        super().__init__(goal_space, n_agents, n_members)
        if p is not None and target_alignment is not None:
            raise ValueError(f"aligned takes p (a probability) or target_alignment, not both; got p={p} and "
                             f"target_alignment={target_alignment}")
        if p is None and target_alignment is None:
            target_alignment = self.DEFAULT_TARGET
        if target_alignment is not None:
            p = p_for_alignment(target_alignment, goal_space, n_agents)
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"aligned: p must be in [0, 1], got {p}")
        self.p = float(p)

    def assign(self, count, sampler, generator, members=None):
        independent = self.independent(count, sampler, generator, members)
        central = self.centralized(count, sampler, generator, members)
        together = torch.rand(count, generator=generator, device=generator.device) < self.p
        return no_messages(torch.where(together.unsqueeze(-1), central, independent))


def alignment_for_p(p: float, goal_space: GoalSpace, n_agents: int) -> float:
    """Expected alignment (SPEC 7) of ``aligned(p)`` with uniform samplers (SPEC 4's formula, for N agents).

    A(p) = [p c + (1 - p) c / G^(N-1)] / [p c + (1 - p) (1 - (1 - c)^N)], c the share of cooperative goals.
    """
    G, c = goal_space.n_goals, float(goal_space.is_cooperative.float().mean())
    num = p * c + (1 - p) * c / G ** (n_agents - 1)
    den = p * c + (1 - p) * (1 - (1 - c) ** n_agents)
    return num / den


def p_for_alignment(target: float, goal_space: GoalSpace, n_agents: int) -> float:
    """The ``p`` of ``aligned(p)`` whose expected alignment is ``target`` (inverse of :func:`alignment_for_p`)."""
    if not goal_space.is_cooperative.any():
        raise ValueError("target_alignment needs cooperative goals; this goal set has none")
    lowest = alignment_for_p(0.0, goal_space, n_agents)
    if not lowest <= target <= 1.0:
        raise ValueError(
            f"target_alignment {target} is unreachable: with {goal_space.n_goals} goals and {n_agents} agents "
            f"alignment lies in [{lowest:.5f} (independent), 1.0 (centralized)]"
        )
    G, c = goal_space.n_goals, float(goal_space.is_cooperative.float().mean())
    indep_num, indep_den = c / G ** (n_agents - 1), 1 - (1 - c) ** n_agents
    # target * (p c + (1-p) indep_den) = p c + (1-p) indep_num, solved for p
    return (indep_num - target * indep_den) / (target * c - target * indep_den - c + indep_num)


# ------------------------------------------------------------------------------------------- configs
@dataclass
class StrategyConfig:
    """A strategy's typed config (``coordinator=<name>``): its fields are the strategy's parameters, and
    :meth:`build` makes the strategy. ``strategy`` is the registered name, or for a strategy from outside the
    package the import path of its config class (``"my_package.module:MyConfig"``), so any process (a resume, a
    collection worker) can rebuild it from a saved config. Fields declare their constraints with
    :func:`~torchrl_decimsap.validation.setting`; a ``check(prefix)`` method adds rules across fields."""

    strategy: str = "independent"

    def build(self, goal_space: GoalSpace, n_agents: int, learner=None, **population) -> CoordinationStrategy:
        """The strategy; ``learner`` (the algorithm config) is given by the training app, for strategies whose
        schedule follows it; ``population``: ``n_members=P`` with a population (a strategy that supports one
        passes it on to :class:`CoordinationStrategy`; one without the keyword is refused with a population).
        Every strategy config defines it (this base only types the config node)."""
        raise NotImplementedError(f"{type(self).__name__} must define build(goal_space, n_agents, learner=None)")


@dataclass
class IndependentConfig(StrategyConfig):
    strategy: str = "independent"

    def build(self, goal_space, n_agents, learner=None, n_members=None):
        return Independent(goal_space, n_agents, n_members)


@dataclass
class CentralizedConfig(StrategyConfig):
    strategy: str = "centralized"

    def build(self, goal_space, n_agents, learner=None, n_members=None):
        return Centralized(goal_space, n_agents, n_members)


@dataclass
class BothGoalsConfig(StrategyConfig):
    strategy: str = "both_goals"

    def build(self, goal_space, n_agents, learner=None, n_members=None):
        return BothGoals(goal_space, n_agents, n_members)


@dataclass
class AlignedConfig(StrategyConfig):
    """``p`` (a probability) or ``target_alignment`` (the measured alignment wanted); neither: 50 %-aligned."""

    strategy: str = "aligned"
    p: float | None = setting(None, ge=0.0, le=1.0, optional="use target_alignment")
    target_alignment: float | None = setting(None, gt=0.0, le=1.0, optional="0.5, unless p is given")

    def check(self, prefix: str) -> None:
        if self.p is not None and self.target_alignment is not None:
            raise ConfigError(f"{prefix}p={self.p} and {prefix}target_alignment={self.target_alignment} are both "
                              f"set; aligned takes one of them (or neither: target_alignment 0.5)")

    def build(self, goal_space, n_agents, learner=None, n_members=None):
        return Aligned(goal_space, n_agents, p=self.p, target_alignment=self.target_alignment, n_members=n_members)
