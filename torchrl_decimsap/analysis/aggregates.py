"""What the report takes over a run's rows (:class:`.runs.Run`, a run directory or an export): the last value, the
mean of the last values, the mean up to a fraction of the run, the per-goal co-evolution curves and the strategy's
snapshots. An export precomputes the statistics over every training row (:data:`AGGREGATES`), so a table from an
export equals the run directory's up to the rounding.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from .run import Run

SMOOTH = 10
"""Iterations in the trailing mean of the co-evolution curves."""

AGGREGATES = {"final": (None,), "mean_last": (20,), "at_fraction": (10,)}
"""What an export precomputes over every training row, per training key (:func:`aggregates`): the last value,
the mean of the last 20 values, the mean of the last 10 values up to each of :data:`FRACTIONS`."""

FRACTIONS = (0.25, 0.5, 0.75, 1.0)


def _aggregate(run: Run, kind: str, key: str, *args) -> float | None:
    """The export's precomputed value (None when not precomputed, e.g. an eval key: every eval row is kept)."""
    node = run.aggregates.get(kind)
    for a in args:
        node = node.get(str(a)) if isinstance(node, dict) else None
    if not isinstance(node, dict) or key not in node:
        return None
    value = node[key]
    return float("nan") if value is None else float(value)


def final(run: Run, key: str) -> float:
    """The last value of ``key`` logged (NaN if none)."""
    pre = _aggregate(run, "final", key)
    if pre is not None:
        return pre
    values = [r[key] for r in run.rows if r.get(key) is not None]
    return float(values[-1]) if values else float("nan")


def _nan_stats(values: list[float]) -> tuple[float, float]:
    """Mean and std over the non-NaN values (NaN, NaN when there are none)."""
    v = np.array([x for x in values if x == x])
    return (float(v.mean()), float(v.std())) if v.size else (float("nan"), float("nan"))


def _mean_last(run: Run, key: str, n: int = 20) -> float:
    """Mean of the last ``n`` values of ``key`` logged (NaN if none)."""
    pre = _aggregate(run, "mean_last", key, n)
    if pre is not None:
        return pre
    values = [r[key] for r in run.rows if r.get(key) is not None]
    return float(np.mean(values[-n:])) if values else float("nan")


def at_fraction(run: Run, key: str, fraction: float, n: int = 10) -> float:
    """Mean of ``key`` over the last ``n`` rows logged up to ``fraction`` of the run's env steps (NaN if none)."""
    pre = _aggregate(run, "at_fraction", key, n, fraction)
    if pre is not None:
        return pre
    limit = fraction * run.rows[-1]["frames"]
    values = [r[key] for r in run.rows if r["frames"] <= limit + 1 and r.get(key) is not None and r[key] == r[key]]
    return float(np.mean(values[-n:])) if values else float("nan")


def aggregate_keys(rows: list[dict]) -> list[str]:
    """The training keys an export precomputes statistics of: every key of a training row but the per-goal ones
    (the co-evolution curves keep those) and the counters."""
    keys = dict.fromkeys(k for r in rows for k in r)
    return [k for k in keys if not k.startswith(("eval/", "train/goal/")) and k not in ("iteration", "frames")]


def aggregates(run: Run) -> dict:
    """:data:`AGGREGATES` of every :func:`aggregate_keys` key, over every row of ``run`` (a run directory)."""
    keys = aggregate_keys(run.rows)
    return {"final": {k: final(run, k) for k in keys},
            "mean_last": {str(n): {k: _mean_last(run, k, n) for k in keys} for n in AGGREGATES["mean_last"]},
            "at_fraction": {str(n): {str(f): {k: at_fraction(run, k, f, n) for k in keys} for f in FRACTIONS}
                            for n in AGGREGATES["at_fraction"]}}


def _smooth(values, window: int = SMOOTH) -> np.ndarray:
    """Trailing mean over ``window`` rows, ignoring NaN (a goal nobody held in a batch)."""
    import pandas as pd

    return pd.Series(np.asarray(values, dtype=float)).rolling(window, min_periods=1).mean().to_numpy()


def coevolution_keys(run: Run) -> list[str]:
    """The per-goal training keys (``train/goal/<goal>/alignment`` and ``.../reward``) of a run."""
    if run.smoothed is not None:
        return [k for k in run.smoothed if k.startswith("train/goal/")]
    return [k for k in dict.fromkeys(k for r in run.rows for k in r) if k.startswith("train/goal/")]


def coevolution(run: Run, key: str) -> tuple[np.ndarray, np.ndarray]:
    """Env steps and the trailing mean over :data:`SMOOTH` iterations of a per-goal training key (NaN where the
    goal was held in none of them): from every row of a run directory, or an export's precomputed curve (at its
    kept training rows)."""
    if run.smoothed is not None:
        values = run.smoothed.get(key)
        n = len(run.smoothed["frames"])
        return (np.array(run.smoothed["frames"]),
                np.array([np.nan if v is None else v for v in values] if values is not None else [np.nan] * n, float))
    rows = run.train_rows()
    return (np.array([r["frames"] for r in rows]),
            _smooth([np.nan if r.get(key) is None else r[key] for r in rows]))


def snapshots(run: Run) -> dict | None:
    """A run's strategy snapshots (gcg: the matrices ``[N, G, M]``): ``iteration``, ``frames``, ``snapshots``
    (tensors), ``index`` (each one's position among the ``count`` the run kept: an export keeps a few). From an
    export, or the run directory's ``snapshots.pt`` (earlier versions: ``gcg_matrices.pt``); None if it has none."""
    if run.matrices is not None:
        return run.matrices
    path = Path(run.path)
    try:
        if (path / "snapshots.pt").exists():
            record = torch.load(path / "snapshots.pt", weights_only=False)
        elif (path / "gcg_matrices.pt").exists():
            old = torch.load(path / "gcg_matrices.pt", weights_only=False)
            record = {"iteration": old["iteration"], "frames": old["frames"], "snapshots": old["matrices"]}
        else:
            return None
    except Exception:  # noqa: BLE001 - a run still going may be writing it
        return None
    if not record["snapshots"]:
        return None
    k = len(record["snapshots"])
    return {**record, "index": list(range(k)), "count": k}



def snapshot_at(record: dict, index: int) -> int:
    """The position in ``record`` of the snapshot kept nearest to the run's ``index``-th one."""
    return min(range(len(record["index"])), key=lambda i: abs(record["index"][i] - index))


def _goal_names(run: Run) -> list[str]:
    from ..env_factory import config_goal_space

    return config_goal_space(run.config).names
