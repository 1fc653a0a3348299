"""Run directories as data: the complete runs under some folders, named by the config keys that tell them apart.

A run's *method* is named by the config keys whose values differ between the runs found (seed and bookkeeping
aside): short names for the usual ones (:data:`FIELDS`: ``coordinator=gcg``, ``beta=4.0``), dotted paths for any
other (``coordinator.alpha=0.05``, ``algorithm.lr=0.0003``), so a sweep over any key is split into its methods.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from ..training.logging import read_metrics
from ..validation import flatten

FIELDS = {  # short names of config keys (any other key is named by its dotted path, e.g. coordinator.alpha)
    "coordinator": ("coordinator", "strategy"), "algorithm": ("algorithm", "name"), "model": ("model", "name"),
    "sampler": ("sampler", "name"), "env": ("env", "layout"), "goal_set": ("env", "goal_set"),
    "beta": ("beta",), "messages": ("coordinator", "messages"),
    "schedule": ("coordinator", "schedule"), "keep_unvisited": ("coordinator", "keep_unvisited"),
}


NOT_A_METHOD = ("seed", "run_dir", "resume", "overwrite", "progress", "threads", "device", "logger")
"""Keys (or sections) that never tell methods apart."""


def _key_path(field: str) -> tuple:
    return FIELDS.get(field) or tuple(field.split("."))


def known_keys() -> set[str]:
    """Every key a config of this package can hold (the short names and the dotted paths)."""
    from dataclasses import asdict, fields

    from ..config import TrainConfig
    from ..coordination import STRATEGY_CONFIGS

    keys = set(flatten(asdict(TrainConfig()))) | set(FIELDS)
    keys |= {f"coordinator.{f.name}" for cls in STRATEGY_CONFIGS.values() for f in fields(cls)}
    return keys


def method_keys(configs: list[dict]) -> list[str]:
    """The config keys whose values differ between runs (seed and bookkeeping aside), short names first. A key
    only some runs have (a strategy's own parameter) counts when its values differ among the runs that have it."""
    flats = [flatten(c) for c in configs]
    alias = {".".join(p): f for f, p in FIELDS.items()}
    out = []
    for key in sorted({k for f in flats for k in f}, key=lambda k: (k not in alias, k)):
        if key.split(".")[0] in NOT_A_METHOD:
            continue
        values = {str(f[key]) for f in flats if key in f}
        if len(values) > 1:
            out.append(alias.get(key, key))
    return out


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
    """``["beta=4.0", "coordinator=gcg"]`` -> ``{"beta": "4.0", "coordinator": "gcg"}``; FIELD is a short name
    of FIELDS or any config key by its dotted path (``coordinator.alpha``), checked before any file is read."""
    out, known = {}, None
    for item in where or []:
        field, sep, value = item.partition("=")
        known = known or known_keys()
        if not sep or field not in known:
            raise ValueError(f"--where {item!r}: expected FIELD=VALUE with FIELD one of {sorted(FIELDS)} or a config "
                             f"key such as coordinator.alpha or algorithm.lr")
        out[field] = value
    return out


def _matches(config: dict, where: dict[str, str]) -> bool:
    def same(a, b: str) -> bool:
        try:
            return float(a) == float(b)
        except (TypeError, ValueError):
            return str(a).lower() == b.lower()
    return all(same(_get(config, _key_path(f)), v) for f, v in where.items())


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
    varying = method_keys([r.config for r in runs])
    for r in runs:
        r.method = ", ".join(f"{f}={_get(r.config, _key_path(f))}" for f in varying
                             if _get(r.config, _key_path(f)) is not None) or str(_get(r.config, FIELDS["coordinator"]))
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


def _snapshots(run: Run) -> dict | None:
    """A run's strategy snapshots (``snapshots.pt``; earlier versions: ``gcg_matrices.pt``), or None."""
    if (run.path / "snapshots.pt").exists():
        return torch.load(run.path / "snapshots.pt", weights_only=False)
    if (run.path / "gcg_matrices.pt").exists():
        old = torch.load(run.path / "gcg_matrices.pt", weights_only=False)
        return {"iteration": old["iteration"], "frames": old["frames"], "snapshots": old["matrices"]}
    return None


def _goal_names(run: Run) -> list[str]:
    from ..envs.layouts import get_layout
    from ..goals import GoalSpace

    env = run.config["env"]
    return GoalSpace(get_layout(env["layout"]).n_landmarks, goal_set=env["goal_set"]).names
