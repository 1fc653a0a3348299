"""Advantage standardisation over live steps only (SPEC.md section 5: PPO; per agent, or per population member).

PPO standardises each batch's advantages; here the masked steps after an agent's own end are left out of the mean
and the variance (TorchRL's normalisation counts them), per agent as RLlib standardises per batch, and per member
with a population (:mod:`.ppo`).
"""

from __future__ import annotations

import torch


def standardize(advantage: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Per agent (dim -2), zero mean and unit variance over the valid steps; invalid steps get 0.

    ``valid``: ``[..., N]`` (the env's mask) or ``[..., N, 1]``, broadcast to ``advantage [..., N, 1]``.

    TorchRL's own normalisation would count the masked steps too: after an agent's end its advantages are
    about 0, and counting them shifts every real advantage upward, which drives the policy's entropy down.
    """
    if valid.ndim < advantage.ndim:
        valid = valid.unsqueeze(-1)
    valid = valid.expand_as(advantage).to(advantage.dtype)
    dims = [d for d in range(advantage.ndim) if d != advantage.ndim - 2]
    count = valid.sum(dims, keepdim=True).clamp(min=1)
    mean = (advantage * valid).sum(dims, keepdim=True) / count
    var = ((advantage - mean).pow(2) * valid).sum(dims, keepdim=True) / count
    return (advantage - mean) / var.sqrt().clamp(min=1e-4) * valid


def standardize_per_member(advantage: torch.Tensor, valid: torch.Tensor, member: torch.Tensor,
                           n_members: int) -> torch.Tensor:
    """:func:`standardize` per population member instead of per slot: ``member [..., N]`` owns each slot's
    steps; every member's valid steps get zero mean and unit variance, invalid steps get 0."""
    shape = advantage.shape
    a = advantage.reshape(-1)
    v = valid.reshape(-1).to(a.dtype)
    m = member.reshape(-1)
    zeros = lambda: torch.zeros(n_members, dtype=a.dtype, device=a.device)  # noqa: E731
    count = zeros().index_add_(0, m, v).clamp(min=1)
    mean = zeros().index_add_(0, m, a * v) / count
    var = zeros().index_add_(0, m, (a - mean[m]).pow(2) * v) / count
    return ((a - mean[m]) / var[m].sqrt().clamp(min=1e-4) * v).reshape(shape)
