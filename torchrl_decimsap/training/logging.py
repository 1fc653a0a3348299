"""Where measures go: ``metrics.jsonl`` always, plus wandb (offline by default) or TorchRL's CSV logger.

wandb runs offline unless ``logger.mode=online``: it needs no network, and ``wandb sync <run_dir>/wandb/...``
uploads later.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from ..config import TrainConfig


def _clean(value):
    return None if isinstance(value, float) and math.isnan(value) else value


class MetricsLog:
    """Appends one JSON object per iteration to ``metrics.jsonl`` and forwards scalars to the chosen logger."""

    def __init__(self, run_dir: Path, cfg: TrainConfig, resume: bool = False):
        self.path = run_dir / "metrics.jsonl"
        self.backend = None
        name = cfg.logger.name
        if name == "csv":
            from torchrl.record.loggers.csv import CSVLogger

            self.backend = CSVLogger(exp_name="csv", log_dir=str(run_dir))
        elif name == "wandb":
            from torchrl.record.loggers.wandb import WandbLogger

            extra = {"group": cfg.logger.group} if cfg.logger.group else {}
            if cfg.logger.mode == "disabled":
                extra["mode"] = "disabled"
            self.backend = WandbLogger(exp_name=run_dir.name, save_dir=str(run_dir), project=cfg.logger.project,
                                       offline=cfg.logger.mode != "online", log_env_packages=False, **extra)

    def write(self, row: dict) -> None:
        with self.path.open("a") as f:
            f.write(json.dumps({k: _clean(v) for k, v in row.items()}) + "\n")
        if self.backend is not None:
            step = int(row["frames"])
            for key, value in row.items():
                if isinstance(value, (int, float)) and not (isinstance(value, float) and math.isnan(value)):
                    self.backend.log_scalar(key, value, step=step)

    def close(self) -> None:
        exp = getattr(self.backend, "experiment", None)
        if exp is not None and hasattr(exp, "finish"):
            exp.finish()


def read_metrics(run_dir: str | Path) -> list[dict]:
    """The rows of a run's ``metrics.jsonl`` (None for NaN)."""
    path = Path(run_dir) / "metrics.jsonl"
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()] if path.exists() else []
