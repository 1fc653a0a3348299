"""Which goals a run's agents sampled, when they sample by learning progress (paper appendix "Learning progress
for sampling goals"; the sampler: :class:`~torchrl_decimsap.samplers.LearningProgressSampler`, SPEC 5).

The paper's finding is that learning progress "did not improve the performance of the independent baseline"
and that its estimates are so noisy that goals are sampled "relatively randomly, certainly not showing a
curriculum from individual to cooperative goals". The training rows do not log the sampler, so this module reads
its state from the run's last checkpoint (``checkpoint.pt``: the coordinator's ``sampler.*`` buffers) and keeps
it in the export (:mod:`.run_record`, key ``sampler``):

- ``counts`` ``[agents, goals]``: the training episodes each agent played with each goal over the whole run
  (the goal it held, whichever strategy set it): ``share`` is each row divided by its sum;
- ``probs``: the sampling distribution at the end (``eps`` uniform plus ``1 - eps`` in proportion to ``|LP|``);
- ``learning_progress`` and ``competence`` at the end (the sampler's own estimates, over its last windows).

Only runs whose sampler is not uniform carry it (a uniform sampler has no state). With one state at the end, a
curriculum over time is not visible in it; the share over the run says how far sampling departed from uniform.
Runs made since training logs ``train/goal/<bits>/share`` (each goal's share of a batch's finished episodes,
:func:`~torchrl_decimsap.measures.per_goal_share`) show it over time: :func:`practice_over_time_lines`, the
individual goals' share in each fifth of training, for every sampler (uniform is the control).
"""

from __future__ import annotations

from pathlib import Path

import torch

from ..training.run_dir import CHECKPOINT
from .aggregates import _goal_names, _mean_last

SAMPLER = "sampler."
"""The prefix of the sampler's buffers in the coordinator's state dict."""


def sampler_state(run_dir: str | Path, config: dict) -> dict | None:
    """The goal sampler's state at the run's last checkpoint, as plain lists (module docstring); None for a
    uniform sampler, a run without a checkpoint, or a checkpoint without a sampler state."""
    from ..config import SamplerConfig
    from ..samplers import make_sampler

    spec = config.get("sampler") or {}
    if spec.get("name", "uniform") == "uniform" or not (Path(run_dir) / CHECKPOINT).exists():
        return None
    state = torch.load(Path(run_dir) / CHECKPOINT, map_location="cpu", weights_only=False)  # the run's own file
    buffers = {k[len(SAMPLER):]: v for k, v in (state.get("coordinator") or {}).items() if k.startswith(SAMPLER)}
    if not buffers:
        return None
    rows, goals = next(iter(buffers.values())).shape[:2]
    sampler = make_sampler(spec["name"], rows, goals, **SamplerConfig(**spec).kwargs())
    sampler.load_state_dict(buffers)
    out = {"iteration": state.get("iteration"), "frames": state.get("frames"), "probs": sampler.probs().tolist()}
    if hasattr(sampler, "counts"):
        counts = sampler.counts.double()
        out["counts"] = sampler.counts.tolist()
        out["share"] = (counts / counts.sum(-1, keepdim=True).clamp(min=1)).tolist()
    for name in ("learning_progress", "competence"):
        if hasattr(sampler, name):
            out[name] = getattr(sampler, name)().tolist()
    return out


def sampled_alignment(probs: list[list[float]], cooperative: list[int]) -> float:
    """The training alignment (SPEC 7: among episodes in which some agent holds a cooperative goal, the share in
    which every agent holds the same goal) that independent draws from the agents' sampling distributions
    ``probs`` ``[agents, goals]`` give by themselves: P(all hold c) summed over the cooperative goals c, over
    P(some agent holds a cooperative goal). Uniform on 3 landmarks: 3 (1/6)^2 / (1 - (1/2)^2) = 0.111."""
    p = torch.tensor(probs, dtype=torch.float64)
    same = p[:, cooperative].prod(0).sum()
    some = 1 - (1 - p[:, cooperative].sum(-1)).prod()
    return float(same / some) if some > 0 else float("nan")


INDEPENDENT_DRAWS = ("independent", "both_goals")
"""The strategies whose every agent draws its own goal from its own sampler (:mod:`..coordination.strategies`):
only for them do the sampling probabilities alone set the alignment (:func:`sampled_alignment`)."""


def _kinds(names: list[str]) -> tuple[list[int], list[int]]:
    """The indices of the individual goals (one landmark) and of the cooperative ones among goal ``names``."""
    individual = [i for i, n in enumerate(names) if n.count("1") == 1]
    return individual, [i for i in range(len(names)) if i not in individual]


def _mean_rows(table: list[list[float]]) -> list[float]:
    return torch.tensor(table, dtype=torch.float64).mean(0).tolist()


def _cell(values: list[float]) -> str:
    return " ".join(f"{x:.3f}" for x in values)


def goal_sampling_lines(runs: list) -> list[str]:
    """The report's table "Goal sampling": per run with a sampler state, each goal's share of the training
    episodes over the run, the individual goals' share together (uniform: their number over the goals), at
    the end each goal's sampling probability and learning progress (means over the run's agents), and the
    alignment those probabilities give by themselves (:func:`sampled_alignment`) beside the measured one."""

    rows = [r for r in runs if getattr(r, "sampler", None)]
    if not rows:
        return []
    names = _goal_names(rows[0])
    lines = ["", "Goal sampling (samplers other than uniform; `analysis/goal_sampling.py`): per run, from its last "
             "checkpoint, each goal's share of the agents' training episodes over the whole run (the goal each "
             "agent held), the individual goals' share together, and at the end each goal's sampling probability "
             "and learning progress (the sampler's own estimates; |LP| sets the probability); means over the "
             "run's agents. Last, the training alignment that the agents' end probabilities give by themselves "
             "where every agent draws its own goal (independent, both-goals; uniform: 0.111 on 3 landmarks; n/a "
             "for strategies that set the goals otherwise) beside the measured one over the last 20 iterations. "
             "Goals in the order " + ", ".join(f"`{n}`" for n in names) + ".", "",
             "| run | method | env steps | share of episodes per goal | individual goals' share (uniform) | "
             "sampling probability at the end | learning progress at the end | alignment from the end "
             "probabilities / measured |", "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        goal_names = _goal_names(r)
        individual, cooperative = _kinds(goal_names)
        s = r.sampler
        share = _mean_rows(s["share"]) if "share" in s else None
        ind = f"{sum(share[i] for i in individual):.3f} ({len(individual) / len(goal_names):.3f})" if share else "n/a"
        lp = _cell(_mean_rows(s["learning_progress"])) if "learning_progress" in s else "n/a"
        strategy = (r.config.get("coordinator") or {}).get("strategy")
        implied = (f"{sampled_alignment(s['probs'], cooperative):.3f}"
                   if cooperative and strategy in INDEPENDENT_DRAWS else "n/a")
        lines.append(f"| {r.name} | {r.method} | {(s.get('frames') or 0) / 1e6:.1f} M | "
                     f"{_cell(share) if share else 'n/a'} | {ind} | {_cell(_mean_rows(s['probs']))} | {lp} | "
                     f"{implied} / {_mean_last(r, 'train/alignment'):.3f} |")
    return lines


FIFTHS = 5
"""Parts of training in :func:`practice_over_time_lines`."""


def individual_share_by_part(run, parts: int = FIFTHS) -> list[float] | None:
    """The individual goals' share of the finished training episodes' goals in each of ``parts`` equal parts of
    the run's training rows (the mean of ``train/goal/<bits>/share`` summed over individual goals, rows without
    an episode left out); None for a run that does not log the share or has no individual goal."""

    names = _goal_names(run)
    individual = [names[i] for i in _kinds(names)[0]]
    keys = [f"train/goal/{n}/share" for n in individual]
    rows = [r for r in run.train_rows() if all(r.get(k) is not None for k in keys)]
    if not individual or len(rows) < parts:
        return None
    bounds = [round(i * len(rows) / parts) for i in range(parts + 1)]
    return [sum(sum(r[k] for k in keys) for r in rows[a:b]) / (b - a) for a, b in zip(bounds, bounds[1:])]


def practice_over_time_lines(runs: list) -> list[str]:
    """The report's table "Goals practised over training": per run that logs ``train/goal/<bits>/share``, the
    individual goals' share of the training episodes in each fifth of its training (a curriculum from individual
    to cooperative goals, the paper's question, would show a share falling from above the uniform value)."""

    rows = [(r, individual_share_by_part(r)) for r in runs]
    rows = [(r, parts) for r, parts in rows if parts]
    if not rows:
        return []
    lines = ["", "Goals practised over training (`analysis/goal_sampling.py`): per run, the individual goals' share "
             "of its finished training episodes' goals (every agent's) in each fifth of its training rows, beside "
             "their number over the goals (what uniform sampling gives before episode lengths: a goal solved "
             "quickly finishes more episodes). A curriculum from individual to cooperative goals would show the "
             "share falling from above that value.", "",
             "| run | method | env steps | " + " | ".join(f"fifth {i + 1}" for i in range(FIFTHS)) +
             " | individual goals / goals |", "|---|---|---|" + "---|" * FIFTHS + "---|"]
    for r, parts in rows:
        names = _goal_names(r)
        n_ind = len(_kinds(names)[0])
        lines.append(f"| {r.name} | {r.method} | {r.frames / 1e6:.1f} M | " + " | ".join(f"{x:.3f}" for x in parts)
                     + f" | {n_ind / len(names):.3f} |")
    return lines
