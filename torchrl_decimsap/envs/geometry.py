"""Vectorised geometry of the Cooperative Landmarks world: observations and gaps (SPEC.md section 2).

Everything here is pure torch over ``[B, N, ...]``; no pymunk.

Observation layout, per agent: for each entity in order (4 walls top/bottom/left/right, landmarks
``k = 0..L-1``, the other agents in index order) the distance from the agent's centre to the closest point of
the entity's solid shape divided by the room size (400), then the bearing of that point relative to the
agent's heading wrapped to ``[-pi, pi)`` and divided by pi. Values are interleaved ``[d_0, a_0, d_1, a_1, ...]``.
"""

from __future__ import annotations

import math

import torch

from ..agent_index import other_agents_index  # noqa: F401  (re-exported: the world's observation uses it)
from .layouts import AGENT_RADIUS, Layout


def entity_boxes(layout: Layout, dtype=torch.float32) -> torch.Tensor:
    """Boxes (xmin, ymin, xmax, ymax) of the walls then the landmarks, ``[4 + L, 4]``."""
    boxes = list(layout.walls) + [lm.bounds for lm in layout.landmarks]
    return torch.tensor(boxes, dtype=dtype)


def wrap_angle(angle: torch.Tensor) -> torch.Tensor:
    """Wrap to ``[-pi, pi)``."""
    return torch.remainder(angle + math.pi, 2 * math.pi) - math.pi


def box_gaps(positions: torch.Tensor, boxes: torch.Tensor) -> torch.Tensor:
    """Distance from each point to each box (0 inside), ``[..., E]`` for positions ``[..., 2]``."""
    p = positions.unsqueeze(-2)
    return (torch.clamp(p, boxes[:, :2], boxes[:, 2:]) - p).norm(dim=-1)


def observe(
    positions: torch.Tensor,
    headings: torch.Tensor,
    boxes: torch.Tensor,
    others: torch.Tensor,
    room_size: float = 400.0,
    agent_radius: float = AGENT_RADIUS,
) -> torch.Tensor:
    """The SPEC 2 observation without the goal, ``[B, N, 2 * (4 + L + N - 1)]``.

    Args:
        positions: ``[B, N, 2]`` agent centres.
        headings: ``[B, N]`` agent angles (radians, pymunk convention).
        boxes: ``[E, 4]`` from :func:`entity_boxes`.
        others: ``[N, N-1]`` from :func:`other_agents_index`.
    """
    p = positions.unsqueeze(-2)  # [B, N, 1, 2]
    # the closest point of each box, then of each other agent's centre: [B, N, E + N - 1, 2]
    closest = torch.cat([torch.clamp(p, boxes[:, :2], boxes[:, 2:]), positions[:, others]], dim=-2)
    vec = closest - p
    n_box = boxes.shape[0]
    # distances to the other agents are to their circles: minus the radius (x - 0.0 == x for the boxes)
    radius = torch.zeros(vec.shape[-2], dtype=vec.dtype, device=vec.device)
    radius[n_box:] = agent_radius
    dist = vec.norm(dim=-1) - radius
    bearing = wrap_angle(torch.atan2(vec[..., 1], vec[..., 0]) - headings.unsqueeze(-1))
    return torch.stack([dist / room_size, bearing / math.pi], dim=-1).flatten(-2)


def observation_size(n_landmarks: int, n_agents: int) -> int:
    """Length of :func:`observe`'s last dimension."""
    return 2 * (4 + n_landmarks + n_agents - 1)
