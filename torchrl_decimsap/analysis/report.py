"""Aggregate runs per method and write a markdown report with the paper's figures.

    python -m torchrl_decimsap.analysis.report multirun/2026-12-12/10-00-00 [--out report.md] [--where beta=4]
    python -m torchrl_decimsap.analysis.report docs/results/main_6landmarks/      # from a study's exports

Runs are the run directories found under the given folders and the exports (:mod:`.export`, ``*.run.json.gz``)
there, read alike (:class:`.runs.Run`): the same tables and figures from either, up to an export's rounding to
4 significant digits (its training curves hold every 10th iteration). Unfinished runs (no ``summary.json``, or
short of ``total_frames``) are reported in a group of their own per method, ``<method> (unfinished)``, with the
env steps they reached; the table says how many seeds of each method finished. A run's method is
named by the config keys that differ between the runs found (seed aside; :mod:`.runs`), e.g. ``coordinator=gcg``,
``beta=4.0`` or ``coordinator.alpha=0.05``. The report holds a table of final numbers per method (evaluation normalised reward as IQM with a
95 % stratified-bootstrap CI and mean +- std over seeds, training alignment, specialization, env steps and wall
time), the evaluation and training curves per method, specialization per method, the co-evolution of alignment
and reward per cooperative goal (gcg and independent), and the gcg matrices early / middle / end for every seed (``--matrix-seeds`` picks some). ``--where
FIELD=VALUE`` keeps only the matching runs (e.g. one beta of a sweep over schedules and betas).
"""

from __future__ import annotations

import argparse
import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .runs import (FIELDS, FRACTIONS, UNFINISHED, Run, _get, _goal_names, _mean_last, _nan_stats,  # noqa: E402,F401
                   at_fraction, by_method, coevolution, coevolution_keys, final, load_runs,
                   parse_where, snapshot_at, snapshots)
from .plots import plot_matrices  # noqa: E402
from .statistics import interval_estimates  # noqa: E402

CURVES = (("eval/reward_normalized", "evaluation normalised reward"), ("train/alignment", "training alignment"),
          ("train/reward_normalized", "training normalised reward"), ("eval/episode_length", "evaluation episode length"))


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


def method_table(groups: dict[str, list[Run]], reps: int = 2000) -> dict[str, dict]:
    """Per group (:func:`.runs.by_method`): the final evaluation normalised reward (IQM with its CI, mean, std
    over seeds; :func:`.statistics.interval_estimates`), training alignment over the last 20 iterations (mean,
    std), final evaluation specialization, mean env steps reached and wall time, and how many seeds finished."""
    stats = interval_estimates({m: np.array([final(r, "eval/reward_normalized") for r in rs])
                                for m, rs in groups.items()}, reps=reps)
    methods: dict[str, list[Run]] = {}
    for rs in groups.values():
        methods.setdefault(rs[0].method, []).extend(rs)
    out = {}
    for m, rs in groups.items():
        align = _nan_stats([_mean_last(r, "train/alignment") for r in rs])
        every = methods[rs[0].method]
        out[m] = {**stats[m], "alignment": align[0], "alignment_std": align[1],
                  "specialization": _nan_stats([final(r, "eval/specialization") for r in rs])[0],
                  "frames": float(np.mean([r.frames for r in rs])),
                  "wall_time_s": float(np.mean([r.wall_time for r in rs])),
                  "finished": all(r.finished for r in rs), "seeds_finished": sum(r.finished for r in every),
                  "seeds_of_method": len(every), "frames_reached": [r.frames for r in rs],
                  "total_frames": max((r.total_frames or 0) for r in rs)}
    return out


def _status(row: dict) -> str:
    if row["finished"]:
        return f"{row['seeds_finished']} of {row['seeds_of_method']}"
    low, high = min(row["frames_reached"]), max(row["frames_reached"])
    reached = f"{low:,}" if low == high else f"{low:,}-{high:,}"
    return (f"**unfinished**: {row['runs']} of {row['seeds_of_method']} at {reached} of {row['total_frames']:,} "
            f"env steps")


def _aligned(series: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Env steps that every run of ``series`` (each ``{frames: value or None}``) logged, and ``[runs, steps]``
    values there (NaN for None): runs of one method read from run directories (every row) and exports (every
    10th training row), or cut off at different points, are compared at the same env steps."""
    common = sorted(set.intersection(*(set(s) for s in series))) if series else []
    values = np.array([[np.nan if s[f] is None else s[f] for f in common] for s in series], dtype=float)
    return np.array(common), values


def plot_method_curves(groups: dict[str, list[Run]], path: Path) -> Path:
    fig, axes = plt.subplots(1, len(CURVES), figsize=(4.2 * len(CURVES), 3.3))
    for ax, (key, label) in zip(axes, CURVES):
        for method, runs in groups.items():
            series = [{r["frames"]: r[key] for r in run.rows if key in r} for run in runs]
            frames, values = _aligned([s for s in series if any(v is not None for v in s.values())])
            if not frames.size:
                continue
            with warnings.catch_warnings():  # a step where no seed has a value (alignment without a pair) stays NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                mean, std = np.nanmean(values, 0), np.nanstd(values, 0)
            ax.plot(frames, mean, label=method, linestyle=":" if method.endswith(UNFINISHED) else "-")
            ax.fill_between(frames, mean - std, mean + std, alpha=0.2)
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_coevolution(runs: list[Run], names: list[str], path: Path, title: str = "") -> Path | None:
    """Per cooperative goal (paper fig. 5): training alignment and mean agent reward on that goal over env steps,
    averaged over ``runs`` (each run's trailing mean over 10 iterations, :func:`.runs.coevolution`)."""
    keys = set(coevolution_keys(runs[0]))
    goals = [n for n in names if f"train/goal/{n}/alignment" in keys]
    if not goals:
        return None
    cols = min(5, len(goals))
    rows_ = -(-len(goals) // cols)
    fig, axes = plt.subplots(rows_, cols, figsize=(3.0 * cols, 2.4 * rows_), squeeze=False, sharex=True, sharey=True)
    for ax, goal in zip(axes.flat, goals):
        for key, label in (("alignment", "alignment"), ("reward", "reward")):
            frames, values = _aligned([dict(zip(f.tolist(), v.tolist()))
                                        for f, v in (coevolution(r, f"train/goal/{goal}/{key}") for r in runs)])
            with warnings.catch_warnings():  # iterations where no seed's batch held the goal stay NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                ax.plot(frames, np.nanmean(values, 0), label=label)
        ax.set_title(f"goal {goal}", fontsize=9)
        ax.set_ylim(-0.05, 1.05)
        ax.grid(alpha=0.3)
    for ax in axes.flat[len(goals):]:
        ax.axis("off")
    axes[0, 0].legend(fontsize=7)
    fig.supxlabel("env steps", fontsize=9)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def plot_specialization(groups: dict[str, list[Run]], path: Path) -> Path:
    """Final evaluation specialization per method (mean +- std over seeds; SPEC 6)."""
    methods = list(groups)
    stats = [_nan_stats([final(r, "eval/specialization") for r in groups[m]]) for m in methods]
    fig, ax = plt.subplots(figsize=(1.2 * len(methods) + 2, 3.2))
    ax.bar(range(len(methods)), [s[0] for s in stats], yerr=[s[1] for s in stats], capsize=4)
    ax.set_xticks(range(len(methods)), methods, rotation=30, ha="right", fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("specialization")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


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
    lines += ["| method | seeds | finished | eval normalised reward: IQM [95 % CI] | mean +- std | training alignment "
              "(last 20 it.) | specialization | env steps | wall time (s) |", "|---|---|---|---|---|---|---|---|---|"]
    for m, row in table.items():
        lines.append(
            f"| {m} | {row['runs']} | {_status(row)} | {row['iqm']:.3f} [{row['iqm_low']:.3f}, "
            f"{row['iqm_high']:.3f}] | "
            f"{row['mean']:.3f} +- {row['std']:.3f} | {row['alignment']:.3f} +- {row['alignment_std']:.3f} | "
            f"{row['specialization']:.3f} | {row['frames']:,.0f} | {row['wall_time_s']:,.0f} |")
    lines += ["", "Seeds finished per method: " + "; ".join(
        f"{m}: {sum(r.finished for r in runs if r.method == m)} of {sum(r.method == m for r in runs)}" for m in methods)
        + "."]
    if unfinished:
        lines += ["", f"Unfinished runs (reported apart, as `<method>{UNFINISHED}`; their numbers are those at the env "
                  f"steps reached, not at the budget):", ""]
        lines += [f"- {r.name} ({r.method}, seed {r.config.get('seed')}): {r.frames:,} of {r.total_frames or 0:,} "
                  f"env steps" for r in unfinished]
    lines += ["", "Over time (mean over seeds; alignment averaged over the last 10 iterations before each point, "
              "evaluation the last one):", "", *over_time_table(groups)]
    curves = plot_method_curves(groups, figures / "curves.png")
    spec = plot_specialization(groups, figures / "specialization.png")
    lines += ["", f"![curves]({figures.name}/{curves.name})", "", f"![specialization]({figures.name}/{spec.name})", ""]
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
    except FileNotFoundError as e:
        parser.exit(2, f"error: {e}\n")
    print(f"report: {out}")


if __name__ == "__main__":
    main()
