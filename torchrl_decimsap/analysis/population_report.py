"""The report's section on populations: per method with a population, the final evaluation of the
worst group beside the mean over groups, the lexicon's sharedness, and the env steps at which each seed first
reaches training alignment >= 0.9 (mean over 10 consecutive logged training rows) and a fully shared lexicon
(``gcg/shared_lexicon`` = 1: every member's best message for every goal is the same and every member reads it
back), and the same over the cooperative goals only (``gcg/shared_lexicon_cooperative``).

From an export the training rows are every 10th iteration, so a first reach is known to that resolution.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .aggregates import _nan_stats, final
from .runs import Run

ALIGNED = 0.9
NAMING_GAME_EXPONENT = 1.5
"""In the minimal naming game the time to consensus grows about as P^1.5 (Baronchelli et al. 2006)."""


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


def _with_population(groups: dict[str, list[Run]]) -> dict[str, list[Run]]:
    return {m: rs for m, rs in groups.items() if rs[0].config.get("population") is not None}


def cross_play_cells(table: dict, key: str) -> np.ndarray:
    """The off-diagonal cells of one of a cross-play table's P x P panels (``coordinated`` or ``game``)."""
    values = np.array(table[key], dtype=float)
    return values[~np.eye(len(values), dtype=bool)]


def cross_play_lines(groups: dict[str, list[Run]], figures: Path | None = None) -> list[str]:
    """Markdown lines of the cross-play table (per method: mean +- std over seeds of each run's mean and worst
    cell, for the coordinated evaluation and for the pair's own game) and, with ``figures``, one figure per run
    (:func:`.plots.plot_cross_play`). Empty when no run has cross-play (written at the end of a population run)."""
    methods = {m: [r for r in rs if r.cross_play is not None] for m, rs in _with_population(groups).items()}
    methods = {m: rs for m, rs in methods.items() if rs}
    if not methods:
        return []
    lines = ["", "Cross-play at the end of each run (`cross_play.json`): per ordered pair of members (the diagonal "
             "aside), the coordinated evaluation (every goal, slot-0 member x slot-1 member) and the reward when the "
             "pair's own game picks the goals (leader x follower); per method the mean +- std over seeds of each "
             "run's mean and worst pair:", "",
             "| method | members | seeds | coordinated: mean | coordinated: worst pair | own game: mean | "
             "own game: worst pair |", "|---|---|---|---|---|---|---|"]
    for m, rs in methods.items():
        cells = []
        for key in ("coordinated", "game"):
            per_run = [cross_play_cells(r.cross_play, key) for r in rs]
            for stat in (np.nanmean, np.nanmin):
                mean, std = _nan_stats([float(stat(c)) if np.isfinite(c).any() else math.nan for c in per_run])
                cells.append(f"{mean:.3f} +- {std:.3f}")
        lines.append(f"| {m} | {rs[0].config['population']} | {len(rs)} | " + " | ".join(cells) + " |")
    if figures is not None:
        from .plots import plot_cross_play

        lines.append("")
        for rs in methods.values():
            for r in rs:
                slug = "".join(c if c.isalnum() else "_" for c in r.name).strip("_")
                f = plot_cross_play(r.cross_play, Path(figures) / f"cross_play_{slug}.png",
                                    f"{r.method}, seed {r.config.get('seed')} ({r.name})")
                lines.append(f"![cross-play {r.name}]({Path(figures).name}/{f.name})")
    return lines


def growth_exponent(members: list[int], steps: list[float]) -> float:
    """The least-squares slope of log(steps) on log(members): t ~ P^slope (NaN with fewer than 2 finite points)."""
    points = [(math.log(p), math.log(t)) for p, t in zip(members, steps) if math.isfinite(t) and t > 0]
    if len(points) < 2 or len({x for x, _ in points}) < 2:
        return math.nan
    x, y = np.array(points).T
    return float(np.polyfit(x, y, 1)[0])


def lexicon_growth_lines(groups: dict[str, list[Run]]) -> list[str]:
    """How the time to a shared lexicon grows with the population, against the naming game's P^1.5: per
    population (finished gcg runs) the median over seeds of the env steps at which the lexicon is first fully shared (a
    seed that never shares it counts as beyond its run), and the exponent of a fit t ~ P^k over the populations
    whose median is reached. Empty with fewer than two populations."""
    by_members: dict[int, list[Run]] = {}
    for rs in _with_population(groups).values():
        for r in rs:  # finished gcg runs only: an unfinished run's "never" is not beyond its budget
            if r.finished and final(r, "gcg/shared_lexicon") == final(r, "gcg/shared_lexicon"):
                by_members.setdefault(r.config["population"], []).append(r)
    if len(by_members) < 2:
        return []
    members = sorted(by_members)
    order = [(p, by_members[p]) for p in members]
    lines = ["", "Time to a shared lexicon against the population (median over seeds of the env steps of the first "
             "fully shared lexicon; never: beyond the run) and the exponent k of a least-squares fit t ~ P^k; the "
             f"minimal naming game's time to consensus grows about as P^{NAMING_GAME_EXPONENT} (in games; here in "
             "env steps, every member's games together):", "",
             "| lexicon over | " + " | ".join(f"P = {p} ({len(by_members[p])} seed{'' if len(by_members[p]) == 1 else 's'})" for p in members) + " | exponent k |",
             "|---|" + "---|" * (len(members) + 1)]
    for label, key in (("all goals", "gcg/shared_lexicon"), ("cooperative goals", "gcg/shared_lexicon_cooperative")):
        medians = []
        for _, rs in order:
            reached = [first_frames(r, key, 1.0) for r in rs]
            medians.append(float(np.median([math.inf if v is None else v for v in reached])))
        k = growth_exponent(members, medians)
        cells = ["never" if not math.isfinite(t) else f"{t / 1e6:.1f} M" for t in medians]
        lines.append(f"| {label} | " + " | ".join(cells) + f" | {'n/a' if k != k else f'{k:.2f}'} |")
    return lines


__all__ = ["NAMING_GAME_EXPONENT", "cross_play_cells", "cross_play_lines", "first_frames", "growth_exponent",
           "lexicon_growth_lines", "population_lines"]
