"""``GoalConditioning``: goals, goal-conditioned rewards and per-agent episode ends as a TorchRL transform.

SPEC.md sections 2 ("Episodes") and 3; DESIGN.md "Goals live in transforms". Put it on top of a
:class:`~torchrl_decimsap.envs.LandmarksEnv` (after a goal coordinator, when there is one)::

    env = TransformedEnv(LandmarksEnv("landmarks3", num_envs=64), GoalConditioning(beta=2))

One owner per piece of goal state: when an earlier transform (a goal coordinator) declares
``("agents", "goal_index")``, that transform owns the goals and writes them; this one only reads them at every
(partial) reset. Standing alone, this transform owns them: each resetting world gets its agents' goals from the
fixed goals given to the constructor or :meth:`set_goals` (indices, bit-string names or multi-hot), else from
uniform draws with this transform's own generator, and it declares and writes ``goal``/``goal_index``.

The other worlds keep their goals. On every step the transform appends the goal (and with
``observe_other_goals=True`` the other agents' goals, the both-goals method) to ``("agents", "observation")``,
computes each agent's own reward from the touches, marks it
``("agents", "terminated")`` when its goal is achieved, replaces its later actions by the null action and ends
the episode (root ``terminated``) once every agent is done.

``("agents", "done")`` and ``("agents", "terminated")`` are declared as observations, not as done entries, so
that TorchRL does not try to reset single agents; give them to the value estimator as ``done_key`` /
``terminated_key`` to cut each agent's returns at its own end.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs.transforms import Transform

from .. import keys
from ..goal_episodes import GoalEpisodes
from ..goals import GoalSpace
from ..seeding import make_generator


class GoalConditioning(Transform):
    """Goal-conditioned rewards and own episode ends for every agent of a batched Landmarks env.

    Args:
        goal_space: the goals; by default built from the env's number of landmarks with ``beta`` and
            ``goal_set``.
        beta: an individual goal pays ``1 / beta`` (> 0). Ignored when ``goal_space`` is given.
        goal_set: ``"all"``, ``"cooperative"`` or ``"individual"``. Ignored when ``goal_space`` is given.
        goals: fixed goals for every episode: ``[N]`` or ``[B, N]`` indices or names, or multi-hot
            ``[N, L]`` / ``[B, N, L]``. ``None`` (default) draws them uniformly.
        observe_other_goals: also append the other agents' goals to each observation (both-goals).
        seed: seed of the goal generator.
    """

    def __init__(
        self,
        goal_space: GoalSpace | None = None,
        *,
        beta: float = 2.0,
        goal_set: str = "all",
        goals=None,
        observe_other_goals: bool = False,
        seed: int | None = None,
    ):
        super().__init__(in_keys=[], out_keys=[])
        if goal_space is None and not beta > 0:
            raise ValueError(f"beta must be > 0, got {beta}")
        self._goal_space, self._beta, self._goal_set = goal_space, beta, goal_set
        self._fixed_goals = goals
        self.observe_other_goals = observe_other_goals
        self._rng = make_generator(seed)
        self.episodes: GoalEpisodes | None = None
        self.owns_goals = True
        """False when an earlier transform declares the goals (it owns and writes them; this one reads them)."""

    # ------------------------------------------------------------------------------------------ set-up
    def _setup(self, observation_spec: Composite) -> None:
        """Build the goal space and per-world state from the env's specs (first use only)."""
        if self.episodes is not None:
            return
        shape = observation_spec[keys.TOUCHES].shape
        num_envs, n_agents, n_landmarks = shape[-3], shape[-2], shape[-1]
        if self._goal_space is None:
            self._goal_space = GoalSpace(n_landmarks, beta=self._beta, goal_set=self._goal_set)
        elif self._goal_space.n_landmarks != n_landmarks:
            raise ValueError(
                f"goal_space has {self._goal_space.n_landmarks} landmarks but the env has {n_landmarks}"
            )
        self.episodes = GoalEpisodes(self._goal_space, num_envs, n_agents, self.observe_other_goals)
        self.owns_goals = "goal_index" not in observation_spec[keys.AGENTS].keys()
        if self._fixed_goals is not None:
            self.set_goals(self._fixed_goals)

    @property
    def goal_space(self) -> GoalSpace:
        if self._goal_space is None:
            raise RuntimeError("the goal space is built when the transform is attached to an env")
        return self._goal_space

    def set_goals(self, goals) -> None:
        """Fix the goals of every later episode (``None``: back to uniform draws). See the class docstring."""
        if goals is None:
            self._fixed_goals = None
            return
        ep = self.episodes
        if ep is None:  # not attached yet: checked at set-up
            self._fixed_goals = goals
            return
        index = self.goal_space.as_index(goals)
        B, N = ep.num_envs, ep.n_agents
        if index.shape == (N,):
            index = index.expand(B, N)
        if index.shape != (B, N):
            raise ValueError(
                f"goals must be given per agent, shape [n_agents={N}] or [num_envs={B}, n_agents={N}] "
                f"(plus a last dimension of {self.goal_space.n_landmarks} for multi-hot), got {tuple(index.shape)}"
            )
        self._fixed_goals = index.clone()

    # ------------------------------------------------------------------------------------------- specs
    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        self._setup(observation_spec)
        ep = self.episodes
        agents = observation_spec[keys.AGENTS]
        obs = agents["observation"]
        B, N = ep.num_envs, ep.n_agents
        device = obs.device
        agents["observation"] = Unbounded((B, N, obs.shape[-1] + ep.goal_size), device=device)
        if self.owns_goals:
            agents["goal"] = Unbounded((B, N, self.goal_space.n_landmarks), device=device)
            agents["goal_index"] = Categorical(self.goal_space.n_goals, shape=(B, N), device=device)
        flag = dict(n=2, shape=(B, N, 1), dtype=torch.bool, device=device)
        agents["done"] = Categorical(**flag)
        agents["terminated"] = Categorical(**flag)
        agents["episode_reward"] = Unbounded((B, N, 1), device=device)
        return observation_spec

    # ------------------------------------------------------------------------------------------- reset
    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        if self.episodes is None:
            self._setup(self.parent.observation_spec)
        ep = self.episodes
        env_ids = keys.reset_env_ids(tensordict, ep.num_envs)
        if env_ids.numel():
            ep.start(env_ids, self._goals_for(env_ids, tensordict_reset))
        return self._write(tensordict_reset, truncated=None)

    def _goals_for(self, env_ids: torch.Tensor, tensordict_reset: TensorDictBase) -> torch.Tensor:
        if not self.owns_goals:  # read from the owner's reset output
            return tensordict_reset.get(keys.GOAL_INDEX).cpu()[env_ids]
        if self._fixed_goals is not None:
            return self._fixed_goals[env_ids]
        return self.goal_space.sample((env_ids.numel(), self.episodes.n_agents), self._rng)

    # -------------------------------------------------------------------------------------------- step
    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get(keys.ACTION)
        nulled = self.episodes.null_finished(action.cpu().reshape(self.episodes.done.shape))
        tensordict.set(keys.ACTION, nulled.reshape(action.shape).to(action.device))
        return tensordict

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        reward, _ = self.episodes.step(next_tensordict.get(keys.TOUCHES).cpu())
        device = next_tensordict.get(keys.TOUCHES).device
        next_tensordict.set(keys.REWARD, reward.unsqueeze(-1).to(device))
        truncated = next_tensordict.get(keys.TRUNCATED)
        terminated = next_tensordict.get(keys.TERMINATED) | self.episodes.all_done.unsqueeze(-1).to(device)
        next_tensordict.set(keys.TERMINATED, terminated)
        next_tensordict.set(keys.DONE, terminated | truncated)
        return self._write(next_tensordict, truncated=truncated)

    def _write(self, td: TensorDictBase, truncated: torch.Tensor | None) -> TensorDictBase:
        ep = self.episodes
        device = td.get(keys.TOUCHES).device
        obs = td.get(keys.OBSERVATION)
        td.set(keys.OBSERVATION, torch.cat([obs, ep.goal_observation().to(device)], dim=-1))
        if self.owns_goals:
            td.set(keys.GOAL, self.goal_space.multi_hot(ep.goal_index).to(device))
            td.set(keys.GOAL_INDEX, ep.goal_index.clone().to(device))
        terminated = ep.done.unsqueeze(-1).to(device, copy=True)  # copies: the buffers change at the next reset
        done = terminated if truncated is None else terminated | truncated.unsqueeze(-2)
        td.set(keys.AGENT_TERMINATED, terminated)
        td.set(keys.AGENT_DONE, done.expand_as(terminated).clone())
        td.set(keys.EPISODE_REWARD, ep.episode_reward.unsqueeze(-1).to(device, copy=True))
        return td

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("GoalConditioning keeps per-world state; use it inside a TransformedEnv")
