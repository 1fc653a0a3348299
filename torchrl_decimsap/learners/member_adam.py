"""Adam and gradient clipping per population member (:mod:`torchrl_decimsap.population`).

A population's weights are stacked: every parameter is ``[P, ...]``, row p belonging to member p
(:class:`~.population_mlp.PopulationMLP`). One ``torch.optim.Adam`` over the stacked tensors would be wrong twice:
a member that played no step of a minibatch has a zero gradient, yet Adam's momentum would still move it, and its
step count (hence the bias correction) would advance; and one clipping norm over all members would let one
member's large gradient shrink everyone's step. :class:`MemberAdam` keeps Adam's state per member (moments per
row, a step count per member), updates only the rows of the members it is told played, with
``torch.optim.Adam``'s arithmetic for each row (bitwise: ``tests/test_population.py``); :func:`clip_grad_norm_per_member` clips each member's gradient
(actor and critic together) to its own norm, as ``torch.nn.utils.clip_grad_norm_`` clips one network's.
"""

from __future__ import annotations

import torch


class MemberAdam(torch.optim.Optimizer):
    """Adam over parameters stacked ``[P, ...]`` by member; :meth:`step` takes ``played [P]`` (bool): only those
    members' rows, moments and step counts change. ``state_dict`` / ``load_state_dict`` are torch's."""

    def __init__(self, params, n_members: int, lr: float = 1e-3, betas=(0.9, 0.999), eps: float = 1e-8):
        super().__init__(params, {"lr": lr, "betas": betas, "eps": eps})
        self.n_members = int(n_members)
        for group in self.param_groups:
            for p in group["params"]:
                if p.ndim == 0 or p.shape[0] != self.n_members:
                    raise ValueError(f"MemberAdam: a parameter of shape {tuple(p.shape)} is not stacked over "
                                     f"{self.n_members} members (its first dim must be the member)")

    @torch.no_grad()
    def step(self, played: torch.Tensor | None = None) -> None:
        """One Adam step for the members in ``played`` (``None``: all)."""
        played = torch.ones(self.n_members, dtype=torch.bool) if played is None else played.bool().cpu()
        rows = played.nonzero().squeeze(-1)
        if rows.numel() == 0:
            return
        for group in self.param_groups:
            beta1, beta2 = group["betas"]
            for p in group["params"]:
                if p.grad is None:
                    continue
                state = self.state[p]
                if not state:
                    state["step"] = torch.zeros(self.n_members, dtype=torch.float32)
                    state["exp_avg"] = torch.zeros_like(p)
                    state["exp_avg_sq"] = torch.zeros_like(p)
                state["step"][rows] += 1
                steps = state["step"][rows]
                for count in steps.unique().tolist():  # members at the same step count share Adam's scalars
                    index = rows[steps == count].to(p.device)
                    self._adam_rows(p, state, index, count, group["lr"], beta1, beta2, group["eps"])

    @staticmethod
    def _adam_rows(p, state, index, step: float, lr: float, beta1: float, beta2: float, eps: float) -> None:
        """``torch.optim.Adam``'s single-tensor update, op for op, on rows ``index`` of ``p`` (all at ``step``)."""
        grad = p.grad.index_select(0, index)
        exp_avg = state["exp_avg"].index_select(0, index).lerp_(grad, 1 - beta1)
        exp_avg_sq = state["exp_avg_sq"].index_select(0, index).mul_(beta2).addcmul_(grad, grad, value=1 - beta2)
        state["exp_avg"].index_copy_(0, index, exp_avg)
        state["exp_avg_sq"].index_copy_(0, index, exp_avg_sq)
        step_size = lr / (1 - beta1 ** step)
        denom = (exp_avg_sq.sqrt() / (1 - beta2 ** step) ** 0.5).add_(eps)
        p.index_copy_(0, index, p.index_select(0, index).addcdiv_(exp_avg, denom, value=-step_size))


@torch.no_grad()
def clip_grad_norm_per_member(parameters, max_norm: float, n_members: int) -> torch.Tensor:
    """Scale each member's gradient (its rows of every stacked parameter) to a norm of at most ``max_norm``;
    returns the members' norms before clipping ``[P]``."""
    grads = [p.grad for p in parameters if p.grad is not None]
    if not grads:
        return torch.zeros(n_members)
    norms = torch.stack([g.reshape(n_members, -1).pow(2).sum(-1) for g in grads]).sum(0).sqrt()
    coef = (max_norm / (norms + 1e-6)).clamp(max=1.0)
    for g in grads:
        g.mul_(coef.to(g.device).view(-1, *[1] * (g.ndim - 1)))
    return norms


__all__ = ["MemberAdam", "clip_grad_norm_per_member"]
