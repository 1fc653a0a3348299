"""The report's section on populations (issue 13): per method with a population, the final evaluation of the
worst group beside the mean over groups, the lexicon's sharedness, and the env steps at which each seed first
reaches training alignment >= 0.9 (mean over 10 consecutive logged training rows) and a fully shared lexicon
(``gcg/shared_lexicon`` = 1: every member's best message for every goal is the same and every member reads it
back), and the same over the cooperative goals only (``gcg/shared_lexicon_cooperative``).

From an export the training rows are every 10th iteration, so a first reach is known to that resolution.
"""

from __future__ import annotations

import numpy as np

from .runs import Run, _nan_stats, final

ALIGNED = 0.9


def first_frames(run: Run, key: str, threshold: float, window: int = 1) -> int | None:
    """Env steps of the first logged row at which the mean of ``key`` over the last ``window`` rows holding it is
    at least ``threshold`` (None: never)."""
    rows = [(r["frames"], r[key]) for r in run.rows if r.get(key) is not None and r[key] == r[key]]
    for i in range(window - 1, len(rows)):
        if np.mean([v for _, v in rows[i - window + 1 : i + 1]]) >= threshold:
            return int(rows[i][0])
    return None


def _reach_cell(values: list[int | None]) -> str:
    return ", ".join("never" if v is None else f"{v / 1e6:.1f} M" for v in values)


def population_lines(groups: dict[str, list[Run]]) -> list[str]:
    """Markdown lines of the population table (empty when no run has a population)."""
    methods = {m: rs for m, rs in groups.items() if rs[0].config.get("population") is not None}
    if not methods:
        return []
    lines = ["", "Populations (final evaluation: mean over the evaluated groups and the worst group; first env steps "
             f"per seed at which training alignment, averaged over 10 logged rows, reaches {ALIGNED} and at which the "
             "lexicon is fully shared):", "",
             "| method | members | eval mean over groups | eval worst group | shared lexicon (final) | "
             f"alignment >= {ALIGNED} at | lexicon shared at | cooperative lexicon shared at |",
             "|---|---|---|---|---|---|---|---|"]
    for m, rs in methods.items():
        mean = _nan_stats([final(r, "eval/reward_normalized") for r in rs])
        worst = _nan_stats([final(r, "eval/reward_normalized_worst_group") for r in rs])
        lexicon = _nan_stats([final(r, "gcg/shared_lexicon") for r in rs])
        align = [first_frames(r, "train/alignment", ALIGNED, window=10) for r in rs]
        game = lexicon[0] == lexicon[0]
        shared = [first_frames(r, "gcg/shared_lexicon", 1.0) for r in rs]
        cooperative = [first_frames(r, "gcg/shared_lexicon_cooperative", 1.0) for r in rs]
        lexicon_cell = f"{lexicon[0]:.3f} +- {lexicon[1]:.3f}" if game else "n/a"
        lines.append(f"| {m} | {rs[0].config['population']} | {mean[0]:.3f} +- {mean[1]:.3f} | "
                     f"{worst[0]:.3f} +- {worst[1]:.3f} | {lexicon_cell} | {_reach_cell(align)} | "
                     f"{_reach_cell(shared) if game else 'n/a'} | {_reach_cell(cooperative) if game else 'n/a'} |")
    return lines


__all__ = ["first_frames", "population_lines"]
