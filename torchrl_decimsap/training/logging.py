"""Where measures go: ``metrics.jsonl`` always, plus wandb (offline by default) or TorchRL's CSV logger.

Both loggers get the composed config and the run's provenance as hyperparameters (wandb's run config, the CSV
logger's ``hparams``), so runs can be filtered by beta, strategy or commit; the wandb run is named
``<strategy>_<layout>_b<beta>_s<seed>`` and grouped by ``logger.group``. wandb runs offline unless
``logger.mode=online``: it needs no network, and ``wandb sync <run_dir>/wandb/...`` uploads later.
"""

from __future__ import annotations

import json
import math
from dataclasses import asdict
from pathlib import Path

from ..config import TrainConfig
from ..validation import flatten
from .provenance import summary_fields


def _clean(value):
    return None if isinstance(value, float) and math.isnan(value) else value


def run_name(cfg: TrainConfig) -> str:
    """``<strategy>_<layout>_b<beta>_s<seed>``, e.g. ``gcg_landmarks6_b2.0_s3``."""
    return f"{cfg.coordinator.strategy}_{cfg.env.layout}_b{cfg.beta}_s{cfg.seed}"


def hyperparameters(cfg: TrainConfig, record: dict | None = None) -> dict:
    """The composed config flattened to ``section.key`` names, with the provenance fields."""
    out = flatten(asdict(cfg))
    if record is not None:
        out.update(summary_fields(record))
    return out


class MetricsLog:
    """Appends one JSON object per iteration to ``metrics.jsonl`` and forwards scalars to the chosen logger."""

    def __init__(self, run_dir: Path, cfg: TrainConfig, record: dict | None = None):
        self.path = run_dir / "metrics.jsonl"
        self.backend = None
        name, hparams = cfg.logger.name, hyperparameters(cfg, record)
        if name == "csv":
            from torchrl.record.loggers.csv import CSVLogger

            self.backend = CSVLogger(exp_name="csv", log_dir=str(run_dir))
            self.backend.log_hparams(hparams)
        elif name == "wandb":
            from torchrl.record.loggers.wandb import WandbLogger

            extra = {"group": cfg.logger.group} if cfg.logger.group else {}
            if cfg.logger.mode == "disabled":
                extra["mode"] = "disabled"
            self.backend = WandbLogger(exp_name=run_name(cfg), save_dir=str(run_dir), project=cfg.logger.project,
                                       offline=cfg.logger.mode != "online", log_env_packages=False,
                                       config=hparams, **extra)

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
    """The rows of a run's ``metrics.jsonl`` (None for NaN). A truncated last line (a run killed mid-write) is
    skipped; a damaged line elsewhere raises, naming it."""
    path = Path(run_dir) / "metrics.jsonl"
    lines = [line for line in path.read_text().splitlines() if line.strip()] if path.exists() else []
    rows = []
    for number, line in enumerate(lines, 1):
        try:
            rows.append(json.loads(line))
        except json.JSONDecodeError:
            if number == len(lines):
                break
            raise ValueError(f"{path}, line {number}, is not a JSON object: the file was damaged") from None
    return rows


def write_metrics(run_dir: str | Path, rows: list[dict]) -> None:
    """Replace ``metrics.jsonl`` by ``rows`` atomically (a kill leaves the old or the new file, never half)."""
    path = Path(run_dir) / "metrics.jsonl"
    tmp = path.with_suffix(".jsonl.tmp")
    tmp.write_text("".join(json.dumps(r) + "\n" for r in rows))
    tmp.replace(path)
