"""Checkpoints: everything needed to continue a run to the same budget.

One file, ``checkpoint.pt``, written atomically (temporary file + rename) so that a run killed mid-write keeps
its previous checkpoint: the networks and optimiser (the learner's state), the coordinator (game matrices,
sampler histories, its generator), the counters (iteration, frames, wall time) and the RNG states.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch

CHECKPOINT = "checkpoint.pt"


def save_checkpoint(run_dir: Path, state: dict) -> Path:
    path = Path(run_dir) / CHECKPOINT
    tmp = path.with_suffix(".pt.tmp")
    torch.save(state, tmp)
    os.replace(tmp, path)
    return path


def load_checkpoint(run_dir: Path) -> dict | None:
    path = Path(run_dir) / CHECKPOINT
    return torch.load(path, weights_only=False) if path.exists() else None
