"""``FixedMembers``: which population members play the slots of each world, fixed per world.

The evaluations (:mod:`torchrl_decimsap.training.evaluation`) and recorded episodes of a population run play given
groups of members, not drawn ones: this transform writes ``("agents", "member")`` ``[B, N]`` from a fixed
per-world table at every reset and step, so that the population's networks
(:class:`~torchrl_decimsap.learners.population_mlp.PopulationMLP`) route each slot to its member. In training the
coordinator draws and writes the members instead (:class:`~.coordinator.GoalCoordinator`).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from torchrl.data import Categorical, Composite
from torchrl.envs.transforms import Transform

from .. import keys


class FixedMembers(Transform):
    """Writes ``members`` (``[B, N]`` long, values below ``n_members``) as ``("agents", "member")``."""

    def __init__(self, members: torch.Tensor, n_members: int):
        super().__init__(in_keys=[], out_keys=[])
        members = torch.as_tensor(members, dtype=torch.long)
        if members.ndim != 2 or members.numel() == 0 or int(members.min()) < 0 or int(members.max()) >= n_members:
            raise ValueError(f"members must be a [worlds, agents] table of members in [0, {n_members}), got "
                             f"shape {tuple(members.shape)}")
        if (members.sort(-1).values.diff(dim=-1) == 0).any():
            raise ValueError("a world's slots must be played by distinct members")
        self.n_members = int(n_members)
        self.register_buffer("members", members.clone())

    def transform_observation_spec(self, observation_spec: Composite) -> Composite:
        agents = observation_spec[keys.AGENTS]
        if tuple(agents.shape) != tuple(self.members.shape):
            raise ValueError(f"members for {tuple(self.members.shape)} [worlds, agents], env has {tuple(agents.shape)}")
        agents["member"] = Categorical(self.n_members, shape=agents.shape, device=agents.device)
        return observation_spec

    def _reset(self, tensordict: TensorDictBase, tensordict_reset: TensorDictBase) -> TensorDictBase:
        return self._write(tensordict_reset)

    def _step(self, tensordict: TensorDictBase, next_tensordict: TensorDictBase) -> TensorDictBase:
        return self._write(next_tensordict)

    def _write(self, td: TensorDictBase) -> TensorDictBase:
        td.set(keys.MEMBER, self.members.clone().to(td.get(keys.OBSERVATION).device))
        return td

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        raise RuntimeError("FixedMembers writes per-world state; use it inside a TransformedEnv")
