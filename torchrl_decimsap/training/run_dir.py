"""A run's directory: what it holds, whether a new start may use it, and which run ``resume=true`` continues.

A run directory is *empty* (none of the run's files), *unfinished* (``config.yaml``, ``metrics.jsonl`` or
``checkpoint.pt`` but no ``summary.json``) or *complete* (``summary.json``, written last). :func:`plan` decides,
before anything is written, what a start does with it:

- no ``resume``: an empty directory starts a fresh run; one holding a run is refused, unless ``overwrite=true``
  (its run files are then deleted first);
- ``resume=true``: an unfinished run continues from its last checkpoint (iteration 0 when it was killed before
  the first one); a complete run is reported complete, or continued when ``total_frames`` was raised; an empty
  directory has nothing to resume. The stored config must equal the new one except for :data:`FREE_KEYS` (what
  does not change what is learned) and a larger ``total_frames``; otherwise the resume is refused, naming the keys.
"""

from __future__ import annotations

import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

from ..config import ConfigError, TrainConfig
from ..validation import flatten

CONFIG, METRICS, CHECKPOINT, SUMMARY, PROVENANCE = (
    "config.yaml", "metrics.jsonl", "checkpoint.pt", "summary.json", "provenance.json")
RUN_FILES = (CONFIG, METRICS, CHECKPOINT, SUMMARY, PROVENANCE, "snapshots.pt", "gcg_matrices.pt", "curves.png", "gcg_matrices.png",
             "checkpoint.pt.tmp", "metrics.jsonl.tmp", "config.yaml.tmp", "summary.json.tmp")
RUN_FOLDERS = ("csv",)
FREE_KEYS = ("run_dir", "resume", "overwrite", "progress", "threads", "device", "logger")
"""Keys (or sections) a resume may change: they do not change what is learned."""


class RunRefused(ConfigError):
    """A start that would lose or mix data (a run exists, nothing to resume, a resume under another config)."""


@dataclass
class Plan:
    kind: str
    """``fresh``, ``overwrite``, ``resume`` (an unfinished run, or a complete one whose budget was raised) or
    ``complete`` (nothing left to do)."""
    run_dir: Path


def run_state(run_dir: str | Path) -> str:
    """``"empty"``, ``"unfinished"`` or ``"complete"``."""
    run_dir = Path(run_dir)
    if (run_dir / SUMMARY).exists():
        return "complete"
    if any((run_dir / name).exists() for name in (CONFIG, METRICS, CHECKPOINT)):
        return "unfinished"
    return "empty"


def config_differences(stored: TrainConfig, new: TrainConfig) -> list[str]:
    """``"key: stored -> new"`` for every key that a resume may not change (see :data:`FREE_KEYS`)."""
    a, b = (flatten({**asdict(c), "eval_authors": c.authors_evaluation}) for c in (stored, new))  # null: its meaning
    out = []
    for key in sorted(set(a) | set(b)):
        if key.split(".")[0] in FREE_KEYS or a.get(key) == b.get(key):
            continue
        if key == "total_frames" and b[key] >= a[key]:
            continue  # extending the budget
        out.append(f"{key}: {a.get(key)!r} -> {b.get(key)!r}")
    return out


def stored_config(run_dir: Path) -> TrainConfig:
    from ..config_files import load_config

    path = Path(run_dir) / CONFIG
    if not path.exists():
        raise RunRefused(f"{run_dir} holds run files but no {CONFIG}: it is not a run of this package, or was "
                         f"damaged; resume cannot check its config (overwrite=true starts again there)")
    return load_config(path)


def check_resumable(cfg: TrainConfig, run_dir: Path) -> None:
    """Refuse (naming the keys) when the config stored in ``run_dir`` differs from ``cfg`` in what is learned."""
    diffs = config_differences(stored_config(run_dir), cfg)
    if diffs:
        raise RunRefused(f"resume=true: the config differs from the one stored in {run_dir / CONFIG} in "
                         f"{', '.join(diffs)}; only {', '.join(FREE_KEYS)} and a larger total_frames may change. "
                         f"Use the run's own settings, or another run_dir for a new run")


def plan(cfg: TrainConfig, run_dir: str | Path) -> Plan:
    """What a start with ``cfg`` does in ``run_dir`` (nothing is written); raises :class:`RunRefused`."""
    run_dir = Path(run_dir)
    state = run_state(run_dir)
    if not cfg.resume:
        if state == "empty":
            return Plan("fresh", run_dir)
        if cfg.overwrite:
            return Plan("overwrite", run_dir)
        raise RunRefused(f"{run_dir} holds {'a complete' if state == 'complete' else 'an unfinished'} run; "
                         f"resume=true continues it, overwrite=true deletes it and starts again, or pick another "
                         f"run directory")
    if state == "empty":
        raise RunRefused(f"resume=true: {run_dir} holds no run to resume")
    check_resumable(cfg, run_dir)
    if state == "complete":
        import json

        done = json.loads((run_dir / SUMMARY).read_text()).get("frames", 0)
        return Plan("resume" if cfg.total_frames > done else "complete", run_dir)
    return Plan("resume", run_dir)


def clear_run(run_dir: Path) -> None:
    """Delete a run's own files (``overwrite=true``); other files in the directory are left alone."""
    for name in RUN_FILES:
        (run_dir / name).unlink(missing_ok=True)
    for name in RUN_FOLDERS:
        shutil.rmtree(run_dir / name, ignore_errors=True)


def find_unfinished_run(cfg: TrainConfig, roots=("outputs", "runs")) -> Path | None:
    """The newest unfinished run under ``roots`` whose stored config a resume with ``cfg`` may continue."""
    found = []
    for root in map(Path, roots):
        for path in root.glob(f"**/{CONFIG}") if root.is_dir() else []:
            run = path.parent
            if run.name == ".hydra" or run_state(run) != "unfinished":  # .hydra/config.yaml is Hydra's record
                continue
            try:
                if not config_differences(stored_config(run), cfg):
                    found.append(run)
            except Exception:  # noqa: BLE001 - a config of another version or program: not a candidate
                continue
    newest = lambda p: max((p / n).stat().st_mtime for n in (CONFIG, METRICS, CHECKPOINT) if (p / n).exists())  # noqa: E731
    return max(found, key=newest) if found else None


__all__ = ["FREE_KEYS", "Plan", "RunRefused", "check_resumable", "clear_run", "config_differences",
           "find_unfinished_run", "plan", "run_state"]
