"""Aggregate run directories per method and write a markdown report with the paper's figures.

    python -m torchrl_decimsap.analysis.report multirun/2026-12-12/10-00-00 [--out report.md] [--where beta=4]

Runs are the complete run directories (with ``summary.json``) found under the given folders. A run's method is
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

from .runs import FIELDS, Run, _get, _goal_names, _mean_last, _nan_stats, _snapshots, at_fraction, by_method, final, load_runs, parse_where  # noqa: E402,F401
from .plots import plot_matrices  # noqa: E402
from .statistics import interval_estimates  # noqa: E402

CURVES = (("eval/reward_normalized", "evaluation normalised reward"), ("train/alignment", "training alignment"),
          ("train/reward_normalized", "training normalised reward"), ("eval/episode_length", "evaluation episode length"))


OVER_TIME = (0.25, 0.5, 0.75, 1.0)


def over_time_table(groups: dict[str, list[Run]]) -> list[str]:
    """Markdown rows: per method, mean over seeds of training alignment and evaluation normalised reward at a
    quarter, half, three quarters and the end of the budget."""
    lines = ["| method | " + " | ".join(f"alignment {int(f * 100)} %" for f in OVER_TIME) + " | "
             + " | ".join(f"eval {int(f * 100)} %" for f in OVER_TIME) + " |", "|---|" + "---|" * (2 * len(OVER_TIME))]
    for m, rs in groups.items():
        cells = [_nan_stats([at_fraction(r, key, f, 10 if key.startswith("train") else 1) for r in rs])[0]
                 for key in ("train/alignment", "eval/reward_normalized") for f in OVER_TIME]
        lines.append(f"| {m} | " + " | ".join(f"{c:.2f}" for c in cells) + " |")
    return lines


def plot_method_curves(groups: dict[str, list[Run]], path: Path) -> Path:
    fig, axes = plt.subplots(1, len(CURVES), figsize=(4.2 * len(CURVES), 3.3))
    for ax, (key, label) in zip(axes, CURVES):
        for method, runs in groups.items():
            series = [[(r["frames"], r[key]) for r in run.rows if r.get(key) is not None] for run in runs]
            series = [s for s in series if s]
            if not series:
                continue
            n = min(len(s) for s in series)
            frames = np.array([p[0] for p in series[0][:n]])
            values = np.array([[p[1] for p in s[:n]] for s in series])
            mean, std = values.mean(0), values.std(0)
            ax.plot(frames, mean, label=method)
            ax.fill_between(frames, mean - std, mean + std, alpha=0.2)
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _smooth(values: np.ndarray, window: int = 10) -> np.ndarray:
    """Trailing mean over ``window`` rows, ignoring NaN (a goal nobody held in a batch)."""
    import pandas as pd

    return pd.Series(values).rolling(window, min_periods=1).mean().to_numpy()


def plot_coevolution(runs: list[Run], names: list[str], path: Path, title: str = "") -> Path | None:
    """Per cooperative goal (paper fig. 5): training alignment and mean agent reward on that goal over env steps,
    averaged over ``runs`` (trailing mean over 10 iterations)."""
    goals = [n for n in names if f"train/goal/{n}/alignment" in runs[0].rows[-1]]
    if not goals:
        return None
    cols = min(5, len(goals))
    rows_ = -(-len(goals) // cols)
    fig, axes = plt.subplots(rows_, cols, figsize=(3.0 * cols, 2.4 * rows_), squeeze=False, sharex=True, sharey=True)
    n = min(len(r.rows) for r in runs)
    frames = np.array([row["frames"] for row in runs[0].rows[:n]])
    for ax, goal in zip(axes.flat, goals):
        for key, label in (("alignment", "alignment"), ("reward", "reward")):
            values = np.array([[row.get(f"train/goal/{goal}/{key}", np.nan) for row in r.rows[:n]] for r in runs],
                              dtype=float)
            with warnings.catch_warnings():  # iterations where no seed's batch held the goal stay NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                ax.plot(frames, _smooth(np.nanmean(values, 0)), label=label)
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
    stats = interval_estimates({m: np.array([final(r, "eval/reward_normalized") for r in rs]) for m, rs in groups.items()},
                               reps=reps)
    lines = [f"# Report: {len(runs)} runs, {len(groups)} methods", "", f"Runs under: {', '.join(map(str, roots))}"
             + (f" (where {', '.join(where)})" if where else ""), "",
             "| method | seeds | eval normalised reward: IQM [95 % CI] | mean +- std | training alignment (last 20 it.) | "
             "specialization | env steps | wall time (s) |", "|---|---|---|---|---|---|---|---|"]
    for m, rs in groups.items():
        s = stats[m]
        align = _nan_stats([_mean_last(r, "train/alignment") for r in rs])
        spec = _nan_stats([final(r, "eval/specialization") for r in rs])
        lines.append(
            f"| {m} | {s['runs']} | {s['iqm']:.3f} [{s['iqm_low']:.3f}, {s['iqm_high']:.3f}] | {s['mean']:.3f} +- "
            f"{s['std']:.3f} | {align[0]:.3f} +- {align[1]:.3f} | {spec[0]:.3f} | "
            f"{np.mean([r.summary['frames'] for r in rs]):,.0f} | {np.mean([r.summary['wall_time_s'] for r in rs]):,.0f} |")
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
        record = _snapshots(r)
        if record is None or (matrix_seeds is not None and r.config.get("seed") not in matrix_seeds):
            continue
        k, slug = len(record["snapshots"]), "".join(c if c.isalnum() else "_" for c in r.path.name).strip("_")
        lines.append(f"{r.method}, seed {r.config.get('seed')} ({r.path.name}):")
        for label, i in (("early", 0), ("middle", k // 2), ("end", k - 1)):
            f = plot_matrices(record["snapshots"][i], names, figures / f"gcg_matrices_{slug}_{label}.png",
                              f"{r.method}, seed {r.config.get('seed')}: {label} ({record['frames'][i]:,} env steps)")
            lines.append(f"![gcg {label}]({figures.name}/{f.name})")
        lines.append("")
    out.write_text("\n".join(lines) + "\n")
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.analysis.report", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("roots", nargs="+", help="folders holding run directories (a multirun folder, outputs/...)")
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
    out = write_report(args.roots, args.out or Path(args.roots[0]) / "report.md", args.reps, args.where,
                       args.matrix_seeds)
    print(f"report: {out}")


if __name__ == "__main__":
    main()
