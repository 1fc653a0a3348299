"""A run as data: :class:`Run` (from a run directory or an export), the config keys that name its method,
and the filters of ``--where`` (:mod:`.runs` loads them).
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass, field
from pathlib import Path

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


UNFINISHED = " (unfinished)"
"""Appended to a method's name for the group of its unfinished runs (:func:`by_method`)."""


def by_method(runs: list[Run]) -> dict[str, list[Run]]:
    """Runs per method, the unfinished runs of a method in a group of their own (``<method> (unfinished)``)."""
    out: dict[str, list[Run]] = {}
    for r in runs:
        out.setdefault(r.method + ("" if r.finished else UNFINISHED), []).append(r)
    return out
