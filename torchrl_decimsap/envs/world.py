"""The batched pymunk world of Cooperative Landmarks (SPEC.md section 2, "Actions and physics").

``B`` worlds live side by side in **one** pymunk space, world ``b`` shifted by ``b * WORLD_SPACING`` along x,
so that one ``space.step`` advances them all: the Python cost of a step is paid once per batch, not once per
world. Worlds are far enough apart that nothing in one can reach another. Body state goes in and out through
``pymunk.batch`` in one call each way; touches are recorded by sensor callbacks, which only fire when a contact
starts or ends.

Physics, as measured on the authors' environment:
- one env step is 10 sub-steps of ``dt = 0.1`` in a space with damping 0.9 and no gravity;
- the force (value x 100 along the heading) acts during the first sub-step only (pymunk clears forces after
  each sub-step), so each step adds exactly 1 to the speed along the heading;
- the angular velocity is *set* to value x 0.3 at the start of each step, then damps;
- an agent touches landmark k on a step when its circle comes within ``TOUCH_MARGIN`` (2.5 px) of the box at
  any of the step's 10 collision checks.

Actions are one categorical of 9 per agent: ``action = 3 * force_index + turn_index`` with indices 0, 1, 2
meaning -1, 0, +1 (see :func:`encode_action`); :data:`NULL_ACTION` (4) does nothing.
"""

from __future__ import annotations

import math

import numpy as np
import pymunk
import pymunk.batch as pmbatch
import torch

from .layouts import (
    AGENT_MASS,
    AGENT_RADIUS,
    ELASTICITY,
    FRICTION,
    SPAWN_RANGE,
    TOUCH_MARGIN,
    WALL_THICKNESS,
    Layout,
)
from .geometry import box_gaps, entity_boxes

SUBSTEPS = 10
DT = 0.1
DAMPING = 0.9
FORCE_SCALE = 100.0
TURN_SCALE = 0.3
WORLD_SPACING = 1000.0
N_ACTIONS = 9
NULL_ACTION = 4

_AGENT_TYPE, _SENSOR_TYPE = 1, 2
_STATE_FIELDS = pmbatch.BodyFields.ANGLE | pmbatch.BodyFields.POSITION | pmbatch.BodyFields.VELOCITY
_CONTROL_FIELDS = pmbatch.BodyFields.ANGULAR_VELOCITY | pmbatch.BodyFields.FORCE


def encode_action(force: int | torch.Tensor, turn: int | torch.Tensor):
    """Categorical action from the two actuator values, each in {-1, 0, +1}."""
    return 3 * (force + 1) + (turn + 1)


def decode_action(action: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(force, turn) values in {-1, 0, +1} from categorical actions."""
    return action // 3 - 1, action % 3 - 1


class LandmarksWorld:
    """``num_worlds`` copies of a layout with ``n_agents`` agents each, stepped together.

    State is exposed as float64 torch tensors in each world's own coordinates: :attr:`positions`
    ``[B, N, 2]``, :attr:`headings` ``[B, N]``, :attr:`velocities` ``[B, N, 2]``.
    """

    def __init__(self, layout: Layout, num_worlds: int, n_agents: int):
        if num_worlds < 1:
            raise ValueError(f"num_worlds must be >= 1, got {num_worlds}")
        if n_agents < 1:
            raise ValueError(f"n_agents must be >= 1, got {n_agents}")
        self.layout, self.num_worlds, self.n_agents = layout, num_worlds, n_agents
        self.n_landmarks = layout.n_landmarks
        self.boxes = entity_boxes(layout, dtype=torch.float64)
        self._landmark_boxes = self.boxes[4:]
        self._offsets = torch.arange(num_worlds, dtype=torch.float64) * WORLD_SPACING
        self._offset_xy = torch.stack([self._offsets, torch.zeros_like(self._offsets)], -1)[:, None]
        self.space = pymunk.Space()
        self.space.damping = DAMPING
        self._bodies: list[pymunk.Body] = []
        self._agent_of_shape: dict[pymunk.Shape, int] = {}
        self._landmark_of_shape: dict[pymunk.Shape, int] = {}
        for b in range(num_worlds):
            self._build_world(float(self._offsets[b]))
        self._in_contact = np.zeros((num_worlds * n_agents, self.n_landmarks), dtype=np.int16)
        self._touched = np.zeros((num_worlds * n_agents, self.n_landmarks), dtype=bool)
        self._substep = 0
        self.space.on_collision(_AGENT_TYPE, _SENSOR_TYPE, begin=self._on_begin, separate=self._on_separate)
        order = self._native_order()
        self._records = len(order)
        self._agent_rows = np.flatnonzero(order >= 0)  # records that are agents
        self._agent_flat = order[self._agent_rows]  # ... and which agent each is
        self._agent_flat_t = torch.from_numpy(self._agent_flat)
        self._control = np.zeros((self._records, 3), dtype=np.float64)
        self._control_buf = pmbatch.Buffer()
        self._state_buf = pmbatch.Buffer()
        self.positions = torch.zeros(num_worlds, n_agents, 2, dtype=torch.float64)
        self.headings = torch.zeros(num_worlds, n_agents, dtype=torch.float64)
        self.velocities = torch.zeros(num_worlds, n_agents, 2, dtype=torch.float64)

    # ----------------------------------------------------------------------------------------- building
    def _build_world(self, ox: float) -> None:
        static = self.space.static_body
        for x0, y0, x1, y1 in self.layout.walls:
            self._add_box(static, ox, (x0, y0, x1, y1))
        for k, lm in enumerate(self.layout.landmarks):
            self._add_box(static, ox, lm.bounds)
            sensor = self._add_box(static, ox, lm.bounds, radius=TOUCH_MARGIN)
            sensor.sensor = True
            sensor.collision_type = _SENSOR_TYPE
            self._landmark_of_shape[sensor] = k
        moment = 0.5 * AGENT_MASS * AGENT_RADIUS**2
        for _ in range(self.n_agents):
            body = pymunk.Body(AGENT_MASS, moment)
            circle = pymunk.Circle(body, AGENT_RADIUS)
            circle.elasticity, circle.friction = ELASTICITY, FRICTION
            circle.collision_type = _AGENT_TYPE
            self.space.add(body, circle)
            self._agent_of_shape[circle] = len(self._bodies)
            self._bodies.append(body)
            body.position = (ox - WORLD_SPACING / 2, -WALL_THICKNESS * 10)  # parked until reset

    def _add_box(self, body, ox, bounds, radius: float = 0.0) -> pymunk.Poly:
        x0, y0, x1, y1 = bounds
        verts = [(ox + x0, y0), (ox + x1, y0), (ox + x1, y1), (ox + x0, y1)]
        shape = pymunk.Poly(body, verts, radius=radius)
        shape.elasticity, shape.friction = ELASTICITY, FRICTION
        self.space.add(shape)
        return shape

    def _native_order(self) -> np.ndarray:
        """For each record of ``pymunk.batch``, the flat agent index ``b * N + n`` of its body.

        The space's static body (which holds walls and landmarks) also has a record; it gets -1.
        """
        buf = pmbatch.Buffer()
        pmbatch.get_space_bodies(self.space, pmbatch.BodyFields.BODY_ID, buf)
        ids = np.frombuffer(buf.int_buf(), dtype=np.uintp)
        flat = {body.id: i for i, body in enumerate(self._bodies)}
        order = np.array([flat.get(int(i), -1) for i in ids], dtype=np.int64)
        if sorted(order[order >= 0].tolist()) != list(range(len(self._bodies))):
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
    def sample_spawn(self, count: int, generator: torch.Generator | None = None):
        """Uniform poses for ``count`` worlds, resampled until no agent touches a landmark or another agent.

        Returns positions ``[count, N, 2]`` and headings ``[count, N]`` (float64).
        """
        lo, hi = SPAWN_RANGE
        n = self.n_agents
        pos = torch.empty(count, n, 2, dtype=torch.float64)
        heading = torch.empty(count, n, dtype=torch.float64)
        todo = torch.arange(count)
        for _ in range(10_000):
            if todo.numel() == 0:
                return pos, heading
            cand = lo + (hi - lo) * torch.rand(todo.numel(), n, 2, generator=generator, dtype=torch.float64)
            pos[todo] = cand
            heading[todo] = (torch.rand(todo.numel(), n, generator=generator, dtype=torch.float64) * 2 - 1) * math.pi
            todo = todo[~self.spawn_valid(cand)]
        raise RuntimeError(
            f"could not place {n} agents in layout {self.layout.name!r} without touching landmarks or each other "
            f"after 10000 tries; the spawn area {SPAWN_RANGE} is too crowded"
        )

    def _gaps_and_overlaps(self, positions: torch.Tensor):
        gaps = box_gaps(positions, self._landmark_boxes) - AGENT_RADIUS  # [R, N, L]
        centre = (positions.unsqueeze(-2) - positions.unsqueeze(-3)).norm(dim=-1)  # [R, N, N]
        centre = centre + torch.eye(self.n_agents, dtype=centre.dtype) * 1e9
        return gaps, (centre < 2 * AGENT_RADIUS).flatten(-2).any(-1)

    def spawn_valid(self, positions: torch.Tensor) -> torch.Tensor:
        """``[R]`` bool: no agent within the touch margin of a landmark, no two agents overlapping."""
        gaps, overlap_agents = self._gaps_and_overlaps(positions)
        return ~((gaps <= TOUCH_MARGIN).flatten(-2).any(-1) | overlap_agents)

    def placement_error(self, positions: torch.Tensor, headings: torch.Tensor | None = None,
                        world_ids: torch.Tensor | None = None) -> str:
        """Why agents cannot be placed by hand at ``positions [R, N, 2]`` with ``headings [R, N]`` ("" when they can).

        Positions and headings must be finite; agents placed by hand may touch landmarks but not overlap them,
        each other or the walls. ``world_ids [R]`` names the rows' worlds in the message (default 0..R-1).
        """
        def world(r: int) -> int:
            return r if world_ids is None else int(world_ids[r])

        finite = torch.isfinite(positions).all(-1)
        if not finite.all():
            r, a = [int(v) for v in (~finite).nonzero()[0]]
            return (
                f"agent {a} of world {world(r)} at {positions[r, a].tolist()} has a non-finite position: "
                f"coordinates must be finite numbers"
            )
        if headings is not None:
            bad = ~torch.isfinite(headings)
            if bad.any():
                r, a = [int(v) for v in bad.nonzero()[0]]
                return (
                    f"agent {a} of world {world(r)} has a non-finite heading {float(headings[r, a])}: "
                    f"headings must be finite (radians)"
                )
        gaps, overlap_agents = self._gaps_and_overlaps(positions)
        inner_lo = WALL_THICKNESS / 2 + AGENT_RADIUS
        inner_hi = self.layout.room_size - WALL_THICKNESS / 2 - AGENT_RADIUS
        outside = ((positions < inner_lo) | (positions > inner_hi)).any(-1)
        if outside.any():
            r, a = [int(v) for v in outside.nonzero()[0]]
            return (
                f"agent {a} of world {world(r)} at {positions[r, a].tolist()} is outside the room: centres must lie "
                f"in [{inner_lo}, {inner_hi}] on both axes (room {self.layout.room_size}, walls, radius {AGENT_RADIUS})"
            )
        if (gaps < 0).any():
            r, a, k = [int(v) for v in (gaps < 0).nonzero()[0]]
            return (
                f"agent {a} of world {world(r)} at {positions[r, a].tolist()} overlaps landmark {k} "
                f"{self.layout.landmarks[k].bounds}; agents may touch landmarks but not overlap them"
            )
        if overlap_agents.any():
            r = int(overlap_agents.nonzero()[0, 0])
            return (
                f"agents of world {world(r)} at {positions[r].tolist()} overlap: centres must be at least "
                f"{2 * AGENT_RADIUS} apart"
            )
        return ""

    def reset(self, env_ids: torch.Tensor, positions: torch.Tensor, headings: torch.Tensor) -> None:
        """Place the agents of worlds ``env_ids`` at rest at the given poses (world coordinates)."""
        ids = env_ids.tolist()
        pos, head = positions.tolist(), headings.tolist()
        for r, b in enumerate(ids):
            ox = float(self._offsets[b])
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
        flat = actions.reshape(-1).numpy()[self._agent_flat]
        force = (flat // 3 - 1) * FORCE_SCALE
        heading = self.headings.reshape(-1).numpy()[self._agent_flat]
        rows = self._agent_rows
        self._control[rows, 0] = (flat % 3 - 1) * TURN_SCALE
        self._control[rows, 1] = force * np.cos(heading)
        self._control[rows, 2] = force * np.sin(heading)
        self._control_buf.set_float_buf(self._control)
        pmbatch.set_space_bodies(self.space, _CONTROL_FIELDS, self._control_buf)
        self._touched[:] = False
        for j in range(SUBSTEPS):
            self._substep = j
            self.space.step(DT)
        self._touched |= self._in_contact > 0
        self._read_state()
        return torch.from_numpy(self._touched.reshape(self.num_worlds, self.n_agents, self.n_landmarks).copy())

    def _read_state(self) -> None:
        self._state_buf.clear()
        pmbatch.get_space_bodies(self.space, _STATE_FIELDS, self._state_buf)
        rec = np.frombuffer(self._state_buf.float_buf(), dtype=np.float64).reshape(-1, 5)[self._agent_rows]
        state = torch.empty(rec.shape, dtype=torch.float64)
        state[self._agent_flat_t] = torch.from_numpy(rec)
        state = state.view(self.num_worlds, self.n_agents, 5)
        self.headings = state[..., 0].clone()
        self.positions = state[..., 1:3] - self._offset_xy
        self.velocities = state[..., 3:5].clone()
