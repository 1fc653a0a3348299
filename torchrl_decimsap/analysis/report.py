"""Aggregate run directories per method and write a markdown report with the paper's figures.

    python -m torchrl_decimsap.analysis.report multirun/2026-12-12/10-00-00 [--out report.md] [--where beta=4]

Runs are the complete run directories (with ``summary.json``) found under the given folders. A run's method is
named by the config fields that differ between the runs found (seed aside), e.g. ``coordinator=gcg`` or
``beta=4.0``. The report holds a table of final numbers per method (evaluation normalised reward as IQM with a
95 % stratified-bootstrap CI and mean +- std over seeds, training alignment, specialization, env steps and wall
time), the evaluation and training curves per method, specialization per method, the co-evolution of alignment
and reward per cooperative goal (gcg and independent), and the gcg matrices early / middle / end. ``--where
FIELD=VALUE`` keeps only the matching runs (e.g. one beta of a sweep over schedules and betas).
"""

from __future__ import annotations

import argparse
import json
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import torch  # noqa: E402

from ..training.logging import read_metrics  # noqa: E402
from .plots import plot_matrices  # noqa: E402
from .statistics import interval_estimates  # noqa: E402

FIELDS = {  # what may tell methods apart, and how to read it from a composed config
    "coordinator": ("coordinator", "strategy"), "algorithm": ("algorithm", "name"), "model": ("model", "name"),
    "sampler": ("sampler", "name"), "env": ("env", "layout"), "goal_set": ("env", "goal_set"),
    "beta": ("beta",), "messages": ("coordinator", "messages"),
    "schedule": ("coordinator", "schedule"), "keep_unvisited": ("coordinator", "keep_unvisited"),
}
CURVES = (("eval/reward_normalized", "evaluation normalised reward"), ("train/alignment", "training alignment"),
          ("train/reward_normalized", "training normalised reward"), ("eval/episode_length", "evaluation episode length"))


@dataclass
class Run:
    path: Path
    config: dict
    rows: list[dict]
    summary: dict
    method: str = ""


def _get(config: dict, path: tuple):
    for key in path:
        config = config.get(key, {}) if isinstance(config, dict) else {}
    return config if not isinstance(config, dict) else None


def _natural(path: Path) -> list:
    """Sort key that puts ``2_gcg_s2`` before ``10_gcg_s1`` (Hydra's job numbers)."""
    return [int(t) if t.isdigit() else t for t in re.split(r"(\d+)", str(path))]


def parse_where(where: list[str] | None) -> dict[str, str]:
    """``["beta=4.0", "coordinator=gcg"]`` -> ``{"beta": "4.0", "coordinator": "gcg"}``, checked against FIELDS."""
    out = {}
    for item in where or []:
        field, sep, value = item.partition("=")
        if not sep or field not in FIELDS:
            raise ValueError(f"--where {item!r}: expected FIELD=VALUE with FIELD one of {sorted(FIELDS)}")
        out[field] = value
    return out


def _matches(config: dict, where: dict[str, str]) -> bool:
    def same(a, b: str) -> bool:
        try:
            return float(a) == float(b)
        except (TypeError, ValueError):
            return str(a).lower() == b.lower()
    return all(same(_get(config, FIELDS[f]), v) for f, v in where.items())


def load_runs(*roots: str | Path, where: list[str] | None = None) -> list[Run]:
    """Every complete run under ``roots`` (those whose config matches every ``FIELD=VALUE`` of ``where``), each
    named by the fields that vary between them."""
    import yaml

    conditions = parse_where(where)
    runs = []
    for root in roots:
        for summary in sorted(Path(root).glob("**/summary.json"), key=_natural):
            path = summary.parent
            config = yaml.safe_load((path / "config.yaml").read_text())
            if _matches(config, conditions):
                runs.append(Run(path, config, read_metrics(path), json.loads(summary.read_text())))
    if not runs:
        raise FileNotFoundError(f"no complete run (a folder with summary.json) under {[str(r) for r in roots]}"
                                + (f" matching {where}" if where else ""))
    varying = [f for f, p in FIELDS.items() if len({str(_get(r.config, p)) for r in runs}) > 1]
    for r in runs:
        r.method = ", ".join(f"{f}={_get(r.config, FIELDS[f])}" for f in varying) or str(
            _get(r.config, FIELDS["coordinator"]))
    return runs


def by_method(runs: list[Run]) -> dict[str, list[Run]]:
    out: dict[str, list[Run]] = {}
    for r in runs:
        out.setdefault(r.method, []).append(r)
    return out


def final(run: Run, key: str) -> float:
    values = [r[key] for r in run.rows if r.get(key) is not None]
    return float(values[-1]) if values else float("nan")


def _nan_stats(values: list[float]) -> tuple[float, float]:
    """Mean and std over the non-NaN values (NaN, NaN when there are none)."""
    v = np.array([x for x in values if x == x])
    return (float(v.mean()), float(v.std())) if v.size else (float("nan"), float("nan"))


def _mean_last(run: Run, key: str, n: int = 20) -> float:
    values = [r[key] for r in run.rows if r.get(key) is not None]
    return float(np.mean(values[-n:])) if values else float("nan")


def at_fraction(run: Run, key: str, fraction: float, n: int = 10) -> float:
    """Mean of ``key`` over the last ``n`` rows logged up to ``fraction`` of the run's env steps (NaN if none)."""
    limit = fraction * run.rows[-1]["frames"]
    values = [r[key] for r in run.rows if r["frames"] <= limit + 1 and r.get(key) is not None and r[key] == r[key]]
    return float(np.mean(values[-n:])) if values else float("nan")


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
                 where: list[str] | None = None) -> Path:
    """The markdown report (and its figures beside it); returns its path. ``where`` keeps only the runs whose
    config matches each ``FIELD=VALUE`` (FIELD one of :data:`FIELDS`)."""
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
    gcg = [r for r in runs if _get(r.config, FIELDS["coordinator"]) == "gcg" and (r.path / "gcg_matrices.pt").exists()]
    if gcg:
        record = torch.load(gcg[0].path / "gcg_matrices.pt", weights_only=False)
        k = len(record["matrices"])
        for label, i in (("early", 0), ("middle", k // 2), ("end", k - 1)):
            f = plot_matrices(record["matrices"][i], names, figures / f"gcg_matrices_{label}.png",
                              f"{gcg[0].method}: {label} ({record['frames'][i]:,} env steps)")
            lines.append(f"![gcg {label}]({figures.name}/{f.name})")
    out.write_text("\n".join(lines) + "\n")
    return out


def _goal_names(run: Run) -> list[str]:
    from ..envs.layouts import get_layout
    from ..goals import GoalSpace

    env = run.config["env"]
    return GoalSpace(get_layout(env["layout"]).n_landmarks, goal_set=env["goal_set"]).names


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.analysis.report", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("roots", nargs="+", help="folders holding run directories (a multirun folder, outputs/...)")
    parser.add_argument("--out", default=None, help="the report's path (default: <first root>/report.md)")
    parser.add_argument("--reps", type=int, default=2000, help="bootstrap resamples")
    parser.add_argument("--where", nargs="*", default=None, metavar="FIELD=VALUE",
                        help=f"keep only the runs whose config matches, FIELD one of {sorted(FIELDS)}")
    args = parser.parse_args(argv)
    try:
        parse_where(args.where)  # a bad filter fails before any file is read
    except ValueError as e:
        parser.error(str(e))
    out = write_report(args.roots, args.out or Path(args.roots[0]) / "report.md", args.reps, args.where)
    print(f"report: {out}")


if __name__ == "__main__":
    main()
