"""Where agents may start (SPEC.md section 2, "Episodes"): spawn draws and the check of given placements.

A mixin of :class:`~.world.LandmarksWorld`: it needs the world's ``layout``, ``n_agents``, ``num_worlds``,
``_landmark_boxes`` and ``_self_pairs`` (``eye(N) * 1e9``, float64).
"""

from __future__ import annotations

import math

import torch

from .geometry import box_gaps
from .layouts import AGENT_RADIUS, SPAWN_RANGE, TOUCH_MARGIN, WALL_THICKNESS


class Placement:
    def sample_spawn(self, count: int, generator: torch.Generator | None = None):
        """Uniform poses for ``count`` worlds, resampled until no agent touches a landmark or another agent.

        Returns positions ``[count, N, 2]`` and headings ``[count, N]`` (float64).
        """
        pos, heading = self._draw_poses(count, generator)
        bad = self._spawn_blocked(pos)
        if not bad.any():  # the usual case: every world placed at the first draw
            return pos, heading
        todo = bad.nonzero().squeeze(-1)
        for _ in range(10_000 - 1):
            cand, cand_heading = self._draw_poses(todo.numel(), generator)
            pos[todo], heading[todo] = cand, cand_heading
            todo = todo[self._spawn_blocked(cand)]
            if todo.numel() == 0:
                return pos, heading
        raise RuntimeError(
            f"could not place {self.n_agents} agents in layout {self.layout.name!r} without touching landmarks or each "
            f"other after 10000 tries; the spawn area {SPAWN_RANGE} is too crowded"
        )

    def _draw_poses(self, count: int, generator: torch.Generator | None):
        """Uniform positions ``[count, N, 2]`` in the spawn area and headings ``[count, N]`` (float64)."""
        lo, hi = SPAWN_RANGE
        n = self.n_agents
        pos = lo + (hi - lo) * torch.rand(count, n, 2, generator=generator, dtype=torch.float64)
        heading = (torch.rand(count, n, generator=generator, dtype=torch.float64) * 2 - 1) * math.pi
        return pos, heading

    def _gaps_and_overlaps(self, positions: torch.Tensor):
        gaps = box_gaps(positions, self._landmark_boxes) - AGENT_RADIUS  # [R, N, L]
        centre = (positions.unsqueeze(-2) - positions.unsqueeze(-3)).norm(dim=-1)  # [R, N, N]
        self_pairs = self._self_pairs  # an agent does not overlap itself
        if self_pairs.dtype != centre.dtype:
            self_pairs = torch.eye(self.n_agents, dtype=centre.dtype) * 1e9
        centre = centre + self_pairs
        return gaps, (centre < 2 * AGENT_RADIUS).flatten(-2).any(-1)

    def spawn_valid(self, positions: torch.Tensor) -> torch.Tensor:
        """``[R]`` bool: no agent within the touch margin of a landmark, no two agents overlapping."""
        return ~self._spawn_blocked(positions)

    def _spawn_blocked(self, positions: torch.Tensor) -> torch.Tensor:
        """``[R]`` bool: some agent within the touch margin of a landmark, or two agents overlapping."""
        gaps, overlap_agents = self._gaps_and_overlaps(positions)
        return (gaps <= TOUCH_MARGIN).flatten(-2).any(-1) | overlap_agents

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
