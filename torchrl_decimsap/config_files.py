"""A run's config as a file, without Hydra: a saved ``config.yaml`` (or any mapping) merged onto the
:class:`~torchrl_decimsap.config.TrainConfig` schema and back as a validated ``TrainConfig``. Reading a run
(resume, :func:`~torchrl_decimsap.training.load_run`, the analysis) needs only OmegaConf; composing a config from
the command line is :mod:`torchrl_decimsap.hydra_config`'s.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

from omegaconf import DictConfig, OmegaConf, open_dict

from .config import TrainConfig, validate
from .coordination import StrategyConfig, strategy_config_class
from .validation import ConfigError, unknown_keys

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


__all__ = ["LEGACY_COORDINATOR", "load_config", "to_train_config", "typed"]
