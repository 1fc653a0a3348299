"""Cooperative Landmarks as a PettingZoo ``ParallelEnv`` (SPEC.md sections 2 and 3).

The same world (:class:`~torchrl_decimsap.envs.world.LandmarksWorld`), observations (:mod:`.geometry`) and goal
rules (:class:`~torchrl_decimsap.goal_episodes.GoalEpisodes`) as the TorchRL stack, for one world::

    import torchrl_decimsap
    env = torchrl_decimsap.parallel_env("landmarks3", beta=2)
    obs, infos = env.reset(seed=0, options={"goals": ["110", "110"]})
    obs, rewards, terminations, truncations, infos = env.step({a: env.action_space(a).sample() for a in env.agents})

:func:`env` gives the AEC version (``pettingzoo.utils.conversions.parallel_to_aec``). Both pass PettingZoo's
``parallel_api_test`` / ``api_test``, ``parallel_seed_test`` / ``seed_test`` and ``render_test``
(``tests/test_pettingzoo.py``).

``reset`` options: ``"goals"`` (one per agent: index, bit-string name or multi-hot; default uniform draws from
the goal set), ``"positions"`` (``[[x, y], ...]`` one per agent) and ``"headings"`` (radians, one per agent;
default uniform); non-finite values, agents outside the room or overlapping a landmark or each other raise
``ValueError``; other options are ignored with a warning. ``reset(seed=s)`` reseeds the env's own generator
(spawns and goals): the same seed and actions give the same episode. An agent leaves ``env.agents`` when its goal
is achieved (terminated, its one reward paid) but its body stays in the arena as an obstacle; everyone is
truncated at the time limit. The dicts ``step`` returns hold the agents that were live before the step.

Actions: ``Discrete(9)``, ``3 * force_index + turn_index`` with indices 0, 1, 2 meaning -1, 0, +1
(4 = do nothing). ``step`` needs one for every agent in ``env.agents`` (finished agents' are ignored);
it refuses with a ``ValueError``, before any physics, a missing or unknown agent and an action that is not
an integer in 0..8 (bools and floats included). After the end (``env.agents == []``) ``step`` moves nothing and
returns five empty dicts, as PettingZoo's own parallel envs do; before the first ``reset`` it raises
``RuntimeError``. Each agent has its own space objects (``observation_spaces`` / ``action_spaces``), so seeding
one agent's space leaves the others'. ``infos[agent]`` holds the agent's ``touches`` (bool per landmark) and its
``goal_index`` (``env.goal_space.names[goal_index]`` is the goal's bit string); arrays only, so TorchRL's
``PettingZooWrapper`` can carry them.

Render modes: ``"rgb_array"`` (``render()`` returns the frame, ``[400, 400, 3]`` uint8) and ``"human"``
(``reset`` and ``step`` show each frame in a matplotlib window at ``metadata["render_fps"]``, ``render()`` returns
None). ``human`` needs a display and an interactive matplotlib backend; without them (a headless machine, a
notebook's inline backend) it shows nothing and warns once per env. pygame is not needed.

TorchRL's ``PettingZooWrapper(env, use_mask=True, done_on_any=False,
group_map=MarlGroupMapType.ALL_IN_ONE_GROUP)`` gives the group ``agents`` with a per-agent ``mask`` (whether
the agent acts: ``("next", "agents", "mask")`` is False from the step on which it finished, ``("agents",
"mask")`` from the step after) and a per-agent ``done`` that stays True; its episode ends when every agent is
done. Its defaults for a parallel env do not fit: ``done_on_any=True`` ends the episode at the first agent's
goal, and without ``use_mask`` a finished agent is an error. SuperSuit's vector envs need ``supersuit.black_death_v3``
first (``pettingzoo_env_to_vec_env_v1`` refuses agents that leave), which zeroes a finished agent's observation
and reward and reports no per-agent end: every agent is done together, one step after the episode's end.
``concat_vec_envs_v1`` copies the env with cloudpickle, even with ``num_cpus=0``, so it needs the env to pickle
(a ``human`` window is not pickled).
"""

from __future__ import annotations

import warnings

import gymnasium
import numpy as np
import torch
from gymnasium import spaces
from pettingzoo import ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec

from ..goal_episodes import GoalEpisodes
from ..goals import GoalSpace
from .geometry import observation_size, observe, other_agents_index, wrap_angle
from .layouts import Layout, get_layout
from .world import N_ACTIONS, NULL_ACTION, LandmarksWorld
from ..seeding import make_generator

_OPTIONS = ("goals", "positions", "headings")


class LandmarksParallelEnv(ParallelEnv):
    """One Cooperative Landmarks world with goal-conditioned agents. See the module docstring."""

    metadata = {"render_modes": ["human", "rgb_array"], "name": "cooperative_landmarks_v0", "render_fps": 20}

    def __init__(
        self,
        layout: str | Layout = "landmarks3",
        n_agents: int = 2,
        beta: float = 2.0,
        goal_set: str = "all",
        max_steps: int | None = None,
        observe_other_goals: bool = False,
        render_mode: str | None = None,
        seed: int | None = None,
    ):
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(f"unknown render_mode {render_mode!r}; allowed: None, 'human', 'rgb_array'")
        self.layout = get_layout(layout)
        self.goal_space = GoalSpace(self.layout.n_landmarks, beta=beta, goal_set=goal_set)
        self.world = LandmarksWorld(self.layout, 1, n_agents)
        self.episodes = GoalEpisodes(self.goal_space, 1, n_agents, observe_other_goals)
        self.max_steps = self.layout.max_steps if max_steps is None else int(max_steps)
        if self.max_steps < 1:
            raise ValueError(f"max_steps must be >= 1, got {max_steps}")
        self.render_mode = render_mode
        self.n_agents = n_agents
        self.possible_agents = [f"agent_{n}" for n in range(n_agents)]
        self.agents: list[str] = []
        self._index = {a: n for n, a in enumerate(self.possible_agents)}
        self._boxes = self.world.boxes.float()
        self._others = other_agents_index(n_agents)
        self._rng = make_generator(seed)
        size = observation_size(self.layout.n_landmarks, n_agents) + self.episodes.goal_size
        # distances lie in [0, sqrt(2)] (a little below 0 while two agents press into each other), bearings
        # in [-1, 1), goals in {0, 1}
        # one space object per agent, as PettingZoo's envs have: seeding one agent's space leaves the others'
        self.observation_spaces = {
            a: spaces.Box(-1.0, 1.5, shape=(size,), dtype=np.float32) for a in self.possible_agents
        }
        self.action_spaces = {a: spaces.Discrete(N_ACTIONS) for a in self.possible_agents}
        self.state_space = spaces.Box(-np.inf, np.inf, shape=(5 * n_agents,), dtype=np.float32)
        self._steps = 0
        self._started = False
        self._touches = torch.zeros(1, n_agents, self.layout.n_landmarks, dtype=torch.bool)
        self._window = None  # render_mode="human": a FrameWindow, or False where no window can be opened

    def observation_space(self, agent: str) -> spaces.Box:
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Discrete:
        return self.action_spaces[agent]

    # ------------------------------------------------------------------------------------------ reset
    def reset(self, seed: int | None = None, options: dict | None = None):
        options = dict(options or {})
        unknown = sorted(set(options) - set(_OPTIONS))
        if unknown:  # PettingZoo envs ignore options they do not know (parallel_api_test sends some)
            warnings.warn(f"reset ignores unknown option(s) {unknown}; known: {list(_OPTIONS)}", stacklevel=2)
        if seed is not None:
            self._rng.manual_seed(seed)
        positions, headings = self.world.sample_spawn(1, self._rng)
        given_h = None
        if options.get("headings") is not None:
            headings = given_h = self._per_agent(options["headings"], "headings", (self.n_agents,)).unsqueeze(0)
        if options.get("positions") is not None:
            positions = self._per_agent(options["positions"], "positions", (self.n_agents, 2)).unsqueeze(0)
        if options.get("positions") is not None or given_h is not None:
            problem = self.world.placement_error(positions, given_h)
            if problem:
                raise ValueError(problem)
        if options.get("goals") is not None:
            goals = options["goals"]
            if not isinstance(goals, str) and np.ndim(goals) == 2:  # one multi-hot row per agent, ints or not
                goals = np.asarray(goals, dtype=np.float32)
            goals = self.goal_space.as_index(goals)
            if goals.shape != (self.n_agents,):
                raise ValueError(
                    f"options['goals'] must give one goal per agent ({self.n_agents}), got shape {tuple(goals.shape)}"
                )
        else:
            goals = self.goal_space.sample((self.n_agents,), self._rng)
        env_ids = torch.zeros(1, dtype=torch.long)
        self.world.reset(env_ids, positions, headings)
        self.episodes.start(env_ids, goals.unsqueeze(0))
        self._steps = 0
        self._started = True
        self._touches.zero_()
        self.agents = list(self.possible_agents)
        if self.render_mode == "human":
            self.render()
        return self._observations(), self._infos()

    def _per_agent(self, value, name: str, shape: tuple) -> torch.Tensor:
        t = torch.as_tensor(value, dtype=torch.float64)
        if t.shape != shape:
            raise ValueError(f"options[{name!r}] must have shape {list(shape)}, got {list(t.shape)}")
        return t

    # ------------------------------------------------------------------------------------------- step
    def step(self, actions: dict):
        if not self._started:
            raise RuntimeError("step() called before reset(); call reset() first")
        act = self._check_actions(actions)
        if not self.agents:  # after the end: nothing moves, nobody is reported (as PettingZoo's own envs do)
            return {}, {}, {}, {}, {}
        live = list(self.agents)
        self._touches = self.world.step(self.episodes.null_finished(act, NULL_ACTION))
        reward, _ = self.episodes.step(self._touches)
        self._steps += 1
        truncated = self._steps >= self.max_steps
        done = self.episodes.done[0]
        rewards = {a: float(reward[0, self._index[a]]) for a in live}
        terminations = {a: bool(done[self._index[a]]) for a in live}
        truncations = {a: truncated for a in live}
        observations, infos = self._observations(live), self._infos(live)
        self.agents = [a for a in live if not (terminations[a] or truncated)]
        if self.render_mode == "human":
            self.render()
        return observations, rewards, terminations, truncations, infos

    def _check_actions(self, actions: dict) -> torch.Tensor:
        """``[1, N]`` long actions (the null action for agents not given); ValueError for a bad ``actions``."""
        if not isinstance(actions, dict):
            raise ValueError(f"step() takes a dict {{agent: action}}, got {type(actions).__name__}")
        unknown = [a for a in actions if a not in self._index]
        if unknown:
            raise ValueError(f"unknown agent(s) {unknown}; possible agents: {self.possible_agents}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for live agent(s) {missing}: step() needs one for each of {self.agents}")
        act = torch.full((1, self.n_agents), NULL_ACTION, dtype=torch.long)
        for agent, a in actions.items():
            value = np.asarray(a) if isinstance(a, (int, np.integer, np.ndarray, torch.Tensor)) else None
            if value is not None and value.shape == () and value.dtype.kind in "iu":
                if 0 <= value < N_ACTIONS:
                    act[0, self._index[agent]] = int(value)
                    continue
                shown = str(int(value))
            elif value is None or value.shape == ():
                shown = repr(a)
            else:
                shown = f"{type(a).__name__} of shape {list(value.shape)}"
            raise ValueError(
                f"action {shown} of {agent} is not in Discrete({N_ACTIONS}): "
                f"actions are integers in 0..{N_ACTIONS - 1} (not bools or floats)"
            )
        return act

    # ------------------------------------------------------------------------------------- read-outs
    def _observations(self, agents: list[str] | None = None) -> dict:
        obs = observe(self.world.positions.float(), wrap_angle(self.world.headings).float(), self._boxes,
                      self._others, self.layout.room_size)
        obs = torch.cat([obs, self.episodes.goal_observation()], dim=-1)[0].numpy()
        return {a: obs[self._index[a]] for a in (agents if agents is not None else self.agents)}

    def _infos(self, agents: list[str] | None = None) -> dict:
        touches = self._touches[0].numpy()
        goals = self.episodes.goal_index[0].tolist()
        return {
            a: {"touches": touches[self._index[a]].copy(), "goal_index": np.int64(goals[self._index[a]])}
            for a in (agents if agents is not None else self.agents)
        }

    def state(self) -> np.ndarray:
        """Positions, headings and velocities of all agents, flat (float32)."""
        w = self.world
        return torch.cat([w.positions[0], wrap_angle(w.headings[0]).unsqueeze(-1), w.velocities[0]], -1).flatten().float().numpy()

    def render(self):
        """``rgb_array``: the current frame, ``[400, 400, 3]`` uint8. ``human``: shows it in a matplotlib window
        (also done by ``reset`` and ``step``) and returns None; without a display nothing is shown (one warning).
        No render mode: a warning, None."""
        if self.render_mode is None:
            gymnasium.logger.warn(
                "You are calling render method without specifying any render mode: "
                "pass render_mode='rgb_array' or 'human' to parallel_env()."
            )
            return None
        from .render import FrameWindow, render_world

        if self.render_mode == "human":
            if self._window is None:
                if FrameWindow.available():
                    self._window = FrameWindow(self.metadata["name"], fps=self.metadata["render_fps"])
                else:
                    import matplotlib

                    self._window = False
                    warnings.warn(
                        "render_mode='human' needs a display and an interactive matplotlib backend (here: "
                        f"{matplotlib.get_backend()!r}), so nothing will be shown. Use render_mode='rgb_array' "
                        "for frames (torchrl_decimsap.envs.render.write_gif makes a GIF of them).",
                        stacklevel=2,
                    )
            if not self._window:
                return None
        frame = render_world(self.layout, self.world.positions[0], self.world.headings[0], touches=self._touches[0])
        if self.render_mode == "rgb_array":
            return frame
        self._window.show(frame)
        return None

    def close(self) -> None:
        """Closes the ``human`` window, if one is open."""
        if self._window:
            self._window.close()
        self._window = None

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_window"] = None  # a GUI window does not travel (a copy opens its own)
        return state


def parallel_env(layout: str | Layout = "landmarks3", **kwargs) -> LandmarksParallelEnv:
    """The Cooperative Landmarks ``ParallelEnv``; keyword arguments as :class:`LandmarksParallelEnv`."""
    return LandmarksParallelEnv(layout, **kwargs)


def env(layout: str | Layout = "landmarks3", **kwargs):
    """The same environment through PettingZoo's AEC API (``parallel_to_aec``)."""
    return parallel_to_aec(parallel_env(layout, **kwargs))
