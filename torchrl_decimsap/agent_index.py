"""Index tables over a group's agents, shared by the world, the goal layer and the learners (plumbing)."""

from __future__ import annotations

import torch


def other_agents_index(n_agents: int, device=None) -> torch.Tensor:
    """``[N, N-1]``: for agent n, the indices of the other agents in index order."""
    idx = torch.arange(n_agents)
    others = torch.stack([torch.cat([idx[:n], idx[n + 1 :]]) for n in range(n_agents)]).reshape(n_agents, -1)
    return others if device is None else others.to(device)
