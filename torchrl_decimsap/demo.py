"""The main job until training lands: render a goal-conditioned episode to a GIF, then benchmark the env.

    python -m torchrl_decimsap.demo [--layout landmarks3] [--out outputs/demo] [--seconds 3]

Random actions in a ``LandmarksEnv`` + ``GoalConditioning`` stack (both agents on one cooperative goal), one
frame per step until the episode ends; then ``bench env`` for the layout at 256 worlds.
"""

from __future__ import annotations

import argparse
import json
import pathlib

from torchrl.envs import TransformedEnv

from .bench import bench_env
from .envs import LandmarksEnv
from .envs.render import record_episode
from .transforms import GoalConditioning


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.demo", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--layout", default="landmarks3")
    parser.add_argument("--out", default="outputs/demo")
    parser.add_argument("--seconds", type=float, default=3.0)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    env = TransformedEnv(LandmarksEnv(args.layout, num_envs=1, seed=args.seed),
                         GoalConditioning(goal_set="cooperative", seed=args.seed))
    path = record_episode(env, path=pathlib.Path(args.out) / f"episode_{args.layout}.gif")
    print(f"episode GIF: {path}")
    print(json.dumps(bench_env(args.layout, 256, 2, args.seconds, "goals", seed=args.seed)))


if __name__ == "__main__":
    main()
