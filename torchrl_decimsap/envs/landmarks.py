"""``LandmarksEnv``: the Cooperative Landmarks world as a batched TorchRL environment (SPEC.md section 2).

The environment knows physics, not goals: it reports each agent's raw observation and the landmarks it
touched this step, and ends an episode only at the time limit (goals, rewards and per-agent ends are added by
:class:`~torchrl_decimsap.transforms.GoalConditioning`). Its reward is 0.

Keys (``B = num_envs``, ``N = n_agents``, ``L`` landmarks), see :mod:`torchrl_decimsap.keys`:

- ``("agents", "observation")`` ``[B, N, 2 (4 + L + N - 1)]`` float32 (layout in :mod:`.geometry`);
- ``("agents", "touches")`` ``[B, N, L]`` bool: touched at any of the step's 10 sub-steps;
- ``("agents", "position")`` ``[B, N, 2]`` and ``("agents", "heading")`` ``[B, N, 1]`` (radians), for
  rendering and analysis; policies should read ``observation`` only;
- ``("agents", "action")`` ``[B, N]``: a categorical of 9, ``3 * force_index + turn_index`` (indices 0, 1, 2
  mean -1, 0, +1; 4 is the null action), see :func:`~torchrl_decimsap.envs.world.encode_action`; any
  integer dtype, ``[B, N, 1]`` also taken. Refused with a ``ValueError`` before any physics: other shapes
  (one-hot included), float or bool dtypes, values outside 0..8;
- ``("agents", "reward")`` ``[B, N, 1]`` (zeros); root ``done``/``terminated``/``truncated`` ``[B, 1]`` and
  ``step_count`` ``[B, 1]`` (steps since the world's reset).

Placing agents by hand (tests, figures): pass ``("agents", "spawn_position")`` ``[B, N, 2]`` and optionally
``("agents", "spawn_heading")`` ``[B, N]`` in the tensordict given to :meth:`reset`; only the rows of the
worlds being reset are used (and checked: finite, inside the room, no overlaps). :meth:`place` does this for you
(:meth:`set_spawn` fixes the starts of every later reset, also through transforms)::

    env = LandmarksEnv("landmarks3", num_envs=1)
    td = env.place([[100.0, 200.0], [300.0, 200.0]], headings=[0.0, 3.14])

An env can be deep-copied and pickled at any point of an episode (process-based collectors, vector envs): the
copy rebuilds its pymunk spaces from the world's saved state and continues exactly as the original would, seeded
spawns included (see :class:`~torchrl_decimsap.envs.world.LandmarksWorld`; saving rebuilds the original's spaces
too, so that both continue alike).
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

from .. import keys
from .geometry import observation_size, observe, other_agents_index, wrap_angle
from .layouts import Layout, get_layout
from .world import N_ACTIONS, NULL_ACTION, LandmarksWorld
from ..seeding import make_generator

_INTEGER_DTYPES = frozenset(
    d for d in (torch.uint8, torch.int8, torch.int16, torch.int32, torch.int64,
                getattr(torch, "uint16", None), getattr(torch, "uint32", None), getattr(torch, "uint64", None))
    if d is not None
)


class LandmarksEnv(EnvBase):
    """``num_envs`` Cooperative Landmarks worlds with ``n_agents`` agents each, stepped in one loop.

    Args:
        layout: a registered layout name (``"landmarks3"``, ``"landmarks6"``) or a :class:`Layout`.
        num_envs: number of worlds B (the env's batch size).
        n_agents: agents per world, >= 1 (default 2).
        max_steps: time limit; defaults to the layout's (250 for landmarks3, 500 for landmarks6).
        device: where the output tensors live (the physics runs on the CPU).
        seed: seed of the spawn generator; ``env.set_seed`` changes it.
    """

    batch_locked = True

    null_action = NULL_ACTION
    """A finished agent's action (no force, no turn): what the goal layer's ``null_action="env"`` reads."""
    seed_bits = 63
    """Its spawn generator takes 63-bit seeds (:func:`~torchrl_decimsap.seeding.stream_seed`'s, unreduced)."""
    zero_reward = True
    """The env's own reward is always 0: the goal layer keeps no copy of it (``env_reward_key="env"``)."""

    def __init__(
        self,
        layout: str | Layout = "landmarks3",
        num_envs: int = 1,
        n_agents: int = 2,
        max_steps: int | None = None,
        device: str | torch.device = "cpu",
        seed: int | None = None,
    ):
        self.layout = get_layout(layout)
        if not isinstance(num_envs, int) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        if not isinstance(n_agents, int) or n_agents < 1:
            raise ValueError(f"n_agents must be an integer >= 1, got {n_agents!r}")
        self.max_steps = self.layout.max_steps if max_steps is None else int(max_steps)
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.num_envs, self.n_agents, self.n_landmarks = num_envs, n_agents, self.layout.n_landmarks
        self.world = LandmarksWorld(self.layout, num_envs, n_agents)
        self._boxes = self.world.boxes.float()
        self._others = other_agents_index(n_agents)
        self._steps = torch.zeros(num_envs, dtype=torch.long)
        self._rng = make_generator(seed)
        self._spawn = None  # fixed start poses (set_spawn), else drawn at every reset
        self._make_specs()

    @property
    def observation_size(self) -> int:
        return observation_size(self.n_landmarks, self.n_agents)

    def _make_specs(self) -> None:
        B, N, L = self.num_envs, self.n_agents, self.n_landmarks
        group = dict(shape=(B, N), device=self.device)
        self.observation_spec = Composite(
            agents=Composite(
                observation=Unbounded((B, N, self.observation_size), device=self.device),
                touches=Binary(n=L, shape=(B, N, L), dtype=torch.bool, device=self.device),
                position=Unbounded((B, N, 2), device=self.device),
                heading=Unbounded((B, N, 1), device=self.device),
                **group,
            ),
            step_count=Unbounded((B, 1), dtype=torch.long, device=self.device),
            shape=(B,),
            device=self.device,
        )
        self.action_spec = Composite(
            agents=Composite(action=Categorical(N_ACTIONS, shape=(B, N), device=self.device), **group),
            shape=(B,),
            device=self.device,
        )
        self.reward_spec = Composite(
            agents=Composite(reward=Unbounded((B, N, 1), device=self.device), **group),
            shape=(B,),
            device=self.device,
        )
        flag = dict(n=2, shape=(B, 1), dtype=torch.bool, device=self.device)
        self.done_spec = Composite(
            done=Categorical(**flag), terminated=Categorical(**flag), truncated=Categorical(**flag),
            shape=(B,), device=self.device,
        )

    @property
    def generator(self) -> torch.Generator:
        """The spawns' random stream (``set_seed`` restarts it); a run's checkpoint and workers save it."""
        return self._rng

    def _set_seed(self, seed: int | None) -> None:
        self._rng.manual_seed(int(torch.randint(0, 2**62, ())) if seed is None else int(seed))

    # ------------------------------------------------------------------------------------------ reset
    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        env_ids = keys.reset_env_ids(tensordict, self.num_envs)
        if env_ids.numel():
            if self._spawn is None:
                positions, headings = self.world.sample_spawn(env_ids.numel(), self._rng)
            else:
                positions, headings = self._spawn[0][env_ids], self._spawn[1][env_ids]
            given = None if tensordict is None else tensordict.get(keys.SPAWN_POSITION, None)
            if given is not None:
                positions, given_h = self._check_placement(given, tensordict.get(keys.SPAWN_HEADING, None), env_ids)
                if given_h is not None:
                    headings = given_h
            self.world.reset(env_ids, positions, headings)
            self._steps[env_ids] = 0
        false = torch.zeros(self.num_envs, 1, dtype=torch.bool)
        out = self._output(torch.zeros(self.num_envs, self.n_agents, self.n_landmarks, dtype=torch.bool))
        out.update({keys.DONE: false, keys.TERMINATED: false.clone(), keys.TRUNCATED: false.clone()})
        return out.to(self.device) if self.device != torch.device("cpu") else out

    def _check_placement(self, given, given_h, env_ids: torch.Tensor):
        """The rows ``env_ids`` of the spawn positions ``[B, N, 2]`` and headings (``[B, N]``, ``[B, N, 1]`` or
        None), float64 on the CPU; ValueError if their shape is wrong or the placement is not allowed."""
        B, N = self.num_envs, self.n_agents
        given = torch.as_tensor(given).to(torch.float64).cpu()
        if given.shape != (B, N, 2):
            raise ValueError(
                f"spawn_position must have shape [num_envs={B}, n_agents={N}, 2], got {tuple(given.shape)}"
            )
        positions, headings = given[env_ids], None
        if given_h is not None:
            given_h = torch.as_tensor(given_h).to(torch.float64).cpu()
            if given_h.shape not in ((B, N), (B, N, 1)):
                raise ValueError(
                    f"spawn_heading must have shape [num_envs={B}, n_agents={N}] or [{B}, {N}, 1], "
                    f"got {tuple(given_h.shape)}"
                )
            headings = given_h.reshape(B, N)[env_ids]
        problem = self.world.placement_error(positions, headings, world_ids=env_ids)
        if problem:
            raise ValueError(problem)
        return positions, headings

    def set_spawn(self, positions=None, headings=None) -> None:
        """Start every later reset of world b at ``positions[b]`` (``[B, N, 2]``) and ``headings[b]`` (``[B, N]``)
        instead of a random draw, through any transforms (a reset's tensordict loses entries that are not in
        the state spec); ``set_spawn()`` goes back to random starts. Checked here: shapes, finite values, inside
        the room, no overlaps (``ValueError``). For analyses that play several goals from the same starts."""
        if positions is None:
            self._spawn = None
            return
        if headings is None:
            raise ValueError("set_spawn needs headings [num_envs, n_agents] with the positions")
        every = torch.arange(self.num_envs)
        self._spawn = self._check_placement(positions, headings, every)

    def place(self, positions, headings=None, env_ids=None) -> TensorDictBase:
        """Reset worlds ``env_ids`` (default: all) with agents at ``positions`` (``[N, 2]`` for every world or
        ``[B, N, 2]``) and ``headings`` (``[N]`` or ``[B, N]``, radians; default: random). Returns the reset
        tensordict (the other worlds' rows show their current state). Non-finite values, agents outside the
        room or overlapping a landmark or each other raise ``ValueError``."""
        B, N = self.num_envs, self.n_agents
        pos = torch.as_tensor(positions, dtype=torch.float64)
        if pos.shape == (N, 2):
            pos = pos.expand(B, N, 2)
        if pos.shape != (B, N, 2):
            raise ValueError(
                f"positions must have shape [n_agents={N}, 2] or [num_envs={B}, n_agents={N}, 2], "
                f"got {list(pos.shape)}"
            )
        td = self._output(torch.zeros(B, N, self.n_landmarks, dtype=torch.bool))  # the other worlds, as they are
        td.set(keys.SPAWN_POSITION, pos)
        if headings is not None:
            head = torch.as_tensor(headings, dtype=torch.float64)
            td.set(keys.SPAWN_HEADING, head.expand(B, N) if head.shape == (N,) else head)
        if env_ids is not None:
            mask = torch.zeros(B, 1, dtype=torch.bool)
            mask[torch.as_tensor(env_ids)] = True
            td.set(keys.RESET, mask)
        return self.reset(td)

    # ------------------------------------------------------------------------------------------- step
    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        touches = self.world.step(self._check_actions(tensordict.get(keys.ACTION)))
        self._steps += 1
        truncated = (self._steps >= self.max_steps).unsqueeze(-1)
        out = self._output(touches)
        out.update(
            {
                keys.REWARD: torch.zeros(self.num_envs, self.n_agents, 1),
                keys.DONE: truncated,
                keys.TERMINATED: torch.zeros_like(truncated),
                keys.TRUNCATED: truncated.clone(),
            }
        )
        return out.to(self.device) if self.device != torch.device("cpu") else out

    def _check_actions(self, action: torch.Tensor) -> torch.Tensor:
        """``action`` as ``[B, N]`` long on the CPU; ValueError for a wrong dtype, shape or value."""
        B, N = self.num_envs, self.n_agents
        if action.shape != (B, N) and action.shape != (B, N, 1):
            one_hot = action.shape == (B, N, N_ACTIONS)
            hint = " (one-hot actions are not accepted: pass action.argmax(-1))" if one_hot else ""
            raise ValueError(
                f"action must have shape [num_envs={B}, n_agents={N}] or [{B}, {N}, 1], "
                f"got {list(action.shape)}{hint}"
            )
        if action.dtype not in _INTEGER_DTYPES:
            raise ValueError(
                f"action must hold integer categorical indices in 0..{N_ACTIONS - 1}, got dtype {action.dtype}"
            )
        action = action.reshape(B, N).cpu().long()
        lo, hi = action.aminmax()  # one reduction: cheaper than a mask and .any() when nothing is wrong
        if lo.item() < 0 or hi.item() >= N_ACTIONS:
            bad = (action < 0) | (action >= N_ACTIONS)
            b, n = [int(v) for v in bad.nonzero()[0]]
            raise ValueError(
                f"action {int(action[b, n])} of agent {n} in world {b} is out of range ({int(bad.sum())} bad of "
                f"{B * N}): actions must be integers in 0..{N_ACTIONS - 1} (3 * force_index + turn_index)"
            )
        return action

    def _output(self, touches: torch.Tensor) -> TensorDict:
        positions = self.world.positions.float()
        headings = wrap_angle(self.world.headings).float()
        obs = observe(positions, headings, self._boxes, self._others, self.layout.room_size)
        agents = TensorDict(
            {"observation": obs, "touches": touches, "position": positions, "heading": headings.unsqueeze(-1)},
            batch_size=[self.num_envs, self.n_agents],
        )
        return TensorDict({keys.AGENTS: agents, keys.STEP_COUNT: self._steps.unsqueeze(-1).clone()},
                          batch_size=[self.num_envs])
