"""The Goal-coordination game (GCG), the paper's Algorithm 1 (SPEC.md section 4; paper section 4.3).

Every agent n holds a matrix ``C_n`` of shape G x M (goals x messages), zeros at the start. Per episode a leader
is drawn uniformly; it draws its goal ``g_l`` from its own goal sampler and a message
``m ~ softmax(C_l[g_l, :] / T)``; every follower f draws its goal ``g_f ~ softmax(C_f[:, m] / T)`` from its
**own** matrix (Algorithm 1 writes ``C_l`` there: a typo). The policies never see the message.

Learning, from the agents' own rewards only: over the training episodes that finished in a collected batch, each
agent sums its episode reward per cell ``[its goal, the message]`` and counts the episodes per cell, then
``C_n <- (1 - alpha) C_n + alpha * sum / count`` for every cell, where a cell without data reads 0 and so
decays toward 0 (the authors' reading of 0/0). Options: ``keep_unvisited=True`` leaves cells without data
unchanged; ``schedule="minibatch"`` is the authors' schedule, one such update per PPO minibatch (the learner
calls :meth:`GoalCoordinator.update_game` for it) instead of one per batch.

With M smaller than the number of goals some goals cannot get a message of their own and the game can
deadlock below full alignment (SPEC 8: M = 21 with 21 goals already does).
"""

from __future__ import annotations

import warnings

import torch
from tensordict import TensorDictBase

from ..goals import GoalSpace
from ..samplers import GoalSampler
from .strategies import Assignment, CoordinationStrategy

SCHEDULES = ("batch", "minibatch")


class GoalCoordinationGame(CoordinationStrategy):
    """A leader's learned message tells the followers which goal to take.

    Args:
        goal_space, n_agents: the goals and the number of agents (any number: the message reaches every follower).
        messages: M, the number of messages (default 30).
        temperature: T of the softmaxes (default 1/30).
        alpha: step size of the matrix update, in (0, 1] (default 0.1).
        keep_unvisited: keep the value of cells without data in a batch instead of decaying them.
        schedule: ``"batch"`` (one update per collected batch, the paper) or ``"minibatch"`` (the authors' code).
    """

    def __init__(
        self,
        goal_space: GoalSpace,
        n_agents: int,
        messages: int = 30,
        temperature: float = 1 / 30,
        alpha: float = 0.1,
        keep_unvisited: bool = False,
        schedule: str = "batch",
    ):
        super().__init__(goal_space, n_agents)
        if int(messages) != messages or messages < 1:
            raise ValueError(f"gcg: messages (M) must be an integer >= 1, got {messages}")
        if not temperature > 0:
            raise ValueError(f"gcg: temperature (T) must be > 0, got {temperature}")
        if not 0 < alpha <= 1:
            raise ValueError(f"gcg: alpha must be in (0, 1], got {alpha}")
        if schedule not in SCHEDULES:
            raise ValueError(f"gcg: unknown schedule {schedule!r}; allowed: {list(SCHEDULES)}")
        if n_agents < 2:
            raise ValueError(f"gcg needs at least 2 agents (a leader and a follower), got {n_agents}")
        if messages < goal_space.n_goals:
            warnings.warn(
                f"gcg: {messages} messages for {goal_space.n_goals} goals; with fewer messages than goals the game "
                "can deadlock below full alignment (SPEC 8)",
                stacklevel=2,
            )
        self.messages, self.temperature, self.alpha = int(messages), float(temperature), float(alpha)
        self.keep_unvisited, self.schedule = keep_unvisited, schedule
        self.register_buffer("matrices", torch.zeros(n_agents, goal_space.n_goals, self.messages))

    def assign(self, count: int, sampler: GoalSampler, generator: torch.Generator) -> Assignment:
        N, G, M = self.n_agents, self.goal_space.n_goals, self.messages
        leader = torch.randint(N, (count,), generator=generator)
        leader_goal = sampler.sample_for(leader, generator)
        rows = self.matrices[leader, leader_goal]  # [R, M]
        message = torch.multinomial(torch.softmax(rows / self.temperature, -1), 1, generator=generator).squeeze(-1)
        cols = self.matrices[:, :, message].permute(2, 0, 1)  # [R, N, G]: every agent decodes with its own matrix
        decoded = torch.multinomial(
            torch.softmax(cols / self.temperature, -1).reshape(-1, G), 1, generator=generator
        ).reshape(count, N)
        is_leader = torch.arange(N) == leader.unsqueeze(-1)
        goal = torch.where(is_leader, leader_goal.unsqueeze(-1), decoded)
        return Assignment(goal, message.unsqueeze(-1).expand(count, N).clone(), is_leader)

    def update(self, episodes: TensorDictBase) -> None:
        """One matrix update from finished episodes ``[E, N]`` (those with a message)."""
        message = episodes.get("message")
        played = message[:, 0] >= 0
        if not played.any():
            if not self.keep_unvisited:
                self.matrices.mul_(1 - self.alpha)
            return
        goal = episodes.get("goal_index")[played]
        message = message[played]
        reward = episodes.get("episode_reward")[played].reshape(goal.shape).to(self.matrices.dtype)
        N, G, M = self.matrices.shape
        cell = (torch.arange(N) * (G * M)).unsqueeze(0) + goal * M + message  # [E, N] flat cells
        sums = torch.zeros(N * G * M).index_add_(0, cell.reshape(-1), reward.reshape(-1)).view(N, G, M)
        counts = torch.zeros(N * G * M).index_add_(0, cell.reshape(-1), torch.ones(cell.numel())).view(N, G, M)
        mean = sums / counts.clamp(min=1)
        updated = (1 - self.alpha) * self.matrices + self.alpha * mean
        self.matrices.copy_(torch.where(counts > 0, updated, self.matrices) if self.keep_unvisited else updated)

    # ---------------------------------------------------------------------------------------- measures
    def agreement(self) -> torch.Tensor:
        """``[G]``: per goal, the share of (leader, follower) role assignments for which goal -> leader's best
        message -> follower's best goal returns the goal (two agents: 1, 0.5 or 0)."""
        best_message = self.matrices.argmax(-1)  # [N, G]
        best_goal = self.matrices.argmax(-2)  # [N, M]
        goals = torch.arange(self.goal_space.n_goals)
        hits, pairs = torch.zeros(self.goal_space.n_goals), 0
        for lead in range(self.n_agents):
            for follow in range(self.n_agents):
                if lead != follow:
                    hits += (best_goal[follow, best_message[lead]] == goals).float()
                    pairs += 1
        return hits / pairs

    def message_entropy(self) -> torch.Tensor:
        """``[N, G]``: entropy (nats) of each agent's message distribution softmax(C_n[g, :] / T) per goal."""
        logp = torch.log_softmax(self.matrices / self.temperature, -1)
        return -(logp.exp() * logp).sum(-1)

    def measures(self) -> dict[str, float]:
        return {
            "gcg/agreement": float(self.agreement().mean()),
            "gcg/message_entropy": float(self.message_entropy().mean()),
        }
