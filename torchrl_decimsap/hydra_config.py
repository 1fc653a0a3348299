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
from omegaconf import DictConfig, OmegaConf, open_dict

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
from .validation import ConfigError, unknown_keys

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


LEGACY_COORDINATOR = {"p", "target_alignment", "messages", "temperature", "alpha", "keep_unvisited", "schedule"}
"""Keys of the single coordinator config of earlier versions; configs saved then are still read."""


def typed(cfg) -> DictConfig:
    """``cfg`` (a mapping) merged onto the :class:`TrainConfig` schema whose coordinator node is the config class
    of ``cfg``'s ``coordinator.strategy``."""
    cfg = OmegaConf.create(cfg) if not isinstance(cfg, DictConfig) else cfg
    name = OmegaConf.select(cfg, "coordinator.strategy", default="gcg")
    schema = strategy_config_class(name)
    coordinator = OmegaConf.select(cfg, "coordinator")
    if coordinator is not None and OmegaConf.get_type(coordinator) is not schema:  # a plain (saved) mapping
        known = {f.name for f in fields(schema)}
        plain = OmegaConf.to_container(coordinator, resolve=False)
        dropped = {k for k in plain if k not in known and k in LEGACY_COORDINATOR}
        plain = {k: v for k, v in plain.items() if k not in dropped}
        if plain.get("schedule") == "minibatch":  # the learner-driven schedule of earlier versions
            plain["schedule"] = "split"
        cfg = OmegaConf.merge(cfg, {})  # a copy
        with open_dict(cfg):
            cfg.coordinator = plain
    base = OmegaConf.merge(OmegaConf.structured(TrainConfig(coordinator=StrategyConfig())),
                           {"coordinator": OmegaConf.structured(schema)})
    return OmegaConf.merge(base, cfg)


register_configs()


def to_train_config(cfg: DictConfig) -> TrainConfig:
    """A composed DictConfig as a validated :class:`TrainConfig` (interpolations resolved).

    Keys the schema lacks (``+misspelt.key=1`` gets past Hydra's struct check) are refused, naming them.
    """
    extra = [k for k in unknown_keys(cfg, TrainConfig) if k != "hydra" and not k.startswith("hydra.")]
    if extra:
        raise ConfigError(f"unknown config key(s) {extra}: they belong to no config section; the sections and root "
                          f"keys are {sorted(f.name for f in fields(TrainConfig))} (see --cfg job for the whole config)")
    if OmegaConf.get_type(cfg) is not TrainConfig:
        cfg = typed(cfg)
    train_cfg = OmegaConf.to_object(cfg)
    assert isinstance(train_cfg, TrainConfig), type(train_cfg)
    return validate(train_cfg)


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


def load_config(path: str | Path) -> TrainConfig:
    """A saved composed config back as a validated :class:`TrainConfig` (for resume and notebooks).

    ``path`` is a yaml file, or a run directory holding ``config.yaml`` (the run's own) or ``.hydra/config.yaml``.
    The file is merged onto the :class:`TrainConfig` schema (with its strategy's config), so keys it lacks take
    their defaults and unknown keys fail.
    """
    path = Path(path)
    if path.is_dir():
        candidates = (path / "config.yaml", path / ".hydra" / "config.yaml")
        found = next((c for c in candidates if c.is_file()), None)
        if found is None:
            raise FileNotFoundError(f"no config.yaml or .hydra/config.yaml in {path}")
        path = found
    loaded = OmegaConf.load(path)
    if not isinstance(loaded, DictConfig):
        raise ValueError(f"{path} does not hold a mapping")
    return to_train_config(typed(loaded))


__all__ = ["CONF_DIR", "GROUP_SCHEMAS", "compose_config", "load_config", "register_configs", "to_train_config"]
