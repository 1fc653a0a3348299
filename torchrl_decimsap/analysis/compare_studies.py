"""Two studies side by side: the paper's claim 4 (SPEC 8: "3 landmarks: same ordering, smaller gaps, about 10x
less training; independent approaches centralized") is a comparison between the 6-landmark and the 3-landmark
main comparisons, so it needs both at once::

    python -m torchrl_decimsap.analysis.compare_studies docs/results/main_6landmarks/ \
        docs/results/main_3landmarks/ [--reference independent] [--threshold 0.9] [--out compare.md]
        [--also-second docs/results/beta/ --where beta=2]

A study's runs can lie in more than one folder: ``--also-second`` reads further folders into the second study
(study e's gcg runs are study c's beta-2 runs, in ``docs/results/beta/``), and ``--where FIELD=VALUE`` keeps
only the matching runs of every folder (as in :mod:`.report`; checked before any file is read).

Methods are matched by name across the studies (``coordinator=gcg`` -> ``gcg``, :func:`.orderings.short_names`);
only finished runs count. Three tables, in our measure and in the authors' (SPEC 6):

- the final IQM [95 % CI] of each method in each study (:func:`.statistics.interval_estimates`);
- the **gap** of each method to the reference method (default: independent), the difference of their IQMs with
  a 95 % percentile-bootstrap interval (each method's seeds resampled on their own, :func:`gap_interval`), and
  whether the gap is smaller in one study: only where the two studies' gap intervals do not overlap (the
  project's rule for orderings, docs/RESULTS.md); otherwise "not separated";
- the **training needed**: per run the env steps of its first evaluation at or above ``threshold`` in our
  measure (:func:`.paper.first_reach`), the median over seeds per method and study, and the ratio of the two
  medians (a seed that never reaches it counts as beyond its run: the median is then a lower bound, marked
  ``>``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy.stats import trim_mean

from .aggregates import final
from .orderings import DIGITS, MIN_SEEDS, short_names
from .paper import AUTHORS_KEY, first_reach, steps
from .runs import Run, by_method, load_runs, parse_where
from .statistics import interval_estimates

MEASURE_KEYS = {"ours": "eval/reward_normalized", "authors'": AUTHORS_KEY}


def finished_methods(*roots: str | Path, where: list[str] | None = None) -> dict[str, list[Run]]:
    """The finished runs of a study's folders that match ``where``, per method by its short name."""
    groups = {m: [r for r in rs if r.finished] for m, rs in by_method(load_runs(*roots, where=where)).items()}
    groups = {m: rs for m, rs in groups.items() if rs}
    name = short_names(groups)
    return {name[m]: rs for m, rs in groups.items()}


def _finals(runs: list[Run], key: str) -> np.ndarray:
    return np.array([v for v in (final(r, key) for r in runs) if v == v])


def gap_interval(a: np.ndarray, b: np.ndarray, reps: int = 2000, confidence: float = 0.95,
                 seed: int = 0) -> tuple[float, float, float]:
    """``IQM(a) - IQM(b)`` and its percentile-bootstrap interval, each group's values resampled with replacement
    on their own (NaN where a group is empty)."""
    if len(a) == 0 or len(b) == 0:
        return float("nan"), float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    iqm = lambda x: trim_mean(x, 0.25, axis=-1)  # noqa: E731  (rliable's IQM)
    draws = iqm(rng.choice(a, (reps, len(a)))) - iqm(rng.choice(b, (reps, len(b))))
    tail = (1 - confidence) / 2 * 100
    low, high = np.percentile(draws, [tail, 100 - tail])
    return float(iqm(a) - iqm(b)), float(low), float(high)


def _smaller(g1: tuple, g2: tuple, names: tuple[str, str], seeds: int = MIN_SEEDS) -> str:
    """Whether the second study's gap is smaller in size than the first's: stated only with at least
    :data:`.orderings.MIN_SEEDS` seeds in each of the four groups (``seeds``: the fewest), where the two intervals
    do not overlap as printed (:data:`.orderings.DIGITS`) and lie on the same side of 0 (a gap's size is its
    distance from 0); else "not separated", or, for separated intervals on different sides of 0 or containing it,
    "separated, not by size"."""
    if seeds < MIN_SEEDS:
        return f"n/a ({seeds} seeds; {MIN_SEEDS} needed)"
    if any(x != x for x in (*g1, *g2)):
        return "n/a"
    g1, g2 = (tuple(round(x, DIGITS) for x in g) for g in (g1, g2))  # as printed
    if not (g1[2] < g2[1] or g2[2] < g1[1]):
        return "not separated"
    if g1[1] > 0 and g2[1] > 0:
        return f"**smaller in {names[1]}**" if g2[2] < g1[1] else f"**larger in {names[1]}**"
    if g1[2] < 0 and g2[2] < 0:
        return f"**smaller in {names[1]}**" if g2[1] > g1[2] else f"**larger in {names[1]}**"
    return "separated, not by size"


def _reach_cell(runs: list[Run], threshold: float) -> tuple[str, float]:
    """``median (per seed)`` of the env steps at which each run first reaches ``threshold`` in our measure."""
    reached = [(r.config.get("seed"), first_reach(r, threshold, "eval/reward_normalized")[0], r.frames) for r in runs]
    median = float(np.median([f if f is not None else float("inf") for _, f, _ in reached]))
    bound = median == float("inf")
    if bound:  # at least half never reach it: a lower bound, each of those counted at its run's end
        median = float(np.median([f if f is not None else frames for _, f, frames in reached]))
    seeds = ", ".join(f"seed {s}: {steps(f) if f is not None else 'never'}" for s, f, _ in reached)
    return f"{'> ' if bound else ''}{steps(median)} ({seeds})", (float("nan") if bound else median)


def compare_lines(studies: dict[str, dict[str, list[Run]]], reference: str = "independent",
                  threshold: float = 0.9, reps: int = 2000, sources: dict[str, str] | None = None) -> list[str]:
    """Markdown: the three tables of the module's docstring for two studies (``{study name: finished_methods}``);
    ``sources``: per study, where its runs were read from (a line each)."""
    (n1, s1), (n2, s2) = studies.items()
    methods = [m for m in s1 if m in s2]
    lines = [f"# {n1} against {n2}", ""]
    lines += [f"Runs of {n}: {where}." for n, where in (sources or {}).items()]
    lines.append(f"Methods in both: {', '.join(methods) or 'none'}; finished runs only.")
    for n, s in studies.items():
        alone = [m for m in s if m not in methods]
        if alone:
            lines.append(f"Only in {n} (left out): {', '.join(alone)}.")
    if reference not in methods:
        lines.append(f"No gaps table: the reference method {reference!r} is not in both studies (--reference).")
    lines.append("")
    def intervals(methods: dict[str, list[Run]], key: str) -> dict:
        values = {m: _finals(rs, key) for m, rs in methods.items()}
        return interval_estimates({m: v for m, v in values.items() if v.size}, reps=reps)

    stats = {(n, measure): intervals(s, key) for n, s in studies.items() for measure, key in MEASURE_KEYS.items()}
    head = " | ".join(f"{measure} {n}" for measure in MEASURE_KEYS for n in (n1, n2))
    lines += ["Final values, IQM [95 % CI] (seeds):", "", f"| method | {head} |", "|---|" + "---|" * 4]
    for m in methods:
        cells = []
        for measure in MEASURE_KEYS:
            for n in (n1, n2):
                row = stats[(n, measure)].get(m)
                cells.append("n/a" if row is None else
                             f"{row['iqm']:.3f} [{row['iqm_low']:.3f}, {row['iqm_high']:.3f}] ({row['runs']})")
        lines.append(f"| {m} | " + " | ".join(cells) + " |")
    if reference in methods:
        lines += ["", f"Gaps to {reference}: IQM(method) - IQM({reference}) [95 % percentile-bootstrap CI, each "
                  "method's seeds resampled on their own]; a gap is smaller in one study only where the two "
                  "intervals do not overlap:", "",
                  f"| method | ours: {n1} | ours: {n2} | ours | authors': {n1} | authors': {n2} | authors' |",
                  "|---|---|---|---|---|---|---|"]
        for m in (m for m in methods if m != reference):
            cells = []
            for key in MEASURE_KEYS.values():
                g = [gap_interval(_finals(s[m], key), _finals(s[reference], key), reps) for s in (s1, s2)]
                cells += [("n/a" if x[0] != x[0] else f"{x[0]:+.3f} [{x[1]:+.3f}, {x[2]:+.3f}]") for x in g]
                fewest = min(len(_finals(s[x], key)) for s in (s1, s2) for x in (m, reference))
                cells.append(_smaller(g[0], g[1], (n1, n2), fewest))
            lines.append(f"| {m} | " + " | ".join(cells) + " |")
    lines += ["", f"Training needed: env steps of the first evaluation at or above {threshold} (our measure), median "
              "over seeds (per seed in brackets; '>': half or more never reach it, so the median is a lower bound, "
              f"with each of those counted at its run's end), and the ratio {n1} / {n2} of the medians:", "", f"| method | {n1} | {n2} | ratio |",
              "|---|---|---|---|"]
    for m in methods:
        (c1, v1), (c2, v2) = _reach_cell(s1[m], threshold), _reach_cell(s2[m], threshold)
        ratio = "n/a" if v1 != v1 or v2 != v2 or v2 == 0 else f"{v1 / v2:.1f}"
        lines.append(f"| {m} | {c1} | {c2} | {ratio} |")
    return lines


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.analysis.compare_studies", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("studies", nargs=2, type=Path, help="two folders of runs or exports")
    parser.add_argument("--reference", default="independent", help="the method the gaps are taken to")
    parser.add_argument("--threshold", type=float, default=0.9, help="evaluation value for 'training needed'")
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap resamples")
    parser.add_argument("--out", type=Path, default=None, help="write the markdown here (default: print it)")
    parser.add_argument("--also-second", nargs="+", type=Path, default=[], metavar="FOLDER",
                        help="further folders of the second study's runs")
    parser.add_argument("--where", nargs="+", default=None, metavar="FIELD=VALUE",
                        help="keep only the runs whose config matches (every folder), e.g. beta=2")
    args = parser.parse_args(argv)
    if not 0 < args.threshold <= 1:
        parser.error(f"--threshold {args.threshold} is not allowed; allowed: a value in (0, 1]")
    try:
        parse_where(args.where)  # a bad filter fails before any file is read
    except ValueError as e:
        parser.error(str(e))
    folders = [[args.studies[0]], [args.studies[1], *args.also_second]]
    try:
        studies = {f[0].as_posix().rstrip("/").split("/")[-1]: finished_methods(*f, where=args.where)
                   for f in folders}
    except (FileNotFoundError, ValueError) as e:
        parser.exit(2, f"error: {e}\n")
    if len(studies) != 2:
        parser.error("the two studies need different folder names")
    for name, methods in studies.items():
        if not methods:
            parser.exit(2, f"error: {name} has no finished run\n")
    filtered = f" (where {', '.join(args.where)})" if args.where else ""
    sources = {n: ", ".join(p.as_posix() for p in f) + filtered for n, f in zip(studies, folders)}
    text = "\n".join(compare_lines(studies, args.reference, args.threshold, args.reps, sources)) + "\n"
    if args.out is None:
        print(text, end="")
    else:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(text)
        print(f"comparison: {args.out}")


if __name__ == "__main__":
    main()
