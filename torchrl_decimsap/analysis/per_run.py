"""The report's table of every run, one row each: the numbers a study's notes quote per seed, from the same data
as the method table (:func:`.report.method_table`), so that a sentence about one seed can be checked against it.

Per run: method, seed, env steps reached (and whether finished), final evaluation normalised reward (ours), the
final authors' measure (SPEC 6) and the env steps at which it first reaches the paper's value (SPEC 8, where the
paper has one), training alignment over the last 20 iterations and the env steps at which its mean over 10
logged rows first reaches 0.9 (from an export: every 10th iteration, so to that resolution), the game's final
agreement (gcg) and the wall time.
"""

from __future__ import annotations

import math

from .aggregates import _mean_last, final
from .paper import AUTHORS_KEY, first_reach, paper_reference, steps
from .population_report import ALIGNED, first_frames
from .runs import Run


def _value(x: float) -> str:
    return "n/a" if x != x else f"{x:.3f}"


def run_row(run: Run) -> dict:
    """The numbers of one run's row (NaN or None where a run has none)."""
    reference = paper_reference(run.config)
    reach = first_reach(run, reference[0]) if reference is not None else None
    return {"name": run.name, "method": run.method, "seed": run.config.get("seed"), "frames": run.frames,
            "finished": run.finished, "eval": final(run, "eval/reward_normalized"), "authors": final(run, AUTHORS_KEY),
            "paper": reference, "first_reach": reach, "alignment": _mean_last(run, "train/alignment"),
            "aligned_at": first_frames(run, "train/alignment", ALIGNED, window=10),
            "agreement": final(run, "gcg/agreement"), "wall_time_s": run.wall_time}


def _reach(row: dict) -> str:
    if row["paper"] is None:
        return "n/a"
    reached, top = row["first_reach"]
    if top != top:
        return "not logged"
    return steps(reached) if reached is not None else f"not reached (max {top:.3f})"


def per_run_lines(runs: list[Run]) -> list[str]:
    """Markdown: a row per run, by method then seed (unfinished runs marked)."""
    if not runs:
        return []
    rows = sorted((run_row(r) for r in runs), key=lambda r: (r["method"], r["seed"] if r["seed"] is not None else -1))
    paper = any(r["paper"] is not None for r in rows)
    game = any(not math.isnan(r["agreement"]) for r in rows)
    lines = ["", f"Every run (final values; alignment over the last 20 iterations, and the first env steps at which "
             f"its mean over 10 logged rows reaches {ALIGNED}; an export logs every 10th iteration, so there the mean is "
             f"over 100 iterations and the first reach later than from every row):", "",
             "| run | method | seed | env steps | eval normalised reward | authors' measure | "
             + ("first reaches the paper's value | " if paper else "") + f"alignment | alignment >= {ALIGNED} at | "
             + ("`gcg/agreement` | " if game else "") + "wall time (s) |",
             "|---|---|---|---|---|---|" + ("---|" if paper else "") + "---|---|" + ("---|" if game else "") + "---|"]
    for r in rows:
        status = f"{r['frames']:,}" + ("" if r["finished"] else " (**unfinished**)")
        aligned = "never" if r["aligned_at"] is None else steps(r["aligned_at"])
        lines.append(f"| {r['name']} | {r['method']} | {r['seed']} | {status} | {_value(r['eval'])} | "
                     f"{_value(r['authors'])} | " + (f"{_reach(r)} | " if paper else "")
                     + f"{_value(r['alignment'])} | {aligned} | " + (f"{_value(r['agreement'])} | " if game else "")
                     + f"{r['wall_time_s']:,.0f} |")
    return lines
