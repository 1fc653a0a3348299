"""The goal space of Dec-IMSAP on Cooperative Landmarks (SPEC.md section 3), pure torch, batched.

A goal is a multi-hot vector over the L landmarks. Goal order, used everywhere (evaluation loops, matrix rows,
metric names): goals by size, and within a size in lexicographic order of their landmarks, so the one-hots
come first in landmark order, then the pairs (0,1), (0,2), ..., (L-2, L-1), then triples if asked for.
A goal of one landmark is *individual*; a goal of several is *cooperative*.

Achievement: every landmark of the goal is touched on the same step, each by a different agent (for a goal of
``s`` landmarks, ``s`` distinct agents; in the paper's layouts no agent can touch two landmarks at once, so
this is "all its landmarks touched"). An individual goal is achieved when any agent touches its landmark.
Reward: 1 for a cooperative goal, ``1 / beta`` for an individual one.

**Achievement rules** (a seam): ``rule`` replaces "k distinct agents on the goal's k targets" by any
predicate of the goals on the achievement signal (``touches``, or any boolean ``[..., N, L]`` an env reports:
:mod:`torchrl_decimsap.transforms.achievement`). A rule is a function ``rule(signal [..., N, L], space) ->
[..., G]`` bool, one column per goal of ``space.goals`` (use ``space.goals`` ``[G, L]`` and the signal's device),
defined at module level so that it pickles to collection workers; :mod:`torchrl_decimsap.achievement_rules` has
the default and an example (``every_agent_on_goal``: a goal is achieved when the whole group is on it).

Indices (``goal_index``) always refer to the goals of the chosen *goal set* (all, cooperative, individual), in
goal order: with ``goal_set="cooperative"`` index 0 is the pair (0, 1).
"""

from __future__ import annotations

import copy
from itertools import combinations

import torch

GOAL_SETS = ("all", "cooperative", "individual")


class GoalSpace:
    """Enumeration, names, masks, achievement and rewards of the goals over ``n_landmarks`` landmarks.

    Args:
        n_landmarks: number of landmarks L.
        beta: an individual goal pays ``1 / beta``; must be > 0. Defaults to 2 (the paper's main figures).
        goal_set: ``"all"`` (default), ``"cooperative"`` or ``"individual"``.
        max_goal_size: the largest cooperative goal (default 2, the paper's); at most the number of agents.
        rule: the achievement rule (module docstring), ``None``: a goal of ``s`` targets needs ``s`` distinct
            agents on them at the same step (the paper's).
    """

    def __init__(self, n_landmarks: int, beta: float = 2.0, goal_set: str = "all", max_goal_size: int = 2,
                 rule=None):
        if n_landmarks < 1:
            raise ValueError(f"n_landmarks must be >= 1, got {n_landmarks}")
        if not beta > 0:
            raise ValueError(f"beta must be > 0, got {beta}")
        if goal_set not in GOAL_SETS:
            raise ValueError(f"unknown goal_set {goal_set!r}; allowed: {list(GOAL_SETS)}")
        if not 1 <= max_goal_size <= n_landmarks:
            raise ValueError(f"max_goal_size must be in [1, n_landmarks={n_landmarks}], got {max_goal_size}")
        if goal_set == "cooperative" and max_goal_size < 2:
            raise ValueError("goal_set='cooperative' needs max_goal_size >= 2 (and at least 2 landmarks)")
        if rule is not None and not callable(rule):
            raise ValueError(f"rule must be a function rule(signal [..., N, L], space) -> [..., G] bool, got {rule!r}")
        self.n_landmarks, self.beta, self.goal_set, self.max_goal_size = n_landmarks, float(beta), goal_set, max_goal_size
        self.rule = rule
        sizes = {"all": range(1, max_goal_size + 1), "cooperative": range(2, max_goal_size + 1), "individual": (1,)}
        combos = [c for s in sizes[goal_set] for c in combinations(range(n_landmarks), s)]
        self.goals = torch.zeros(len(combos), n_landmarks)
        for g, c in enumerate(combos):
            self.goals[g, list(c)] = 1.0
        self.sizes = self.goals.sum(-1).long()
        self.is_cooperative = self.sizes > 1
        self.is_individual = ~self.is_cooperative
        self.rewards = torch.where(self.is_cooperative, 1.0, 1.0 / self.beta)
        self.names = ["".join(str(int(v)) for v in g.tolist()) for g in self.goals]
        self._index_of_name = {name: g for g, name in enumerate(self.names)}
        # Hall's condition for "each landmark touched by a different agent": every non-empty subset S of the
        # goal's landmarks is touched by at least |S| distinct agents.
        subsets = sorted({s for c in combos for r in range(1, len(c) + 1) for s in combinations(c, r)})
        self._subsets = torch.zeros(len(subsets), n_landmarks)
        for q, s in enumerate(subsets):
            self._subsets[q, list(s)] = 1.0
        self._subset_sizes = self._subsets.sum(-1)
        col = {s: q for q, s in enumerate(subsets)}
        self._goal_subsets = torch.zeros(len(combos), len(subsets))
        for g, c in enumerate(combos):
            for r in range(1, len(c) + 1):
                for s in combinations(c, r):
                    self._goal_subsets[g, col[s]] = 1.0

    # ------------------------------------------------------------------------------------------ basics
    @property
    def n_goals(self) -> int:
        return self.goals.shape[0]

    @property
    def n_targets(self) -> int:
        """L, the width of the achievement signal: the landmarks of Cooperative Landmarks, any env's targets."""
        return self.n_landmarks

    @property
    def device(self) -> torch.device:
        return self.goals.device

    def to(self, device) -> "GoalSpace":
        """This goal space with its tables on ``device`` (itself when they are there already; copies are cached, so
        a transform's per-step calls allocate nothing)."""
        device = torch.device(device)
        if device == self.device or (device.type == self.device.type and device.index is None):
            return self
        cache = self.__dict__.setdefault("_on_device", {})
        if device not in cache:
            moved = copy.copy(self)
            moved.__dict__ = {k: v.to(device) if isinstance(v, torch.Tensor) else v
                              for k, v in self.__dict__.items() if k != "_on_device"}
            cache[device] = moved
        return cache[device]

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k != "_on_device"}

    def __len__(self) -> int:
        return self.n_goals

    def __repr__(self) -> str:
        return (
            f"GoalSpace(n_landmarks={self.n_landmarks}, goal_set={self.goal_set!r}, n_goals={self.n_goals}, "
            f"beta={self.beta})"
        )

    def goal_set_indices(self, subset: str) -> torch.Tensor:
        """Indices of the goals of this space that are in ``subset`` ("all", "cooperative", "individual")."""
        if subset not in GOAL_SETS:
            raise ValueError(f"unknown goal set {subset!r}; allowed: {list(GOAL_SETS)}")
        mask = {"all": torch.ones_like(self.is_cooperative), "cooperative": self.is_cooperative,
                "individual": self.is_individual}[subset]
        return mask.nonzero().squeeze(-1)

    def multi_hot(self, goal_index: torch.Tensor) -> torch.Tensor:
        """``[..., L]`` multi-hot goals for indices ``[...]``."""
        return self.to(goal_index.device).goals[goal_index]

    def sample(self, shape, generator: torch.Generator | None = None) -> torch.Tensor:
        """Uniform goal indices of ``shape``, on the generator's device."""
        device = generator.device if generator is not None else self.device
        return torch.randint(self.n_goals, tuple(shape), generator=generator, device=device)

    # -------------------------------------------------------------------------------- input checking
    def as_index(self, goals) -> torch.Tensor:
        """Goal indices from indices, bit-string names or multi-hot vectors (a tensor or nested lists).

        Integer input is read as indices; multi-hot goals are float or bool.

        Raises ``ValueError`` naming the bad goal when one is not in this goal set.
        """
        if isinstance(goals, str) or (isinstance(goals, (list, tuple)) and goals and _all_str(goals)):
            names = [goals] if isinstance(goals, str) else _flatten(goals)
            bad = [n for n in names if n not in self._index_of_name]
            if bad:
                raise ValueError(f"goal {bad[0]!r} is not in the {self.goal_set!r} goal set; allowed: {self.names}")
            idx = torch.tensor([self._index_of_name[n] for n in names])
            return idx.reshape(_shape_of(goals)) if not isinstance(goals, str) else idx.squeeze(0)
        t = torch.as_tensor(goals)
        if t.is_floating_point() or t.dtype == torch.bool:
            if t.shape[-1:] != (self.n_landmarks,):
                raise ValueError(
                    f"multi-hot goals must have last dimension {self.n_landmarks} (one per landmark), "
                    f"got shape {tuple(t.shape)}"
                )
            match = (t.float().unsqueeze(-2) == self.goals).all(-1)  # [..., G]
            if not match.any(-1).all():
                bad = t.reshape(-1, self.n_landmarks)[~match.reshape(-1, self.n_goals).any(-1)][0]
                raise ValueError(
                    f"goal {bad.int().tolist()} is not in the {self.goal_set!r} goal set; allowed: {self.names}"
                )
            return match.float().argmax(-1)
        t = t.long()
        if ((t < 0) | (t >= self.n_goals)).any():
            bad = int(t[(t < 0) | (t >= self.n_goals)][0])
            raise ValueError(
                f"goal index {bad} is not in the {self.goal_set!r} goal set; allowed: 0..{self.n_goals - 1}"
            )
        return t

    # --------------------------------------------------------------------------- achievement, reward
    def achieved(self, touches: torch.Tensor) -> torch.Tensor:
        """Which goals the touches achieve: ``[..., G]`` bool from touches ``[..., N, L]`` (by :attr:`rule`)."""
        space = self.to(touches.device)
        if self.rule is not None:
            return self.rule(touches, space)
        return space._distinct_agents(touches)

    def _distinct_agents(self, touches: torch.Tensor) -> torch.Tensor:
        """The paper's rule: every landmark of the goal touched, each by a different agent (Hall's condition)."""
        hits = (touches.float() @ self._subsets.T) > 0  # [..., N, Q]: agent touches some landmark of subset q
        enough = hits.sum(-2) >= self._subset_sizes  # [..., Q]
        return ((~enough).float() @ self._goal_subsets.T) == 0

    def achieved_by(self, goal_index: torch.Tensor, touches: torch.Tensor) -> torch.Tensor:
        """For each agent, whether its goal is achieved: ``[..., N]`` bool.

        ``goal_index`` is ``[..., N]``; ``touches`` is ``[..., N, L]`` (all agents' touches of the same world).
        """
        return self.achieved(touches).gather(-1, goal_index)

    def reward(self, goal_index: torch.Tensor) -> torch.Tensor:
        """The reward an agent gets for achieving its goal: 1 (cooperative) or 1/beta (individual)."""
        return self.to(goal_index.device).rewards[goal_index]


def _all_str(x) -> bool:
    return all(_all_str(v) if isinstance(v, (list, tuple)) else isinstance(v, str) for v in x)


def _flatten(x) -> list:
    return [w for v in x for w in (_flatten(v) if isinstance(v, (list, tuple)) else [v])]


def _shape_of(x) -> tuple:
    return (len(x),) + (_shape_of(x[0]) if x and isinstance(x[0], (list, tuple)) else ())
