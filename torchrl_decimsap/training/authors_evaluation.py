"""The authors' evaluation protocol (SPEC.md section 6, "The authors' measure"), beside the coordinated one.

The authors evaluated with a fixed budget of env steps per goal rather than a fixed number of episodes: for each
goal in goal order, ``episodes`` worlds (default 10) each run ``steps // episodes`` env steps (default 5,000 / 10
= 500; at least 1) with every agent holding that goal, and every world is reset as soon as its episode ends (auto-reset; the
goals stay fixed). Every episode that finished within the budget counts; an episode still running when the
budget is spent is dropped. Quickly solved goals therefore give more episodes and weigh more in

    eval/reward_normalized_authors = mean group reward over all counted episodes, pooled across goals
                                     / authors_constant(goal_space, N)

(:func:`~torchrl_decimsap.measures.authors_constant`: N times the mean best reward of one agent over the goals,
12/7 on 6 landmarks at beta 2). With every goal solved it stays below 1 when cooperative goals take longer
(``docs/TRAINING.md`` "The two normalised rewards"). Also reported: ``eval/authors_episodes`` (the counted
episodes) and per goal ``eval/goal/<bits>/authors_episodes``. The coordinated evaluation
(:class:`~.evaluation.CoordinatedEvaluator`, ``eval/reward_normalized``) stays the primary measure.

The env, the seed and the fork of torch's generator are :class:`~.evaluation.GoalEvaluator`'s; a recurrent
policy's state is zeroed at every reset (the env's ``is_init``, set on the worlds that auto-reset).
"""

from __future__ import annotations

import torch

from .. import keys
from ..config import TrainConfig
from ..env_factory import evaluation_world
from ..goals import GoalSpace
from ..measures import authors_constant, authors_normalized_reward
from ..seeding import stream_seed
from .evaluation import GoalEvaluator


class AuthorsEvaluator(GoalEvaluator):
    """``episodes`` auto-resetting worlds per goal of ``goal_space``, ``steps`` env steps per goal in all;
    :meth:`run` returns the authors' measure. The other arguments are :class:`~.evaluation.GoalEvaluator`'s.

    Building it draws nothing from torch's generator (unlike the coordinated evaluator, whose draw at build time
    is part of every run's trajectory), so adding it to a run leaves the training unchanged. With a population
    (``groups``) the worlds take the groups in turn, goal after goal (the same budget as without one; every group
    gets ``G * episodes / K`` worlds, give or take one)."""

    GROUP_WORLDS = False

    def __init__(self, layout, n_agents: int, goal_space: GoalSpace, episodes: int = 10, steps: int = 5000,
                 **kwargs):
        if steps < 1:
            raise ValueError(f"steps per goal must be >= 1, got {steps}")
        with torch.random.fork_rng(devices=[]):  # GoalConditioning's unused generator draws its seed
            super().__init__(layout, n_agents, goal_space, episodes, **kwargs)
        self.steps_per_world = max(1, steps // episodes)

    def _run(self, policy, prefix: str) -> dict[str, float]:
        env, B = self.env, self.env.batch_size[0]
        group_reward, count = torch.zeros(B), torch.zeros(B, dtype=torch.long)  # over each world's finished episodes
        td = env.reset()
        for _ in range(self.steps_per_world):
            td, td_next = env.step_and_maybe_reset(policy(td))  # worlds whose episode ended start a new one
            nxt = td.get("next")
            done = nxt.get(keys.DONE).squeeze(-1).cpu()
            group_reward += torch.where(done, nxt.get(keys.EPISODE_REWARD).squeeze(-1).cpu().sum(-1), 0.0)
            count += done
            td = td_next
        return self._measures(group_reward, count, prefix)

    def _measures(self, group_reward: torch.Tensor, count: torch.Tensor, prefix: str) -> dict[str, float]:
        """The measure from each world's summed group reward and number of finished episodes ``[G * episodes]``."""
        reward_g, count_g = self.per_goal(group_reward).sum(-1), self.per_goal(count).sum(-1)
        constant = authors_constant(self.goal_space, self.n_agents)
        out = {f"{prefix}reward_normalized_authors": authors_normalized_reward(reward_g, count_g, constant),
               f"{prefix}authors_episodes": float(count_g.sum())}
        for name, n in zip(self.goal_space.names, count_g.tolist()):
            out[f"{prefix}goal/{name}/authors_episodes"] = float(n)
        return out


def authors_evaluator(cfg: TrainConfig, goal_space: GoalSpace, observe_other_goals: bool,
                      groups: torch.Tensor | None = None) -> AuthorsEvaluator | None:
    """The run's authors' evaluator (``None`` with ``eval_authors=false``, and by default on a factory env), on
    the run's world and goals, seeded by its own stream (``authors_evaluation``), apart from the coordinated
    evaluation's; ``groups``: with a population, the coordinated evaluation's groups."""
    if not cfg.authors_evaluation:
        return None
    e, m = cfg.env, cfg.model
    seed = stream_seed(cfg.seed, "authors_evaluation")
    return AuthorsEvaluator(evaluation_world(e, cfg.device), e.n_agents, goal_space, cfg.eval_episodes,
                            cfg.eval_authors_steps, max_steps=e.max_steps, observe_other_goals=observe_other_goals, seed=seed,
                            device=cfg.device, recurrent_hidden=m.hidden if m.name == "gru" else 0,
                            groups=groups, n_members=cfg.population)


__all__ = ["AuthorsEvaluator", "authors_evaluator"]
