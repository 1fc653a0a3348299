"""Aggregate run directories per method and write a markdown report with the paper's figures.

    python -m torchrl_decimsap.analysis.report multirun/2026-12-12/10-00-00 [--out report.md]

Runs are the complete run directories (with ``summary.json``) found under the given folders. A run's method is
named by the config fields that differ between the runs found (seed aside), e.g. ``coordinator=gcg`` or
``beta=4.0``. The report holds a table of final numbers per method (evaluation normalised reward as IQM with a
95 % stratified-bootstrap CI and mean +- std over seeds, training alignment, specialization, env steps and wall
time), the evaluation and training curves per method, and the gcg matrices early / middle / end.
"""

from __future__ import annotations

import argparse
import json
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


def load_runs(*roots: str | Path) -> list[Run]:
    """Every complete run under ``roots``, each named by the fields that vary between them."""
    import yaml

    runs = []
    for root in roots:
        for summary in sorted(Path(root).glob("**/summary.json")):
            path = summary.parent
            runs.append(Run(path, yaml.safe_load((path / "config.yaml").read_text()), read_metrics(path),
                            json.loads(summary.read_text())))
    if not runs:
        raise FileNotFoundError(f"no complete run (a folder with summary.json) under {[str(r) for r in roots]}")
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


def write_report(roots: list[str | Path], out: str | Path = "report.md", reps: int = 2000) -> Path:
    """The markdown report (and its figures beside it); returns its path."""
    runs = load_runs(*roots)
    groups = by_method(runs)
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    figures = out.parent / (out.stem + "_figures")
    figures.mkdir(exist_ok=True)
    stats = interval_estimates({m: np.array([final(r, "eval/reward_normalized") for r in rs]) for m, rs in groups.items()},
                               reps=reps)
    lines = [f"# Report: {len(runs)} runs, {len(groups)} methods", "", f"Runs under: {', '.join(map(str, roots))}", "",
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
    curves = plot_method_curves(groups, figures / "curves.png")
    lines += ["", f"![curves]({figures.name}/{curves.name})", ""]
    gcg = [r for r in runs if _get(r.config, FIELDS["coordinator"]) == "gcg" and (r.path / "gcg_matrices.pt").exists()]
    if gcg:
        record = torch.load(gcg[0].path / "gcg_matrices.pt", weights_only=False)
        names = _goal_names(gcg[0])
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
    args = parser.parse_args(argv)
    out = write_report(args.roots, args.out or Path(args.roots[0]) / "report.md", args.reps)
    print(f"report: {out}")


if __name__ == "__main__":
    main()
