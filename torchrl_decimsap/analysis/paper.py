"""The paper's reference results (SPEC 8) and when a run first reaches them.

The paper (Nisioti et al. 2023) reports, for 6 landmarks and beta 2, the final evaluation normalised reward after
42.6 M env steps, mean +- std over 5 seeds, in the authors' measure (SPEC 6 "The authors' measure"; our
``eval/reward_normalized_authors``, not ``eval/reward_normalized``). :func:`paper_reference` finds the entry of a
run's config; :func:`first_reach` the env steps at which a run's authors' measure first reaches a value.
"""

from __future__ import annotations

import math

from .run_record import round_sig
from .runs import FIELDS, Run, _get

AUTHORS_KEY = "eval/reward_normalized_authors"
"""The measure the paper's numbers are in (SPEC 6)."""

PAPER_SEEDS = 5

PAPER_FINAL: dict[tuple[str, str, float, str], tuple[float, float | None, int]] = {
    # (env.layout, env.goal_set, beta, coordinator.strategy) -> (mean, std or None, env steps); SPEC 8
    ("landmarks6", "all", 2.0, "independent"): (0.8277, 0.0436, 42_600_000),
    ("landmarks6", "all", 2.0, "aligned"): (0.9133, 0.0027, 42_600_000),  # the 50 %-aligned baseline only
    ("landmarks6", "all", 2.0, "centralized"): (0.9166, None, 42_600_000),  # the paper gives no std
    ("landmarks6", "all", 2.0, "gcg"): (0.9144, 0.0044, 42_600_000),
}


COMPARABLE = {("algorithm", "name"): "ippo", ("model", "name"): "mlp", ("sampler", "name"): "uniform",
              ("env", "n_agents"): 2, ("eval_authors_steps",): 5000, ("eval_deterministic",): False}
"""What a run must share with the paper's runs for its numbers to stand beside theirs: IPPO with MLP networks,
uniform goal sampling, two agents, the authors' 5,000-step evaluation budget with stochastic actions (and, for
gcg, the paper's 30 messages). A key absent from an old run's config counts as its default."""


def paper_reference(config: dict) -> tuple[float, float | None, int] | None:
    """The paper's ``(mean, std, env steps)`` for a run's config (:data:`PAPER_FINAL`), None when it has none or
    when the run is not comparable (:data:`COMPARABLE`). The aligned baseline matches only at its default, 50 %
    target (neither ``p`` nor another target given)."""
    if config.get("population") is not None:  # the paper trains the arena's two agents, no population
        return None
    for path, value in COMPARABLE.items():
        got = _get(config, path)
        if got is not None and got != value:
            return None
    coordinator = config.get("coordinator") or {}
    strategy = _get(config, FIELDS["coordinator"])
    if strategy == "gcg" and coordinator.get("messages", 30) != 30:
        return None
    if strategy == "aligned" and (coordinator.get("p") is not None
                                  or coordinator.get("target_alignment") not in (None, 0.5)):
        return None
    try:
        beta = float(_get(config, FIELDS["beta"]))
    except (TypeError, ValueError):
        return None
    return PAPER_FINAL.get((_get(config, FIELDS["env"]), _get(config, FIELDS["goal_set"]), beta, strategy))


def first_reach(run: Run, value: float, key: str = AUTHORS_KEY) -> tuple[int | None, float]:
    """The env steps of the first row where ``key``, to 4 significant digits (the paper's and the export's
    precision, so that a run directory and its export agree), is at least ``value`` (None if never), and the
    highest value of ``key`` the run logged (NaN if none)."""
    logged = [(r["frames"], r[key]) for r in run.rows if r.get(key) is not None and not math.isnan(r[key])]
    reached = next((f for f, v in logged if round_sig(v) >= value), None)
    return reached, max((v for _, v in logged), default=float("nan"))


def steps(frames: float) -> str:
    """Env steps as the paper prints them: ``42.6 M`` from a million up, else with thousands separators."""
    return f"{frames / 1e6:.1f} M" if frames >= 1e6 else f"{frames:,.0f}"


def paper_cell(reference: tuple[float, float | None, int] | None) -> str:
    """``0.9144 +- 0.0044 at 42.6 M`` (no std when the paper gives none), ``n/a`` without a reference."""
    if reference is None:
        return "n/a"
    mean, std, frames = reference
    return f"{mean:.4f}" + ("" if std is None else f" +- {std:.4f}") + f" at {steps(frames)}"
