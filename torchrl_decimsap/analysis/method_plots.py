"""Figures of a study, across runs: the curves of each method (mean +- std over seeds, the paper's values as
dashed lines), the co-evolution of alignment and reward per cooperative goal (paper fig. 5) and the
specialization per method (SPEC 6). Figures of one run are in :mod:`.plots`."""

from __future__ import annotations

import warnings
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .aggregates import _nan_stats, coevolution, coevolution_keys, final  # noqa: E402
from .paper import AUTHORS_KEY  # noqa: E402
from .runs import UNFINISHED, Run  # noqa: E402

CURVES = (("eval/reward_normalized", "evaluation normalised reward"), ("train/alignment", "training alignment"),
          ("train/reward_normalized", "training normalised reward"), ("eval/episode_length", "evaluation episode length"))
AUTHORS_CURVES = ((AUTHORS_KEY, "evaluation, authors' measure"),
                  ("train/reward_normalized_authors", "training, authors' measure"))
"""The second figure (``curves_authors.png``): the authors' measure (SPEC 6), at the evaluations that hold it."""


def _aligned(series: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """Env steps that every run of ``series`` (each ``{frames: value or None}``) logged, and ``[runs, steps]``
    values there (NaN for None): runs of one method read from run directories (every row) and exports (every
    10th training row), or cut off at different points, are compared at the same env steps."""
    common = sorted(set.intersection(*(set(s) for s in series))) if series else []
    values = np.array([[np.nan if s[f] is None else s[f] for f in common] for s in series], dtype=float)
    return np.array(common), values


def plot_method_curves(groups: dict[str, list[Run]], path: Path, curves=CURVES, sparse: bool = False,
                       references: dict[str, float] | None = None) -> Path:
    """One panel per ``(key, label)`` of ``curves``: mean +- std over seeds per method over env steps.
    ``sparse``: a key some rows lack (the authors' measure, every 4th evaluation) is drawn at the rows that hold
    it; ``references``: per method a value drawn as a dashed line (the paper's, SPEC 8) in the first panel."""
    fig, axes = plt.subplots(1, len(curves), figsize=(4.2 * len(curves), 3.3), squeeze=False)
    axes = axes[0]
    for ax, (key, label) in zip(axes, curves):
        for method, runs in groups.items():
            series = [{r["frames"]: r[key] for r in run.rows if key in r and (r[key] is not None or not sparse)}
                      for run in runs]
            frames, values = _aligned([s for s in series if any(v is not None for v in s.values())])
            if not frames.size:
                continue
            with warnings.catch_warnings():  # a step where no seed has a value (alignment without a pair) stays NaN
                warnings.simplefilter("ignore", RuntimeWarning)
                mean, std = np.nanmean(values, 0), np.nanstd(values, 0)
            line, = ax.plot(frames, mean, label=method, linestyle=":" if method.endswith(UNFINISHED) else "-",
                            marker="." if sparse and len(frames) < 30 else None)
            ax.fill_between(frames, mean - std, mean + std, alpha=0.2)
            if ax is axes[0] and (references or {}).get(method) is not None:
                ax.axhline(references[method], color=line.get_color(), linestyle="--", linewidth=0.8)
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
    averaged over ``runs`` (each run's trailing mean over 10 iterations, :func:`.aggregates.coevolution`)."""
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
