"""Coordinated evaluation (SPEC.md section 6).

For each goal in goal order every agent is handed that goal and a fixed number of fresh, complete episodes is
run; all goals run side by side, one world per (goal, episode). No learning, no coordinator or sampler update
happens here (the evaluation has its own env and never touches the training coordinator). Stochastic actions by
default, deterministic (the mode) as an option.

Reported, per goal and overall: the group reward (sum over agents), the success rate (every agent achieved the
goal), the episode length; the normalised reward = mean group reward / mean best group reward over the goals
(best: N for a cooperative goal, N/beta for an individual one), also split into individual and cooperative
goals; and the specialization: for each cooperative goal and agent, over the episodes in which the agent
succeeded, the share that ended at its most frequent landmark, averaged over goals and agents.

With a population the evaluation plays given groups of members (``groups [K, N]``: the member of each
slot; :func:`~torchrl_decimsap.population.ordered_groups` picks them): every group gets its own ``episodes``
worlds per goal, ``eval/reward_normalized`` is the mean over the groups, and every group's and member's
normalised reward is reported beside the worst group's (``eval/group/<members>/reward_normalized``,
``eval/member/<m>/reward_normalized``, ``eval/reward_normalized_worst_group``).

:class:`GoalEvaluator` holds what this protocol shares with the authors' fixed-budget one
(:mod:`.authors_evaluation`, ``eval/reward_normalized_authors``): the env with one world per (goal, slot), the
seed and the fork of torch's generator.
"""

from __future__ import annotations

import math

import torch
from torchrl.envs import ExplorationType, InitTracker, TransformedEnv, set_exploration_type
from torchrl.envs.utils import step_mdp

from .. import keys
from ..env_factory import FACTORY_SEED_BITS, FactoryWorld
from ..envs import LandmarksEnv
from ..goals import GoalSpace
from ..learners.recurrent import recurrent_primers
from ..population import group_name
from ..transforms import FixedMembers, GoalConditioning
from ..transforms.null_action import env_attribute


def goal_landmark(touches: torch.Tensor, goal_hot: torch.Tensor) -> torch.Tensor:
    """``[B, N]``: the goal landmark each agent touches (the first, if several), -1 when it touches none of its
    goal's landmarks (with three agents, one can share a cooperative success standing anywhere)."""
    on_goal = touches.bool() & goal_hot
    return torch.where(on_goal.any(-1), on_goal.float().argmax(-1), torch.full(on_goal.shape[:-1], -1))


def play_episodes(env, policy, max_steps: int, goal_hot: torch.Tensor,
                  per_agent: bool = False, achievement_key=keys.TOUCHES) -> tuple[torch.Tensor, ...]:
    """One fresh, complete episode in every world of ``env`` (no reset after it ends); per world ``[B]``: the group
    reward (``per_agent``: each agent's own, ``[B, N]``), success (every agent achieved its goal), the length, and
    ``[B, N]`` the goal landmark each agent stood on when it succeeded (-1: none; ``goal_hot [B, 1 or N, L]``: the
    goals' landmarks; ``achievement_key``: where the env reports which agent is on which target)."""
    B, N = env.batch_size[0], env.observation_spec[keys.AGENTS].shape[-1]
    finished = torch.zeros(B, dtype=torch.bool)
    agent_reward, length = torch.zeros(B, N), torch.zeros(B)
    success = torch.zeros(B, dtype=torch.bool)
    landmark = torch.full((B, N), -1, dtype=torch.long)  # where each agent stood when it succeeded
    td = env.reset()
    for t in range(max_steps):
        td = env.step(policy(td))
        nxt = td.get("next")
        reward = nxt.get(keys.REWARD).squeeze(-1).cpu()
        hit = (reward > 0) & (landmark < 0) & ~finished.unsqueeze(-1)
        landmark = torch.where(hit, goal_landmark(nxt.get(achievement_key).cpu(), goal_hot), landmark)
        done = nxt.get(keys.DONE).squeeze(-1).cpu() & ~finished
        agent_reward = torch.where(done.unsqueeze(-1), nxt.get(keys.EPISODE_REWARD).squeeze(-1).cpu(), agent_reward)
        success = torch.where(done, nxt.get(keys.AGENT_TERMINATED).squeeze(-1).cpu().all(-1), success)
        length = torch.where(done, torch.tensor(float(t + 1)), length)
        finished |= done
        if finished.all():
            break
        td = step_mdp(td)  # no reset: every world plays exactly one episode
    return (agent_reward if per_agent else agent_reward.sum(-1)), success, length, landmark


class GoalEvaluator:
    """What both evaluation protocols share (SPEC 6): their own env of ``G * W`` worlds, the ``W`` worlds of goal g
    (``W = episodes``, times the groups with a population when :attr:`GROUP_WORLDS`) holding g for every agent in
    every episode, their own seed, and :meth:`run`, which evaluates inside a fork of torch's generator. A protocol
    implements :meth:`_run`.

    ``groups [K, N]`` (with a population of ``n_members``): the members playing the slots. With
    :attr:`GROUP_WORLDS` every group gets ``episodes`` worlds per goal (world order: goal, group, episode);
    otherwise the worlds (goal after goal) take the groups in turn."""

    GROUP_WORLDS = True

    def __init__(self, layout, n_agents: int, goal_space: GoalSpace, episodes: int = 10, max_steps: int | None = None,
                 observe_other_goals: bool = False, seed: int = 0, device="cpu", recurrent_hidden: int = 0,
                 groups: torch.Tensor | None = None, n_members: int | None = None):
        if isinstance(episodes, bool) or not isinstance(episodes, int) or episodes < 1:
            raise ValueError(f"episodes={episodes!r} per goal is not allowed; allowed: an integer >= 1")
        self.goal_space, self.episodes, self.n_agents = goal_space, episodes, n_agents
        self.groups = None if groups is None else torch.as_tensor(groups, dtype=torch.long)
        K = 1 if self.groups is None else len(self.groups)
        self.worlds_per_goal = episodes * K if self.GROUP_WORLDS else episodes
        G, W = goal_space.n_goals, self.worlds_per_goal
        goals = torch.arange(G).repeat_interleave(W).unsqueeze(-1).expand(G * W, n_agents)
        self.world_goal = goals[:, 0]
        if self.GROUP_WORLDS:
            self.world_group = torch.arange(K).repeat_interleave(episodes).repeat(G)
        else:  # the groups in turn over all the worlds, so that every group gets its share of the goals' worlds
            self.world_group = torch.arange(G * episodes) % K
        if isinstance(layout, FactoryWorld):  # a user's env (env._target_), with training's goal-layer settings
            base, settings = layout.make(G * W, seed), layout.settings
            self.achievement_key, self.max_steps = layout.achievement_key, max_steps
        else:
            base, settings = LandmarksEnv(layout, num_envs=G * W, n_agents=n_agents, max_steps=max_steps,
                                          device=device, seed=seed), {}
            self.achievement_key, self.max_steps = keys.TOUCHES, base.max_steps
        self.env = TransformedEnv(base, GoalConditioning(goal_space, goals=goals.clone(),
                                                         observe_other_goals=observe_other_goals, **settings),
                                  auto_unwrap=True)  # TorchRL's default (one stack), said
        if self.groups is not None:  # the population's networks read which member plays each slot
            self.env.append_transform(FixedMembers(self.groups[self.world_group], n_members))
        if recurrent_hidden:  # a recurrent policy's state, zeroed at every (partial) reset
            self.env.append_transform(InitTracker())
            self.env.append_transform(recurrent_primers(G * W, n_agents, recurrent_hidden, names=("actor",)))
        self.seed = seed

    @torch.no_grad()
    def run(self, policy, deterministic: bool = False, prefix: str = "eval/") -> dict[str, float]:
        """The measures of ``policy``. The evaluation's randomness (start states, action draws) comes from its own
        seed, inside a fork of torch's generator: training's random streams are left exactly where they were."""
        devices = [self.env.device] if self.env.device is not None and self.env.device.type == "cuda" else []
        mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
        with torch.random.fork_rng(devices=devices), set_exploration_type(mode):
            torch.manual_seed(self.seed)
            bits = env_attribute(self.env, "seed_bits", FACTORY_SEED_BITS)  # VMAS & co. take 32-bit seeds
            self.env.base_env.set_seed(self.seed % 2**bits)  # the same start states at every evaluation (fixed goals)
            return self._run(policy, prefix)

    def _run(self, policy, prefix: str) -> dict[str, float]:
        raise NotImplementedError

    def per_goal(self, x: torch.Tensor) -> torch.Tensor:
        """``[G * W, ...]`` per world -> ``[G, W, ...]`` per goal."""
        return x.view(self.goal_space.n_goals, self.worlds_per_goal, *x.shape[1:])


class CoordinatedEvaluator(GoalEvaluator):
    """Runs ``episodes`` fresh episodes per goal of ``goal_space`` with a policy; :meth:`run` returns measures."""

    def _run(self, policy, prefix: str) -> dict[str, float]:
        goal_hot = self.goal_space.multi_hot(self.world_goal).bool().unsqueeze(1)  # [B, 1, L]
        return self._measures(*play_episodes(self.env, policy, self.max_steps, goal_hot,
                                             achievement_key=self.achievement_key), prefix)

    def _measures(self, group_reward, success, length, landmark, prefix) -> dict[str, float]:
        gs, N = self.goal_space, self.n_agents
        reward_g, success_g, length_g = (self.per_goal(x.float()).mean(-1) for x in (group_reward, success, length))
        best_g = N * gs.rewards
        out = {
            f"{prefix}reward": float(reward_g.mean()),
            f"{prefix}reward_normalized": float(reward_g.sum() / best_g.sum()),
            f"{prefix}success_rate": float(success_g.mean()),
            f"{prefix}episode_length": float(length_g.mean()),
            f"{prefix}specialization": self._specialization(landmark),
        }
        for part, mask in (("individual", gs.is_individual), ("cooperative", gs.is_cooperative)):
            if mask.any():
                out[f"{prefix}reward_normalized_{part}"] = float(reward_g[mask].sum() / best_g[mask].sum())
        for g, name in enumerate(gs.names):
            out[f"{prefix}goal/{name}/reward"] = float(reward_g[g])
            out[f"{prefix}goal/{name}/success_rate"] = float(success_g[g])
            out[f"{prefix}goal/{name}/episode_length"] = float(length_g[g])
        if self.groups is not None:
            out.update(self._per_group(group_reward, best_g, prefix))
        return out

    def _per_group(self, group_reward: torch.Tensor, best_g: torch.Tensor, prefix: str) -> dict[str, float]:
        """Every group's normalised reward, the worst group's, and every member's (mean over its groups)."""
        K = len(self.groups)
        reward_gk = self.per_goal(group_reward.float()).view(self.goal_space.n_goals, K, self.episodes).mean(-1)
        per_group = reward_gk.sum(0) / best_g.sum()  # [K]
        out = {f"{prefix}reward_normalized_worst_group": float(per_group.min())}
        for group, value in zip(self.groups, per_group.tolist()):
            out[f"{prefix}group/{group_name(group)}/reward_normalized"] = value
        for m in self.groups.unique().tolist():
            out[f"{prefix}member/{m}/reward_normalized"] = float(per_group[(self.groups == m).any(-1)].mean())
        return out

    def _specialization(self, landmark: torch.Tensor) -> float:
        """Mean over cooperative goals and agents (with a population: members, whichever slot they played) of
        the share of the agent's successes that ended at its most frequent landmark."""
        gs = self.goal_space
        shares = []
        by_goal = self.per_goal(landmark)
        owners = None if self.groups is None else self.per_goal(self.groups[self.world_group])  # [G, W, N]
        learners = range(self.n_agents) if owners is None else owners.unique().tolist()
        for g in gs.goal_set_indices("cooperative").tolist():
            for n in learners:
                ended = by_goal[g, :, n] if owners is None else by_goal[g][owners[g] == n]
                ended = ended[ended >= 0]
                if ended.numel():
                    shares.append(float(torch.bincount(ended).max()) / ended.numel())
        return sum(shares) / len(shares) if shares else math.nan
