"""Typed configuration of a training run, one dataclass per seam.

The Hydra app (:mod:`torchrl_decimsap.train`) registers these as structured configs, so a misspelt key fails at
composition; :func:`validate` checks the values before any work is done or any file is written. Everything is
usable without Hydra::

    from torchrl_decimsap.config import TrainConfig
    from torchrl_decimsap.coordination import IndependentConfig
    cfg = TrainConfig(beta=4.0, coordinator=IndependentConfig())

Validation is one generic mechanism (:mod:`torchrl_decimsap.validation`): every field declares what it allows
with :func:`~torchrl_decimsap.validation.setting` (a range, a set of choices, whether ``None`` is allowed), and a
section with rules across its fields has a ``check(prefix)`` method. A strategy config of its own plugs in the
same way.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from .coordination import GcgConfig, StrategyConfig, strategy_config_class
from .env_factory import check_factory, is_factory, n_targets
from .envs.layouts import LAYOUTS
from .goals import GOAL_SETS
from .samplers import SAMPLERS
from .validation import ConfigError, check_fields, setting

ALGORITHMS = ("ippo", "mappo", "mappo_local")
"""ippo: critic on the agent's own observation; mappo: CTDE critic on all observations (with goals) and the
other agents' actions; mappo_local: critic on the agent's own observation plus all goals (not its own action:
see :mod:`.learners.models`)."""
MODELS = ("mlp", "gru")
LOGGERS = ("wandb", "csv", "none")
LOGGER_MODES = ("offline", "online", "disabled")
ACTIVATIONS = ("tanh", "relu", "elu")
SEED_LIMIT = 2**63 - 1
"""Largest root seed (a signed 64-bit integer, as torch's generators and JSON readers take it)."""


@dataclass
class EnvConfig:
    """The world: Cooperative Landmarks on ``layout``, or a user's env from the factory ``_target_``
    (:mod:`torchrl_decimsap.env_factory`, docs/YOUR_ENV.md "In the app")."""

    layout: str = "landmarks3"
    """Cooperative Landmarks' layout (one of :data:`~torchrl_decimsap.envs.layouts.LAYOUTS`); with ``_target_``,
    a name for the world (in run names, titles and the report)."""
    n_agents: int = setting(2, ge=1)
    max_steps: int | None = setting(None, ge=1, optional="the layout's time limit")
    num_envs: int = setting(128, ge=1)
    goal_set: str = setting("all", choices=GOAL_SETS)
    _target_: str | None = None
    """A factory ``f(num_envs, device, seed, max_steps, **kwargs)`` returning a TorchRL multi-agent env (dotted
    path); null: ``LandmarksEnv``."""
    kwargs: dict[str, Any] = field(default_factory=dict)
    """The factory's own keyword arguments."""
    n_targets: int | None = setting(None, ge=1, optional="the layout's landmarks (Cooperative Landmarks)")
    """L, the targets of the factory env's achievement key (checked against its spec)."""
    achievement_key: str = "agents.touches"
    """The factory env's achievement key, dotted (the contract: :mod:`torchrl_decimsap.transforms.contract`)."""
    null_action: Any = "env"
    """A finished agent's action on the factory env: an index, a value, null (the mask alone), or ``env`` (the
    env class's ``null_action``) (:mod:`torchrl_decimsap.transforms.null_action`)."""
    env_reward_key: str | None = "env"
    """Where the factory env's own reward is kept in the group (``env``: ``env_reward``; null: dropped)."""

    def check(self, prefix: str) -> None:
        if self._target_ is None:
            if self.layout not in LAYOUTS:
                raise ConfigError(f"{prefix}layout={self.layout!r} is not allowed; allowed: one of "
                                  f"{sorted(LAYOUTS)} (or a factory env: {prefix}_target_=<package.module.function>)")
            defaults = {"n_targets": None, "achievement_key": "agents.touches", "null_action": "env",
                        "env_reward_key": "env"}
            changed = [f"{prefix}{name}" for name, default in defaults.items() if getattr(self, name) != default]
            changed += [f"{prefix}kwargs"] if self.kwargs else []
            if changed:
                raise ConfigError(f"{', '.join(changed)} apply to a factory env only ({prefix}_target_ is null: "
                                  f"Cooperative Landmarks); set {prefix}_target_ or leave them at their defaults")
            return
        for name, meaning in (("n_targets", "targets L"), ("max_steps", "time limit")):
            if getattr(self, name) is None:
                raise ConfigError(f"{prefix}{name} is null but {prefix}_target_={self._target_!r} is set; allowed: "
                                  f"an integer >= 1 (a factory env's {meaning})")


@dataclass
class SamplerConfig:
    name: str = setting("uniform", choices=lambda: SAMPLERS)
    eps: float = setting(0.4, ge=0.0, le=1.0)
    window: int = setting(500, ge=1)

    def kwargs(self) -> dict:
        """The keyword arguments of this sampler's constructor."""
        return {} if self.name == "uniform" else {"eps": self.eps, "window": self.window}


@dataclass
class AlgorithmConfig:
    name: str = setting("ippo", choices=ALGORITHMS)
    frames_per_batch: int = setting(16_384, ge=1)
    minibatch_size: int = setting(4096, ge=1)
    epochs: int = setting(4, ge=1)
    lr: float = setting(1e-3, gt=0.0, le=1.0)
    gamma: float = setting(0.99, gt=0.0, le=1.0)
    gae_lambda: float = setting(0.9, ge=0.0, le=1.0)
    clip_epsilon: float = setting(0.3, gt=0.0)
    entropy_coeff: float = setting(0.01, ge=0.0)
    kl_coeff: float = setting(0.0, ge=0.0)
    """Initial coefficient of the adaptive KL penalty (0: none); the authors used 0.2 with target 0.01."""
    kl_target: float = setting(0.01, gt=0.0)
    critic_coeff: float = setting(1.0, gt=0.0)
    """Weight of the critic's loss; > 0, since the critic learns only through it (GAE needs a learning critic)."""
    max_grad_norm: float | None = setting(1.0, gt=0.0, optional="no clipping")
    normalize_advantage: bool = True
    decoupled: str = setting("auto", choices=("auto", "always", "never"))
    """Decoupled PPO objective (clip centred on the policy at the update's start, advantages weighted by
    proximal / behaviour probability; :mod:`torchrl_decimsap.learners.ppo`). auto: with stale batches only
    (``collector.workers >= 1`` with ``collector.overlap``); never: the clip is centred on the behaviour policy."""

    def check(self, prefix: str) -> None:
        if self.minibatch_size > self.frames_per_batch:
            raise ConfigError(f"{prefix}minibatch_size={self.minibatch_size} is larger than {prefix}frames_per_batch="
                              f"{self.frames_per_batch}; allowed: 1 <= minibatch_size <= frames_per_batch")


@dataclass
class ModelConfig:
    name: str = setting("mlp", choices=MODELS)
    hidden: int = setting(64, ge=1)
    layers: int = setting(2, ge=1)
    activation: str = setting("tanh", choices=ACTIVATIONS)
    sequence_length: int = setting(32, ge=1)
    """gru only: steps of back-propagation through time. Each world's steps of a batch are cut into chunks of this
    many consecutive steps (the last one padded with masked steps when they do not divide; at most the batch's
    steps per world), PPO's minibatches are ``algorithm.minibatch_size // sequence_length`` whole chunks (at least
    one) and the GRU is unrolled over each from its stored state (:mod:`torchrl_decimsap.learners.ppo`)."""


@dataclass
class CollectorConfig:
    workers: int = setting(1, ge=0)
    """Collection worker processes (:mod:`torchrl_decimsap.training.collection`); ``env.num_envs`` worlds are
    split evenly over them, and each batch is collected while the learner learns from the previous one, with
    weights and coordinator state one update old. 0: collect in the learner's process, one after the other."""
    overlap: bool = True
    """With workers: collect batch k+1 while learning from batch k (weights one update old). False: the learner
    waits for each batch, collected with the latest weights (no staleness; the workers still split the worlds)."""


@dataclass
class LoggerConfig:
    name: str = setting("csv", choices=LOGGERS)
    project: str = "torchrl_decimsap"
    mode: str = setting("offline", choices=LOGGER_MODES)
    """wandb mode: offline (default, works without network; ``wandb sync`` later), online or disabled."""
    group: str | None = None


@dataclass
class TrainConfig:
    env: EnvConfig = field(default_factory=EnvConfig)
    coordinator: StrategyConfig = field(default_factory=GcgConfig)
    """The strategy's own config (``coordinator=<name>``): :class:`~torchrl_decimsap.coordination.GcgConfig`,
    ``AlignedConfig``, ... Set another strategy by replacing it (``cfg.coordinator = IndependentConfig()``)."""
    algorithm: AlgorithmConfig = field(default_factory=AlgorithmConfig)
    model: ModelConfig = field(default_factory=ModelConfig)
    sampler: SamplerConfig = field(default_factory=SamplerConfig)
    logger: LoggerConfig = field(default_factory=LoggerConfig)
    collector: CollectorConfig = field(default_factory=CollectorConfig)
    beta: float = setting(2.0, gt=0.0)
    seed: int = setting(0, ge=0, le=SEED_LIMIT)
    population: int | None = setting(None, ge=1, optional="env.n_agents: the arena's agents are the learners")
    """Members of the population (paper Algorithm 1; :mod:`torchrl_decimsap.population`): every member has its
    own policy, critic, goal sampler and (gcg) matrix, and for every episode of every world ``env.n_agents`` distinct
    members are drawn uniformly to play the arena's slots. At least ``env.n_agents``; ``model=mlp`` only."""
    eval_groups: int = setting(8, ge=1)
    """With a population: the groups (ordered pairs with two agents) the coordinated evaluation plays, each for
    ``eval_episodes`` episodes per goal: all ordered groups of distinct members when there are at most this many,
    else a fixed sample of this many (drawn from the evaluation's seed). Ignored without a population."""
    total_frames: int = setting(15_000_000, ge=1)
    """About 11 minutes with the default settings on 2 cores (docs/BENCHMARKS.md); the authors' 3-landmark budget was 18 M."""
    eval_every: int = setting(25, ge=1)
    """Run the coordinated evaluation every this many iterations (and after the last)."""
    eval_episodes: int = setting(10, ge=1)
    """Evaluation episodes per goal."""
    eval_deterministic: bool = False
    """Evaluate with the policy's mode instead of sampled actions (both evaluation protocols)."""
    eval_authors: bool | None = None
    """Also run the authors' fixed-budget evaluation; null (default): on for Cooperative Landmarks, off for a
    factory env (``env._target_``). The evaluation (``eval_authors_every``; SPEC 6 "The authors' measure",
    :mod:`torchrl_decimsap.training.authors_evaluation`): logs ``eval/reward_normalized_authors`` and
    ``eval/authors_episodes``, the numbers to compare with the paper; ``eval/reward_normalized`` stays primary."""
    eval_authors_every: int = setting(4, ge=1)
    """The authors' evaluation runs at every ``eval_authors_every``-th evaluation (iterations that are multiples
    of ``eval_every * eval_authors_every``) and at the last iteration. It always plays its whole budget (5,000 env
    steps per goal: 3-4 s on 6 landmarks, against 0.3 s for the coordinated evaluation of a trained policy), so
    running it at every evaluation would cost about a fifth of a run's time."""
    eval_authors_steps: int = setting(5000, ge=1)
    """Env steps per goal of the authors' evaluation (theirs: 5,000 = 10 worlds x 500), split evenly over
    ``eval_episodes`` auto-resetting worlds (``eval_authors_steps // eval_episodes`` steps each, at least 1).
    Its cost grows with the steps per world: with ``eval_episodes=1`` one world runs all 5,000 steps."""
    checkpoint_every: int = setting(10, ge=1)
    device: str = setting("cpu", pattern=r"cpu|cuda(:\d+)?|mps")
    threads: int = setting(1, ge=0)
    """torch intra-op threads of the learner and of each collection worker (0: torch's default, one per core,
    which collapses when other processes share the cores)."""
    run_dir: str | None = None
    """Where outputs go; under Hydra, its run directory."""
    resume: bool = False
    """Continue the unfinished run with this config (run_dir, or the newest under outputs/)."""
    overwrite: bool = False
    """Start again in a run_dir that holds a run (its files are deleted); without it such a run_dir is refused."""
    progress: bool = True

    def check(self, prefix: str) -> None:
        if self.resume and self.overwrite:
            raise ConfigError("resume=true and overwrite=true contradict each other; pick one")
        a = self.algorithm
        if a.frames_per_batch % self.env.num_envs:
            raise ConfigError(f"algorithm.frames_per_batch={a.frames_per_batch} must be a multiple of env.num_envs="
                              f"{self.env.num_envs} (each batch is the same number of steps of every world)")
        workers = self.collector.workers
        if workers and self.env.num_envs % workers:
            raise ConfigError(f"env.num_envs={self.env.num_envs} must be a multiple of collector.workers={workers} "
                              f"(the worlds are split evenly over the workers)")
        if self.population is not None:
            if self.population < self.env.n_agents:
                raise ConfigError(f"population={self.population} cannot fill env.n_agents={self.env.n_agents} slots "
                                  f"with distinct members; allowed: population >= env.n_agents, or null")
            if self.model.name != "mlp":
                raise ConfigError(f"population={self.population} with model={self.model.name} is not supported yet; "
                                  f"allowed with a population: model=mlp")
        if is_factory(self.env):
            if self.population is not None:
                raise ConfigError(f"population={self.population} with a factory env (env._target_) is not supported "
                                  f"yet (cross-play and roles are built on Cooperative Landmarks); allowed: "
                                  f"population=null")
        _check_pieces(self)
        if is_factory(self.env):
            check_factory(self.env, self.device)

    @property
    def authors_evaluation(self) -> bool:
        """Whether the run plays the authors' evaluation: ``eval_authors``, or when null, Cooperative Landmarks."""
        return (not is_factory(self.env)) if self.eval_authors is None else self.eval_authors


def _check_pieces(cfg: TrainConfig) -> None:
    """Build the pure pieces (goal space, strategy, sampler; no env) so that their own checks run now."""
    from .goals import GoalSpace
    from .samplers import make_sampler
    try:
        expected = strategy_config_class(cfg.coordinator.strategy)
    except ValueError as error:
        raise ConfigError(f"coordinator.strategy={cfg.coordinator.strategy!r}: {error}") from None
    if type(cfg.coordinator) is not expected:
        raise ConfigError(f"coordinator.strategy={cfg.coordinator.strategy!r} but the coordinator config is a "
                          f"{type(cfg.coordinator).__name__}; choose the strategy with coordinator=<name> (in Python: "
                          f"cfg.coordinator = {expected.__name__}())")
    try:
        goal_space = GoalSpace(n_targets(cfg.env), beta=cfg.beta, goal_set=cfg.env.goal_set)
        build_strategy(cfg, goal_space)
        make_sampler(cfg.sampler.name, cfg.population or cfg.env.n_agents, goal_space.n_goals, **cfg.sampler.kwargs())
    except ValueError as error:
        raise ConfigError(f"{error} (coordinator={cfg.coordinator.strategy}, env.layout={cfg.env.layout}, "
                          f"env.goal_set={cfg.env.goal_set}, env.n_agents={cfg.env.n_agents})") from None


def build_strategy(cfg: TrainConfig, goal_space):
    """The run's coordination strategy (with a population: one built for its members)."""
    if cfg.population is None:
        return cfg.coordinator.build(goal_space, cfg.env.n_agents, learner=cfg.algorithm)
    try:
        return cfg.coordinator.build(goal_space, cfg.env.n_agents, learner=cfg.algorithm, n_members=cfg.population)
    except TypeError as error:
        if "n_members" not in str(error):
            raise
        raise ConfigError(f"coordinator={cfg.coordinator.strategy} does not support populations (its config's build "
                          f"takes no n_members); run it with population=null") from None


def validate(cfg: TrainConfig) -> TrainConfig:
    """Check every value of ``cfg``; raise :class:`ConfigError` (a ``ValueError``) naming the key, the bad value
    and what is allowed."""
    check_fields(cfg)
    return cfg


__all__ = ["AlgorithmConfig", "CollectorConfig", "ConfigError", "EnvConfig", "LoggerConfig", "ModelConfig",
           "SamplerConfig", "TrainConfig", "validate"]
