"""Populations: members and slots (paper Algorithm 1, "a population P = [n_1, ..., N]").

A *member* is a learner (policy, critic, goal sampler and, for gcg, a matrix); a *slot* is a place in the arena.
The env and the transforms stay in slots (``env.n_agents`` of them); for every episode of every world the
coordinator draws which members play the slots (:class:`MemberDraw`) and writes them as ``("agents", "member")``
(``[B, N]`` long); the networks route each slot's rows to its member's weights
(:class:`~torchrl_decimsap.learners.population_mlp.PopulationMLP`) and the learner updates every member from the
steps it played (:class:`~torchrl_decimsap.learners.member_adam.MemberAdam`).

With ``population=null`` (the default) none of this runs: the members are the slots, in order, and no draw uses
randomness, so a run is bit-identical to one without population support.
"""

from __future__ import annotations

import itertools

import torch


class MemberDraw:
    """Draws, per episode, a group of ``n_slots`` distinct members out of ``n_members``, uniformly: every ordered
    group (member of slot 0, of slot 1, ...) has probability ``(P - N)! / P!``.

    ``uniform=False``: the first ``n_slots`` members in their slots, every episode, with no randomness (what
    ``population=null`` means; tests use it to compare the population code path with the default one).
    """

    def __init__(self, n_members: int, n_slots: int, uniform: bool = True):
        if n_slots < 1 or n_members < n_slots:
            raise ValueError(f"a population of {n_members} members cannot fill {n_slots} slots with distinct "
                             f"members; allowed: population >= env.n_agents = {n_slots}")
        self.n_members, self.n_slots, self.uniform = int(n_members), int(n_slots), uniform

    def __call__(self, count: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """``[count, n_slots]`` long: the members playing each slot of ``count`` new episodes."""
        if not self.uniform:
            device = None if generator is None else generator.device
            return torch.arange(self.n_slots, device=device).expand(count, self.n_slots).clone()
        # a uniform random permutation per episode (argsort of iid uniforms), its first n_slots entries
        keys = torch.rand(count, self.n_members, generator=generator,
                          device=None if generator is None else generator.device)
        return keys.argsort(-1)[:, : self.n_slots].contiguous()


class FixedGroup(MemberDraw):
    """The same ``members`` (one per slot, distinct, below ``n_members``) in every episode: to record or inspect
    one group of a trained population (:mod:`torchrl_decimsap.training.record`)."""

    def __init__(self, n_members: int, members):
        members = [int(m) for m in members]
        super().__init__(n_members, len(members))
        if len(set(members)) != len(members) or not all(0 <= m < n_members for m in members):
            raise ValueError(f"members {members} must be distinct members of the population, in [0, {n_members})")
        self.members = torch.tensor(members)

    def __call__(self, count: int, generator: torch.Generator | None = None) -> torch.Tensor:
        device = None if generator is None else generator.device
        return self.members.to(device).expand(count, self.n_slots).clone()


def ordered_groups(n_members: int, n_slots: int, cap: int, generator: torch.Generator | None = None) -> torch.Tensor:
    """``[K, n_slots]``: the groups an evaluation plays. All ordered groups of distinct members (in lexicographic
    order) when there are at most ``cap`` of them, else ``cap`` of them drawn without replacement with
    ``generator`` and sorted (a fixed sample for a fixed generator seed)."""
    groups = torch.tensor(list(itertools.permutations(range(n_members), n_slots)), dtype=torch.long)
    if len(groups) <= cap:
        return groups
    pick = torch.randperm(len(groups), generator=generator)[:cap].sort().values
    return groups[pick]


def group_name(group) -> str:
    """``"3-0"``: the members of slot 0, slot 1, ... of a group, as metric keys name it."""
    return "-".join(str(int(m)) for m in group)


__all__ = ["FixedGroup", "MemberDraw", "group_name", "ordered_groups"]
