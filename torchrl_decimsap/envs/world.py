"""The batched pymunk world of Cooperative Landmarks (SPEC.md section 2, "Actions and physics").

``B`` worlds live side by side in a few pymunk spaces ("chunks" of :data:`CHUNK_WORLDS` worlds each), world
``b`` shifted by ``(b % chunk_size) * WORLD_SPACING`` along x inside its chunk, so that a handful of
``space.step`` calls advance them all: the Python cost of a step is paid once per chunk, not once per world.
Worlds are far enough apart that nothing in one can reach another. Body state goes in and out through
``pymunk.batch`` in one call each way per chunk; touches are recorded by sensor callbacks, which only fire when a
contact starts or ends.

Why chunks: pymunk's broad phase (Chipmunk's bounding-box trees) never rebalances, and shapes added in x order
along a line of worlds make it a chain, so one space holding thousands of worlds costs O(B) per query and
O(B^2) per step and to build. Each chunk holds few enough worlds, added in bit-reversed order (which keeps its
trees balanced), that its cost stays linear. Building also turns Python's cyclic garbage collector off: the tens
of thousands of pymunk objects would otherwise trigger collections whose cost grows with everything allocated.

Physics, as measured on the authors' environment:
- one env step is 10 sub-steps of ``dt = 0.1`` in a space with damping 0.9 and no gravity;
- the force (value x 100 along the heading) acts during the first sub-step only (pymunk clears forces after
  each sub-step), so each step adds exactly 1 to the speed along the heading;
- the angular velocity is *set* to value x 0.3 at the start of each step, then damps;
- an agent touches landmark k on a step when its circle comes within ``TOUCH_MARGIN`` (2.5 px) of the box at
  any of the step's 10 collision checks.

Actions are one categorical of 9 per agent: ``action = 3 * force_index + turn_index`` with indices 0, 1, 2
meaning -1, 0, +1 (:mod:`.actions`); :data:`~.actions.NULL_ACTION` (4) does nothing. The chunks' spaces and
their building: :mod:`.chunks`.

A :class:`LandmarksWorld` can be pickled and deep-copied (:mod:`.world_state`).
"""

from __future__ import annotations


import numpy as np
import pymunk
import pymunk.batch as pmbatch
import torch

from .layouts import (
    AGENT_MASS,
    AGENT_RADIUS,
    ELASTICITY,
    FRICTION,
    TOUCH_MARGIN,
    WALL_THICKNESS,
    Layout,
)
from .actions import N_ACTIONS, NULL_ACTION, decode_action, encode_action  # noqa: F401 (re-exported)
from .chunks import _AGENT_TYPE, _CONTROL_FIELDS, _SENSOR_TYPE, _STATE_FIELDS, Chunk, bit_reversed, gc_paused
from .geometry import entity_boxes
from .placement import Placement

SUBSTEPS = 10
DT = 0.1
DAMPING = 0.9
FORCE_SCALE = 100.0
TURN_SCALE = 0.3
WORLD_SPACING = 1000.0

CHUNK_WORLDS = 128
"""Worlds per pymunk space (the last chunk holds the rest)."""

class LandmarksWorld(Placement):
    """``num_worlds`` copies of a layout with ``n_agents`` agents each, stepped together.

    State is exposed as float64 torch tensors in each world's own coordinates: :attr:`positions`
    ``[B, N, 2]``, :attr:`headings` ``[B, N]``, :attr:`velocities` ``[B, N, 2]``.

    ``chunk_size`` is the number of worlds per pymunk space (default :data:`CHUNK_WORLDS`); it changes the
    cost, not the physics. :attr:`spaces` lists the spaces, world ``b`` lives in ``spaces[b // chunk_size]``.
    """

    def __init__(self, layout: Layout, num_worlds: int, n_agents: int, chunk_size: int | None = None):
        if num_worlds < 1:
            raise ValueError(f"num_worlds must be >= 1, got {num_worlds}")
        if n_agents < 1:
            raise ValueError(f"n_agents must be >= 1, got {n_agents}")
        chunk_size = CHUNK_WORLDS if chunk_size is None else chunk_size
        if not isinstance(chunk_size, int) or chunk_size < 1:
            raise ValueError(f"chunk_size must be an integer >= 1, got {chunk_size!r}")
        self._build(layout, num_worlds, n_agents, chunk_size)

    # ----------------------------------------------------------------------------------------- building
    def _build(self, layout: Layout, num_worlds: int, n_agents: int, chunk_size: int) -> None:
        self.layout, self.num_worlds, self.n_agents = layout, num_worlds, n_agents
        self.chunk_size = chunk_size
        self.n_landmarks = layout.n_landmarks
        self.boxes = entity_boxes(layout, dtype=torch.float64)
        self._landmark_boxes = self.boxes[4:]
        self._self_pairs = torch.eye(n_agents, dtype=torch.float64) * 1e9  # for Placement's overlap test
        # each world's x shift inside its own space
        self._offsets = (torch.arange(num_worlds) % chunk_size).to(torch.float64) * WORLD_SPACING
        self._offset_xy = torch.stack([self._offsets, torch.zeros_like(self._offsets)], -1)[:, None]
        self._offset_list = self._offsets.tolist()
        self._walls = [tuple(map(float, w)) for w in layout.walls]
        self._landmark_bounds = [tuple(map(float, lm.bounds)) for lm in layout.landmarks]
        self._bodies: list[pymunk.Body] = [None] * (num_worlds * n_agents)  # flat order b * N + n
        self._agent_of_shape: dict[pymunk.Shape, int] = {}
        self._landmark_of_shape: dict[pymunk.Shape, int] = {}
        self._chunks: list[Chunk] = []
        with gc_paused():
            for start in range(0, num_worlds, chunk_size):
                chunk = Chunk(start, min(start + chunk_size, num_worlds), DAMPING)
                for local in bit_reversed(chunk.stop - start):
                    self._build_world(chunk, start + local)
                chunk.space.on_collision(_AGENT_TYPE, _SENSOR_TYPE, begin=self._on_begin, separate=self._on_separate)
                self._chunks.append(chunk)
        for chunk in self._chunks:
            order = self._native_order(chunk)
            chunk.agent_rows = np.flatnonzero(order >= 0)  # records that are agents
            chunk.agent_flat = order[chunk.agent_rows]  # ... and which agent each is
            chunk.control = np.zeros((len(order), 3), dtype=np.float64)
        self._in_contact = np.zeros((num_worlds * n_agents, self.n_landmarks), dtype=np.int16)
        self._touched = np.zeros((num_worlds * n_agents, self.n_landmarks), dtype=bool)
        self._substep = 0
        self.positions = torch.zeros(num_worlds, n_agents, 2, dtype=torch.float64)
        self.headings = torch.zeros(num_worlds, n_agents, dtype=torch.float64)
        self.velocities = torch.zeros(num_worlds, n_agents, 2, dtype=torch.float64)

    @property
    def spaces(self) -> list[pymunk.Space]:
        """The pymunk spaces, one per chunk of ``chunk_size`` worlds."""
        return [chunk.space for chunk in self._chunks]

    def _build_world(self, chunk: Chunk, b: int) -> None:
        space, ox = chunk.space, self._offset_list[b]
        static = space.static_body
        for bounds in self._walls:
            self._add_box(chunk, static, ox, bounds)
        for k, bounds in enumerate(self._landmark_bounds):
            self._add_box(chunk, static, ox, bounds)
            sensor = self._add_box(chunk, static, ox, bounds, radius=TOUCH_MARGIN)
            sensor.sensor = True
            sensor.collision_type = _SENSOR_TYPE
            self._landmark_of_shape[sensor] = k
        moment = 0.5 * AGENT_MASS * AGENT_RADIUS**2
        for n in range(self.n_agents):
            body = pymunk.Body(AGENT_MASS, moment)
            circle = pymunk.Circle(body, AGENT_RADIUS)
            circle.elasticity, circle.friction = ELASTICITY, FRICTION
            circle.collision_type = _AGENT_TYPE
            space.add(body, circle)
            chunk.shapes.append(circle)
            i = b * self.n_agents + n
            self._agent_of_shape[circle] = i
            self._bodies[i] = body
            body.position = (ox - WORLD_SPACING / 2, -WALL_THICKNESS * 10)  # parked until reset

    @staticmethod
    def _add_box(chunk: Chunk, body, ox, bounds, radius: float = 0.0) -> pymunk.Poly:
        x0, y0, x1, y1 = bounds
        verts = [(ox + x0, y0), (ox + x1, y0), (ox + x1, y1), (ox + x0, y1)]
        shape = pymunk.Poly(body, verts, radius=radius)
        shape.elasticity, shape.friction = ELASTICITY, FRICTION
        chunk.space.add(shape)
        chunk.shapes.append(shape)
        return shape

    def _native_order(self, chunk: Chunk) -> np.ndarray:
        """For each record of ``pymunk.batch`` in ``chunk``, the flat agent index ``b * N + n`` of its body.

        The space's static body (which holds walls and landmarks) also has a record; it gets -1.
        """
        buf = pmbatch.Buffer()
        pmbatch.get_space_bodies(chunk.space, pmbatch.BodyFields.BODY_ID, buf)
        ids = np.frombuffer(buf.int_buf(), dtype=np.uintp)
        lo, hi = chunk.start * self.n_agents, chunk.stop * self.n_agents
        flat = {self._bodies[i].id: i for i in range(lo, hi)}
        order = np.array([flat.get(int(i), -1) for i in ids], dtype=np.int64)
        if sorted(order[order >= 0].tolist()) != list(range(lo, hi)):
            raise RuntimeError("pymunk.batch did not report every agent body once")
        return order

    # -------------------------------------------------------------------------------------- callbacks
    def _pair(self, arbiter) -> tuple[int, int]:
        a, s = arbiter.shapes
        return self._agent_of_shape[a], self._landmark_of_shape[s]

    def _on_begin(self, arbiter, space, data) -> None:
        i, k = self._pair(arbiter)
        self._in_contact[i, k] += 1
        self._touched[i, k] = True

    def _on_separate(self, arbiter, space, data) -> None:
        i, k = self._pair(arbiter)
        self._in_contact[i, k] -= 1
        # Separating at the first check means the last overlap was at the previous step's final check.
        if self._substep > 0:
            self._touched[i, k] = True

    # ------------------------------------------------------------------------------------------ reset
    def reset(self, env_ids: torch.Tensor, positions: torch.Tensor, headings: torch.Tensor) -> None:
        """Place the agents of worlds ``env_ids`` at rest at the given poses (world coordinates)."""
        ids = env_ids.tolist()
        pos, head = positions.tolist(), headings.tolist()
        for r, b in enumerate(ids):
            ox = self._offset_list[b]
            for n in range(self.n_agents):
                body = self._bodies[b * self.n_agents + n]
                body.position = (ox + pos[r][n][0], pos[r][n][1])
                body.angle = head[r][n]
                body.velocity = (0.0, 0.0)
                body.angular_velocity = 0.0
                body.force = (0.0, 0.0)
        self.positions[env_ids] = positions.to(torch.float64)
        self.headings[env_ids] = headings.to(torch.float64)
        self.velocities[env_ids] = 0.0

    # ------------------------------------------------------------------------------------------- step
    def step(self, actions: torch.Tensor) -> torch.Tensor:
        """Advance every world by one env step. ``actions`` is ``[B, N]`` long; returns touches ``[B, N, L]``."""
        flat = actions.reshape(-1).numpy()
        force = (flat // 3 - 1) * FORCE_SCALE
        heading = self.headings.reshape(-1).numpy()
        control = np.empty((flat.shape[0], 3), dtype=np.float64)  # [B * N]: angular velocity, force x, force y
        control[:, 0] = (flat % 3 - 1) * TURN_SCALE
        control[:, 1] = force * np.cos(heading)
        control[:, 2] = force * np.sin(heading)
        self._touched[:] = False
        for chunk in self._chunks:
            chunk.control[chunk.agent_rows] = control[chunk.agent_flat]
            chunk.control_buf.set_float_buf(chunk.control)
            pmbatch.set_space_bodies(chunk.space, _CONTROL_FIELDS, chunk.control_buf)
            for j in range(SUBSTEPS):
                self._substep = j
                chunk.space.step(DT)
        self._touched |= self._in_contact > 0
        self._read_state()
        return torch.from_numpy(self._touched.reshape(self.num_worlds, self.n_agents, self.n_landmarks).copy())

    def _read_state(self) -> None:
        state = np.empty((self.num_worlds * self.n_agents, 5), dtype=np.float64)
        for chunk in self._chunks:
            chunk.state_buf.clear()
            pmbatch.get_space_bodies(chunk.space, _STATE_FIELDS, chunk.state_buf)
            rec = np.frombuffer(chunk.state_buf.float_buf(), dtype=np.float64).reshape(-1, 5)
            state[chunk.agent_flat] = rec[chunk.agent_rows]
        state = torch.from_numpy(state).view(self.num_worlds, self.n_agents, 5)
        self.headings = state[..., 0].clone()
        self.positions = state[..., 1:3] - self._offset_xy
        self.velocities = state[..., 3:5].clone()

    # --------------------------------------------------------------------------------------- pickling
    def __getstate__(self) -> dict:
        """Everything that decides the next steps, without pymunk objects (:mod:`.world_state`).

        Saving also *re-seats* this world: its spaces are rebuilt from the state just saved, exactly as a copy
        builds its own, so that the original and its copies continue bit for bit alike (see
        :func:`.world_state.save_state`). What the world exposes (poses, velocities, touches) does not change.
        """
        from .world_state import load_state, save_state

        state = save_state(self)
        load_state(self, state)
        return state

    def __setstate__(self, state: dict) -> None:
        from .world_state import load_state

        load_state(self, state)

