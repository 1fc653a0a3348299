"""A population's networks: one MLP per member, every slot's rows routed to its member's weights in one call.

:class:`PopulationMLP` holds the weights of all P members stacked, exactly as TorchRL's ``MultiAgentMLP`` holds
one set per agent (it is :class:`~.agent_mlp.AgentMLP` built for P "agents": the same parameters, layout and
initialisation). Its input is the arena's ``[..., N, F]`` (N slots) and ``("agents", "member")`` ``[..., N]``:
the rows are sorted by member into a padded ``[P, K, F]`` block (K: the most rows any member has), every layer is
one ``bmm`` over the members, and the outputs go back to their rows. No Python loop over worlds or members; the
padding rows are zeros whose outputs are dropped, so they add no gradient. With P = N and the slots' own members
(member n in slot n), the block is exactly the ``[N, batch, F]`` one of ``AgentMLP`` and the outputs are the same.
"""

from __future__ import annotations

import torch

from .agent_mlp import AgentMLP


def route(member: torch.Tensor, n_members: int) -> tuple[torch.Tensor, torch.Tensor, int]:
    """For rows owned by ``member [R]``: each row's position among its member's rows (in row order), and the
    most rows of any member: ``(member, position, K)``, so that ``block[member, position] = rows``."""
    member = member.reshape(-1)
    counts = torch.bincount(member, minlength=n_members)
    order = torch.argsort(member, stable=True)
    starts = counts.cumsum(0) - counts
    position = torch.empty_like(member)
    position[order] = torch.arange(member.numel(), device=member.device) - starts[member[order]]
    return member, position, int(counts.max()) if member.numel() else 0


class PopulationMLP(AgentMLP):
    """``n_members`` MLPs (``MultiAgentMLP`` parameters with ``n_agents = n_members``); ``forward(x, member)``
    evaluates row ``[..., n, :]`` of ``x [..., N, F]`` with the weights of member ``member[..., n]``."""

    def __init__(self, n_members: int, **mlp):
        super().__init__(n_agents=n_members, centralized=False, share_params=False, **mlp)
        self.n_members = n_members

    def forward(self, x: torch.Tensor, member: torch.Tensor) -> torch.Tensor:
        if member.shape != x.shape[:-1]:
            raise ValueError(f"member {tuple(member.shape)} must have the shape of the input's rows {tuple(x.shape[:-1])}")
        rows = x.reshape(-1, x.shape[-1])
        who, position, k = route(member, self.n_members)
        h = rows.new_zeros(self.n_members, k, rows.shape[-1])
        h[who, position] = rows
        h = self.stacked(h)
        return h[who, position].reshape(*x.shape[:-1], h.shape[-1])


__all__ = ["PopulationMLP", "route"]
