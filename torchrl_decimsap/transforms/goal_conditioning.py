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
from torchrl._utils import seed_generator
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import Compose, TransformedEnv
from torchrl.envs.transforms import Transform

from .. import keys
from ..goal_episodes import GoalEpisodes
from ..goals import GoalSpace
from ..seeding import make_generator, stream_seed


def seed_stack(env: TransformedEnv, seed: int | None = None, static_seed: bool = False) -> int | None:
    """Seed every random stream of a goal stack from ``seed`` (module docstring "Seeding"; README "Random streams").

    The base env's spawn generator gets ``stream_seed(seed, "spawn")`` and every transform with a ``seed_stream``
    (GoalConditioning: ``"goals"``, GoalCoordinator: ``"coordinator"``) gets ``stream_seed(seed, seed_stream)``
    through its ``set_seed``: the streams a training run derives from its root seed. ``seed=None`` draws the root
    from torch's global generator. Returns what ``EnvBase.set_seed`` returns: the next seed in TorchRL's chain
    (``seed`` itself with ``static_seed``).
    """
    root = int(torch.randint(0, 2**62, ())) if seed is None else int(seed)
    env.base_env.set_seed(stream_seed(root, "spawn"))
    pending = [env.transform]
    while pending:  # the transforms of the stack, nested Composes included
        t = pending.pop()
        if isinstance(t, Compose):
            pending.extend(t.transforms)
        elif isinstance(getattr(t, "seed_stream", None), str):
            t.set_seed(stream_seed(root, t.seed_stream))
    return seed if seed is None or static_seed else seed_generator(seed)


class _StackSeed:
    """``env.set_seed`` of a goal stack: TorchRL's ``TransformedEnv.set_seed`` seeds its base env only."""

    def __init__(self, env: TransformedEnv):
        self.env = env

    def __call__(self, seed: int | None = None, static_seed: bool = False) -> int | None:
        return seed_stack(self.env, seed, static_seed)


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
        seed: seed of the goal generator (``env.set_seed(s)`` reseeds it with ``stream_seed(s, "goals")``).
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
    def set_container(self, container) -> None:
        """Joining a ``TransformedEnv`` gives it :func:`seed_stack` as its ``set_seed`` (module docstring)."""
        super().set_container(container)
        env = container
        while isinstance(env, Compose):  # not yet in an env while a Compose is being built
            ref = env.__dict__.get("_container")
            env = None if ref is None else ref()
        if isinstance(env, TransformedEnv):
            env.__dict__["set_seed"] = _StackSeed(env)

    def set_seed(self, seed: int) -> None:
        """Restart the goal generator (the uniform draws when this transform owns the goals) from ``seed``."""
        self._rng.manual_seed(int(seed))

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
        agents["mask"] = Categorical(n=2, shape=(B, N), dtype=torch.bool, device=device)
        agents["episode_reward"] = Unbounded((B, N, 1), device=device)
        return observation_spec

    def transform_done_spec(self, done_spec: Composite) -> Composite:
        """Adds the per-agent ``done``/``terminated``/``truncated`` ``[B, N, 1]`` (module docstring)."""
        if self.episodes is None:
            self._setup(self.parent.observation_spec)
        B, N = self.episodes.num_envs, self.episodes.n_agents
        flag = dict(n=2, shape=(B, N, 1), dtype=torch.bool, device=done_spec.device)
        done_spec[keys.AGENTS] = Composite(
            done=Categorical(**flag), terminated=Categorical(**flag), truncated=Categorical(**flag),
            shape=(B, N), device=done_spec.device,
        )
        return done_spec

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
        B, N = self.episodes.done.shape
        if action.numel() != B * N:  # the env would say so too, but the reshape below fails first
            raise ValueError(f"('agents', 'action') has shape {tuple(action.shape)}; expected one action index per "
                             f"agent, shape [{B}, {N}] or [{B}, {N}, 1] (one-hot actions: pass action.argmax(-1))")
        nulled = self.episodes.null_finished(action.cpu().reshape(B, N))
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
        cut = torch.zeros_like(terminated) if truncated is None else truncated.unsqueeze(-2) & ~terminated
        done = terminated | cut
        td.set(keys.AGENT_TERMINATED, terminated)
        td.set(keys.AGENT_TRUNCATED, cut)
        td.set(keys.AGENT_DONE, done)
        td.set(keys.AGENT_MASK, ~done.squeeze(-1))
        td.set(keys.EPISODE_REWARD, ep.episode_reward.unsqueeze(-1).to(device, copy=True))
        return td

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("GoalConditioning keeps per-world state; use it inside a TransformedEnv")
