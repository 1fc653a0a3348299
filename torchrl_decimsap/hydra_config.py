"""Hydra side of the typed configuration.

The dataclasses of :mod:`torchrl_decimsap.config` are registered in Hydra's ConfigStore: the root
:class:`~torchrl_decimsap.config.TrainConfig` as ``base_config`` and each group's dataclass as ``base_<group>``
in its group. ``conf/config.yaml`` starts from ``base_config`` (so every group lands on a typed node) and the
group yamls start from their ``base_<group>`` (except ``env/*.yaml``, which stay plain LandmarksEnv keyword
arguments and are typed by ``base_config`` alone). Composition thus merges onto typed (struct) nodes: a misspelt
key, in a yaml or on the command line, fails with OmegaConf's error naming the key, and a wrong type
(``beta=abc``) fails too; an unknown group choice fails with Hydra's list of the available ones. :func:`validate` then checks the
values (choices, ranges).

From Python, without ``@hydra.main`` (tests, notebooks)::

    from torchrl_decimsap.hydra_config import compose_config, load_config
    cfg = compose_config(["coordinator=gcg", "beta=4"])       # a validated TrainConfig
    cfg = load_config("outputs/2025-01-01/12-00-00_gcg_landmarks3_b4.0_s0")   # a run's saved config
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

from hydra import compose, initialize_config_dir
from hydra.core.config_store import ConfigStore
from hydra.core.global_hydra import GlobalHydra
from omegaconf import DictConfig, OmegaConf  # noqa: F401

from .coordination import STRATEGY_CONFIGS, StrategyConfig, strategy_config_class
from .config import (
    AlgorithmConfig,
    EnvConfig,
    LoggerConfig,
    ModelConfig,
    SamplerConfig,
    TrainConfig,
    validate,
)
from .config_files import LEGACY_COORDINATOR, load_config, to_train_config, typed  # noqa: F401 - re-exported
from .validation import ConfigError  # noqa: F401

CONF_DIR = Path(__file__).resolve().parent / "conf"
"""The package's ``conf/`` folder (config.yaml and one folder per group), package data shipped in the wheel."""

GROUP_SCHEMAS: dict[str, type] = {
    "env": EnvConfig,
    "algorithm": AlgorithmConfig,
    "model": ModelConfig,
    "sampler": SamplerConfig,
    "logger": LoggerConfig,
}
"""Config group -> the dataclass that types it (stored as ``<group>/base_<group>``). The ``coordinator`` group
holds one dataclass per strategy instead (``coordinator/base_<name>``, from ``STRATEGY_CONFIGS``)."""
def built_in_strategies() -> set[str]:
    """Strategies with a yaml of their own in ``conf/coordinator/``."""
    return {p.stem for p in (CONF_DIR / "coordinator").glob("*.yaml")}


def local_jobs(workers: int, threads: int, cores: int | None = None) -> int:
    """How many runs the local sweep launcher runs side by side (``hydra.launcher.n_jobs``): the cores divided
    by the processes of a run (the learner and its ``collector.workers``) times their ``threads`` (0: torch's
    default, one per core), at least 1."""
    import os

    if not cores:
        cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count() or 1
    per_thread = int(threads) if int(threads) > 0 else cores
    return max(1, cores // ((1 + int(workers)) * per_thread))


if not OmegaConf.has_resolver("decimsap_local_jobs"):
    OmegaConf.register_new_resolver("decimsap_local_jobs", local_jobs)


def register_configs() -> None:
    """Store the schemas in Hydra's ConfigStore, the registered strategies' configs included (idempotent; done on
    import of this module, by :func:`compose_config` and by the app before it composes).

    The root's ``coordinator`` node holds the base :class:`StrategyConfig`, so that the chosen strategy's
    config (a subclass) merges onto it and a key of another strategy fails at composition.
    """
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=TrainConfig(coordinator=StrategyConfig()))
    for group, schema in GROUP_SCHEMAS.items():
        cs.store(group=group, name=f"base_{group}", node=schema)
    built_in = built_in_strategies()
    for name, schema in STRATEGY_CONFIGS.items():
        cs.store(group="coordinator", name=f"base_{name}", node=schema)
        if name not in built_in:  # a registered strategy without a yaml: coordinator=<name> picks its defaults
            cs.store(group="coordinator", name=name, node=schema)


register_configs()


def compose_config(
    overrides: list[str] | tuple[str, ...] = (), config_name: str = "config", config_dir: str | Path | None = None
) -> TrainConfig:
    """Compose ``conf/`` (or ``config_dir``) with command-line style ``overrides`` (``["coordinator=gcg", "beta=4"]``).

    Raises Hydra's ``ConfigCompositionException`` (or an OmegaConf error) for an unknown key or group choice, and
    ``ValueError`` from :func:`~torchrl_decimsap.config.validate` for a bad value. Works inside a running Hydra
    app too (the app's global state is put back afterwards).
    """
    global_hydra = GlobalHydra.instance()
    outer = global_hydra.hydra if global_hydra.is_initialized() else None
    if outer is not None:
        global_hydra.clear()
    register_configs()  # strategies registered since the last composition
    try:
        conf = str(Path(config_dir or CONF_DIR).resolve())
        with initialize_config_dir(config_dir=conf, version_base="1.3", job_name="compose_config"):
            cfg = compose(config_name=config_name, overrides=list(overrides))
    finally:
        if outer is not None:
            GlobalHydra.instance().clear()
            GlobalHydra.instance().initialize(outer)
    return to_train_config(cfg)


__all__ = ["CONF_DIR", "GROUP_SCHEMAS", "compose_config", "load_config", "register_configs", "to_train_config"]
