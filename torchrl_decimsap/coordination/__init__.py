"""Goal coordination (SPEC.md section 4): strategies that hand out goals before each episode.

Strategies are plug-ins of :class:`~torchrl_decimsap.transforms.GoalCoordinator`. Each has a typed config
(:class:`StrategyConfig`, ``coordinator=<name>`` in the app) that builds it. Add one with
:func:`register_strategy`, or name its config class by import path (``coordinator.strategy=pkg.mod:MyConfig``)
so that any process can rebuild it; docs/EXTENDING.md has the recipe.
"""

import importlib

from .game import GcgConfig, GoalCoordinationGame
from .strategies import (
    Aligned,
    AlignedConfig,
    Assignment,
    BothGoals,
    BothGoalsConfig,
    Centralized,
    CentralizedConfig,
    CoordinationStrategy,
    Independent,
    IndependentConfig,
    StrategyConfig,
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
STRATEGY_CONFIGS: dict[str, type[StrategyConfig]] = {
    "independent": IndependentConfig,
    "aligned": AlignedConfig,
    "centralized": CentralizedConfig,
    "both_goals": BothGoalsConfig,
    "gcg": GcgConfig,
}


def register_strategy(name: str, cls: type[CoordinationStrategy], config: type[StrategyConfig] | None = None) -> None:
    """Make a strategy available by name to :meth:`GoalCoordinator.make` (and, with its ``config`` class, to the
    configs: ``coordinator=<name>`` from the next composition on; the Hydra layer reads this registry when it
    composes, this layer never calls it)."""
    if not (isinstance(cls, type) and issubclass(cls, CoordinationStrategy)):
        raise TypeError(f"a strategy must subclass CoordinationStrategy, got {cls!r}")
    if config is not None and not (isinstance(config, type) and issubclass(config, StrategyConfig)):
        raise TypeError(f"a strategy config must subclass StrategyConfig, got {config!r}")
    STRATEGIES[name] = cls
    if config is not None:
        STRATEGY_CONFIGS[name] = config


def strategy_config_class(name: str) -> type[StrategyConfig]:
    """The config class of a registered strategy name, or of an import path ``"package.module:ConfigClass"``."""
    if name in STRATEGY_CONFIGS:
        return STRATEGY_CONFIGS[name]
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            cls = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as error:
            raise ValueError(f"coordinator.strategy={name!r}: cannot import {attr!r} from {module!r} ({error})") from None
        if not (isinstance(cls, type) and issubclass(cls, StrategyConfig)):
            raise ValueError(f"coordinator.strategy={name!r} is not a StrategyConfig subclass")
        return cls
    raise ValueError(f"unknown coordination strategy {name!r}; allowed: {sorted(STRATEGY_CONFIGS)} or an import "
                     f"path 'package.module:ConfigClass' of a StrategyConfig")


def make_strategy(name: str, goal_space, n_agents: int, **kwargs) -> CoordinationStrategy:
    """A registered strategy by name, with its keyword arguments."""
    if name not in STRATEGIES:
        raise ValueError(f"unknown coordination strategy {name!r}; allowed: {sorted(STRATEGIES)}")
    return STRATEGIES[name](goal_space, n_agents, **kwargs)


__all__ = [
    "Aligned", "AlignedConfig", "Assignment", "BothGoals", "BothGoalsConfig", "Centralized", "CentralizedConfig",
    "CoordinationStrategy", "GcgConfig", "GoalCoordinationGame", "Independent", "IndependentConfig", "STRATEGIES",
    "STRATEGY_CONFIGS", "StrategyConfig", "alignment_for_p", "make_strategy", "p_for_alignment",
    "register_strategy", "strategy_config_class",
]
