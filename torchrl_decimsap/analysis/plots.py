"""Figures of one run: training and evaluation curves, and the Goal-coordination game's matrices (paper fig. 4-5)."""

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


def plot_matrices(matrices: torch.Tensor, goal_names: list[str], path: str | Path, title: str = "") -> Path:
    """One heat map per agent: rows are goals (individual first), columns messages."""
    n = matrices.shape[0]
    fig, axes = plt.subplots(1, n, figsize=(4.5 * n, 0.25 * len(goal_names) + 1.5), squeeze=False)
    vmax = max(float(matrices.max()), 1e-6)
    for i, ax in enumerate(axes[0]):
        im = ax.imshow(matrices[i].numpy(), aspect="auto", cmap="viridis", vmin=0, vmax=vmax)
        ax.set_yticks(range(len(goal_names)), goal_names, fontsize=7)
        ax.set_xlabel("message")
        ax.set_title(f"agent {i}", fontsize=10)
    fig.colorbar(im, ax=axes[0].tolist(), shrink=0.8)
    fig.suptitle(title, fontsize=10, y=1.04)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return Path(path)
