"""The app's world: Cooperative Landmarks, or a user's env from a factory (``env._target_``; docs/YOUR_ENV.md "In
the app").

A config without ``env._target_`` builds :class:`~torchrl_decimsap.envs.LandmarksEnv` from ``env.layout``, as
every run so far. With ``env._target_: "pkg.module.function"`` the app calls

    function(num_envs=..., device=..., seed=..., max_steps=env.max_steps, **env.kwargs)

once per collection worker (with its share of the worlds), once for the learner's own stack and once per
evaluator, and puts the goal layer on what it returns, with ``env.achievement_key``, ``env.null_action`` and
``env.env_reward_key`` (the contract of :mod:`torchrl_decimsap.transforms.contract`). The env must be a TorchRL
``EnvBase`` of batch ``[num_envs]`` whose agent group is ``agents`` (the learner's keys; rename another group in
the factory with TorchRL's ``RenameTransform``), with ``env.n_agents`` agents and ``env.n_targets`` targets. The
seed given to a factory is below ``2**32`` (VMAS, PettingZoo and gymnasium take 32-bit seeds).

:func:`check_factory` builds one world at validation (before any run directory exists), so that a ``_target_``
that does not import, that returns something else than a TorchRL env, or whose env breaks the contract fails
with a :class:`~torchrl_decimsap.validation.ConfigError` that names what is wrong.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from .validation import ConfigError

FACTORY_SEED_BITS = 32


def is_factory(env_cfg) -> bool:
    """Whether the config's world comes from a factory (``env._target_``) rather than ``env.layout``."""
    return getattr(env_cfg, "_target_", None) is not None


def n_targets(env_cfg) -> int:
    """L: ``env.n_targets`` for a factory env, the layout's landmarks otherwise."""
    if is_factory(env_cfg):
        return env_cfg.n_targets
    from .envs.layouts import get_layout

    return len(get_layout(env_cfg.layout).landmarks)


def config_goal_space(config: dict):
    """The goal space of a run's stored config (a mapping, e.g. an export's): its targets (``env.n_targets`` of a
    factory env, else its layout's landmarks), goal set and beta."""
    from .goals import GoalSpace

    env = config["env"]
    if env.get("_target_") is not None:
        targets = int(env["n_targets"])
    else:
        from .envs.layouts import get_layout

        targets = get_layout(env["layout"]).n_landmarks
    return GoalSpace(targets, beta=float(config.get("beta") or 2.0), goal_set=env["goal_set"])


def goal_settings(env_cfg) -> dict:
    """The goal layer's keyword arguments (:func:`~torchrl_decimsap.transforms.goal_env`): none for Cooperative
    Landmarks (the contract's defaults), the config's for a factory env."""
    if not is_factory(env_cfg):
        return {}
    return {"achievement_key": tuple(env_cfg.achievement_key.split(".")), "null_action": env_cfg.null_action,
            "env_reward_key": env_cfg.env_reward_key}


def load_factory(target: str):
    """The callable named ``target`` (``"pkg.module.function"`` or ``"pkg.module:function"``)."""
    module_name, sep, name = target.partition(":") if ":" in target else target.rpartition(".")
    if not module_name or not name:
        raise ConfigError(f"env._target_={target!r} is not a dotted path; allowed: 'package.module.function' (a "
                          f"function f(num_envs, device, seed, max_steps, **kwargs) returning a TorchRL env)")
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise ConfigError(f"env._target_={target!r}: module {module_name!r} does not import ({error}); allowed: "
                          f"an importable 'package.module.function'") from None
    factory = getattr(module, name, None)
    if not callable(factory):
        raise ConfigError(f"env._target_={target!r}: {module_name!r} has no callable {name!r}; allowed: a "
                          f"function f(num_envs, device, seed, max_steps, **kwargs) returning a TorchRL env")
    return factory


def make_env(env_cfg, num_envs: int, device, seed: int, layout=None):
    """The base env of a run's stack with ``num_envs`` worlds (no goal layer): ``LandmarksEnv`` (on ``layout``, a
    :class:`~torchrl_decimsap.envs.layouts.Layout`, when given; else ``env.layout``), or the factory's env,
    checked to be a TorchRL env of batch ``[num_envs]``."""
    if not is_factory(env_cfg):
        from .envs import LandmarksEnv

        return LandmarksEnv(layout or env_cfg.layout, num_envs=num_envs, n_agents=env_cfg.n_agents, max_steps=env_cfg.max_steps,
                            device=device, seed=seed)
    from torchrl.envs import EnvBase

    target = env_cfg._target_
    env = load_factory(target)(num_envs=num_envs, device=device, seed=int(seed) % 2**FACTORY_SEED_BITS,
                               max_steps=env_cfg.max_steps, **dict(env_cfg.kwargs))
    if not isinstance(env, EnvBase):
        raise ConfigError(f"env._target_={target!r} returned a {type(env).__name__}, not a TorchRL env; allowed: a "
                          f"factory returning a torchrl.envs.EnvBase (e.g. VmasEnv, PettingZooWrapper, a "
                          f"TransformedEnv)")
    if tuple(env.batch_size) != (num_envs,):
        raise ConfigError(f"env._target_={target!r} returned an env of batch {list(env.batch_size)} for "
                          f"num_envs={num_envs}; allowed: batch [num_envs] (wrap an unbatched env in SerialEnv or "
                          f"ParallelEnv inside the factory)")
    return env


@dataclass
class FactoryWorld:
    """A factory env for an evaluator (:class:`~torchrl_decimsap.training.evaluation.GoalEvaluator`): the same
    factory and goal-layer settings as training, with the evaluator's own worlds and seed."""

    env_cfg: object
    device: str

    def make(self, num_envs: int, seed: int):
        return make_env(self.env_cfg, num_envs, self.device, seed)

    @property
    def settings(self) -> dict:
        return goal_settings(self.env_cfg)

    @property
    def achievement_key(self) -> tuple:
        return tuple(self.env_cfg.achievement_key.split("."))


def evaluation_world(env_cfg, device):
    """What an evaluator builds its env from: the layout's name (Cooperative Landmarks), or a :class:`FactoryWorld`."""
    return FactoryWorld(env_cfg, device) if is_factory(env_cfg) else env_cfg.layout


_CHECKED: set = set()


def check_factory(env_cfg, device) -> None:
    """Build one world of the factory env and its goal layer now, and check it against the config: raises
    :class:`ConfigError` naming what is wrong and what the contract needs. Cached per setting."""
    from .transforms.contract import GoalContract

    key = (env_cfg._target_, repr(env_cfg.kwargs), env_cfg.max_steps, str(device), env_cfg.n_agents,
           env_cfg.n_targets, env_cfg.achievement_key, repr(env_cfg.null_action), env_cfg.env_reward_key)
    if key in _CHECKED:
        return
    where = f"env._target_={env_cfg._target_!r}"
    try:
        env = make_env(env_cfg, 1, device, 0)
    except ConfigError:
        raise
    except Exception as error:  # noqa: BLE001 - the user's factory: report what it raised, with the config
        raise ConfigError(f"{where} failed with {type(error).__name__}: {error} (called with num_envs=1, "
                          f"device={device!r}, seed=0, max_steps={env_cfg.max_steps}, and env.kwargs)") from error
    try:
        settings = goal_settings(env_cfg)
        contract = GoalContract(achievement_key=settings["achievement_key"])
        try:
            layout = contract.read(env.observation_spec, env.full_action_spec, env.full_reward_spec,
                                   env.full_done_spec)
        except ValueError as error:
            raise ConfigError(f"{where}: {error}") from None
        if layout.n_agents != env_cfg.n_agents:
            raise ConfigError(f"{where}: its env has {layout.n_agents} agents in group 'agents' but env.n_agents="
                              f"{env_cfg.n_agents}; set env.n_agents={layout.n_agents}")
        if layout.n_targets != env_cfg.n_targets:
            raise ConfigError(f"{where}: its achievement key {env_cfg.achievement_key} has {layout.n_targets} "
                              f"targets but env.n_targets={env_cfg.n_targets}; set env.n_targets={layout.n_targets}")
        from .goals import GoalSpace
        from .transforms import goal_env

        try:
            goal_env(env, "independent", goal_space=GoalSpace(layout.n_targets), seed=0, **settings)
        except ValueError as error:
            raise ConfigError(f"{where}: {error}") from None
    finally:
        if not env.is_closed:
            env.close()
    _CHECKED.add(key)


__all__ = ["FactoryWorld", "check_factory", "config_goal_space", "evaluation_world", "goal_settings", "is_factory", "load_factory", "make_env", "n_targets"]
