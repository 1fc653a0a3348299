"""The training loop, in the order of the paper's Algorithm 1 (SPEC.md sections 4-7).

    collect a batch (TorchRL Collector; goals handed out by the coordinator at every reset)
    -> coordinator.update(batch)        the game's matrices and the agents' samplers learn
    -> advantages (MultiAgentGAE) -> PPO epochs (per agent, own rewards)
    -> every few iterations: the coordinated evaluation
    -> log (metrics.jsonl, wandb/csv) -> checkpoint

Run directory: ``config.yaml`` (the composed config), ``metrics.jsonl``, ``checkpoint.pt``, ``gcg_matrices.pt``
(gcg: the matrices at every evaluation), and at the end ``curves.png``, ``gcg_matrices.png`` and
``summary.json``. ``summary.json`` is written last: a directory without it is an unfinished run, which
``resume=true`` continues from its last checkpoint to the same total budget.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass
from datetime import datetime
from pathlib import Path

import torch
from omegaconf import OmegaConf
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.envs import InitTracker
from tqdm import tqdm

from .. import keys
from ..config import TrainConfig, validate
from ..envs import LandmarksEnv
from ..goals import GoalSpace
from ..learners import (
    PPOLearner,
    add_critic_inputs,
    critic_input_module,
    make_actor,
    make_critic,
    recurrent_primers,
)
from ..measures import training_measures
from ..transforms import GoalCoordinator, goal_env
from .checkpoint import load_checkpoint, save_checkpoint
from .evaluation import CoordinatedEvaluator
from .logging import MetricsLog, read_metrics

SUMMARY = "summary.json"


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


def strategy_kwargs(cfg: TrainConfig) -> dict:
    c = cfg.coordinator
    if c.strategy == "aligned":
        return {"p": c.p, "target_alignment": c.target_alignment}
    if c.strategy == "gcg":
        return {"messages": c.messages, "temperature": c.temperature, "alpha": c.alpha,
                "keep_unvisited": c.keep_unvisited, "schedule": c.schedule}
    return {}


def build(cfg: TrainConfig) -> Components:
    """Every piece of a run from its config; raises before any file is written when something is wrong."""
    validate(cfg)
    torch.manual_seed(cfg.seed)
    e = cfg.env
    base = LandmarksEnv(e.layout, num_envs=e.num_envs, n_agents=e.n_agents, max_steps=e.max_steps,
                        device=cfg.device, seed=cfg.seed)
    goal_space = GoalSpace(base.n_landmarks, beta=cfg.beta, goal_set=e.goal_set)
    sampler_kwargs = {"eps": cfg.sampler.eps, "window": cfg.sampler.window} if cfg.sampler.name != "uniform" else {}
    coordinator = GoalCoordinator.make(cfg.coordinator.strategy, goal_space, e.n_agents, e.num_envs,
                                       sampler=cfg.sampler.name, sampler_kwargs=sampler_kwargs, seed=cfg.seed,
                                       **strategy_kwargs(cfg))
    env = goal_env(base, coordinator, seed=cfg.seed)
    m, recurrent = cfg.model, cfg.model.name == "gru"
    if recurrent:  # hidden states travel with the data, zeroed at every reset
        env.append_transform(InitTracker())
        env.append_transform(recurrent_primers(e.num_envs, e.n_agents, m.hidden))
    obs_dim = env.observation_spec[keys.OBSERVATION].shape[-1]
    actor = make_actor(obs_dim, e.n_agents, m.hidden, m.layers, m.activation, cfg.device, m.name)
    critic = make_critic(cfg.algorithm.name, obs_dim, e.n_agents, base.n_landmarks, m.hidden, m.layers,
                         m.activation, cfg.device, m.name)
    policy = actor
    if recurrent:  # the critic runs during collection too, so that its hidden state is carried
        features = critic_input_module(cfg.algorithm.name)
        policy = TensorDictSequential(actor, *([features] if features else []), critic)
    learner = PPOLearner(cfg.algorithm, actor, critic)
    evaluator = CoordinatedEvaluator(e.layout, e.n_agents, goal_space, cfg.eval_episodes, e.max_steps,
                                     coordinator.observe_other_goals, seed=cfg.seed + 10_000, device=cfg.device,
                                     recurrent_hidden=m.hidden if recurrent else 0)
    return Components(env, coordinator, actor, critic, learner, evaluator, goal_space, policy)


def _comparable(cfg: TrainConfig) -> dict:
    d = asdict(cfg)
    for k in ("run_dir", "resume", "progress"):
        d.pop(k)
    return d


def find_unfinished_run(cfg: TrainConfig, roots=("outputs", "runs")) -> Path | None:
    """The newest run directory with the same config (up to run_dir/resume/progress) and no summary yet."""
    from ..hydra_config import load_config

    found = []
    for root in roots:
        for path in Path(root).glob("**/config.yaml") if Path(root).exists() else []:
            run = path.parent
            if (run / SUMMARY).exists() or not (run / "checkpoint.pt").exists():
                continue
            try:
                if _comparable(load_config(path)) == _comparable(cfg):
                    found.append(run)
            except Exception:  # noqa: BLE001 - not one of ours
                continue
    return max(found, key=lambda p: (p / "checkpoint.pt").stat().st_mtime) if found else None


def resolve_run_dir(cfg: TrainConfig) -> Path:
    if cfg.resume and not cfg.run_dir:
        found = find_unfinished_run(cfg)
        if found is None:
            raise FileNotFoundError("resume=true: no unfinished run with this config under outputs/ or runs/; "
                                    "pass run_dir=<path> to name one")
        return found
    if cfg.run_dir:
        return Path(cfg.run_dir)
    stamp = datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    return Path("runs") / f"{stamp}_{cfg.coordinator.strategy}_{cfg.env.layout}_b{cfg.beta}_s{cfg.seed}"


def _rng_state(c: Components, ppo_gen: torch.Generator) -> dict:
    base = c.env.base_env
    return {"torch": torch.get_rng_state(), "env": base._rng.get_state(), "ppo": ppo_gen.get_state(),
            "conditioning": c.env.transform[1]._rng.get_state()}


def _set_rng_state(c: Components, ppo_gen: torch.Generator, state: dict) -> None:
    torch.set_rng_state(state["torch"])
    c.env.base_env._rng.set_state(state["env"])
    ppo_gen.set_state(state["ppo"])
    c.env.transform[1]._rng.set_state(state["conditioning"])


def train(cfg: TrainConfig) -> dict:
    """Train (or resume) one run; returns ``run_dir``, ``final`` (the last evaluation) and a ``summary`` text."""
    c = build(cfg)
    run_dir = resolve_run_dir(cfg)
    if (run_dir / SUMMARY).exists():
        if not cfg.resume:
            raise FileExistsError(f"{run_dir} holds a complete run; pick another run_dir (or resume=true to read it)")
        summary = json.loads((run_dir / SUMMARY).read_text())
        return {"run_dir": str(run_dir), "final": summary["final"], "summary": f"already complete: {run_dir}"}
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    run_dir.mkdir(parents=True, exist_ok=True)
    (run_dir / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.structured(cfg)))
    ppo_gen = torch.Generator().manual_seed(cfg.seed)
    is_gcg = cfg.coordinator.strategy == "gcg"
    iteration, frames, wall, matrices = 0, 0, 0.0, {"iteration": [], "frames": [], "matrices": []}
    state = load_checkpoint(run_dir) if cfg.resume else None
    if state is not None:
        c.learner.load_state_dict(state["learner"])
        c.learner.optimizer.load_state_dict(state["optimizer"])
        c.coordinator.load_state_dict(state["coordinator"])
        _set_rng_state(c, ppo_gen, state["rng"])
        iteration, frames, wall, matrices = state["iteration"], state["frames"], state["wall_time_s"], state["matrices"]
        kept = [r for r in read_metrics(run_dir) if r["iteration"] <= iteration]
        (run_dir / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in kept))
    elif (run_dir / "metrics.jsonl").exists():
        (run_dir / "metrics.jsonl").unlink()
    log = MetricsLog(run_dir, cfg)
    remaining = cfg.total_frames - frames
    collector = Collector(c.env, c.policy, frames_per_batch=cfg.algorithm.frames_per_batch,
                          total_frames=max(remaining, cfg.algorithm.frames_per_batch),
                          auto_register_policy_transforms=False)
    bar = tqdm(total=cfg.total_frames, initial=frames, unit="fr", disable=not cfg.progress, dynamic_ncols=True)
    last_eval, start = {}, time.perf_counter() - wall
    try:
        for batch in collector if remaining > 0 else []:
            iteration += 1
            frames += batch.numel()
            row = {"iteration": iteration, "frames": frames}
            row.update(c.coordinator.update(batch))  # Algorithm 1: the coordinator learns from the batch first
            row.update(training_measures(batch, c.goal_space))
            add_critic_inputs(cfg.algorithm.name, batch, c.actor)
            row.update(c.learner.learn(batch, c.coordinator, ppo_gen))
            collector.update_policy_weights_()
            last = frames >= cfg.total_frames
            if iteration % cfg.eval_every == 0 or last:
                last_eval = c.evaluator.run(c.actor, cfg.eval_deterministic)
                row.update(last_eval)
                if is_gcg:
                    matrices["iteration"].append(iteration)
                    matrices["frames"].append(frames)
                    matrices["matrices"].append(c.coordinator.strategy.matrices.clone())
            row["wall_time_s"] = round(time.perf_counter() - start, 3)
            log.write(row)
            bar.update(batch.numel())
            bar.set_postfix(fps=f"{frames / max(row['wall_time_s'], 1e-9):.0f}",
                            eval=f"{last_eval.get('eval/reward_normalized', float('nan')):.3f}",
                            align=f"{row.get('train/alignment', float('nan')):.2f}")
            if iteration % cfg.checkpoint_every == 0 or last:
                save_checkpoint(run_dir, {
                    "iteration": iteration, "frames": frames, "wall_time_s": row["wall_time_s"],
                    "learner": c.learner.state_dict(), "optimizer": c.learner.optimizer.state_dict(),
                    "coordinator": c.coordinator.state_dict(), "rng": _rng_state(c, ppo_gen), "matrices": matrices,
                })
                if is_gcg:
                    torch.save(matrices, run_dir / "gcg_matrices.pt")
            if last:
                break
    finally:
        bar.close()
        collector.shutdown()
        log.close()
    return finish(run_dir, cfg, c, matrices)


def finish(run_dir: Path, cfg: TrainConfig, c: Components, matrices: dict) -> dict:
    """Figures and ``summary.json`` (written last: it marks the run complete)."""
    from ..analysis.plots import plot_curves, plot_matrices

    rows = read_metrics(run_dir)
    title = f"{cfg.coordinator.strategy}, {cfg.env.layout}, beta={cfg.beta}, seed={cfg.seed}"
    figure = plot_curves(rows, run_dir / "curves.png", title)
    if cfg.coordinator.strategy == "gcg":
        plot_matrices(c.coordinator.strategy.matrices, c.goal_space.names, run_dir / "gcg_matrices.png", title)
    evals = [r for r in rows if r.get("eval/reward_normalized") is not None]
    final = {k: v for k, v in (evals[-1] if evals else {}).items() if not k.startswith(("eval/goal/", "train/goal/"))}
    summary = {"run_dir": str(run_dir), "figure": str(figure), "frames": rows[-1]["frames"] if rows else 0,
               "wall_time_s": rows[-1]["wall_time_s"] if rows else 0.0, "final": final}
    (run_dir / SUMMARY).write_text(json.dumps(summary, indent=1))
    text = (f"run: {run_dir}\nfigure: {figure}\nframes: {summary['frames']}  wall time: {summary['wall_time_s']:.0f} s\n"
            + "  ".join(f"{k}={v:.3f}" for k, v in final.items()
                        if k in ("eval/reward_normalized", "eval/success_rate", "train/alignment")
                        and isinstance(v, float)))
    return {"run_dir": str(run_dir), "final": final, "summary": text}
