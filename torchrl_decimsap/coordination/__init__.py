"""Goal coordination (SPEC.md section 4): strategies that hand out goals before each episode.

Strategies are plug-ins of :class:`~torchrl_decimsap.transforms.GoalCoordinator`; add one with
:func:`register_strategy` (a subclass of :class:`CoordinationStrategy`).
"""

from .game import GoalCoordinationGame
from .strategies import (
    Aligned,
    Assignment,
    BothGoals,
    Centralized,
    CoordinationStrategy,
    Independent,
    alignment_for_p,
    p_for_alignment,
)

STRATEGIES: dict[str, type[CoordinationStrategy]] = {
    "independent": Independent,
    "aligned": Aligned,
    "centralized": Centralized,
    "both_goals": BothGoals,
    "gcg": GoalCoordinationGame,
}


def register_strategy(name: str, cls: type[CoordinationStrategy]) -> None:
    """Make a strategy available by name to :meth:`GoalCoordinator.make` and the configs."""
    if not (isinstance(cls, type) and issubclass(cls, CoordinationStrategy)):
        raise TypeError(f"a strategy must subclass CoordinationStrategy, got {cls!r}")
    STRATEGIES[name] = cls


def make_strategy(name: str, goal_space, n_agents: int, **kwargs) -> CoordinationStrategy:
    """A registered strategy by name, with its keyword arguments."""
    if name not in STRATEGIES:
        raise ValueError(f"unknown coordination strategy {name!r}; allowed: {sorted(STRATEGIES)}")
    return STRATEGIES[name](goal_space, n_agents, **kwargs)


__all__ = [
    "Aligned",
    "Assignment",
    "BothGoals",
    "Centralized",
    "CoordinationStrategy",
    "GoalCoordinationGame",
    "Independent",
    "STRATEGIES",
    "alignment_for_p",
    "make_strategy",
    "p_for_alignment",
    "register_strategy",
]
