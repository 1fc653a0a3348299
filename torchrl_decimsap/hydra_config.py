"""Hydra side of the typed configuration (DESIGN.md "Hydra composes it").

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
from omegaconf import DictConfig, OmegaConf

from .config import (
    AlgorithmConfig,
    CoordinatorConfig,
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
    "coordinator": CoordinatorConfig,
    "algorithm": AlgorithmConfig,
    "model": ModelConfig,
    "sampler": SamplerConfig,
    "logger": LoggerConfig,
}
"""Config group -> the dataclass that types it (stored as ``<group>/base_<group>``)."""


def register_configs() -> None:
    """Store the schemas in Hydra's ConfigStore (idempotent; done on import of this module)."""
    cs = ConfigStore.instance()
    cs.store(name="base_config", node=TrainConfig)
    for group, schema in GROUP_SCHEMAS.items():
        cs.store(group=group, name=f"base_{group}", node=schema)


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
        cfg = OmegaConf.merge(OmegaConf.structured(TrainConfig), cfg)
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

    ``path`` is a yaml file, or a run directory holding ``.hydra/config.yaml`` or ``config.yaml``. The file is
    merged onto the :class:`TrainConfig` schema, so keys it lacks take their defaults and unknown keys fail.
    """
    path = Path(path)
    if path.is_dir():
        candidates = (path / ".hydra" / "config.yaml", path / "config.yaml")
        found = next((c for c in candidates if c.is_file()), None)
        if found is None:
            raise FileNotFoundError(f"no config.yaml or .hydra/config.yaml in {path}")
        path = found
    loaded = OmegaConf.load(path)
    if not isinstance(loaded, DictConfig):
        raise ValueError(f"{path} does not hold a mapping")
    return to_train_config(OmegaConf.merge(OmegaConf.structured(TrainConfig), loaded))


__all__ = ["CONF_DIR", "GROUP_SCHEMAS", "compose_config", "load_config", "register_configs", "to_train_config"]
