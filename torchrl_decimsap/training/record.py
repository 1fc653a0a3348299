"""An annotated GIF of a trained run's episode, for any goal and any group of members.

    python -m torchrl_decimsap.training.record <run_dir> [--goal 110] [--members 0 3] [--seed 0] [--out ep.gif]

``--goal``: every agent holds that goal (the coordinated evaluation's setting, SPEC 6); without it the run's own
coordinator hands out the goals (gcg: a leader, its message, the follower's decoded goal), from its learned state
in the checkpoint. ``--members``: with a population, the members in the slots (default: the first ones). The
frames show the goals as rings, the members, the leader and message, the step and a mark per achieved goal
(:mod:`torchrl_decimsap.envs.annotate`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from torchrl.envs import ExplorationType, TransformedEnv, set_exploration_type

from ..env_factory import is_factory
from ..envs import LandmarksEnv
from ..envs.render import record_episode
from ..population import FixedGroup
from ..transforms import FixedMembers, GoalConditioning, GoalCoordinator
from .components import load_run


def record_run(run_dir: str | Path, path: str | Path = "episode.gif", goal: str | None = None,
               members: list[int] | None = None, seed: int = 0, deterministic: bool = False, size: int = 400) -> Path:
    """Play one episode of the run's last checkpoint into an annotated GIF at ``path``; returns the path."""
    from ..config_files import load_config

    run_dir = Path(run_dir)
    cfg = load_config(run_dir / "config.yaml")
    if is_factory(cfg.env):
        raise ValueError(f"{run_dir} trained on a factory env (env._target_={cfg.env._target_!r}); recording draws "
                         f"Cooperative Landmarks only (render your env's frames with its own renderer)")
    c = load_run(run_dir)
    e, P = cfg.env, cfg.population
    if members is not None and P is None:
        raise ValueError(f"--members {members}: the run at {run_dir} has no population (population=null)")
    if P is not None:
        members = list(range(e.n_agents)) if members is None else [int(m) for m in members]
        FixedGroup(P, members)  # checks the group
    base = LandmarksEnv(e.layout, num_envs=1, n_agents=e.n_agents, max_steps=e.max_steps, seed=seed)
    observe = c.coordinator.observe_other_goals
    if goal is not None:
        transforms = [GoalConditioning(c.goal_space, goals=[goal] * e.n_agents, observe_other_goals=observe, seed=seed)]
        if P is not None:
            transforms.append(FixedMembers(torch.tensor([members]), P))
    else:  # the run's coordinator, with its learned state, hands out the goals to the chosen group
        draw = FixedGroup(P, members) if P is not None else None
        coordinator = GoalCoordinator(c.coordinator.strategy, c.coordinator.sampler, 1, seed=seed, draw=draw)
        transforms = [coordinator, GoalConditioning(c.goal_space, observe_other_goals=observe, seed=seed)]
    env = TransformedEnv(base)
    for t in transforms:
        env.append_transform(t)
    mode = ExplorationType.DETERMINISTIC if deterministic else ExplorationType.RANDOM
    torch.manual_seed(seed)
    with set_exploration_type(mode), torch.no_grad():
        return record_episode(env, c.actor.eval(), path, size=size)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.training.record", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("--goal", default=None, help="a goal name (e.g. 110) for every agent; default: the run's "
                                                      "coordinator picks")
    parser.add_argument("--members", type=int, nargs="+", default=None, help="population members, one per slot")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--deterministic", action="store_true")
    parser.add_argument("--out", type=Path, default=None, help="default: <run_dir>/episode_<goal>_<members>.gif")
    args = parser.parse_args(argv)
    out = args.out or args.run_dir / (f"episode_{args.goal or 'coordinator'}"
                                      + (f"_{'-'.join(map(str, args.members))}" if args.members else "") + ".gif")
    print(record_run(args.run_dir, out, args.goal, args.members, args.seed, args.deterministic))


if __name__ == "__main__":
    main()
