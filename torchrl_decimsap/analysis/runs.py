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
import re
from dataclasses import dataclass, field
from pathlib import Path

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
    """One run: its config, rows (dicts as in ``metrics.jsonl``, None for NaN), ``summary.json`` (empty when
    unfinished) and where it came from (``source``: ``"run"`` a run directory, ``"export"`` an export file)."""

    path: Path
    config: dict
    rows: list[dict]
    summary: dict
    method: str = ""
    finished: bool = True
    provenance: list = field(default_factory=list)
    source: str = "run"
    name: str = ""
    stride: int = 1
    """Training rows kept: every row (1, a run directory) or every ``stride``-th (an export)."""
    aggregates: dict = field(default_factory=dict)
    """Statistics over every training row, computed at export time (:func:`aggregates`); empty for a run dir."""
    smoothed: dict | None = None
    """An export's co-evolution curves: ``iteration``, ``frames`` and per ``train/goal/...`` key the trailing
    mean over :data:`SMOOTH` iterations at each kept training row; None for a run directory (computed from rows)."""
    matrices: dict | None = None
    """An export's strategy snapshots at a few points (:func:`snapshots`); None for a run directory."""
    cross_play: dict | None = None
    """A population run's cross-play tables (``cross_play.json``, :mod:`..training.cross_play`); None without."""
    roles: dict | None = None
    """A population run's roles in the cooperative goals (``roles.json``, :mod:`..training.roles`); None without."""
    sampler: dict | None = None
    """The goal sampler's state at the last checkpoint (:mod:`.goal_sampling`); None for a uniform sampler."""

    def __post_init__(self):
        self.name = self.name or Path(self.path).name

    @property
    def frames(self) -> int:
        """Env steps reached (the budget for a finished run)."""
        return int(self.summary.get("frames") or (self.rows[-1]["frames"] if self.rows else 0))

    @property
    def total_frames(self) -> int | None:
        return self.config.get("total_frames")

    @property
    def wall_time(self) -> float:
        value = self.summary.get("wall_time_s") if self.summary else None
        return float(value if value is not None else (self.rows[-1].get("wall_time_s") or 0.0) if self.rows else 0.0)

    @property
    def commits(self) -> list[str]:
        """The git commits of the run's starts (one per start and resume), each once, in order."""
        return list(dict.fromkeys(r.get("commit") for r in self.provenance if r.get("commit")))

    @property
    def branches(self) -> list[dict]:
        """The ``branched_from`` records of ``python -m torchrl_decimsap.branch`` (source, env steps, changes), oldest
        first: the rows up to each are its source's."""
        return [r["branched_from"] for r in self.provenance if "branched_from" in r]

    @property
    def branches_key(self) -> str:
        """The branch records as one canonical string ("[]" for a run that is no branch): what tells a branch from
        its source, which shares its first start and seed (:func:`_one_per_run`, :func:`.export._identity`)."""
        return json.dumps(self.branches, sort_keys=True, default=str)

    @property
    def dirty(self) -> bool | None:
        """Whether any start ran from a modified work tree (None when unknown)."""
        flags = [r.get("dirty") for r in self.provenance if r.get("dirty") is not None]
        return any(flags) if flags else None

    def train_rows(self) -> list[dict]:
        """The rows holding training measures (an export's eval-only rows aside)."""
        return [r for r in self.rows if any(k.startswith("train/") for k in r)]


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


def _finished(config: dict, summary: dict | None, rows: list[dict]) -> bool:
    """A run is finished when it wrote ``summary.json`` and reached its budget (``total_frames``)."""
    reached = (summary or {}).get("frames") or (rows[-1]["frames"] if rows else 0)
    return summary is not None and reached >= (config.get("total_frames") or 0)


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
    from .goal_sampling import sampler_state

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
    from .run_record import SUFFIX

    root = Path(root)
    if root.is_file():
        return [root] if root.name.endswith(SUFFIX) else []
    return sorted(root.glob(f"**/*{SUFFIX}"), key=_natural)


def load_runs(*roots: str | Path, where: list[str] | None = None) -> list[Run]:
    """Every run (finished or not) under ``roots``, from run directories and exports alike, whose config matches
    every ``FIELD=VALUE`` of ``where``, each named by the fields that vary between them. A run without a row
    yet is skipped."""
    from .run_record import SUFFIX, load_export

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


UNFINISHED = " (unfinished)"
"""Appended to a method's name for the group of its unfinished runs (:func:`by_method`)."""


def by_method(runs: list[Run]) -> dict[str, list[Run]]:
    """Runs per method, the unfinished runs of a method in a group of their own (``<method> (unfinished)``)."""
    out: dict[str, list[Run]] = {}
    for r in runs:
        out.setdefault(r.method + ("" if r.finished else UNFINISHED), []).append(r)
    return out
