"""The policy's action distribution, chosen from the env's action spec (SPEC.md section 5; docs/YOUR_ENV.md).

- ``Categorical`` spec (indices, Cooperative Landmarks' 9 actions, VMAS/MPE discrete): a categorical policy over
  the spec's ``n`` actions, from logits;
- ``OneHot`` spec: the same distribution, drawing one-hot actions (TorchRL's ``OneHotCategorical``);
- ``Bounded`` continuous spec ``[..., D]``: a ``TanhNormal`` squashed into the spec's bounds, from a location and
  a scale (TorchRL's ``NormalParamExtractor``: scale = softplus, as BenchMARL's continuous policies).

The CTDE critic reads the other agents' actions: one-hot for discrete actions, the values for continuous ones
(:attr:`ActionHead.critic_width`).
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torchrl.data import Bounded, Categorical, OneHot, TensorSpec, Unbounded

from ..envs.actions import N_ACTIONS  # no physics: the world's package imports lazily

KINDS = ("categorical", "onehot", "tanh_normal")


@dataclass(frozen=True)
class ActionHead:
    """What the actor outputs for one agent: ``kind`` (:data:`KINDS`), ``n`` actions (discrete) or ``dim``
    values in ``[low, high]`` (continuous)."""

    kind: str = "categorical"
    n: int = 9
    dim: int = 1
    low: tuple = ()
    high: tuple = ()

    @property
    def discrete(self) -> bool:
        return self.kind != "tanh_normal"

    @property
    def net_outputs(self) -> int:
        """Numbers the actor's network outputs per agent: logits, or location and scale."""
        return self.n if self.discrete else 2 * self.dim

    @property
    def critic_width(self) -> int:
        """Numbers one agent's action adds to a CTDE critic's input."""
        return self.n if self.discrete else self.dim

    def critic_encoding(self, action: torch.Tensor, dtype: torch.dtype) -> torch.Tensor:
        """``[..., N, critic_width]``: one-hot of the indices (categorical), the one-hot or continuous values."""
        if self.kind == "categorical":
            return torch.nn.functional.one_hot(action.long(), self.n).to(dtype)
        return action.to(dtype)




def landmarks_head() -> ActionHead:
    """The default head: the Cooperative Landmarks world's categorical actions."""
    return ActionHead("categorical", N_ACTIONS)


def action_head(spec: TensorSpec | ActionHead | None, n_agents: int | None = None) -> ActionHead:
    """The head for one group's action spec (``[*batch, N]`` indices, ``[*batch, N, A]`` one-hot or
    ``[*batch, N, D]`` continuous); ``None``: Cooperative Landmarks' actions. ``ValueError`` for other specs."""
    if spec is None:
        return landmarks_head()
    if isinstance(spec, ActionHead):
        return spec
    if isinstance(spec, OneHot):
        return ActionHead("onehot", int(spec.space.n))
    if isinstance(spec, Categorical):
        if len(spec.shape) and n_agents is not None and spec.shape[-1] != n_agents and spec.shape[-1] != 1:
            raise ValueError(f"a categorical action spec of shape {tuple(spec.shape)}: one index per agent is "
                             f"needed (shape [*batch, N={n_agents}]); multi-dimensional discrete actions are not "
                             f"supported")
        return ActionHead("categorical", int(spec.space.n))
    if isinstance(spec, Bounded) and not spec.dtype.is_floating_point:
        raise ValueError("an integer Bounded action spec is not supported; use a Categorical spec")
    if isinstance(spec, Bounded):
        low = spec.space.low.reshape(-1, spec.shape[-1])[0]
        high = spec.space.high.reshape(-1, spec.shape[-1])[0]
        return ActionHead("tanh_normal", dim=int(spec.shape[-1]), low=tuple(low.tolist()), high=tuple(high.tolist()))
    if isinstance(spec, Unbounded):
        raise ValueError("an Unbounded continuous action spec has no bounds for a TanhNormal policy; wrap the env "
                         "so that its action spec is Bounded (e.g. TorchRL's ActionScaling / clip)")
    raise ValueError(f"action spec {type(spec).__name__} is not supported; allowed: Categorical, OneHot, Bounded")
