"""The training loop, in the order of the paper's Algorithm 1 (SPEC.md sections 4-7).

    collect a batch (TorchRL Collector, in worker processes one batch ahead: .collection; goals handed out by
                     the coordinator at every reset)
    -> coordinator.update(batch)        the game's matrices and the agents' samplers learn
    -> advantages (MultiAgentGAE) -> PPO epochs (per agent, own rewards)
    -> every few iterations: the coordinated evaluation, and the authors' fixed-budget one (SPEC 6;
       ``eval_authors``, :mod:`.authors_evaluation`)
    -> log (metrics.jsonl, wandb/csv) -> checkpoint

Run directory: ``config.yaml`` (the composed config), ``provenance.json`` (code and versions of every start),
``metrics.jsonl``, ``checkpoint.pt``, ``snapshots.pt`` (strategies with a snapshot, e.g. gcg's matrices, at every
evaluation), and at the end ``curves.png``, the strategy's figures (gcg: ``gcg_matrices.png``) and
``summary.json`` (with a population also ``cross_play.json`` and ``cross_play.png``,
:mod:`.cross_play`, and ``roles.json``, :mod:`.roles`). ``summary.json`` is written last: a directory
without it is an unfinished run, which ``resume=true`` continues from its last checkpoint to the same total
budget (:mod:`.run_dir` says what a start may do with a directory).

What a resumed run keeps: every metrics row up to the last checkpoint (later rows are dropped and recomputed),
the networks, optimiser, coordinator (matrices, samplers, generator) and every random stream, the frame and
iteration counters, and the budget, and with collection workers every worker's random streams. What differs
from an uninterrupted run: the episodes in flight at the checkpoint are not continued (every world starts a fresh
episode), and with workers the first batch after the resume is collected with the checkpoint's weights (one
update fresher than uninterrupted), so the trajectory after the resume differs.
"""

from __future__ import annotations

import json
import time
from datetime import datetime
from pathlib import Path

import torch
from omegaconf import OmegaConf
from tqdm import tqdm

from ..config import TrainConfig, validate
from ..learners import add_critic_inputs
from ..measures import training_measures
from .authors_evaluation import authors_evaluator
from .checkpoint import load_checkpoint, save_checkpoint
from .collection import make_collection
from .components import Components, build, restore, rng_state
from .logging import MetricsLog, read_metrics, write_metrics
from .provenance import record_start
from .run_dir import CONFIG, SUMMARY, RunRefused, clear_run, find_unfinished_run, plan


def resolve_run_dir(cfg: TrainConfig) -> Path:
    """``run_dir``; with ``resume=true`` and none given, the newest unfinished run with this config under
    ``outputs/`` or ``runs/``; else a new directory under ``runs/``."""
    if cfg.run_dir:
        return Path(cfg.run_dir)
    if cfg.resume:
        found = find_unfinished_run(cfg)
        if found is None:
            raise RunRefused("resume=true: no unfinished run with this config under outputs/ or runs/; pass "
                             "run_dir=<path> to name one")
        return found
    stamp = datetime.now().strftime("%Y-%m-%d_%H-%M-%S")
    return Path("runs") / f"{stamp}_{cfg.coordinator.strategy}_{cfg.env.layout}_b{cfg.beta}_s{cfg.seed}"


def _write_config(run_dir: Path, cfg: TrainConfig) -> None:
    tmp = run_dir / f"{CONFIG}.tmp"
    tmp.write_text(OmegaConf.to_yaml(OmegaConf.structured(cfg)))
    tmp.replace(run_dir / CONFIG)


def train(cfg: TrainConfig) -> dict:
    """Train (or resume) one run; returns ``run_dir``, ``final`` (the last evaluation) and a ``summary`` text.

    Every check (the config's values, what the run directory holds, a resume's config) runs before anything
    is written.
    """
    validate(cfg)
    run_dir = resolve_run_dir(cfg)
    todo = plan(cfg, run_dir)
    if todo.kind == "complete":  # nothing to build
        summary = json.loads((run_dir / SUMMARY).read_text())
        return {"run_dir": str(run_dir), "final": summary["final"], "summary": f"already complete: {run_dir}"}
    c = build(cfg, validated=True)
    if cfg.threads > 0:
        torch.set_num_threads(cfg.threads)
    if todo.kind == "overwrite":
        clear_run(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    state = load_checkpoint(run_dir) if todo.kind == "resume" else None
    iteration, frames, wall, snapshots = 0, 0, 0.0, {"iteration": [], "frames": [], "snapshots": []}
    if state is not None:
        restore(c, state, cfg.algorithm.lr)
        iteration, frames, wall = state["iteration"], state["frames"], state["wall_time_s"]
        snapshots = state.get("snapshots") or {"iteration": state["matrices"]["iteration"],  # earlier versions
                                               "frames": state["matrices"]["frames"],
                                               "snapshots": state["matrices"]["matrices"]}
    if todo.kind == "resume":  # keep the rows up to the checkpoint (a truncated last line is dropped too)
        write_metrics(run_dir, [r for r in read_metrics(run_dir) if r["iteration"] <= iteration])
        (run_dir / SUMMARY).unlink(missing_ok=True)  # a complete run whose budget was raised: unfinished again
    _write_config(run_dir, cfg if state is None else _with_budget(run_dir, cfg))
    record = record_start(run_dir, resumed_at=iteration if todo.kind == "resume" else None)
    if record.get("differs_from_start"):
        print(f"note: resumed under other code than the run's start ({', '.join(record['differs_from_start'])}); "
              f"see {run_dir / 'provenance.json'}")
    log = MetricsLog(run_dir, cfg, record)
    try:
        _loop(cfg, c, run_dir, log, iteration, frames, wall, snapshots,
              worker_rng=state["rng"].get("workers") if state is not None else None)
    finally:
        log.close()
    return finish(run_dir, cfg, c, snapshots)


def _with_budget(run_dir: Path, cfg: TrainConfig) -> TrainConfig:
    """The stored config with the new budget (what a resume may change in what is learned)."""
    from ..config_files import load_config

    stored = load_config(run_dir / CONFIG)
    stored.total_frames = cfg.total_frames
    return stored


def _loop(cfg: TrainConfig, c: Components, run_dir: Path, log: MetricsLog, iteration: int, frames: int,
          wall: float, snapshots: dict, worker_rng: list | None = None) -> None:
    strategy = c.coordinator.strategy
    remaining = cfg.total_frames - frames
    if remaining <= 0:
        return
    collection = make_collection(cfg, c, remaining, worker_rng)
    authors = authors_evaluator(cfg, c.goal_space, c.coordinator.observe_other_goals, c.evaluator.groups)
    bar = tqdm(total=cfg.total_frames, initial=frames, unit="fr", disable=not cfg.progress, dynamic_ncols=True)
    last_eval, start = {}, time.perf_counter() - wall
    try:
        for batch in collection:
            iteration += 1
            frames += batch.numel()
            row = {"iteration": iteration, "frames": frames}
            row.update(c.coordinator.update(batch))  # Algorithm 1: the coordinator learns from the batch first
            row.update(training_measures(batch, c.goal_space, n_members=cfg.population))
            add_critic_inputs(cfg.algorithm.name, batch, c.actor)
            row.update(c.learner.learn(batch, c.ppo_generator))
            last = frames >= cfg.total_frames
            if iteration % cfg.eval_every == 0 or last:
                last_eval = c.evaluator.run(c.actor, cfg.eval_deterministic)
                if authors is not None and (last or (iteration // cfg.eval_every) % cfg.eval_authors_every == 0):
                    last_eval.update(authors.run(c.actor, cfg.eval_deterministic))
                row.update(last_eval)
                snapshot = strategy.snapshot()
                if snapshot is not None:
                    snapshots["iteration"].append(iteration)
                    snapshots["frames"].append(frames)
                    snapshots["snapshots"].append(snapshot)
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
                    "coordinator": c.coordinator.state_dict(), "snapshots": snapshots,
                    "rng": {**rng_state(c), "workers": collection.rng_states()},
                })
                if snapshots["snapshots"]:
                    torch.save(snapshots, run_dir / "snapshots.pt")
            if last:
                break
    finally:
        bar.close()
        collection.shutdown()


def finish(run_dir: Path, cfg: TrainConfig, c: Components, snapshots: dict) -> dict:
    """Figures and ``summary.json`` (written last: it marks the run complete)."""
    from ..analysis.plots import plot_curves

    rows = read_metrics(run_dir)
    title = f"{cfg.coordinator.strategy}, {cfg.env.layout}, beta={cfg.beta}, seed={cfg.seed}"
    figure = plot_curves(rows, run_dir / "curves.png", title)
    c.coordinator.strategy.figures(snapshots["snapshots"], run_dir, title)
    cross = None
    if cfg.population is not None and cfg.env.n_agents == 2:  # do the members' policies fit together?
        from .cross_play import write_cross_play

        cross = write_cross_play(run_dir, cfg, c, title)
        from .roles import write_roles

        write_roles(run_dir, cfg, c)  # who takes which landmark of each cooperative goal
    evals = [r for r in rows if r.get("eval/reward_normalized") is not None]
    final = {k: v for k, v in (evals[-1] if evals else {}).items() if not k.startswith(("eval/goal/", "train/goal/"))}
    summary = {"run_dir": str(run_dir), "figure": str(figure), "frames": rows[-1]["frames"] if rows else 0,
               "iterations": rows[-1]["iteration"] if rows else 0,
               "wall_time_s": rows[-1]["wall_time_s"] if rows else 0.0, "final": final}
    if cross is not None:
        summary["cross_play"] = {k: _off_diagonal_stats(cross[k]) for k in ("coordinated", "game")}
    tmp = run_dir / f"{SUMMARY}.tmp"
    tmp.write_text(json.dumps(summary, indent=1))
    tmp.replace(run_dir / SUMMARY)
    text = (f"run: {run_dir}\nfigure: {figure}\nframes: {summary['frames']}  wall time: {summary['wall_time_s']:.0f} s\n"
            + "  ".join(f"{k}={v:.3f}" for k, v in final.items()
                        if k in ("eval/reward_normalized", "eval/success_rate", "train/alignment")
                        and isinstance(v, float)))
    return {"run_dir": str(run_dir), "final": final, "summary": text}


def _off_diagonal_stats(table: list[list[float]]) -> dict[str, float]:
    values = torch.tensor(table).flatten()
    values = values[~values.isnan()]
    return {"mean": float(values.mean()), "worst": float(values.min())} if values.numel() else {}


__all__ = ["finish", "resolve_run_dir", "train"]
