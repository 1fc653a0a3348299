"""``GoalConditioning``: goals, goal-conditioned rewards and per-agent episode ends as a TorchRL transform.

SPEC.md sections 2 ("Episodes") and 3. Put it on top of a
:class:`~torchrl_decimsap.envs.LandmarksEnv` (after a goal coordinator, when there is one)::

    env = TransformedEnv(LandmarksEnv("landmarks3", num_envs=64), GoalConditioning(beta=2))

**The achievement contract** (docs/YOUR_ENV.md): the transform sits on any TorchRL multi-agent env whose group
``group`` (default ``"agents"``) carries ``observation``, ``action``, ``reward`` and one boolean
``achievement_key`` ``[*batch, N, L]`` (default ``(group, "touches")``): which agent is on which of L targets at
this step. N comes from the group's spec, L from that key's; any batch shape works (unbatched ``[]``, ``[B]``,
``[W, B]`` under ``SerialEnv``/``ParallelEnv``); the worlds are flattened inside. The root ``truncated`` is
optional. The env's own reward is kept as ``(group, env_reward_key)`` (``None``: dropped), the env's own
per-agent ends and mask (a ``PettingZooWrapper(use_mask=True)``'s) are kept and the goal ends OR-ed into them,
and what a finished agent's action becomes is ``null_action`` (:mod:`.null_action`).

One owner per piece of goal state: when an earlier transform (a goal coordinator) declares
``("agents", "goal_index")``, that transform owns the goals and writes them; this one only reads them at every
(partial) reset. Standing alone, this transform owns them: each resetting world gets its agents' goals from the
fixed goals given to the constructor or :meth:`set_goals` (indices, bit-string names or multi-hot), else from
uniform draws with this transform's own generator, and it declares and writes ``goal``/``goal_index``.

The other worlds keep their goals. On every step the transform appends the goal (and with
``observe_other_goals=True`` the other agents' goals, the both-goals method) to ``("agents", "observation")``,
computes each agent's own reward from the touches, ends the agent's own episode when its goal is achieved,
replaces its later actions by the null action and ends the world's episode once every agent is done.

**Per-agent ends** (SPEC 2 "Episodes"; DESIGN "Names on the wire", "One owner per piece of state"), declared as
TorchRL's PettingZoo wrapper declares them with ``use_mask=True``:

- ``("agents", "done" | "terminated" | "truncated")`` ``[B, N, 1]`` are done entries (``env.done_keys``):
  ``terminated``: the agent achieved its goal; ``truncated``: the time limit cut its still running episode (on
  that last step); ``done = terminated | truncated``. Once set they stay set until the world resets.
- ``("agents", "mask")`` ``[B, N]`` bool, an observation: True while the agent's own episode runs, i.e.
  ``~("agents", "done")`` of the same observation. At the root of a transition it marks the agent's *live*
  steps: the step on which an agent finishes is live (root mask True, ``("next", "agents", "mask")`` False) and
  carries its reward. Loss mask: the root mask; an agent's ends: ``("next", "agents", "done") & mask``.
- Root ``done`` / ``terminated`` / ``truncated`` ``[B, 1]``: the world's episode ended (every agent done, or the
  time limit). TorchRL resets a world on its root done only: a root done entry prevails over the nested ones
  (``EnvBase.any_done``, ``_reset_check_done`` and ``_update_during_reset`` skip ``("agents", "_reset")``
  under a root ``"_reset"``), so a finished agent is never reset alone. One TorchRL function reads every done
  entry: a ``Collector``'s ``("collector", "traj_ids")`` starts a new id on each step after an agent's end;
  split episodes on the root ``done``.

**Seeding**: ``env.set_seed(s)`` on a ``TransformedEnv`` holding this transform seeds every random stream of the
stack from ``s`` (:func:`seed_stack`) and returns the next seed as ``EnvBase.set_seed`` does, so that a
``ParallelEnv`` gives each worker its own. ``env.base_env.set_seed(s)`` seeds the spawns alone, with ``s``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.transforms import Transform

from .. import keys
from ..goal_episodes import GoalEpisodes
from ..goals import GoalSpace
from ..seeding import make_generator
from .contract import GoalContract
from .null_action import ENV, NullAction, env_attribute, env_null_action
from .stack_seed import _StackSeed, seed_stack  # noqa: F401 - seed_stack re-exported


class GoalConditioning(Transform):
    """Goal-conditioned rewards and own episode ends for every agent of a multi-agent env (module docstring).

    Args:
        goal_space: the goals; by default built from the number of targets L (the achievement key's last
            dimension) with ``beta`` and ``goal_set``.
        beta: an individual goal pays ``1 / beta`` (> 0). Ignored when ``goal_space`` is given.
        goal_set: ``"all"``, ``"cooperative"`` or ``"individual"``. Ignored when ``goal_space`` is given.
        goals: fixed goals for every episode: ``[N]`` or ``[B, N]`` indices or names, or multi-hot
            ``[N, L]`` / ``[B, N, L]`` (B: the flattened worlds). ``None`` (default) draws them uniformly.
        observe_other_goals: also append the other agents' goals to each observation (both-goals).
        seed: seed of the goal generator (``env.set_seed(s)`` reseeds it with ``stream_seed(s, "goals")``).
        group: the env's agent group (default ``"agents"``).
        achievement_key: the boolean ``[*batch, N, L]`` signal (default ``(group, "touches")``).
        null_action: a finished agent's action: ``"env"`` (default: the env's ``null_action``, 4 on
            ``LandmarksEnv``, else ``None``), an index, a value, or ``None`` (:mod:`.null_action`).
        env_reward_key: where the env's own reward is kept, a name in the group; ``"env"`` (default):
            ``"env_reward"``, or nothing when the env declares ``zero_reward`` (``LandmarksEnv``: its reward is
            always 0); ``None``: dropped.
    """

    seed_stream = "goals"

    def __init__(
        self,
        goal_space: GoalSpace | None = None,
        *,
        beta: float = 2.0,
        goal_set: str = "all",
        goals=None,
        observe_other_goals: bool = False,
        seed: int | None = None,
        group: str = keys.AGENTS,
        achievement_key=None,
        null_action=ENV,
        env_reward_key: str | None = ENV,
    ):
        super().__init__(in_keys=[], out_keys=[])
        if goal_space is None and not beta > 0:
            raise ValueError(f"beta must be > 0, got {beta}")
        self._goal_space, self._beta, self._goal_set = goal_space, beta, goal_set
        self._fixed_goals = goals
        self.observe_other_goals = observe_other_goals
        self.contract = GoalContract(group, achievement_key, None)
        self._env_reward_key = env_reward_key
        self._null_value = null_action
        self.null_action: NullAction | None = None
        self._rng = make_generator(seed)
        self.episodes: GoalEpisodes | None = None
        self.owns_goals = True
        """False when an earlier transform declares the goals (it owns and writes them; this one reads them)."""

    # ------------------------------------------------------------------------------------------ set-up
    def set_container(self, container) -> None:
        """Joining a ``TransformedEnv`` gives it :func:`seed_stack` as its ``set_seed`` (module docstring)."""
        super().set_container(container)
        env = container
        while isinstance(env, Compose):  # not yet in an env while a Compose is being built
            ref = env.__dict__.get("_container")
            env = None if ref is None else ref()
        if isinstance(env, TransformedEnv):
            env.__dict__["set_seed"] = _StackSeed(env)

    @property
    def generator(self) -> torch.Generator:
        """The goal draws' random stream (used when this transform owns the goals); a run saves and restores it."""
        return self._rng

    def set_seed(self, seed: int) -> None:
        """Restart the goal generator (the uniform draws when this transform owns the goals) from ``seed``."""
        self._rng.manual_seed(int(seed))

    def _setup(self, observation_spec: Composite) -> None:
        """Read the contract from the env's specs, build the goal space and per-world state (first use only)."""
        if self.episodes is not None:
            return
        c = self.contract
        parent = self.parent
        reward_key = self._env_reward_key
        if reward_key == ENV:
            reward_key = None if env_attribute(parent, "zero_reward", False) else "env_reward"
        c.env_reward = None if reward_key is None else (c.group, reward_key)
        layout = c.read(observation_spec, parent.full_action_spec, parent.full_reward_spec, parent.full_done_spec)
        if self._goal_space is None:
            self._goal_space = GoalSpace(layout.n_targets, beta=self._beta, goal_set=self._goal_set)
        c.check_goal_space(self._goal_space, layout)
        self.layout = layout
        device = layout.device
        if self._rng.device != device:  # a generator on the data's device, seeded from this one
            self._rng = make_generator(int(torch.randint(0, 2**62, (), generator=self._rng)), device)
        self.episodes = GoalEpisodes(self._goal_space, layout.num_worlds, layout.n_agents, self.observe_other_goals,
                                     device=device)
        value = env_null_action(parent) if self._null_value == ENV else self._null_value
        self.null_action = NullAction(value, parent.full_action_spec[c.action], layout.group_shape)
        self.owns_goals = c.goal_index not in observation_spec.keys(True)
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
        self._fixed_goals = index.clone().to(ep.done.device)

    # ------------------------------------------------------------------------------------------- specs
    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        self._setup(observation_spec)
        c, ep, layout = self.contract, self.episodes, self.layout
        shape, device = layout.group_shape, layout.device
        obs = observation_spec[c.observation]
        observation_spec[c.observation] = Unbounded((*shape, obs.shape[-1] + ep.goal_size), dtype=obs.dtype,
                                                    device=obs.device)
        if self.owns_goals:
            observation_spec[c.goal] = Unbounded((*shape, self.goal_space.n_landmarks), device=device)
            observation_spec[c.goal_index] = Categorical(self.goal_space.n_goals, shape=shape, device=device)
        observation_spec[c.mask] = Categorical(n=2, shape=shape, dtype=torch.bool, device=device)
        observation_spec[c.episode_reward] = Unbounded((*shape, 1), device=device)
        if c.env_reward is not None:
            observation_spec[c.env_reward] = self.parent.full_reward_spec[c.reward].clone()
        return observation_spec

    def transform_done_spec(self, done_spec: Composite) -> Composite:
        """Adds (or keeps, when the env has them) the per-agent ``done``/``terminated``/``truncated``
        ``[*batch, N, 1]`` (module docstring)."""
        if self.episodes is None:
            self._setup(self.parent.observation_spec)
        c, shape = self.contract, self.layout.group_shape
        flag = dict(n=2, shape=(*shape, 1), dtype=torch.bool, device=self.layout.device)
        if c.group not in done_spec.keys():
            done_spec[c.group] = Composite(shape=shape, device=done_spec.device)
        for key in (c.done, c.terminated, c.truncated):
            done_spec[key] = Categorical(**flag)
        return done_spec

    # ------------------------------------------------------------------------------------------- reset
    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        if self.episodes is None:
            self._setup(self.parent.observation_spec)
        ep = self.episodes
        env_ids = keys.reset_env_ids(tensordict, ep.num_envs, device=ep.done.device)
        if env_ids.numel():
            ep.start(env_ids, self._goals_for(env_ids, tensordict_reset))
        c = self.contract
        if c.env_reward is not None:
            tensordict_reset.set(c.env_reward, self.parent.full_reward_spec[c.reward].zero())
        return self._write(tensordict_reset, truncated=None)

    def _goals_for(self, env_ids: torch.Tensor, tensordict_reset: TensorDictBase) -> torch.Tensor:
        if not self.owns_goals:  # read from the owner's reset output
            return tensordict_reset.get(self.contract.goal_index).reshape(self.episodes.done.shape)[env_ids]
        if self._fixed_goals is not None:
            return self._fixed_goals[env_ids]
        return self.goal_space.sample((env_ids.numel(), self.episodes.n_agents), self._rng)

    # -------------------------------------------------------------------------------------------- step
    def _inv_call(self, tensordict: TensorDictBase) -> TensorDictBase:
        c, layout = self.contract, self.layout
        action = tensordict.get(c.action)
        shape = layout.group_shape
        if self.null_action.kind == "index" and (action.shape[: len(shape)] != shape or action.numel() != shape.numel()):
            raise ValueError(f"{c.action} has shape {tuple(action.shape)}; expected one action index per agent, "
                             f"shape {list(shape)} or {[*shape, 1]} (one-hot actions: pass action.argmax(-1))")
        finished = self.episodes.done.reshape(shape)
        tensordict.set(c.action, self.null_action.apply(action, finished))
        return tensordict

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        c, layout = self.contract, self.layout
        signal = next_tensordict.get(c.achievement)
        ended = tensordict.get(c.done, None) if layout.agent_ends else None  # ended before this step, by the env
        if ended is not None:
            ended = ended.reshape(layout.num_worlds, layout.n_agents)
        reward, _ = self.episodes.step(signal.reshape(layout.num_worlds, layout.n_agents, layout.n_targets), ended)
        if c.env_reward is not None:
            next_tensordict.set(c.env_reward, next_tensordict.get(c.reward))
        next_tensordict.set(c.reward, reward.reshape(layout.reward_shape).to(layout.reward_dtype))
        truncated = next_tensordict.get(keys.TRUNCATED, None)
        next_tensordict = self._write(next_tensordict, truncated=truncated)
        everyone = next_tensordict.get(c.terminated).reshape(layout.num_worlds, -1).all(-1)
        everyone = everyone.reshape(*layout.batch_shape, 1)
        if layout.root_terminated:
            next_tensordict.set(keys.TERMINATED, next_tensordict.get(keys.TERMINATED) | everyone)
        next_tensordict.set(keys.DONE, next_tensordict.get(keys.DONE) | everyone)
        return next_tensordict

    def _write(self, td: TensorDictBase, truncated: torch.Tensor | None) -> TensorDictBase:
        c, ep, layout = self.contract, self.episodes, self.layout
        shape = layout.group_shape
        obs = td.get(c.observation)
        goal_obs = ep.goal_observation().reshape(*shape, -1).to(obs.dtype)
        td.set(c.observation, torch.cat([obs, goal_obs], dim=-1))
        if self.owns_goals:
            td.set(c.goal, self.goal_space.multi_hot(ep.goal_index).reshape(*shape, -1))
            td.set(c.goal_index, ep.goal_index.reshape(shape).clone())
        terminated = ep.done.reshape(*shape, 1).clone()  # copies: the buffers change at the next reset
        own = layout.agent_ends and td.get(c.terminated, None) is not None  # the env's own per-agent ends
        if own:
            terminated = terminated | td.get(c.terminated)
        cut = torch.zeros_like(terminated) if truncated is None else truncated.unsqueeze(-2) & ~terminated
        if own and td.get(c.truncated, None) is not None:
            cut = cut | (td.get(c.truncated) & ~terminated)
        done = terminated | cut
        if own:
            done = done | td.get(c.done)
        mask = ~done.squeeze(-1)
        if layout.env_mask and td.get(c.mask, None) is not None:
            mask = mask & td.get(c.mask)
        td.set(c.terminated, terminated)
        td.set(c.truncated, cut)
        td.set(c.done, done)
        td.set(c.mask, mask)
        td.set(c.episode_reward, ep.episode_reward.reshape(*shape, 1).clone())
        return td

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("GoalConditioning keeps per-world state; use it inside a TransformedEnv")
