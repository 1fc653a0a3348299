"""Every piece of a run from its config, the random streams that drive them, and a trained run loaded back.

Each piece draws from its own stream of the root seed (:data:`~torchrl_decimsap.seeding.STREAMS`): torch's
global generator (network initialisation and the policy's draws in collection), the training env's spawns,
GoalConditioning's goals, the coordinator, PPO's minibatch order and the evaluation (which runs inside its own
fork of torch's generator), so that changing ``eval_every`` or ``eval_episodes`` leaves training unchanged.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import torch
from tensordict.nn import TensorDictSequential
from torchrl.envs import InitTracker

from .. import keys
from ..config import TrainConfig, build_strategy, validate
from ..env_factory import evaluation_world, goal_settings, make_env, n_targets
from ..goals import GoalSpace
from ..learners import PPOLearner, critic_input_module, make_actor, make_critic, recurrent_primers
from ..population import MemberDraw, ordered_groups
from ..samplers import make_sampler
from ..seeding import stream_seed
from ..transforms import GoalCoordinator, goal_env, goal_layer
from .evaluation import CoordinatedEvaluator


@dataclass
class Components:
    env: object
    coordinator: GoalCoordinator
    actor: torch.nn.Module
    critic: torch.nn.Module
    learner: PPOLearner
    evaluator: CoordinatedEvaluator
    goal_space: GoalSpace
    policy: torch.nn.Module
    """What the collector runs: the actor (and, for recurrent models, the critic, to carry its state)."""
    ppo_generator: torch.Generator
    """PPO's minibatch order."""


@dataclass
class Collection:
    """What collects a run's training data: its env stack (with the coordinator inside) and its policy."""
    env: object
    coordinator: GoalCoordinator
    actor: torch.nn.Module
    critic: torch.nn.Module
    policy: torch.nn.Module


def build_collection(cfg: TrainConfig, num_envs: int, worker: int | None = None, strategy=None,
                     sampler=None, layout=None) -> Collection:
    """The env stack and the networks of a run with ``num_envs`` worlds.

    ``worker``: build the pieces of that collection worker (its own spawn, goal and coordinator streams); the
    caller seeds torch's generator. ``strategy``, ``sampler`` and ``layout`` (a
    :class:`~torchrl_decimsap.envs.layouts.Layout`): use these objects (e.g. sent to a worker process, which
    may not know a plug-in registered at run time) instead of building them from the config.
    """
    seed = lambda stream: stream_seed(cfg.seed, stream, worker)  # noqa: E731
    e = cfg.env
    base = make_env(e, num_envs, cfg.device, seed("spawn"), layout)
    goal_space = strategy.goal_space if strategy is not None else GoalSpace(n_targets(e), beta=cfg.beta,
                                                                             goal_set=e.goal_set)
    if strategy is None:
        strategy = build_strategy(cfg, goal_space)
    if sampler is None:
        sampler = make_sampler(cfg.sampler.name, cfg.population or e.n_agents, goal_space.n_goals,
                               **cfg.sampler.kwargs())
    draw = MemberDraw(cfg.population, e.n_agents) if cfg.population is not None else None
    coordinator = GoalCoordinator(strategy, sampler, num_envs, seed=seed("coordinator"), draw=draw)
    env = goal_env(base, coordinator, **goal_settings(e))
    goal_layer(env)[1].generator.manual_seed(seed("goals"))
    m, recurrent = cfg.model, cfg.model.name == "gru"
    if recurrent:  # hidden states travel with the data, zeroed at every reset
        env.append_transform(InitTracker())
        env.append_transform(recurrent_primers(num_envs, e.n_agents, m.hidden))
    obs_dim = env.observation_spec[keys.OBSERVATION].shape[-1]
    action_spec = env.full_action_spec[keys.ACTION]
    actor = make_actor(obs_dim, e.n_agents, m.hidden, m.layers, m.activation, cfg.device, m.name, cfg.population,
                       action_spec=action_spec)
    critic = make_critic(cfg.algorithm.name, obs_dim, e.n_agents, goal_space.n_targets, m.hidden, m.layers,
                         m.activation, cfg.device, m.name, cfg.population, action_spec=action_spec)
    policy = actor
    if recurrent:  # the critic runs during collection too, so that its hidden state is carried
        features = critic_input_module(cfg.algorithm.name, actor.action_head)
        policy = TensorDictSequential(actor, *([features] if features else []), critic)
    return Collection(env, coordinator, actor, critic, policy)


def build(cfg: TrainConfig, num_envs: int | None = None, validated: bool = False) -> Components:
    """Every piece of a run from its config; raises before any file is written when something is wrong.

    ``num_envs`` replaces ``env.num_envs`` (e.g. 1 to load a trained policy cheaply); ``validated``: the caller
    has just run :func:`~torchrl_decimsap.config.validate` on ``cfg`` (else it runs here).
    """
    if not validated:
        validate(cfg)
    seed = lambda stream: stream_seed(cfg.seed, stream)  # noqa: E731
    torch.manual_seed(seed("init"))
    e, m = cfg.env, cfg.model
    col = build_collection(cfg, num_envs or e.num_envs)
    stale = cfg.collector.workers > 0 and cfg.collector.overlap  # batches one update old
    learner = PPOLearner(cfg.algorithm, col.actor, col.critic, stale=stale, sequence_length=m.sequence_length)
    groups = None
    if cfg.population is not None:  # a fixed sample of groups, from the evaluation's stream (not torch's generator)
        groups = ordered_groups(cfg.population, e.n_agents, cfg.eval_groups,
                                torch.Generator().manual_seed(seed("evaluation")))
    evaluator = CoordinatedEvaluator(evaluation_world(e, cfg.device), e.n_agents, col.coordinator.goal_space,
                                     cfg.eval_episodes, e.max_steps, col.coordinator.observe_other_goals, seed=seed("evaluation"),
                                     device=cfg.device, recurrent_hidden=m.hidden if m.name == "gru" else 0,
                                     groups=groups, n_members=cfg.population)
    ppo_generator = torch.Generator().manual_seed(seed("ppo"))
    return Components(col.env, col.coordinator, col.actor, col.critic, learner, evaluator,
                      col.coordinator.goal_space, col.policy, ppo_generator)


def spawn_generator(env):
    """The base env's own spawn generator (``LandmarksEnv.generator``), or ``None`` (a factory env's randomness
    is its own: VMAS draws from torch's generator, which the run's state holds)."""
    rng = getattr(env.base_env, "generator", None)
    return rng if isinstance(rng, torch.Generator) else None


def stack_rng_state(env) -> dict:
    """The random streams of a run's env stack: the base env's spawns (``None`` for a factory env) and the goals'."""
    spawn = spawn_generator(env)
    return {"env": None if spawn is None else spawn.get_state(), "conditioning": goal_layer(env)[1].generator.get_state()}


def set_stack_rng_state(env, state: dict) -> None:
    spawn = spawn_generator(env)
    if spawn is not None and state["env"] is not None:
        spawn.set_state(state["env"])
    goal_layer(env)[1].generator.set_state(state["conditioning"])


def rng_state(c: Components) -> dict:
    return {"torch": torch.get_rng_state(), **stack_rng_state(c.env), "ppo": c.ppo_generator.get_state()}


def set_rng_state(c: Components, state: dict) -> None:
    torch.set_rng_state(state["torch"])
    set_stack_rng_state(c.env, state)
    c.ppo_generator.set_state(state["ppo"])


def restore(c: Components, state: dict, lr: float) -> None:
    """A checkpoint's learned state (networks, optimiser, coordinator) and random streams into freshly built
    components; raises when they do not fit (other shapes). The optimiser runs at ``lr``, the config's
    ``algorithm.lr``: a plain resume cannot change it, a branch (:mod:`torchrl_decimsap.branch`) may, and
    ``load_state_dict`` alone would bring back the checkpoint's rate."""
    c.learner.load_state_dict(state["learner"])
    c.learner.optimizer.load_state_dict(state["optimizer"])
    for group in c.learner.optimizer.param_groups:
        group["lr"] = lr
    c.coordinator.load_state_dict(state["coordinator"])
    set_rng_state(c, state["rng"])


def load_policy(run_dir: str | Path):
    """A trained run's policy in one call: the actor of ``run_dir``'s last checkpoint, in eval mode.

    It reads ``("agents", "observation")`` (the goal-conditioned observation of the run's env stack) and writes
    ``("agents", "action")``; use it with :class:`~torchrl_decimsap.training.CoordinatedEvaluator`,
    :func:`~torchrl_decimsap.envs.render.record_episode` or an env from :func:`load_run`. Its actions are
    sampled; for the mode, call it under ``torchrl.envs.set_exploration_type(ExplorationType.DETERMINISTIC)``.
    """
    return load_run(run_dir).actor.eval()


def load_run(run_dir: str | Path, num_envs: int | None = 1) -> Components:
    """A run's pieces (config from ``config.yaml``, networks, optimiser and coordinator from its last checkpoint),
    with ``num_envs`` worlds in its env (``None``: the run's own number)."""
    from ..config_files import load_config
    from .checkpoint import load_checkpoint

    run_dir = Path(run_dir)
    cfg = load_config(run_dir / "config.yaml")
    state = load_checkpoint(run_dir)
    if state is None:
        raise FileNotFoundError(f"{run_dir} has no checkpoint.pt yet: nothing trained to load")
    c = build(cfg, num_envs=num_envs)
    c.learner.load_state_dict(state["learner"])
    learned = state["coordinator"]
    if num_envs is not None and num_envs != cfg.env.num_envs:  # per-world buffers of another shape: keep the
        learned = {k: v for k, v in learned.items() if k not in GoalCoordinator.PER_WORLD}  # learned state only
    c.coordinator.load_state_dict(learned, strict=False)
    return c


__all__ = ["Collection", "Components", "build", "build_collection", "load_policy", "load_run", "restore", "rng_state", "set_rng_state",
           "set_stack_rng_state", "spawn_generator", "stack_rng_state"]
