"""What the authors' measure weighs once goals are solved: the speed of each goal's episodes (SPEC 6).

The authors' measure pools every episode of a fixed budget of env steps per goal, so a goal whose episodes are
short counts more episodes; a cooperative goal pays twice an individual one at beta 2. Two runs that solve every
goal can therefore differ in it only by how fast they solve the cooperative goals against the individual ones.

:func:`authors_if_solved` recomputes the measure from the per-goal episode counts alone, as if every counted
episode had earned its goal's best group reward (N for a cooperative goal, N / beta for an individual one). The
gap between the logged measure and this value is the reward the counted episodes missed; the value itself is set
by the episode counts, i.e. by speed. :func:`authors_speed_lines` is the report's table of both per method.
"""

from __future__ import annotations

import math

import numpy as np

from .aggregates import _nan_stats
from .paper import AUTHORS_KEY
from .runs import FIELDS, Run, _get


def _goal_space(run: Run):
    from ..env_factory import config_goal_space

    return config_goal_space({**run.config, "beta": _get(run.config, FIELDS["beta"])})


def authors_if_solved(run: Run) -> dict | None:
    """At the run's last authors' evaluation: ``measure`` (logged), ``if_solved`` (from the per-goal episode
    counts, every episode at its goal's best group reward, over the same constant), ``cooperative_share`` (of the
    counted episodes) and the mean count per ``individual`` and per ``cooperative`` goal; None without per-goal
    counts."""
    space = _goal_space(run)
    keys = [f"eval/goal/{g}/authors_episodes" for g in space.names]
    rows = [r for r in run.rows if r.get(AUTHORS_KEY) is not None and all(r.get(k) is not None for k in keys)]
    if not rows:
        return None
    counts = np.array([rows[-1][k] for k in keys], dtype=float)
    if counts.sum() <= 0:
        return None
    best = space.rewards.double().numpy()  # one agent's best reward; times N for the group, as in the constant
    cooperative = space.is_cooperative.numpy()
    n_agents = run.config["env"].get("n_agents", 2)
    constant = n_agents * best.mean()  # measures.authors_constant
    individual = counts[~cooperative].mean() if (~cooperative).any() else math.nan
    return {"measure": float(rows[-1][AUTHORS_KEY]), "frames": int(rows[-1]["frames"]),
            "if_solved": float((counts * n_agents * best).sum() / counts.sum() / constant),
            "cooperative_share": float(counts[cooperative].sum() / counts.sum()),
            "individual": float(individual), "cooperative": float(counts[cooperative].mean())}


def authors_speed_lines(groups: dict[str, list[Run]]) -> list[str]:
    """Markdown lines of the table (per method, mean +- std over seeds); empty when no run has per-goal counts."""
    table = {m: [x for x in map(authors_if_solved, rs) if x is not None] for m, rs in groups.items()}
    table = {m: xs for m, xs in table.items() if xs}
    if not table:
        return []
    lines = ["", "The authors' measure at each run's last authors' evaluation beside the value its per-goal episode "
             "counts alone give (every counted episode at its goal's best reward): where the two agree, every "
             "counted episode was solved and the measure is set by speed, the cooperative goals' share of the "
             "episodes (`analysis/authors_speed.py`):", "",
             "| method | seeds | authors' measure | from the episode counts alone | missed reward | cooperative share "
             "of episodes | episodes per individual goal | episodes per cooperative goal |",
             "|---|---|---|---|---|---|---|---|"]
    for m, xs in table.items():
        def cell(key, digits=3, values=None):
            stats = _nan_stats(values if values is not None else [x[key] for x in xs])
            if math.isnan(stats[0]):
                return "n/a"  # e.g. episodes per individual goal where the goal set has none
            mean, std = (round(v, digits) + 0.0 for v in stats)  # + 0.0: no "-0.000" from rounding
            return f"{mean:.{digits}f} +- {std:.{digits}f}"
        missed = [x["if_solved"] - x["measure"] for x in xs]
        lines.append(f"| {m} | {len(xs)} | {cell('measure')} | {cell('if_solved')} | {cell(None, values=missed)} | "
                     f"{cell('cooperative_share')} | {cell('individual', 0)} | {cell('cooperative', 0)} |")
    return lines


__all__ = ["authors_if_solved", "authors_speed_lines"]
