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

import math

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
from ..seeding import make_generator, stream_seed
from .contract import GoalContract
from .goal_conditioning import GoalConditioning
from .null_action import ENV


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
        group: the env's agent group (default ``"agents"``; :mod:`.contract`).

    ``num_envs`` counts the worlds flattened over the env's batch shape (1 for an unbatched env, ``W * B`` for
    ``[W, B]``). The coordinator's buffers, generator, strategy and samplers move to the device of the env's
    specs when it joins the env, so that every draw happens where the data lives.

    :meth:`make` builds one from names: ``GoalCoordinator.make("aligned", goal_space, n_agents=2,
    num_envs=64, target_alignment=0.5)``.
    """

    seed_stream = "coordinator"
    PER_WORLD = ("goal_index", "message", "is_leader", "member")
    """Buffers of the worlds' current episodes (everything else in the state dict is learned, or the generator)."""

    def __init__(self, strategy: CoordinationStrategy, sampler: GoalSampler, num_envs: int, seed: int | None = None,
                 draw: MemberDraw | None = None, group: str = keys.AGENTS):
        super().__init__(in_keys=[], out_keys=[])
        self.contract = GoalContract(group, None, None)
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
             group: str = keys.AGENTS, **strategy_kwargs) -> "GoalCoordinator":
        """A coordinator from registered names: strategy (``independent``, ``aligned``, ``centralized``,
        ``both_goals``, ``gcg``) with its keyword arguments, and sampler (``uniform``, ``learning_progress``);
        ``population``: that many members, a group drawn uniformly per episode (``None``: the agents)."""
        rows = n_agents if population is None else population
        sampler_obj = make_sampler(sampler, rows, goal_space.n_goals, **(sampler_kwargs or {}))
        if population is not None:
            strategy_kwargs["n_members"] = population
        draw = None if population is None else MemberDraw(population, n_agents)
        return cls(make_strategy(strategy, goal_space, n_agents, **strategy_kwargs), sampler_obj, num_envs, seed,
                   draw, group)

    @property
    def generator(self) -> torch.Generator:
        """The coordinator's random stream (goal draws, the game's messages); a run's checkpoint and workers save it."""
        return self._rng

    def set_seed(self, seed: int) -> None:
        """Restart the coordinator's generator (leaders, messages, the samplers' draws) from ``seed``."""
        self._rng.manual_seed(int(seed))

    @property
    def observe_other_goals(self) -> bool:
        return self.strategy.observe_other_goals

    # ------------------------------------------------------------------------------------------- specs
    def _check_shape(self, shape) -> None:
        shape = tuple(shape)
        worlds = math.prod(shape[:-1])
        if worlds != self.num_envs or shape[-1:] != (self.n_agents,):
            raise ValueError(f"coordinator built for {self.num_envs} worlds of {self.n_agents} agents, the env's "
                             f"group {self.contract.group!r} has shape {list(shape)} ({worlds} worlds of "
                             f"{shape[-1] if shape else 0} agents)")

    def _group_spec(self, observation_spec: Composite) -> Composite:
        group = self.contract.group
        if group not in observation_spec.keys():
            groups = [k for k, v in observation_spec.items() if isinstance(v, Composite)]
            raise ValueError(f"the env has no agent group {group!r} in its observation spec (its groups: {groups}); "
                             f"pass group=<name>, or rename the env's group with TorchRL's RenameTransform")
        return observation_spec[group]

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        agents = self._group_spec(observation_spec)
        self._check_shape(agents.shape)
        shape, N = agents.shape, agents.shape[-1]
        device = agents.device or observation_spec.device or torch.device("cpu")
        self._follow(torch.device(device))
        self._group_shape = shape
        agents["goal"] = Unbounded((*shape, self.goal_space.n_landmarks), device=device)
        agents["goal_index"] = Categorical(self.goal_space.n_goals, shape=shape, device=device)
        agents["message"] = Unbounded(shape, dtype=torch.long, device=device)
        agents["is_leader"] = Binary(n=N, shape=shape, dtype=torch.bool, device=device)
        if self.draw is not None:
            agents["member"] = Categorical(self.draw.n_members, shape=shape, device=device)
        return observation_spec

    def _follow(self, device: torch.device) -> None:
        """Move the buffers, the strategy, the samplers and the generator to ``device`` (the env's data)."""
        if self.goal_index.device == device:
            return
        self.to(device)
        if self._rng.device != device:  # a generator on the data's device, seeded from the current one
            self._rng = make_generator(int(torch.randint(0, 2**62, (), generator=self._rng)), device)

    # ----------------------------------------------------------------------------------- reset, step
    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        self._check_shape(tensordict_reset.get(self.contract.group).batch_size)
        env_ids = keys.reset_env_ids(tensordict, self.num_envs, device=self.goal_index.device)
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
        c = self.contract
        shape = td.get(c.group).batch_size
        td.set(c.goal_index, self.goal_index.reshape(shape).clone())
        td.set(c.goal, self.goal_space.multi_hot(self.goal_index).reshape(*shape, -1))
        td.set(c.message, self.message.reshape(shape).clone())
        td.set(c.is_leader, self.is_leader.reshape(shape).clone())
        if self.draw is not None:
            td.set(c.member, self.member.reshape(shape).clone())
        return td

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("GoalCoordinator keeps per-world state; use it inside a TransformedEnv")

    # ---------------------------------------------------------------------------------------- learning
    def update(self, batch: TensorDictBase) -> dict[str, float]:
        """Learn from the training episodes that finished in a collected ``batch``: every agent's sampler from
        its own outcomes (with a population: every member's from the episodes it played), then the strategy (with
        its own schedule). Returns the strategy's measures."""
        episodes = finished_episodes(batch, self.contract.group)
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
    goal_space: GoalSpace | None = None,
    sampler: str = "uniform",
    sampler_kwargs: dict | None = None,
    seed: int | None = None,
    population: int | None = None,
    group: str = keys.AGENTS,
    achievement_key=None,
    null_action=ENV,
    env_reward_key=ENV,
    **strategy_kwargs,
) -> TransformedEnv:
    """``env`` (any TorchRL multi-agent env that meets the achievement contract, :mod:`.contract`; e.g. a
    :class:`~torchrl_decimsap.envs.LandmarksEnv`) + a :class:`GoalCoordinator` + a :class:`GoalConditioning`
    sharing one goal space; ``transform[0]`` is the coordinator. The number of agents, of targets and of worlds
    come from the env's specs. ``seed`` is the root of the two transforms' separate random streams
    (:func:`~torchrl_decimsap.seeding.stream_seed`); the env's spawns keep their own seed. ``goal_space``: the
    goals (e.g. with an achievement rule of one's own), else built from the targets with ``beta`` and
    ``goal_set``. ``population``: a population of that many members (:mod:`~torchrl_decimsap.population`).
    ``group``, ``achievement_key``, ``null_action``, ``env_reward_key``: :class:`GoalConditioning`'s.
    ``env.set_seed(s)`` reseeds the stack from ``s`` (:func:`~torchrl_decimsap.transforms.goal_conditioning.seed_stack`)."""
    if isinstance(strategy, GoalCoordinator):
        coordinator = strategy
    else:
        contract = GoalContract(group, achievement_key, None)
        layout = contract.read(env.observation_spec, env.full_action_spec, env.full_reward_spec, env.full_done_spec)
        if goal_space is None:
            goal_space = GoalSpace(layout.n_targets, beta=beta, goal_set=goal_set)
        contract.check_goal_space(goal_space, layout)
        coordinator = GoalCoordinator.make(strategy, goal_space, layout.n_agents, layout.num_worlds, sampler=sampler,
                                           sampler_kwargs=sampler_kwargs, seed=stream(seed, "coordinator"),
                                           population=population, group=group, **strategy_kwargs)
    conditioning = GoalConditioning(coordinator.goal_space, observe_other_goals=coordinator.observe_other_goals,
                                    seed=stream(seed, "goals"), group=group, achievement_key=achievement_key,
                                    null_action=null_action, env_reward_key=env_reward_key)
    stack = TransformedEnv(env, Compose(coordinator, conditioning), auto_unwrap=True)  # TorchRL's default, said
    stack.observation_spec, stack.full_done_spec  # reads the contract now: bad input fails here, before any work
    return stack


def stream(seed: int | None, name: str) -> int | None:
    return None if seed is None else stream_seed(seed, name)


def goal_layer(env: TransformedEnv) -> tuple[GoalCoordinator | None, GoalConditioning]:
    """The coordinator (``None`` without one) and the conditioning of a goal stack, wherever they sit among its
    transforms (TorchRL merges the transforms of nested ``TransformedEnv`` into one ``Compose``, so on an env
    with transforms of its own ``env.transform[0]`` is not the coordinator)."""
    found, pending = [], [env.transform]
    while pending:
        t = pending.pop(0)
        if isinstance(t, Compose):
            pending[:0] = list(t.transforms)
        else:
            found.append(t)
    coordinators = [t for t in found if isinstance(t, GoalCoordinator)]
    conditionings = [t for t in found if isinstance(t, GoalConditioning)]
    if not conditionings:
        raise ValueError("this env has no GoalConditioning transform: it is not a goal stack (see goal_env)")
    return (coordinators[0] if coordinators else None), conditionings[0]
