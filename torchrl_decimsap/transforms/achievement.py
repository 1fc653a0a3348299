"""``PositionsToAchievement``: the achievement signal from positions, for worlds without touches (docs/YOUR_ENV.md).

The goal layer reads one boolean ``[*batch, N, L]`` (:mod:`.contract`). Cooperative Landmarks reports it as
``touches``; any other world can compute it here from where its agents are: agent n *reaches* target l when

- ``radius`` (a number, or one per target): its position lies within that distance of the target's centre; or
- ``half_size`` (``[D]`` or ``[L, D]``, with ``margin``): it lies inside the target's axis-aligned box grown by
  ``margin`` on every side.

Positions come from a key (``positions_key``, ``[*batch, N, D]``) or a slice of one (``positions_slice``, e.g. the
first two numbers of VMAS's and MPE's observation). Targets are fixed (``targets``: ``[L, D]`` numbers) or read at
every step from a key (``targets_key``: ``[*batch, L * D]``, ``[*batch, N, L * D]``, or its ``targets_slice``, reshaped
to ``[L, D]``), because MPE and VMAS redraw their landmarks at every reset. ``relative=True``: the targets are
given relative to each agent (MPE's and VMAS's observations hold ``landmark - agent``), so no position is needed.

Example, the paper's goals on VMAS's ``simple_spread`` with 2 agents (observation: position, velocity, then its 2
landmarks relative to the agent, then the other agent)::

    env = TransformedEnv(VmasEnv("simple_spread", num_envs=64, n_agents=2),
                         Compose(StepCounter(100), PositionsToAchievement(targets_key=("agents", "observation"),
                                 targets_slice=(4, 8), relative=True, radius=0.1)))
    env = goal_env(env, "gcg", null_action=0)

or fixed targets, read against the agent's position (the first two numbers): ``PositionsToAchievement([[-0.5,
-0.5], [0.5, -0.5], [0.0, 0.5]], radius=0.2)`` (:mod:`torchrl_decimsap.envs.vmas_targets`).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Binary, Composite
from torchrl.envs.transforms import Transform

from .. import keys


class PositionsToAchievement(Transform):
    """Writes ``out_key`` (default ``(group, "touches")``), bool ``[*batch, N, L]``: agent n reaches target l.

    Args:
        targets: fixed target centres ``[L, D]``; or ``None`` with ``targets_key``.
        targets_key, targets_slice: read the centres at every step from this key (``[*batch, L*D]`` shared by the
            group, or ``[*batch, N, L*D]`` per agent), optionally from ``[start, stop)`` of its last dimension.
        n_targets: L when the targets are read from a key (default: the slice's width / D, D = 2).
        positions_key, positions_slice: the agents' positions ``[*batch, N, D]`` (default: the first ``D`` numbers
            of ``(group, "observation")``). Not read with ``relative=True``.
        relative: the targets are relative to each agent (``target - agent``).
        radius: reach = within this distance of the centre (a number or ``[L]``).
        half_size, margin: reach = inside the box ``centre +- (half_size + margin)`` (``half_size``: ``[D]`` or
            ``[L, D]``).
        dim: D, the space's dimension (default 2).
        group: the agent group (default ``"agents"``).
    """

    def __init__(self, targets=None, *, targets_key=None, targets_slice=None, n_targets: int | None = None,
                 positions_key=None, positions_slice=None, relative: bool = False, radius=None, half_size=None,
                 margin: float = 0.0, dim: int = 2, group: str = keys.AGENTS, out_key=None):
        super().__init__(in_keys=[], out_keys=[])
        if (targets is None) == (targets_key is None):
            raise ValueError("give the targets as fixed centres (targets=[[x, y], ...]) or as a key read at every "
                             "step (targets_key=...), one of the two")
        if (radius is None) == (half_size is None):
            raise ValueError("give the reach as radius=<distance> or as half_size=<box half extents> (+ margin), one "
                             "of the two")
        if relative and targets_key is None:
            raise ValueError("relative=True reads targets relative to each agent from targets_key; fixed targets "
                             "are absolute positions")
        self.dim, self.group, self.relative, self.margin = int(dim), group, bool(relative), float(margin)
        self.out_key = (group, "touches") if out_key is None else out_key
        self.targets_key = _key(targets_key)
        self.targets_slice = None if targets_slice is None else tuple(int(v) for v in targets_slice)
        self.positions_key = (group, "observation") if positions_key is None else _key(positions_key)
        self.positions_slice = (0, self.dim) if positions_slice is None and positions_key is None else (
            None if positions_slice is None else tuple(int(v) for v in positions_slice))
        if targets is not None:
            centres = torch.as_tensor(targets, dtype=torch.float32)
            if centres.ndim != 2 or centres.shape[-1] != self.dim:
                raise ValueError(f"targets must be [L, D={self.dim}] centres, got shape {tuple(centres.shape)}")
            n = centres.shape[0]
        else:
            centres = None
            width = None if self.targets_slice is None else self.targets_slice[1] - self.targets_slice[0]
            n = n_targets if n_targets is not None else (None if width is None else width // self.dim)
            if width is not None and (width % self.dim or (n_targets is not None and width != n_targets * self.dim)):
                raise ValueError(f"targets_slice {self.targets_slice} holds {width} numbers; it must hold L * D = "
                                 f"{n_targets or 'L'} * {self.dim}")
        self.n_targets = n
        self.register_buffer("centres", centres if centres is not None else torch.zeros(0, self.dim))
        reach = torch.as_tensor(radius if radius is not None else half_size, dtype=torch.float32)
        self.shape_kind = "radius" if radius is not None else "box"
        if (reach < 0).any():
            raise ValueError(f"{self.shape_kind} must be >= 0, got {reach.tolist()}")
        self.register_buffer("reach", reach)

    # ------------------------------------------------------------------------------------------- specs
    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        group = observation_spec[self.group] if self.group in observation_spec.keys() else None
        if group is None:
            raise ValueError(f"PositionsToAchievement: the env has no agent group {self.group!r}; its keys: "
                             f"{list(observation_spec.keys())}")
        for key in [self.targets_key] if self.targets_key is not None else []:
            if key not in observation_spec.keys(True, True):
                raise ValueError(f"PositionsToAchievement: no targets key {key} in the env's observations "
                                 f"{sorted(str(k) for k in observation_spec.keys(True, True))}")
        if self.n_targets is None:
            self.n_targets = observation_spec[self.targets_key].shape[-1] // self.dim
        observation_spec[self.out_key] = Binary(n=self.n_targets, shape=(*group.shape, self.n_targets),
                                                dtype=torch.bool, device=group.device)
        return observation_spec

    # -------------------------------------------------------------------------------- reset and step
    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict_reset)

    def _call(self, td: TensorDictBase) -> TensorDictBase:
        group_shape = td.get(self.group).batch_size  # [*batch, N]
        centres = self._centres(td, group_shape)  # [*batch, N, L, D] (relative: target - agent)
        if self.relative:
            offset = centres
        else:
            positions = _read(td, self.positions_key, self.positions_slice)  # [*batch, N, D]
            offset = centres - positions.unsqueeze(-2)
        if self.shape_kind == "radius":
            reached = offset.norm(dim=-1) <= self.reach.to(offset.dtype)
        else:
            reached = (offset.abs() <= self.reach.to(offset.dtype) + self.margin).all(-1)
        td.set(self.out_key, reached)
        return td

    def _centres(self, td: TensorDictBase, group_shape) -> torch.Tensor:
        L, D = self.n_targets, self.dim
        if self.targets_key is None:
            return self.centres.to(td.device or self.centres.device).expand(*group_shape, L, D)
        raw = _read(td, self.targets_key, self.targets_slice)
        raw = raw.reshape(*raw.shape[:-1], L, D)
        if raw.ndim == len(group_shape) + 1:  # shared by the group: [*batch, L, D]
            raw = raw.unsqueeze(-3).expand(*group_shape, L, D)
        return raw

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._call(tensordict)


def _key(key):
    if key is None or isinstance(key, str):
        return key
    return tuple(key)


def _read(td: TensorDictBase, key, where) -> torch.Tensor:
    value = td.get(key)
    return value if where is None else value[..., where[0]:where[1]]
