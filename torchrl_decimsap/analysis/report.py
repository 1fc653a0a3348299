"""Aggregate runs per method and write a markdown report with the paper's figures.

    python -m torchrl_decimsap.analysis.report multirun/main_3landmarks [--out report.md] [--where beta=4]
    python -m torchrl_decimsap.analysis.report docs/results/main_6landmarks/      # from a study's exports

Runs are the run directories found under the given folders and the exports (:mod:`.export`, ``*.run.json.gz``)
there, read alike (:class:`.runs.Run`): the same tables and figures from either, up to an export's rounding to
4 significant digits (its training curves hold every 10th iteration). Unfinished runs (no ``summary.json``, or
short of ``total_frames``) are reported in a group of their own per method, ``<method> (unfinished)``, with the
env steps they reached; the table says how many seeds of each method finished. A run's method is
named by the config keys that differ between the runs found (seed aside; :mod:`.runs`), e.g. ``coordinator=gcg``,
``beta=4.0`` or ``coordinator.alpha=0.05``. The report holds a table of final numbers per method (evaluation normalised reward as IQM with a
95 % stratified-bootstrap CI and mean +- std over seeds, the same for the final authors' measure, SPEC 6
``eval/reward_normalized_authors``, training alignment, specialization, env steps and wall time; where the paper
has a number for the method, SPEC 8 and :mod:`.paper`, that number and the env steps at which each seed first
reaches it), the pairs of methods whose intervals separate in either measure (:mod:`.orderings`), a row per run
(:mod:`.per_run`), the code commits the runs were made with, the evaluation and training curves per method (and
those of the authors' measure), specialization per method, the co-evolution of alignment
and reward per cooperative goal (gcg and independent), the gcg matrices early / middle / end for every seed (``--matrix-seeds`` picks some), and
each gcg run's misread goals at the end by what they pay (:mod:`.misreadings`), and for a sampler other than
uniform which goals the agents trained on, and for runs that log ``train/goal/<bits>/share`` the individual
goals' share of the training episodes in each fifth of training (:mod:`.goal_sampling`). ``--where
FIELD=VALUE`` keeps only the matching runs (e.g. one beta of a sweep over schedules and betas).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from .authors_speed import authors_speed_lines
from .misreadings import misreading_lines
from .orderings import ordering_lines, over_time_lines
from .per_run import per_run_lines
from .provenance_lines import branches_lines, provenance_line
from .roles_report import role_lines
from .goal_sampling import goal_sampling_lines, practice_over_time_lines
from .population_report import cross_play_lines, lexicon_growth_lines, population_lines
from .aggregates import (FRACTIONS, _goal_names, _mean_last, _nan_stats, at_fraction, coevolution,  # noqa: F401
                         coevolution_keys, final, snapshot_at, snapshots)
from .runs import FIELDS, UNFINISHED, Run, _get, by_method, load_runs, parse_where  # noqa: F401
from .paper import AUTHORS_KEY, first_reach, paper_cell, paper_reference, steps
from .method_plots import AUTHORS_CURVES, CURVES, plot_coevolution, plot_method_curves, plot_specialization  # noqa: F401
from .plots import plot_matrices
from .statistics import interval_estimates

OVER_TIME = FRACTIONS


def over_time_values(groups: dict[str, list[Run]]) -> dict[str, list[float]]:
    """Per method: mean over seeds of training alignment (the last 10 iterations before each point) at a quarter,
    half, three quarters and the end of the budget, then of evaluation normalised reward (the last one)."""
    return {m: [_nan_stats([at_fraction(r, key, f, 10 if key.startswith("train") else 1) for r in rs])[0]
                for key in ("train/alignment", "eval/reward_normalized") for f in OVER_TIME]
            for m, rs in groups.items()}


def over_time_table(groups: dict[str, list[Run]]) -> list[str]:
    """Markdown rows of :func:`over_time_values`."""
    lines = ["| method | " + " | ".join(f"alignment {int(f * 100)} %" for f in OVER_TIME) + " | "
             + " | ".join(f"eval {int(f * 100)} %" for f in OVER_TIME) + " |", "|---|" + "---|" * (2 * len(OVER_TIME))]
    for m, cells in over_time_values(groups).items():
        lines.append(f"| {m} | " + " | ".join(f"{c:.2f}" for c in cells) + " |")
    return lines


TRAINING_KEY = "train/reward_normalized"
"""The training measure beside the evaluation's: the normalised reward of the training episodes (SPEC 6)."""


def method_table(groups: dict[str, list[Run]], reps: int = 2000) -> dict[str, dict]:
    """Per group (:func:`.runs.by_method`): the final evaluation normalised reward (IQM with its CI, mean, std
    over seeds; :func:`.statistics.interval_estimates`), training alignment over the last 20 iterations (mean,
    std), final evaluation specialization, mean env steps reached and wall time, and how many seeds finished.
    Beside it the final authors' measure (SPEC 6; ``authors_*``, over the runs that logged it, ``authors_runs``),
    the IQM interval of the training alignment (``alignment_iqm``, ``alignment_iqm_low``... ``alignment_runs``)
    and of the training normalised reward over the last 20 iterations (``training_iqm``... ``training_runs``; the
    paper's training figures; :data:`TRAINING_KEY`)
    and, where the paper has a number for the method (:func:`.paper.paper_reference`, SPEC 8), that number
    (``paper``) and per run ``(seed, env steps or None, highest value)`` of :func:`.paper.first_reach`."""
    stats = interval_estimates({m: np.array([final(r, "eval/reward_normalized") for r in rs])
                                for m, rs in groups.items()}, reps=reps)
    authors = {m: np.array([v for v in (final(r, AUTHORS_KEY) for r in rs) if v == v]) for m, rs in groups.items()}
    logged = {m: v for m, v in authors.items() if v.size}
    authors_stats = interval_estimates(logged, reps=reps) if logged else {}
    aligned = {m: np.array([v for v in (_mean_last(r, "train/alignment") for r in rs) if v == v])
               for m, rs in groups.items()}
    alignment_stats = interval_estimates({m: v for m, v in aligned.items() if v.size}, reps=reps)
    trained = {m: np.array([v for v in (_mean_last(r, TRAINING_KEY) for r in rs) if v == v])
               for m, rs in groups.items()}
    training_stats = interval_estimates({m: v for m, v in trained.items() if v.size}, reps=reps)
    nan = {k: float("nan") for k in ("iqm", "iqm_low", "iqm_high", "mean", "std")}
    methods: dict[str, list[Run]] = {}
    for rs in groups.values():
        methods.setdefault(rs[0].method, []).extend(rs)
    out = {}
    for m, rs in groups.items():
        align = _nan_stats([_mean_last(r, "train/alignment") for r in rs])
        every = methods[rs[0].method]
        references = {paper_reference(r.config) for r in rs}
        paper = references.pop() if len(references) == 1 else None
        out[m] = {**stats[m], "alignment": align[0], "alignment_std": align[1],
                  **{f"authors_{k}": v for k, v in authors_stats.get(m, nan).items() if k != "runs"},
                  "authors_runs": int(authors[m].size), "paper": paper,
                  **{f"alignment_{k}": v for k, v in alignment_stats.get(m, nan).items()
                     if k not in ("runs", "mean", "std")}, "alignment_runs": int(aligned[m].size),
                  **{f"training_{k}": v for k, v in training_stats.get(m, nan).items() if k != "runs"},
                  "training_runs": int(trained[m].size),
                  "first_reach": None if paper is None else
                  [(r.config.get("seed"), *first_reach(r, paper[0])) for r in rs],
                  "specialization": _nan_stats([final(r, "eval/specialization") for r in rs])[0],
                  "frames": float(np.mean([r.frames for r in rs])),
                  "wall_time_s": float(np.mean([r.wall_time for r in rs])),
                  "finished": all(r.finished for r in rs), "seeds_finished": sum(r.finished for r in every),
                  "seeds_of_method": len(every), "frames_reached": [r.frames for r in rs],
                  "total_frames": max((r.total_frames or 0) for r in rs)}
    return out


def _authors_cells(row: dict) -> str:
    """The final authors' measure: ``IQM [CI] | mean +- std`` (``n/a`` where no run logged it)."""
    if not row["authors_runs"]:
        return "n/a | n/a"
    part = "" if row["authors_runs"] == row["runs"] else f" ({row['authors_runs']} of {row['runs']} runs)"
    return (f"{row['authors_iqm']:.3f} [{row['authors_iqm_low']:.3f}, {row['authors_iqm_high']:.3f}]{part} | "
            f"{row['authors_mean']:.3f} +- {row['authors_std']:.3f}")


def first_reach_cell(row: dict) -> str:
    """The median over seeds of the env steps at which the authors' measure first reaches the paper's mean (a
    seed that never does counts as beyond its run), then per seed: ``median 18.0 M (seed 0: 18.0 M, seed 1: not
    reached (max 0.905))``; ``n/a`` without a reference, ``not logged`` for a run without the measure."""
    if row["first_reach"] is None:
        return "n/a"
    logged = [(seed, f, top) for seed, f, top in row["first_reach"] if top == top]
    per_seed = ", ".join(f"seed {seed}: " + ("not logged" if top != top else steps(f) if f is not None
                                             else f"not reached (max {top:.3f})")
                         for seed, f, top in row["first_reach"])
    if not logged:
        return f"n/a ({per_seed})"
    median = float(np.median([np.inf if f is None else f for _, f, _ in logged]))
    return f"median {'not reached' if median == np.inf else steps(median)} ({per_seed})"


def _status(row: dict) -> str:
    if row["finished"]:
        return f"{row['seeds_finished']} of {row['seeds_of_method']}"
    low, high = min(row["frames_reached"]), max(row["frames_reached"])
    reached = f"{low:,}" if low == high else f"{low:,}-{high:,}"
    return (f"**unfinished**: {row['runs']} of {row['seeds_of_method']} at {reached} of {row['total_frames']:,} "
            f"env steps")


def table_lines(table: dict[str, dict]) -> list[str]:
    """Markdown rows of :func:`method_table`; the paper's columns (SPEC 8) only when some method has a reference
    (``n/a`` for the others)."""
    paper = any(row["paper"] is not None for row in table.values())
    lines = ["| method | seeds | finished | eval normalised reward: IQM [95 % CI] | mean +- std | authors' measure: "
             "IQM [95 % CI] | mean +- std | " + ("paper (authors' measure) | " if paper else "") + "training "
             "alignment (last 20 it.) | specialization | env steps | wall time (s) |"
             + (" first reaches the paper's value |" if paper else ""), "|---|" + "---|" * (10 + 2 * paper)]
    for m, row in table.items():
        lines.append(
            f"| {m} | {row['runs']} | {_status(row)} | {row['iqm']:.3f} [{row['iqm_low']:.3f}, "
            f"{row['iqm_high']:.3f}] | {row['mean']:.3f} +- {row['std']:.3f} | {_authors_cells(row)} | "
            + (f"{paper_cell(row['paper'])} | " if paper else "")
            + f"{row['alignment']:.3f} +- {row['alignment_std']:.3f} | "
            f"{row['specialization']:.3f} | {row['frames']:,.0f} | {row['wall_time_s']:,.0f} |"
            + (f" {first_reach_cell(row)} |" if paper else ""))
    return lines


def write_report(roots: list[str | Path], out: str | Path = "report.md", reps: int = 2000,
                 where: list[str] | None = None, matrix_seeds: list[int] | None = None) -> Path:
    """The markdown report (and its figures beside it); returns its path. ``where`` keeps only the runs whose
    config matches each ``FIELD=VALUE``; ``matrix_seeds`` limits the game's matrix figures to these seeds."""
    runs = load_runs(*roots, where=where)
    groups = by_method(runs)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    figures = out.parent / (out.stem + "_figures")
    figures.mkdir(exist_ok=True)
    table = method_table(groups, reps)
    methods = list(dict.fromkeys(r.method for r in runs))
    unfinished = [r for r in runs if not r.finished]
    exported = [r for r in runs if r.source == "export"]
    lines = [f"# Report: {len(runs)} runs, {len(methods)} methods", "", f"Runs under: {', '.join(map(str, roots))}"
             + (f" (where {', '.join(where)})" if where else ""), ""]
    if exported:
        lines += [f"{len(exported)} of the runs are read from exports: their evaluations are complete; their "
                  f"training curves hold every {exported[0].stride}th iteration, while the tables' training numbers "
                  f"were computed from every iteration at export; values to 4 significant digits.", ""]
    lines += table_lines(table)
    lines += ordering_lines(table) + over_time_lines(groups, reps=reps)
    paper = any(row["paper"] is not None for row in table.values())
    lines += ["", "Seeds finished per method: " + "; ".join(
        f"{m}: {sum(r.finished for r in runs if r.method == m)} of {sum(r.method == m for r in runs)}" for m in methods)
        + "."]
    lines += ["", "The authors' measure (SPEC 6: a fixed budget of env steps per goal, pooled episodes over a "
              "constant; `eval/reward_normalized_authors`) is evaluated at every `eval_authors_every`-th evaluation "
              "(default 4) and at the end; its final value is the last one logged (n/a: never logged)."]
    if paper:
        lines += ["", "Paper: the final evaluation reward the paper reports for the method (SPEC 8: 6 landmarks, "
                  "beta 2, mean +- std over 5 seeds, in the authors' measure); \"first reaches\": per seed the env "
                  "steps of the first evaluation whose authors' measure is at least the paper's mean, and the median "
                  "over seeds (a seed that never reaches it counts as beyond its run)."]
    lines += ["", provenance_line(runs)]
    lines += branches_lines(runs)
    if unfinished:
        lines += ["", f"Unfinished runs (reported apart, as `<method>{UNFINISHED}`; their numbers are those at the env "
                  f"steps reached, not at the budget):", ""]
        lines += [f"- {r.name} ({r.method}, seed {r.config.get('seed')}): {r.frames:,} of {r.total_frames or 0:,} "
                  f"env steps" for r in unfinished]
    lines += per_run_lines(runs)
    lines += authors_speed_lines(groups)
    lines += population_lines(groups) + lexicon_growth_lines(groups) + cross_play_lines(groups, figures)
    lines += role_lines(groups)
    lines += goal_sampling_lines(runs)
    lines += practice_over_time_lines(runs)
    lines += misreading_lines(runs)
    lines += ["", "Over time (mean over seeds; alignment averaged over the last 10 iterations before each point, "
              "evaluation the last one):", "", *over_time_table(groups)]
    curves = plot_method_curves(groups, figures / "curves.png")
    lines += ["", f"![curves]({figures.name}/{curves.name})"]
    if any(r.get(AUTHORS_KEY) is not None for run in runs for r in run.rows):
        refs = {m: row["paper"][0] for m, row in table.items() if row["paper"] is not None}
        authors = plot_method_curves(groups, figures / "curves_authors.png", AUTHORS_CURVES, sparse=True,
                                     references=refs)
        lines += ["", "The authors' measure over env steps" + (" (dashed: the paper's final value)" if refs else "")
                  + ":", "", f"![curves, authors' measure]({figures.name}/{authors.name})"]
    spec = plot_specialization(groups, figures / "specialization.png")
    lines += ["", f"![specialization]({figures.name}/{spec.name})", ""]
    names = _goal_names(runs[0])
    for m, rs in groups.items():
        if _get(rs[0].config, FIELDS["coordinator"]) not in ("gcg", "independent"):
            continue  # centralized is aligned by construction; aligned(p) by its coin
        slug = "".join(c if c.isalnum() else "_" for c in m).strip("_")
        f = plot_coevolution(rs, names, figures / f"coevolution_{slug}.png",
                             f"{m}: per cooperative goal, training alignment and reward (mean over {len(rs)} seeds)")
        if f is not None:
            lines.append(f"![co-evolution {m}]({figures.name}/{f.name})")
    lines.append("")
    for r in runs:  # the game's matrices early / middle / end, for every seed (or the chosen ones)
        record = snapshots(r)
        if record is None or (matrix_seeds is not None and r.config.get("seed") not in matrix_seeds):
            continue
        k, slug = record["count"], "".join(c if c.isalnum() else "_" for c in r.name).strip("_")
        lines.append(f"{r.method}, seed {r.config.get('seed')} ({r.name}{'' if r.finished else ', unfinished'}):")
        for label, index in (("early", 0), ("middle", k // 2), ("end", k - 1)):
            i = snapshot_at(record, index)
            f = plot_matrices(record["snapshots"][i], names, figures / f"gcg_matrices_{slug}_{label}.png",
                              f"{r.method}, seed {r.config.get('seed')}: {label} ({record['frames'][i]:,} env steps)")
            lines.append(f"![gcg {label}]({figures.name}/{f.name})")
        lines.append("")
    out.write_text("\n".join(lines) + "\n")
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.analysis.report", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("roots", nargs="+", help="folders holding run directories (a multirun folder, outputs/...) "
                        "or exports (docs/results/<study>/), or export files")
    parser.add_argument("--out", default=None, help="the report's path (default: <first root>/report.md)")
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap resamples")
    parser.add_argument("--where", nargs="*", default=None, metavar="FIELD=VALUE",
                        help=f"keep only the runs whose config matches, FIELD one of {sorted(FIELDS)} or any "
                             f"config key by its dotted path (coordinator.alpha)")
    parser.add_argument("--matrix-seeds", nargs="*", type=int, default=None, metavar="SEED",
                        help="draw the game's matrices for these seeds only (default: every seed)")
    args = parser.parse_args(argv)
    try:
        parse_where(args.where)  # a bad filter fails before any file is read
    except ValueError as e:
        parser.error(str(e))
    first = Path(args.roots[0])
    default = (first if first.is_dir() else first.parent) / "report.md"
    try:
        out = write_report(args.roots, args.out or default, args.reps, args.where, args.matrix_seeds)
    except (FileNotFoundError, ValueError) as e:  # no run found; a file that is not an export
        parser.exit(2, f"error: {e}\n")
    print(f"report: {out}")


if __name__ == "__main__":
    main()
