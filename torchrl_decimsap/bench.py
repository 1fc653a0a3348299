"""Benchmarks that print numbers (one JSON object per line); not tests.

    python -m torchrl_decimsap.bench env                      # both layouts, 64 and 256 worlds
    python -m torchrl_decimsap.bench env --layout landmarks3 --num-envs 256 --seconds 5 --stack raw

``env`` steps the TorchRL stack with uniformly random actions for a few seconds per configuration, auto-resetting
finished worlds like a collector does, and reports env steps/s (world steps), agent steps/s and the peak
resident memory. Each configuration runs in its own subprocess so that its ``peak_rss_mb`` is its own.
``--stack goals`` (default) measures ``LandmarksEnv`` + ``GoalConditioning``, what training uses;
``--stack raw`` the env alone.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import time

import torch


def peak_rss_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024  # Linux reports KiB


def bench_env(layout: str, num_envs: int, n_agents: int, seconds: float, stack: str, seed: int = 0) -> dict:
    """Random-action throughput of one configuration in this process."""
    from torchrl.envs import TransformedEnv

    from . import keys
    from .envs import LandmarksEnv
    from .transforms import GoalConditioning

    torch.set_num_threads(1)
    env = LandmarksEnv(layout, num_envs=num_envs, n_agents=n_agents, seed=seed)
    if stack == "goals":
        env = TransformedEnv(env, GoalConditioning(seed=seed))
    gen = torch.Generator().manual_seed(seed)
    td = env.reset()

    def run(steps: int):
        nonlocal td
        for _ in range(steps):
            td.set(keys.ACTION, torch.randint(9, (num_envs, n_agents), generator=gen))
            _, td = env.step_and_maybe_reset(td)

    run(20)  # warm-up
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        run(20)
        steps += 20
    elapsed = time.perf_counter() - start
    return {
        "bench": "env",
        "layout": layout,
        "stack": stack,
        "num_envs": num_envs,
        "n_agents": n_agents,
        "env_steps_per_s": round(steps * num_envs / elapsed),
        "agent_steps_per_s": round(steps * num_envs * n_agents / elapsed),
        "batch_steps": steps,
        "seconds": round(elapsed, 2),
        "peak_rss_mb": round(peak_rss_mb(), 1),
        "machine": f"{platform.machine()} {torch.get_num_threads()}t/{_cores()} cores",
        "torch": torch.__version__,
    }


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    env = sub.add_parser("env", help="environment steps/s with random actions")
    env.add_argument("--layout", nargs="+", default=["landmarks3", "landmarks6"])
    env.add_argument("--num-envs", nargs="+", type=int, default=[64, 256])
    env.add_argument("--n-agents", type=int, default=2)
    env.add_argument("--seconds", type=float, default=3.0)
    env.add_argument("--stack", choices=["goals", "raw"], default="goals")
    env.add_argument("--in-process", action="store_true", help="run every configuration in this process")
    args = parser.parse_args(argv)

    if args.what == "env":
        for layout in args.layout:
            for num_envs in args.num_envs:
                if num_envs < 1:
                    parser.error(f"--num-envs must be >= 1, got {num_envs}")
                if args.in_process:
                    print(json.dumps(bench_env(layout, num_envs, args.n_agents, args.seconds, args.stack)), flush=True)
                    continue
                code = (
                    "import json; from torchrl_decimsap.bench import bench_env; "
                    f"print(json.dumps(bench_env({layout!r}, {num_envs}, {args.n_agents}, {args.seconds}, "
                    f"{args.stack!r})))"
                )
                out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
                if out.returncode != 0:
                    sys.stderr.write(out.stderr)
                    raise SystemExit(out.returncode)
                print(out.stdout.strip().splitlines()[-1], flush=True)


if __name__ == "__main__":
    main()
