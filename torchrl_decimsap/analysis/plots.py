"""Figures of one run: training and evaluation curves, the Goal-coordination game's matrices (paper fig. 4-5) and,
with a population, the cross-play tables."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import torch  # noqa: E402

CURVES = (
    ("eval/reward_normalized", "evaluation normalised reward"),
    ("train/reward_normalized", "training normalised reward"),
    ("train/alignment", "training alignment"),
    ("eval/episode_length", "evaluation episode length"),
)


def plot_curves(rows: list[dict], path: str | Path, title: str = "") -> Path:
    """Four panels over env steps: evaluation and training normalised reward, alignment, episode length."""
    fig, axes = plt.subplots(1, len(CURVES), figsize=(4 * len(CURVES), 3.2))
    for ax, (key, label) in zip(axes, CURVES):
        pts = [(r["frames"], r[key]) for r in rows if r.get(key) is not None]
        if pts:
            ax.plot(*zip(*pts), marker="." if len(pts) < 30 else None)
        ax.set_title(label, fontsize=10)
        ax.set_xlabel("env steps")
        ax.grid(alpha=0.3)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def plot_matrices(matrices: torch.Tensor, goal_names: list[str], path: str | Path, title: str = "",
                  owner: str = "agent") -> Path:
    """One heat map per agent (or population member: ``owner``), four to a row: rows are goals (individual first),
    columns messages."""
    n = matrices.shape[0]
    cols = min(n, 4)
    rows = -(-n // cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.5 * cols, rows * (0.25 * len(goal_names) + 1.5)), squeeze=False)
    vmax = max(float(matrices.max()), 1e-6)
    for i, ax in enumerate(axes.flat):
        if i >= n:
            ax.axis("off")
            continue
        im = ax.imshow(matrices[i].numpy(), aspect="auto", cmap="viridis", vmin=0, vmax=vmax)
        ax.set_yticks(range(len(goal_names)), goal_names, fontsize=7)
        ax.set_xlabel("message")
        ax.set_title(f"{owner} {i}", fontsize=10)
    fig.colorbar(im, ax=axes.flat[:n], shrink=0.8)
    fig.suptitle(title, fontsize=10, y=1.04)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return Path(path)


def plot_cross_play(table: dict, path: str | Path, title: str = "") -> Path:
    """A population's cross-play (:mod:`torchrl_decimsap.training.cross_play`): two P x P heat maps, the coordinated
    evaluation per (slot-0 member, slot-1 member) and the reward when the pair's own game picks the goals."""
    import math

    fig, axes = plt.subplots(1, 2, figsize=(10, 4.4))
    panels = (("coordinated", "coordinated evaluation (every goal)", "slot-0 member", "slot-1 member"),
              ("game", "the pair's own game picks the goals", table["game_rows"],
               "follower" if table["game_rows"] == "leader" else "slot-1 member"))
    for ax, (key, label, ylabel, xlabel) in zip(axes, panels):
        values = table[key]
        im = ax.imshow(values, cmap="viridis", vmin=0, vmax=1)
        for i, row in enumerate(values):
            for j, v in enumerate(row):
                if not math.isnan(v) and len(values) <= 8:
                    ax.text(j, i, f"{v:.2f}", ha="center", va="center", fontsize=7,
                            color="white" if v < 0.5 else "black")
        ax.set_title(label, fontsize=10)
        ax.set_ylabel(ylabel)
        ax.set_xlabel(xlabel)
        ax.set_xticks(range(len(values)))
        ax.set_yticks(range(len(values)))
    fig.colorbar(im, ax=axes.tolist(), shrink=0.8, label="normalised reward")
    fig.suptitle(title, fontsize=10)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return Path(path)
