"""Benchmarks that print numbers (one JSON object per line); not tests.

    python -m torchrl_decimsap.bench env                      # both layouts, 64, 256, 1024 and 4096 worlds
    python -m torchrl_decimsap.bench env --layout landmarks3 --num-envs 256 --seconds 5 --stack raw

``env`` steps the TorchRL stack with uniformly random actions for a few seconds per configuration, auto-resetting
finished worlds like a collector does, and reports env steps/s (world steps), agent steps/s, the time to build
the stack (``construct_s``) and to reset it the first time (``first_reset_s``), and the peak resident memory.
Each configuration runs in its own subprocess so that its ``peak_rss_mb`` and timings are its own.
``--stack goals`` (default) measures ``LandmarksEnv`` + ``GoalConditioning``, what training uses;
``--stack raw`` the env alone.

    python -m torchrl_decimsap.bench train                    # the default config and the paper preset
    python -m torchrl_decimsap.bench train --preset default --iterations 10 --override env.num_envs=256

``train`` runs the real training loop (collection + coordinator update + PPO; no evaluation) for a few
iterations after one warm-up iteration and reports end-to-end env steps/s, the share of time spent collecting,
and the peak resident memory; then, in the same process, the env alone (the same worlds and goal stack, random
actions, through the same collector) and the learner alone (PPO epochs on one collected batch, again and again),
and the end-to-end figure as a fraction of min(env alone, learner alone). ``--competitor`` adds a line with one
CPU-bound process running beside it (started and stopped by the benchmark), as a fraction of the quiet figure.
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
    tick = time.perf_counter()
    env = LandmarksEnv(layout, num_envs=num_envs, n_agents=n_agents, seed=seed)
    if stack == "goals":
        env = TransformedEnv(env, GoalConditioning(seed=seed))
    construct = time.perf_counter() - tick
    gen = torch.Generator().manual_seed(seed)
    tick = time.perf_counter()
    td = env.reset()
    first_reset = time.perf_counter() - tick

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
        "construct_s": round(construct, 3),
        "first_reset_s": round(first_reset, 3),
        "peak_rss_mb": round(peak_rss_mb(), 1),
        "machine": f"{platform.machine()} {torch.get_num_threads()}t/{_cores()} cores",
        "torch": torch.__version__,
    }


TRAIN_PRESETS = {"default": [], "paper": ["algorithm=ippo_paper"]}


def bench_train(preset: str, iterations: int, overrides: list[str], threads: int = 0) -> dict:
    """End-to-end training throughput of one configuration, collected as a run collects
    (``collector.workers`` worker processes one batch ahead, or in this process with 0)."""

    from .hydra_config import compose_config
    from .learners import add_critic_inputs
    from .measures import training_measures
    from .training import build
    from .training.collection import make_collection
    from torchrl.collectors import Collector

    cfg = compose_config(TRAIN_PRESETS[preset] + ["logger=none", "progress=false"] + overrides
                         + ([f"threads={threads}"] if threads else []))
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    c = build(cfg)
    fpb = cfg.algorithm.frames_per_batch
    collection = make_collection(cfg, c, fpb * (iterations + 1))
    wait = learn = 0.0
    tick = time.perf_counter()
    try:
        for i, batch in enumerate(collection):
            t0 = time.perf_counter()
            c.coordinator.update(batch)
            training_measures(batch, c.goal_space)
            add_critic_inputs(cfg.algorithm.name, batch, c.actor)
            c.learner.learn(batch, c.ppo_generator)
            t1 = time.perf_counter()
            if i == 0:  # warm-up (and the workers' start)
                start = t1
            else:
                wait += t0 - tick
                learn += t1 - t0
            tick = time.perf_counter()
        elapsed = time.perf_counter() - start
        worker_rss = [s.get("peak_rss_mb", 0.0) for s in getattr(collection, "stats", [])]
    finally:
        collection.shutdown()
    env_alone = _env_alone(c.env, fpb, iterations)
    fresh = Collector(c.env, c.policy, frames_per_batch=fpb, total_frames=fpb, auto_register_policy_transforms=False)
    batch = next(iter(fresh))  # an unprocessed batch for the learner alone
    fresh.shutdown()
    learner_alone = _learner_alone(c, cfg, batch, iterations)
    e2e = fpb * iterations / elapsed
    learner_rss = peak_rss_mb()
    return {
        "bench": "train", "preset": preset, "overrides": overrides, "layout": cfg.env.layout,
        "algorithm": cfg.algorithm.name, "num_envs": cfg.env.num_envs, "frames_per_batch": fpb,
        "epochs": cfg.algorithm.epochs, "minibatch_size": cfg.algorithm.minibatch_size, "hidden": cfg.model.hidden,
        "workers": cfg.collector.workers, "iterations": iterations, "env_steps_per_s": round(e2e),
        "wait_share": round(wait / (wait + learn), 3), "seconds": round(elapsed, 1),
        "env_alone_steps_per_s": round(env_alone), "learner_alone_steps_per_s": round(learner_alone),
        "fraction_of_min": round(e2e / min(env_alone, learner_alone), 3),
        "peak_rss_mb": round(learner_rss + sum(worker_rss), 1), "peak_rss_mb_learner": round(learner_rss, 1),
        "peak_rss_mb_workers": [round(r, 1) for r in worker_rss], "torch_threads": torch.get_num_threads(),
        "machine": f"{platform.machine()} {_cores()} cores", "torch": torch.__version__,
    }


def _env_alone(env, frames_per_batch: int, iterations: int) -> float:
    """Env steps/s of the training env stack with random actions, collected as in training."""
    from torchrl.collectors import Collector

    collector = Collector(env, None, frames_per_batch=frames_per_batch,
                          total_frames=frames_per_batch * (iterations + 1))
    for i, _ in enumerate(collector):
        if i == 0:
            start = time.perf_counter()
    collector.shutdown()
    return frames_per_batch * iterations / (time.perf_counter() - start)


def _learner_alone(c, cfg, batch, iterations: int) -> float:
    """Env steps/s the learner alone would allow: PPO epochs (and the coordinator update) on a collected batch."""
    from .learners import add_critic_inputs

    start = time.perf_counter()
    for _ in range(iterations):
        data = batch.clone()
        c.coordinator.update(data)
        add_critic_inputs(cfg.algorithm.name, data, c.actor)
        c.learner.learn(data, c.ppo_generator)
    return batch.numel() * iterations / (time.perf_counter() - start)


def _with_competitor(code: str) -> str:
    """Run ``code`` (a benchmark) with one CPU-bound process beside it."""
    competitor = subprocess.Popen([sys.executable, "-c", "while True: pass"])
    try:
        return _subprocess_json(code)
    finally:
        competitor.kill()
        competitor.wait()


def _subprocess_json(code: str) -> str:
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    if out.returncode != 0:
        sys.stderr.write(out.stderr)
        raise SystemExit(out.returncode)
    return out.stdout.strip().splitlines()[-1]


def _cores() -> int:
    import os

    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.bench", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = parser.add_subparsers(dest="what", required=True)
    env = sub.add_parser("env", help="environment steps/s with random actions")
    env.add_argument("--layout", nargs="+", default=["landmarks3", "landmarks6"])
    env.add_argument("--num-envs", nargs="+", type=int, default=[64, 256, 1024, 4096])
    env.add_argument("--n-agents", type=int, default=2)
    env.add_argument("--seconds", type=float, default=3.0)
    env.add_argument("--stack", choices=["goals", "raw"], default="goals")
    env.add_argument("--in-process", action="store_true", help="run every configuration in this process")
    tr = sub.add_parser("train", help="end-to-end training env steps/s")
    tr.add_argument("--preset", nargs="+", choices=sorted(TRAIN_PRESETS), default=["default", "paper"])
    tr.add_argument("--iterations", type=int, default=None, help="timed iterations (default 8; paper preset 2)")
    tr.add_argument("--override", nargs="*", default=[], help="Hydra overrides, e.g. env.num_envs=256")
    tr.add_argument("--threads", type=int, default=0,
                    help="torch threads of the learner and of each worker (default: the config's, 1)")
    tr.add_argument("--competitor", action="store_true",
                    help="also run end to end with one CPU-bound process beside it")
    args = parser.parse_args(argv)

    if args.what == "train":
        for preset in args.preset:
            iters = args.iterations or (2 if preset == "paper" else 8)
            code = ("import json; from torchrl_decimsap.bench import bench_train; "
                    f"print(json.dumps(bench_train({preset!r}, {iters}, {args.override!r}, {args.threads})))")
            quiet = _subprocess_json(code)
            print(quiet, flush=True)
            if args.competitor:
                shared = json.loads(_with_competitor(code))
                shared["competitor"] = "one CPU-bound process"
                shared["fraction_of_quiet"] = round(shared["env_steps_per_s"] / json.loads(quiet)["env_steps_per_s"], 3)
                print(json.dumps(shared), flush=True)
        return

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
                print(_subprocess_json(code), flush=True)


if __name__ == "__main__":
    main()
