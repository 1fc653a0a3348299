"""``GoalCoordinator``: how agents get their goals before each episode, as a TorchRL transform (SPEC.md 4, 6).

At every full or partial reset the coordinator gives each agent of each resetting world its goal, through its
strategy (:mod:`torchrl_decimsap.coordination`) and the agents' own goal samplers (:mod:`torchrl_decimsap.samplers`),
and writes ``("agents", ...)`` ``goal``, ``goal_index``, ``message`` (-1: none) and ``is_leader`` at reset and on
every step, so collected batches carry them; the other worlds keep theirs. Place it before
:class:`GoalConditioning`, which reads the goals; :func:`goal_env` builds the whole stack::

    env = goal_env(LandmarksEnv("landmarks3", num_envs=256), strategy="gcg", beta=2, seed=0)
    batch = env.rollout(250, break_when_any_done=False)
    env.transform[0].update(batch)      # the game and the samplers learn from the finished episodes

With a population (``population=P``, :mod:`torchrl_decimsap.population`) the coordinator also draws, at every
reset, which members play the slots of each resetting world, before the goals, and writes them as
``("agents", "member")``; the strategy then reads the drawn members' samplers (and, for gcg, matrices), and
:meth:`update` feeds each member's sampler and matrix only with the episodes that member played.

Learning happens only in :meth:`update`, from the training episodes that finished in a batch (the strategy's
own schedule, e.g. the game's split into groups, runs inside it). The coordinated evaluation of SPEC 6 has its
own env and never touches the coordinator (:class:`~torchrl_decimsap.training.CoordinatedEvaluator`).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Binary, Categorical, Composite, Unbounded
from torchrl.envs import Compose, EnvBase, TransformedEnv
from torchrl.envs.transforms import Transform

from .. import keys
from ..coordination import CoordinationStrategy, make_strategy
from ..goals import GoalSpace
from ..measures import finished_episodes
from ..population import MemberDraw
from ..samplers import GoalSampler, make_sampler
from .goal_conditioning import GoalConditioning
from ..seeding import make_generator, stream_seed


class GoalCoordinator(Transform):
    """Assigns goals, messages and roles at reset; learns from finished episodes in :meth:`update`.

    Args:
        strategy: a :class:`~torchrl_decimsap.coordination.CoordinationStrategy`.
        sampler: the agents' goal samplers (a :class:`~torchrl_decimsap.samplers.GoalSampler`, one row per agent).
        num_envs: number of worlds of the env it is attached to.
        seed: seed of the coordinator's generator (leaders, messages, draws); ``env.set_seed(s)`` on the stack
            reseeds it with ``stream_seed(s, "coordinator")`` (:func:`.goal_conditioning.seed_stack`).
        draw: with a population, the :class:`~torchrl_decimsap.population.MemberDraw` of the members playing each
            world's slots (the sampler then has one row per member); ``None``: the slots are the members.

    :meth:`make` builds one from names: ``GoalCoordinator.make("aligned", goal_space, n_agents=2,
    num_envs=64, target_alignment=0.5)``.
    """

    seed_stream = "coordinator"
    PER_WORLD = ("goal_index", "message", "is_leader", "member")
    """Buffers of the worlds' current episodes (everything else in the state dict is learned, or the generator)."""

    def __init__(self, strategy: CoordinationStrategy, sampler: GoalSampler, num_envs: int, seed: int | None = None,
                 draw: MemberDraw | None = None):
        super().__init__(in_keys=[], out_keys=[])
        members = strategy.n_agents if draw is None else draw.n_members
        if getattr(strategy, "population", False) != (draw is not None):
            raise ValueError("a population needs both a member draw and a strategy built for it (n_members=P); got "
                             f"draw={'a MemberDraw' if draw is not None else None} and a strategy "
                             f"{'with' if getattr(strategy, 'population', False) else 'without'} n_members")
        if draw is not None and (draw.n_slots != strategy.n_agents or strategy.n_members != members):
            raise ValueError(f"member draw of {draw.n_members} members into {draw.n_slots} slots, strategy for "
                             f"{strategy.n_members} members and {strategy.n_agents} slots")
        if sampler.n_agents != members or sampler.n_goals != strategy.goal_space.n_goals:
            raise ValueError(
                f"sampler is for {sampler.n_agents} agents and {sampler.n_goals} goals, strategy for "
                f"{members} {'members' if draw is not None else 'agents'} and {strategy.goal_space.n_goals} goals"
            )
        self.strategy, self.sampler, self.draw = strategy, sampler, draw
        self.goal_space: GoalSpace = strategy.goal_space
        self.num_envs, self.n_agents = num_envs, strategy.n_agents
        self._rng = make_generator(seed)
        shape = (num_envs, self.n_agents)
        self.register_buffer("goal_index", torch.zeros(shape, dtype=torch.long))
        self.register_buffer("message", torch.full(shape, -1, dtype=torch.long))
        self.register_buffer("is_leader", torch.zeros(shape, dtype=torch.bool))
        if draw is not None:  # only with a population, so that checkpoints without one keep their keys
            self.register_buffer("member", torch.arange(self.n_agents).expand(shape).clone())

    @classmethod
    def make(cls, strategy: str, goal_space: GoalSpace, n_agents: int, num_envs: int, sampler: str = "uniform",
             sampler_kwargs: dict | None = None, seed: int | None = None, population: int | None = None,
             **strategy_kwargs) -> "GoalCoordinator":
        """A coordinator from registered names: strategy (``independent``, ``aligned``, ``centralized``,
        ``both_goals``, ``gcg``) with its keyword arguments, and sampler (``uniform``, ``learning_progress``);
        ``population``: that many members, a group drawn uniformly per episode (``None``: the agents)."""
        rows = n_agents if population is None else population
        sampler_obj = make_sampler(sampler, rows, goal_space.n_goals, **(sampler_kwargs or {}))
        if population is not None:
            strategy_kwargs["n_members"] = population
        draw = None if population is None else MemberDraw(population, n_agents)
        return cls(make_strategy(strategy, goal_space, n_agents, **strategy_kwargs), sampler_obj, num_envs, seed,
                   draw)

    def set_seed(self, seed: int) -> None:
        """Restart the coordinator's generator (leaders, messages, the samplers' draws) from ``seed``."""
        self._rng.manual_seed(int(seed))

    @property
    def observe_other_goals(self) -> bool:
        return self.strategy.observe_other_goals

    # ------------------------------------------------------------------------------------------- specs
    def _check_shape(self, shape) -> None:
        if tuple(shape) != (self.num_envs, self.n_agents):
            B, N = shape
            raise ValueError(
                f"coordinator built for {self.num_envs} worlds of {self.n_agents} agents, env has {B} of {N}"
            )

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        agents = observation_spec[keys.AGENTS]
        self._check_shape(agents.shape)
        B, N = agents.shape
        device = agents.device
        agents["goal"] = Unbounded((B, N, self.goal_space.n_landmarks), device=device)
        agents["goal_index"] = Categorical(self.goal_space.n_goals, shape=(B, N), device=device)
        agents["message"] = Unbounded((B, N), dtype=torch.long, device=device)
        agents["is_leader"] = Binary(n=N, shape=(B, N), dtype=torch.bool, device=device)
        if self.draw is not None:
            agents["member"] = Categorical(self.draw.n_members, shape=(B, N), device=device)
        return observation_spec

    # ----------------------------------------------------------------------------------- reset, step
    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        self._check_shape(tensordict_reset.get(keys.AGENTS).batch_size)
        env_ids = keys.reset_env_ids(tensordict, self.num_envs)
        if env_ids.numel():
            members = None
            if self.draw is not None:  # who plays the slots, before the goals (they come from the members)
                members = self.member[env_ids] = self.draw(env_ids.numel(), self._rng)
            goal, message, leader = self.strategy.assign(env_ids.numel(), self.sampler, self._rng, members)
            self.goal_index[env_ids], self.message[env_ids], self.is_leader[env_ids] = goal, message, leader
        return self._write(tensordict_reset)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._write(next_tensordict)

    def _write(self, td: TensorDictBase) -> TensorDictBase:
        device = td.get(keys.OBSERVATION).device
        td.set(keys.GOAL_INDEX, self.goal_index.clone().to(device))
        td.set(keys.GOAL, self.goal_space.multi_hot(self.goal_index).to(device))
        td.set(keys.MESSAGE, self.message.clone().to(device))
        td.set(keys.IS_LEADER, self.is_leader.clone().to(device))
        if self.draw is not None:
            td.set(keys.MEMBER, self.member.clone().to(device))
        return td

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("GoalCoordinator keeps per-world state; use it inside a TransformedEnv")

    # ---------------------------------------------------------------------------------------- learning
    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """Learn from the training episodes that finished in a collected ``batch``: every agent's sampler from
        its own outcomes (with a population: every member's from the episodes it played), then the strategy (with
        its own schedule). Returns the strategy's measures."""
        episodes = finished_episodes(batch)
        if episodes.batch_size[0] and self.draw is None:
            self.sampler.update(episodes.get("goal_index"), episodes.get("episode_reward"))
        elif episodes.batch_size[0]:
            self.sampler.update(episodes.get("goal_index"), episodes.get("episode_reward"), episodes.get("member"))
        self.strategy.update(episodes, self._rng)
        return self.strategy.measures()

    # ------------------------------------------------------------------------------------- checkpoints
    def learned_state(self) -> dict:
        """What the coordinator has learned (the strategy's state, e.g. the game's matrices, and the samplers'
        statistics), without the per-world buffers and the generator: what a collection worker needs."""
        return {k: v for k, v in self.state_dict().items() if k not in self.PER_WORLD and k != "_extra_state"}

    def load_learned_state(self, state: dict) -> None:
        """Take over :meth:`learned_state` of another coordinator (any number of worlds); keeps this one's
        worlds and generator."""
        self.load_state_dict(state, strict=False)

    def get_extra_state(self) -> dict:
        return {"rng": self._rng.get_state()}

    def set_extra_state(self, state: dict) -> None:
        self._rng.set_state(state["rng"])


def goal_env(
    env: EnvBase,
    strategy: str | GoalCoordinator = "independent",
    *,
    beta: float = 2.0,
    goal_set: str = "all",
    sampler: str = "uniform",
    sampler_kwargs: dict | None = None,
    seed: int | None = None,
    population: int | None = None,
    **strategy_kwargs,
) -> TransformedEnv:
    """``env`` (a :class:`~torchrl_decimsap.envs.LandmarksEnv`) + a :class:`GoalCoordinator` + a
    :class:`GoalConditioning` sharing one goal space; ``transform[0]`` is the coordinator. ``seed`` is the root
    of the two transforms' separate random streams (:func:`~torchrl_decimsap.seeding.stream_seed`); the env's
    spawns keep their own seed. ``population``: a population of that many members (:mod:`~torchrl_decimsap.population`).
    ``env.set_seed(s)`` reseeds all three from ``s``
    (:func:`~torchrl_decimsap.transforms.goal_conditioning.seed_stack`)."""
    base = env.base_env if isinstance(env, TransformedEnv) else env
    if isinstance(strategy, GoalCoordinator):
        coordinator = strategy
    else:
        goal_space = GoalSpace(base.n_landmarks, beta=beta, goal_set=goal_set)
        coordinator = GoalCoordinator.make(strategy, goal_space, base.n_agents, base.num_envs, sampler=sampler,
                                           sampler_kwargs=sampler_kwargs, seed=stream(seed, "coordinator"),
                                           population=population, **strategy_kwargs)
    conditioning = GoalConditioning(coordinator.goal_space, observe_other_goals=coordinator.observe_other_goals,
                                    seed=stream(seed, "goals"))
    return TransformedEnv(env, Compose(coordinator, conditioning))


def stream(seed: int | None, name: str) -> int | None:
    return None if seed is None else stream_seed(seed, name)
