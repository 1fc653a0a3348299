"""Which methods' final numbers are ordered, as far as the seeds go: the report's table of pairwise orderings.

The project's rule for claims (docs/RESULTS.md): an ordering between two methods is stated only where their
95 % stratified-bootstrap confidence intervals of the IQM (:mod:`.statistics`, Agarwal et al. 2021) do not
overlap; otherwise the pair is "not separated at N seeds". :func:`ordering` applies the rule to two rows of
:func:`.report.method_table`, in our measure (``eval/reward_normalized``), in the authors' (SPEC 6,
``eval/reward_normalized_authors``) and in training alignment; :func:`ordering_lines` writes a row per pair of
finished methods, beside the paper's means where it has a number for both (SPEC 8; the paper gives no intervals,
so its column is its means only). A verdict needs :data:`MIN_SEEDS` seeds of each method. How strong it is depends on the seeds: at 3
and 4 seeds the bootstrap interval of the IQM is the range of the values, so two methods are ordered when their
seeds' ranges do not overlap, which two methods of one and the same distribution do with probability
2 / C(2n, n): 0.10 at 3 + 3 seeds, 0.03 at 4 + 4, 0.008 at 5 + 5 (:func:`chance_of_separation`), with no
correction over the pairs, the two measures and the fractions of the budget.
:func:`over_time_lines` gives the same verdicts at fractions of the budget (the paper's "behind early, then
catching up" is a claim about them), from each run's last evaluation up to that point.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

from .aggregates import at_fraction
from .paper import AUTHORS_KEY
from .statistics import interval_estimates

MIN_SEEDS = 3
"""Seeds of each method below which no ordering is stated (a 1- or 2-seed interval is the values themselves)."""

DIGITS = 3
"""The intervals are compared as the tables print them, to this many decimals: two intervals that read as
touching (``[0.956, 1.000]`` against ``[1.000, 1.000]``) are not separated, even where the unrounded ends differ
(0.9996 against 1)."""

MEASURES = {"ours": "", "authors": "authors_"}
"""A measure's prefix of the keys of a :func:`.report.method_table` row (``iqm_low``, ``authors_iqm_low``...)."""

FINAL_MEASURES = {**MEASURES, "alignment": "alignment_", "training": "training_"}
"""The final numbers' table adds the training alignment over the last 20 iterations (the paper's claims 2, 5 and
6 are about it: ``alignment_iqm_low``...) and the training normalised reward over the same iterations (the
paper's training figures, e.g. of the recurrent baseline: ``training_iqm_low``...). The over-the-budget table
keeps the two evaluation measures: an export precomputes training values at a quarter, half, three quarters and
the end only (:data:`.aggregates.FRACTIONS`)."""


def chance_of_separation(n: int) -> float:
    """The probability that the values of two groups of ``n`` seeds from one continuous distribution have ranges
    that do not overlap (every value of one below every value of the other): 2 / C(2n, n)."""
    from math import comb

    return 2 / comb(2 * n, n)


def ordering(a: str, row_a: dict, b: str, row_b: dict, measure: str = "ours", min_seeds: int = MIN_SEEDS) -> str:
    """``a < b`` or ``b < a`` where the two 95 % CIs of the IQM do not overlap at the printed precision
    (:data:`DIGITS`; touching intervals overlap),
    else ``not separated at n_a / n_b seeds``, in ``measure`` (a key of :data:`FINAL_MEASURES`); ``n/a`` where a
    method has fewer than ``min_seeds`` seeds with the measure, or an interval is missing (NaN: a run without the
    value)."""
    k = FINAL_MEASURES[measure]
    n_a, n_b = row_a[k + "runs"], row_b[k + "runs"]
    if min(n_a, n_b) < min_seeds:
        return f"n/a ({n_a} / {n_b} seeds; {min_seeds} needed)"
    ends = (row_a[k + "iqm_low"], row_a[k + "iqm_high"], row_b[k + "iqm_low"], row_b[k + "iqm_high"])
    if any(x != x for x in ends):
        return "n/a (a run without the value)"
    low_a, high_a, low_b, high_b = (round(x, DIGITS) for x in ends)
    if high_a < low_b:
        return f"**{a} < {b}**"
    if high_b < low_a:
        return f"**{b} < {a}**"
    seeds = f"{n_a}" if n_a == n_b else f"{n_a} / {n_b}"
    return f"not separated at {seeds} seeds"


def short_names(methods) -> dict[str, str]:
    """``coordinator=gcg`` -> ``gcg`` when every method is named by ``coordinator=`` alone (the strategies'
    names say what they are; ``population=4`` stays as it is), else the names as they are."""
    methods = list(methods)
    if all(m.startswith("coordinator=") and " " not in m and "," not in m for m in methods):
        return {m: m.split("=", 1)[1] for m in methods}
    return {m: m for m in methods}


def _interval(row: dict, measure: str) -> str:
    k = FINAL_MEASURES[measure]
    if row[k + "iqm"] != row[k + "iqm"]:
        return "n/a"
    return f"{row[k + 'iqm']:.3f} [{row[k + 'iqm_low']:.3f}, {row[k + 'iqm_high']:.3f}]"


def ordering_lines(table: dict[str, dict], min_seeds: int = MIN_SEEDS) -> list[str]:
    """Markdown: a row per pair of the finished methods of ``table`` (:func:`.report.method_table`; unfinished
    groups are left out, their numbers are not at the budget), with each measure's verdict of :func:`ordering`
    and the two intervals, and the paper's two means where it has both. Empty with fewer than two finished
    methods."""
    done = {m: row for m, row in table.items() if row["finished"]}
    if len(done) < 2:
        return []
    paper = any(row["paper"] is not None for row in done.values())
    name = short_names(done)
    lines = ["", f"Orderings of the final numbers (a pair is ordered, in bold, only where the 95 % CIs of the IQM do "
             f"not overlap; at least {min_seeds} seeds of each method; unfinished runs left out). At 3-4 seeds "
             "these intervals are the ranges of the values: two methods of one distribution would be ordered with "
             f"probability {chance_of_separation(3):.2f} at 3 + 3 seeds, {chance_of_separation(4):.2f} at 4 + 4, "
             f"{chance_of_separation(5):.3f} at 5 + 5, with no correction over the pairs and measures. Training "
             "alignment and the training normalised reward are over each run's last 20 iterations; centralized's "
             "alignment (1) and the aligned baselines' (their target) are set by construction:", "",
             "| pair | ours | intervals (ours) | authors' measure | intervals (authors') | training alignment | "
             "intervals (alignment) | training reward | intervals (training reward) |"
             + (" paper's means (authors' measure) |" if paper else ""),
             "|---|---|---|---|---|---|---|---|---|" + ("---|" if paper else "")]
    for a, b in combinations(done, 2):
        ra, rb = done[a], done[b]
        cells = [f"{name[a]} vs {name[b]}"]
        for measure in FINAL_MEASURES:
            cells += [ordering(name[a], ra, name[b], rb, measure, min_seeds),
                      f"{_interval(ra, measure)} / {_interval(rb, measure)}"]
        if paper:
            both = ra["paper"] is not None and rb["paper"] is not None
            cells.append(f"{ra['paper'][0]:.3f} / {rb['paper'][0]:.3f}" if both else "n/a")
        lines.append("| " + " | ".join(cells) + " |")
    return lines


FRACTIONS = (0.1, 0.25, 0.5, 1.0)
"""Where :func:`over_time_lines` compares: fractions of each run's env steps."""


def _rows_at(groups: dict, fraction: float, reps: int) -> dict[str, dict]:
    """Per group: the intervals of each measure's last value up to ``fraction`` of each run's env steps, as
    :func:`ordering` reads them (``runs``, ``iqm_low``... and ``authors_*``)."""
    out = {m: {} for m in groups}
    for prefix, key in (("", "eval/reward_normalized"), ("authors_", AUTHORS_KEY)):
        values = {m: np.array([v for v in (at_fraction(r, key, fraction, 1) for r in rs) if v == v])
                  for m, rs in groups.items()}
        stats = interval_estimates({m: v for m, v in values.items() if v.size}, reps=reps)
        for m in groups:
            row = stats.get(m, {"runs": 0, "iqm": float("nan"), "iqm_low": float("nan"), "iqm_high": float("nan")})
            out[m].update({prefix + k: row[k] for k in ("runs", "iqm", "iqm_low", "iqm_high")})
    return out


def over_time_lines(groups: dict[str, list], fractions=FRACTIONS, reps: int = 2000,
                    min_seeds: int = MIN_SEEDS) -> list[str]:
    """Markdown: per pair of methods whose runs all finished, :func:`ordering`'s verdict in each measure at each
    of ``fractions`` of the budget. Empty with fewer than two such methods."""
    done = {m: rs for m, rs in groups.items() if all(r.finished for r in rs)}
    if len(done) < 2:
        return []
    at = {f: _rows_at(done, f, reps) for f in fractions}
    head = " | ".join(f"{label} {int(f * 100)} %" for label in ("ours", "authors'") for f in fractions)
    lines = ["", "Orderings over the budget (the same rule, on each run's last evaluation up to 10 %, 25 %, 50 % and "
             "100 % of its env steps; the authors' measure is logged at every 4th evaluation by default, so its value "
             "at a fraction can be from somewhat earlier, and n/a there can mean not yet logged):", "", f"| pair | {head} |", "|---|" + "---|" * (2 * len(fractions))]
    name = short_names(done)
    for a, b in combinations(done, 2):
        cells = [ordering(name[a], at[f][a], name[b], at[f][b], measure, min_seeds) for measure in MEASURES
                 for f in fractions]
        lines.append(f"| {name[a]} vs {name[b]} | " + " | ".join(cells) + " |")
    return lines
