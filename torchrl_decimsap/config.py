"""Typed configuration of a training run, one dataclass per seam (DESIGN.md "Hydra composes it").

The Hydra app (:mod:`torchrl_decimsap.train`) registers these as structured configs, so a misspelt key fails at
composition; :func:`validate` checks the values (choices, ranges) before any work is done. Everything is
usable without Hydra::

    from torchrl_decimsap.config import TrainConfig
    cfg = TrainConfig(beta=4.0)
    cfg.coordinator.strategy = "gcg"
"""

from __future__ import annotations

from dataclasses import dataclass, field

from .coordination import STRATEGIES
from .coordination.game import SCHEDULES
from .envs.layouts import LAYOUTS
from .goals import GOAL_SETS
from .samplers import SAMPLERS

ALGORITHMS = ("ippo", "mappo", "mappo_local")
"""ippo: critic on the agent's own observation; mappo: CTDE critic on all observations (with goals) and the
other agents' actions; mappo_local: critic on the agent's own observation and action plus all goals."""
MODELS = ("mlp", "gru")
LOGGERS = ("wandb", "csv", "none")
ACTIVATIONS = ("tanh", "relu", "elu")


@dataclass
class EnvConfig:
    layout: str = "landmarks3"
    n_agents: int = 2
    max_steps: int | None = None
    num_envs: int = 128
    goal_set: str = "all"


@dataclass
class CoordinatorConfig:
    strategy: str = "gcg"
    p: float | None = None
    target_alignment: float | None = None
    messages: int = 30
    temperature: float = 1 / 30
    alpha: float = 0.1
    keep_unvisited: bool = False
    schedule: str = "minibatch"  # the schedule that reproduces the paper (docs/RESULTS.md)


@dataclass
class SamplerConfig:
    name: str = "uniform"
    eps: float = 0.4
    window: int = 500


@dataclass
class AlgorithmConfig:
    name: str = "ippo"
    frames_per_batch: int = 16_384
    minibatch_size: int = 4096
    epochs: int = 4
    lr: float = 1e-3
    gamma: float = 0.99
    gae_lambda: float = 0.9
    clip_epsilon: float = 0.3
    entropy_coeff: float = 0.01
    kl_coeff: float = 0.0
    """Initial coefficient of the adaptive KL penalty (0: none); the authors used 0.2 with target 0.01."""
    kl_target: float = 0.01
    critic_coeff: float = 1.0
    max_grad_norm: float | None = 1.0
    normalize_advantage: bool = True


@dataclass
class ModelConfig:
    name: str = "mlp"
    hidden: int = 64
    layers: int = 2
    activation: str = "tanh"


@dataclass
class LoggerConfig:
    name: str = "csv"
    project: str = "torchrl_decimsap"
    mode: str = "offline"
    """wandb mode: offline (default, works without network; ``wandb sync`` later), online or disabled."""
    group: str | None = None


@dataclass
class TrainConfig:
    env: EnvConfig = field(default_factory=EnvConfig)
    coordinator: CoordinatorConfig = field(default_factory=CoordinatorConfig)
    algorithm: AlgorithmConfig = field(default_factory=AlgorithmConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    beta: float = 2.0
    seed: int = 0
    total_frames: int = 15_000_000
    """About 15 minutes with the default settings on 2 cores (the authors' 3-landmark budget was 18 M)."""
    eval_every: int = 25
    """Run the coordinated evaluation every this many iterations (and after the last)."""
    eval_episodes: int = 10
    """Evaluation episodes per goal."""
    eval_deterministic: bool = False
    checkpoint_every: int = 10
    device: str = "cpu"
    threads: int = 0
    """torch threads (0: leave torch's default)."""
    run_dir: str | None = None
    """Where outputs go; under Hydra, its run directory."""
    resume: bool = False
    progress: bool = True


def _choice(value, allowed, what: str) -> None:
    if value not in allowed:
        raise ValueError(f"unknown {what} {value!r}; allowed: {sorted(allowed)}")


def _positive(value, what: str, strict: bool = True) -> None:
    if value is None or (value <= 0 if strict else value < 0):
        raise ValueError(f"{what} must be {'> 0' if strict else '>= 0'}, got {value}")


def validate(cfg: TrainConfig) -> TrainConfig:
    """Check every value that the dataclass types do not; raise ``ValueError`` naming the bad one."""
    _choice(cfg.env.layout, LAYOUTS, "env.layout")
    _choice(cfg.env.goal_set, GOAL_SETS, "env.goal_set")
    _choice(cfg.coordinator.strategy, STRATEGIES, "coordinator.strategy")
    _choice(cfg.coordinator.schedule, SCHEDULES, "coordinator.schedule")
    _choice(cfg.sampler.name, SAMPLERS, "sampler.name")
    _choice(cfg.algorithm.name, ALGORITHMS, "algorithm.name")
    _choice(cfg.model.name, MODELS, "model.name")
    _choice(cfg.model.activation, ACTIVATIONS, "model.activation")
    _choice(cfg.logger.name, LOGGERS, "logger.name")
    _choice(cfg.logger.mode, ("offline", "online", "disabled"), "logger.mode")
    if cfg.env.n_agents < 1:
        raise ValueError(f"env.n_agents must be >= 1, got {cfg.env.n_agents}")
    _positive(cfg.env.num_envs, "env.num_envs")
    _positive(cfg.beta, "beta")
    a = cfg.algorithm
    for name in ("frames_per_batch", "minibatch_size", "epochs", "lr"):
        _positive(getattr(a, name), f"algorithm.{name}")
    if a.frames_per_batch % cfg.env.num_envs:
        raise ValueError(
            f"algorithm.frames_per_batch ({a.frames_per_batch}) must be a multiple of env.num_envs "
            f"({cfg.env.num_envs})"
        )
    if a.minibatch_size > a.frames_per_batch:
        raise ValueError(f"algorithm.minibatch_size ({a.minibatch_size}) > frames_per_batch ({a.frames_per_batch})")
    if not 0 < a.gamma <= 1 or not 0 <= a.gae_lambda <= 1:
        raise ValueError(f"algorithm.gamma must be in (0, 1] and gae_lambda in [0, 1], got {a.gamma}, {a.gae_lambda}")
    _positive(a.clip_epsilon, "algorithm.clip_epsilon")
    _positive(a.kl_coeff, "algorithm.kl_coeff", strict=False)
    _positive(a.entropy_coeff, "algorithm.entropy_coeff", strict=False)
    _positive(cfg.model.hidden, "model.hidden")
    _positive(cfg.model.layers, "model.layers")
    _positive(cfg.total_frames, "total_frames")
    _positive(cfg.eval_every, "eval_every")
    _positive(cfg.eval_episodes, "eval_episodes")
    _positive(cfg.checkpoint_every, "checkpoint_every")
    return cfg
