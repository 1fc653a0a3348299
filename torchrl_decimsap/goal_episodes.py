"""Each agent's own episode under its goal (SPEC.md section 2 "Episodes", section 3 rewards).

Shared by the TorchRL :class:`~torchrl_decimsap.transforms.GoalConditioning` transform and the PettingZoo
env, so both follow the same rules (the worlds are flat here, ``[B, N]``: the transform flattens any batch shape):

- an agent's own episode ends on the step its goal is achieved, and it receives its one reward then
  (1 for a cooperative goal, 1/beta for an individual one);
- afterwards its actions are replaced by the null action (when the env has one), its body stays in the arena as an obstacle and its
  touches still count towards the other agents' goals;
- the world's episode ends when every agent's own episode has ended.
"""

from __future__ import annotations

import torch

from .agent_index import other_agents_index
from .goals import GoalSpace


class GoalEpisodes:
    """Goals, own-episode ends and rewards of ``n_agents`` agents in each of ``num_envs`` worlds."""

    def __init__(self, goal_space: GoalSpace, num_envs: int, n_agents: int, observe_other_goals: bool = False,
                 device=None):
        if goal_space.max_goal_size > n_agents:
            raise ValueError(
                f"goals of up to {goal_space.max_goal_size} landmarks need at least that many agents; "
                f"got n_agents={n_agents}"
            )
        self.goal_space, self.num_envs, self.n_agents = goal_space, num_envs, n_agents
        self.observe_other_goals = observe_other_goals
        self.goal_index = torch.zeros(num_envs, n_agents, dtype=torch.long, device=device)
        self.done = torch.zeros(num_envs, n_agents, dtype=torch.bool, device=device)
        self.episode_reward = torch.zeros(num_envs, n_agents, device=device)
        self._others = other_agents_index(n_agents, device)

    @property
    def goal_size(self) -> int:
        """How many values the goals add to an observation."""
        per_goal = self.goal_space.n_landmarks
        return per_goal * (self.n_agents if self.observe_other_goals else 1)

    def start(self, env_ids: torch.Tensor, goal_index: torch.Tensor) -> None:
        """Begin new episodes in worlds ``env_ids`` with goals ``goal_index [R, N]``."""
        self.goal_index[env_ids] = goal_index
        self.done[env_ids] = False
        self.episode_reward[env_ids] = 0.0

    def step(self, touches: torch.Tensor, ended: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
        """Rewards ``[B, N]`` and newly achieved ``[B, N]`` for this step's touches ``[B, N, L]``; ``ended``
        ``[B, N]``: agents the env itself had already ended (no goal reward after that)."""
        achieved = self.goal_space.achieved_by(self.goal_index, touches) & ~self.done
        if ended is not None:
            achieved = achieved & ~ended
        reward = achieved * self.goal_space.reward(self.goal_index)
        self.done |= achieved
        self.episode_reward += reward
        return reward, achieved

    @property
    def all_done(self) -> torch.Tensor:
        """``[B]``: every agent's own episode has ended."""
        return self.done.all(-1)

    def goal_observation(self) -> torch.Tensor:
        """``[B, N, goal_size]``: the agent's goal, then (both-goals) the others' goals in index order."""
        goals = self.goal_space.multi_hot(self.goal_index)
        if not self.observe_other_goals or self.n_agents == 1:
            return goals
        return torch.cat([goals, goals[:, self._others].flatten(-2)], dim=-1)

    def null_finished(self, actions: torch.Tensor, null_action: int) -> torch.Tensor:
        """``actions [B, N]`` (indices) with ``null_action`` for agents whose own episode has ended."""
        return torch.where(self.done, torch.full_like(actions, null_action), actions)
