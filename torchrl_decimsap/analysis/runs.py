"""Runs as data: the run directories and the exports (:mod:`.export`) under some folders, each a :class:`Run`,
named by the config keys that tell them apart.

A :class:`Run` is the same record whichever it came from, so the report does not care: a run directory gives
every row; an export gives every evaluation row and every 10th training row (floats to 4 significant digits),
with the statistics the report takes over training rows (:data:`.aggregates.AGGREGATES`) computed from every row at export
time, so tables from an export equal those from the run directory up to the rounding. A run is *finished* when
it has ``summary.json`` and reached its ``total_frames``; an unfinished run (killed, or still going) is loaded
too, marked so (``finished``, ``frames`` reached), and the report keeps it apart from the finished ones.

A run's *method* is named by the config keys whose values differ between the runs found (seed and bookkeeping
aside): short names for the usual ones (:data:`FIELDS`: ``coordinator=gcg``, ``beta=4.0``), dotted paths for any
other (``coordinator.alpha=0.05``, ``algorithm.lr=0.0003``), so a sweep over any key is split into its methods.
"""

from __future__ import annotations

import json
from pathlib import Path

from ..training.logging import read_metrics
from .goal_sampling import sampler_state
from .run import (  # noqa: F401 - re-exported: the record and its naming
    FIELDS, NOT_A_METHOD, UNFINISHED, Run, _finished, _get, _key_path, _matches, _natural, by_method, known_keys,
    method_keys, parse_where,
)
from .run_record import SUFFIX, load_export


def load_run_dir(path: str | Path) -> Run:
    """The run in a run directory (finished or not): every row of ``metrics.jsonl``."""
    import yaml

    path = Path(path)
    config = yaml.safe_load((path / "config.yaml").read_text())
    summary = json.loads((path / "summary.json").read_text()) if (path / "summary.json").exists() else None
    provenance = json.loads((path / "provenance.json").read_text()) if (path / "provenance.json").exists() else []
    rows = read_metrics(path)
    cross = json.loads((path / "cross_play.json").read_text()) if (path / "cross_play.json").exists() else None
    roles = json.loads((path / "roles.json").read_text()) if (path / "roles.json").exists() else None

    return Run(path, config, rows, summary or {}, finished=_finished(config, summary, rows), provenance=provenance,
               cross_play=cross, roles=roles, sampler=sampler_state(path, config))


def run_dirs(root: str | Path) -> list[Path]:
    """The run directories at or under ``root`` (a folder with ``config.yaml`` and ``metrics.jsonl``; Hydra's
    ``.hydra`` records aside), in Hydra's job order."""
    root = Path(root)
    found = [p.parent for p in root.glob("**/metrics.jsonl") if (p.parent / "config.yaml").exists()]
    return sorted({p for p in found if ".hydra" not in p.parts}, key=_natural)


def export_files(root: str | Path) -> list[Path]:
    """The exports (:mod:`.export`) at or under ``root``."""
    root = Path(root)
    if root.is_file():
        return [root] if root.name.endswith(SUFFIX) else []
    return sorted(root.glob(f"**/*{SUFFIX}"), key=_natural)


def load_runs(*roots: str | Path, where: list[str] | None = None) -> list[Run]:
    """Every run (finished or not) under ``roots``, from run directories and exports alike, whose config matches
    every ``FIELD=VALUE`` of ``where``, each named by the fields that vary between them. A run without a row
    yet is skipped."""
    conditions = parse_where(where)
    runs = []
    for root in roots:
        if not Path(root).exists():
            raise FileNotFoundError(f"{root}: no such folder or file")
        found = [load_run_dir(p) for p in run_dirs(root)] if Path(root).is_dir() else []
        found += [load_export(p) for p in export_files(root)]
        runs += [r for r in found if r.rows and _matches(r.config, conditions)]
    runs = _one_per_run(runs)
    if not runs:
        raise FileNotFoundError(f"no run (a run directory with metrics.jsonl and config.yaml, or an export "
                                f"*{SUFFIX}) under {[str(r) for r in roots]}" + (f" matching {where}" if where else ""))
    varying = method_keys([r.config for r in runs])
    for r in runs:
        r.method = ", ".join(f"{f}={_get(r.config, _key_path(f))}" for f in varying
                             if _get(r.config, _key_path(f)) is not None) or str(_get(r.config, FIELDS["coordinator"]))
    return runs


def _one_per_run(runs: list[Run]) -> list[Run]:
    """One record per run: a run found both as a run directory and as an export (the same first start, seed, name
    and branch records) is kept once, from its run directory (every row). A branch shares its source's first start
    and seed (``python -m torchrl_decimsap.branch`` copies the provenance) and may share its name: its
    ``branched_from`` records tell the two apart."""
    import warnings

    first: dict[tuple, int] = {}
    keep: list[Run | None] = list(runs)
    for i, r in enumerate(runs):
        if not r.provenance:
            continue
        key = (r.provenance[0].get("time"), r.provenance[0].get("host"), r.config.get("seed"), r.name,
               r.branches_key)
        if key not in first:
            first[key] = i
            continue
        j = first[key]
        kept, dropped = (i, j) if r.source == "run" and runs[j].source == "export" else (j, i)
        warnings.warn(f"{runs[dropped].path} and {runs[kept].path} hold the same run; reading {runs[kept].path}",
                      stacklevel=3)
        keep[dropped], first[key] = None, kept
    return [r for r in keep if r is not None]
