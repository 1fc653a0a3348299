"""Statistics over seeds: IQM with stratified bootstrap confidence intervals (rliable) and mean +- std.

Agarwal et al., *Deep RL at the edge of the statistical precipice* (NeurIPS 2021): with few seeds, report the
interquartile mean with bootstrap confidence intervals rather than a bare mean. ``scores`` map a method to an
array ``[runs]`` (or ``[runs, tasks]``) of final scores.
"""

from __future__ import annotations

import numpy as np


def iqm(scores: np.ndarray) -> float:
    """Interquartile mean: the mean of the middle 50 % of the runs (rliable's ``aggregate_iqm``)."""
    from rliable import metrics

    return float(metrics.aggregate_iqm(np.asarray(scores, dtype=float).reshape(len(scores), -1)))


def interval_estimates(scores: dict[str, np.ndarray], reps: int = 2000, confidence: float = 0.95,
                       seed: int = 0) -> dict[str, dict[str, float]]:
    """Per method: IQM with its stratified-bootstrap CI, and mean +- std (population std over runs). Each method's
    bootstrap starts from ``seed`` on its own, so its interval depends on its scores alone, not on which other
    methods are estimated beside it."""
    from rliable import library as rly
    from rliable import metrics

    prepared = {m: np.asarray(s, dtype=float).reshape(len(s), -1) for m, s in scores.items()}
    point, ci = {}, {}
    for m, s in prepared.items():
        np.random.seed(seed)  # rliable's bootstrap draws from numpy's global generator
        p, c = rly.get_interval_estimates({m: s}, lambda x: np.array([metrics.aggregate_iqm(x)]),
                                          reps=reps, confidence_interval_size=confidence)
        point[m], ci[m] = p[m], c[m]
    out = {}
    for m, s in prepared.items():
        flat = s.mean(-1)
        out[m] = {"runs": int(len(flat)), "iqm": float(point[m][0]), "iqm_low": float(ci[m][0, 0]),
                  "iqm_high": float(ci[m][1, 0]), "mean": float(flat.mean()), "std": float(flat.std())}
    return out
