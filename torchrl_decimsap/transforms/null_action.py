"""What a finished agent does: its actions after its own episode ended (SPEC.md section 2 "Episodes").

The paper's agent stays in the arena as an obstacle and does nothing: Cooperative Landmarks' null action (4: no
force, no turn) replaces its actions. Other envs name their own "do nothing" (VMAS's and MPE's discrete action 0,
a zero force for continuous actions), or have none: then ``None`` leaves the actions as the policy drew them,
and the loss mask (``(group, "mask")``) alone keeps those steps out of learning.

:class:`NullAction` turns the user's choice into the replacement for the env's action spec:

- ``Categorical`` (indices ``[..., N]`` or ``[..., N, 1]``): an index;
- ``OneHot`` (``[..., N, A]``): an index, written as its one-hot vector;
- ``Bounded`` / ``Unbounded`` (continuous ``[..., N, D]``): a value, a number or ``D`` numbers;
- ``"env"``: the env's own ``null_action`` attribute (``LandmarksEnv`` has one), else ``None``.
"""

from __future__ import annotations

import torch
from torchrl.data import Categorical, OneHot, TensorSpec

ENV = "env"


def env_attribute(env, name: str, default=None):
    """A class attribute the base env declares (``null_action``, ``zero_reward``, ``seed_bits``), through
    ``TransformedEnv``; read from the class, so a batched env's workers are never asked."""
    from torchrl.envs import TransformedEnv

    while isinstance(env, TransformedEnv):
        env = env.base_env
    return getattr(type(env), name, default)


def env_null_action(env) -> int | None:
    """The ``null_action`` the env declares, or ``None``."""
    return env_attribute(env, "null_action")


class NullAction:
    """The replacement action of a finished agent, built once from the action spec ``spec`` (``[*batch, N, ...]``).

    Raises ``ValueError`` at construction when ``value`` is not an action of ``spec``.
    """

    def __init__(self, value, spec: TensorSpec, group_shape: torch.Size):
        self.value = value
        self.kind = "none" if value is None else ("onehot" if isinstance(spec, OneHot) else
                                                  "index" if isinstance(spec, Categorical) else "value")
        self.event_ndim = len(spec.shape) - len(group_shape)
        if value is None:
            self.action = None
            return
        one = spec[(0,) * len(group_shape)] if len(group_shape) else spec  # the spec of a single agent's action
        if self.kind in ("index", "onehot"):
            n = spec.space.n
            if isinstance(value, bool) or not isinstance(value, int) or not 0 <= value < n:
                raise ValueError(f"null_action={value!r} is not an action of the env's {type(spec).__name__}({n}) "
                                 f"action spec; allowed: an integer in 0..{n - 1}, or None (the mask alone)")
            action = torch.tensor(value, dtype=torch.long, device=spec.device)
            if self.kind == "onehot":
                action = torch.nn.functional.one_hot(action, n)
            action = action.to(spec.dtype)
            action = action.reshape(one.shape) if one.shape.numel() == action.numel() else action
        else:
            action = torch.as_tensor(value, dtype=spec.dtype, device=spec.device)
            try:
                action = action.expand(one.shape).clone()
            except RuntimeError:
                raise ValueError(f"null_action={value!r} does not fit the env's continuous actions of shape "
                                 f"{tuple(one.shape)}; allowed: a number or {tuple(one.shape)} numbers, or None")
        if not one.is_in(action):
            raise ValueError(f"null_action={value!r} is outside the env's action spec {type(spec).__name__} "
                             f"(one agent's action: shape {tuple(one.shape)}"
                             f"{', bounds ' + _bounds(one) if hasattr(one.space, 'low') else ''}); allowed: an "
                             f"action inside it, or None (the mask alone)")
        self.action = action

    def apply(self, action: torch.Tensor, finished: torch.Tensor) -> torch.Tensor:
        """``action`` ``[*batch, N, ...]`` with the null action where ``finished`` ``[*batch, N]`` (no host sync)."""
        if self.action is None:
            return action
        if self.kind == "index" and self.event_ndim == 0:
            return torch.where(finished, self.action.reshape(()).to(action.dtype), action)
        mask = finished.reshape(*finished.shape, *(1,) * self.event_ndim)
        return torch.where(mask, self.action.to(action.dtype), action)


def _bounds(spec) -> str:
    return f"[{spec.space.low.min().item()}, {spec.space.high.max().item()}]"
