"""Goal samplers D(G) (SPEC.md section 4, paper appendix "Learning progress").

Every agent owns its sampler and feeds it only with its own episode outcomes. The classes here hold the
samplers of all N agents at once (one row per agent) so that drawing and updating are batched; row n never
sees agent n' != n's data. With a population (:mod:`torchrl_decimsap.population`) there is one row per member,
and the slots of each episode draw from, and feed, the rows of the members playing them.

- :class:`UniformSampler`: every goal of the set with probability 1/G (the paper's default).
- :class:`LearningProgressSampler`: per agent and goal, competence = mean of the agent's last ``window`` final
  rewards on that goal, LP = competence now minus competence ``window`` episodes ago (defined once the goal has
  ``2 * window`` outcomes, 0 before), and P(g) = eps/G + (1 - eps) |LP_g| / sum |LP| (uniform while all LP
  are 0). The authors used eps = 0.4, window = 500.
"""

from __future__ import annotations

from abc import ABC, abstractmethod

import torch
from torch import nn


class GoalSampler(nn.Module, ABC):
    """Base class: per-agent goal distributions over ``n_goals`` goals. Subclasses define :meth:`probs`."""

    def __init__(self, n_agents: int, n_goals: int):
        super().__init__()
        if n_agents < 1 or n_goals < 1:
            raise ValueError(f"a goal sampler needs n_agents >= 1 and n_goals >= 1, got {n_agents}, {n_goals}")
        self.n_agents, self.n_goals = n_agents, n_goals
        self.register_buffer("_anchor", torch.zeros(0), persistent=False)  # follows .to(device); not saved

    @property
    def device(self) -> torch.device:
        """Where the samplers' statistics and draws live (the coordinator moves them to the env's device)."""
        return self._anchor.device

    @abstractmethod
    def probs(self) -> torch.Tensor:
        """``[N, G]``: each agent's goal distribution."""

    def sample(self, count: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """``[count, N]``: an independent draw per agent from its own distribution."""
        p = self.probs()  # [N, G]
        draws = torch.multinomial(p, count, replacement=True, generator=generator)  # [N, count]
        return draws.T.contiguous()

    def sample_for(self, agents: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """``[R]``: one draw from the sampler of each agent listed in ``agents [R]`` (leaders, centralized)."""
        if agents.numel() == 0:
            return torch.zeros(0, dtype=torch.long, device=self.device)
        return torch.multinomial(self.probs()[agents], 1, generator=generator).squeeze(-1)

    def sample_members(self, members: torch.Tensor, generator: torch.Generator | None = None) -> torch.Tensor:
        """``[R, N]``: one draw per slot from the sampler of the member playing it (``members [R, N]``)."""
        return self.sample_for(members.reshape(-1), generator).view(members.shape)

    def update(self, goal_index: torch.Tensor, reward: torch.Tensor, members: torch.Tensor | None = None) -> None:
        """Learn from finished episodes: ``goal_index`` and final ``reward`` of each agent, ``[E, N]``; with a
        population, ``members [E, N]`` says whose row each slot's outcome feeds (``None``: slot n feeds row n)."""


class UniformSampler(GoalSampler):
    """Uniform over the goal set; learns nothing."""

    def probs(self) -> torch.Tensor:
        return torch.full((self.n_agents, self.n_goals), 1.0 / self.n_goals, device=self.device)


class LearningProgressSampler(GoalSampler):
    """Sampling in proportion to absolute learning progress, with ``eps`` uniform exploration."""

    def __init__(self, n_agents: int, n_goals: int, eps: float = 0.4, window: int = 500):
        super().__init__(n_agents, n_goals)
        if not 0.0 <= eps <= 1.0:
            raise ValueError(f"eps must be in [0, 1], got {eps}")
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.eps, self.window = float(eps), int(window)
        # the last 2 * window outcomes of each (agent, goal), oldest first, and how many are filled
        self.register_buffer("history", torch.zeros(n_agents, n_goals, 2 * window))
        self.register_buffer("counts", torch.zeros(n_agents, n_goals, dtype=torch.long))

    def learning_progress(self) -> torch.Tensor:
        """``[N, G]``: competence over the last ``window`` outcomes minus over the ``window`` before."""
        w = self.window
        lp = self.history[..., w:].mean(-1) - self.history[..., :w].mean(-1)
        return torch.where(self.counts >= 2 * w, lp, torch.zeros_like(lp))

    def competence(self) -> torch.Tensor:
        """``[N, G]``: mean of the last ``window`` outcomes (of those recorded)."""
        w = self.window
        filled = self.counts.clamp(max=w).clamp(min=1)
        recent = self.history[..., w:]
        mask = torch.arange(w, device=self.device) >= (w - self.counts.clamp(max=w)).unsqueeze(-1)
        return (recent * mask).sum(-1) / filled

    def probs(self) -> torch.Tensor:
        lp = self.learning_progress().abs()
        total = lp.sum(-1, keepdim=True)
        uniform = torch.full_like(lp, 1.0 / self.n_goals)
        lp_share = torch.where(total > 0, lp / total.clamp(min=1e-12), uniform)
        return self.eps * uniform + (1 - self.eps) * lp_share

    def update(self, goal_index: torch.Tensor, reward: torch.Tensor, members: torch.Tensor | None = None) -> None:
        if members is not None:  # one column per member: its outcomes in episode order, whichever slot it played
            self._update_members(goal_index, reward, members)
            return
        h = 2 * self.window
        for n in range(self.n_agents):
            for g in goal_index[:, n].unique().tolist():
                mine = goal_index[:, n] == g
                new = reward[mine, n].to(self.history.dtype)[-h:]
                self.history[n, g] = torch.cat([self.history[n, g, new.numel():], new])
                self.counts[n, g] += int(mine.sum())

    def _update_members(self, goal_index: torch.Tensor, reward: torch.Tensor, members: torch.Tensor) -> None:
        h = 2 * self.window
        goal, outcome, member = goal_index.reshape(-1), reward.reshape(-1), members.reshape(-1)
        for n in member.unique().tolist():
            played = member == n
            for g in goal[played].unique().tolist():
                mine = played & (goal == g)
                new = outcome[mine].to(self.history.dtype)[-h:]
                self.history[n, g] = torch.cat([self.history[n, g, new.numel():], new])
                self.counts[n, g] += int(mine.sum())


SAMPLERS: dict[str, type[GoalSampler]] = {"uniform": UniformSampler, "learning_progress": LearningProgressSampler}


def make_sampler(name: str, n_agents: int, n_goals: int, **kwargs) -> GoalSampler:
    """A registered sampler by name (``"uniform"``, ``"learning_progress"``)."""
    if name not in SAMPLERS:
        raise ValueError(f"unknown goal sampler {name!r}; allowed: {sorted(SAMPLERS)}")
    return SAMPLERS[name](n_agents, n_goals, **kwargs)
