"""Provenance of a run: which code made it (git commit and dirty flag, package and library versions, command).

Written to ``provenance.json`` in the run directory: one record per start, the first for the fresh start and
one more for every resume; a resume under other code (another commit, a dirty tree, other versions) says so in
its record's ``differs_from_start``.
"""

from __future__ import annotations

import json
import platform
import socket
import subprocess
import sys
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

LIBRARIES = ("torch", "torchrl", "tensordict", "pymunk", "pettingzoo", "hydra-core", "numpy")
COMPARED = ("commit", "dirty", "versions")


def _git(*args: str) -> str | None:
    root = Path(__file__).resolve().parents[2]
    try:
        done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True, timeout=10)
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


def _version(name: str) -> str | None:
    try:
        return metadata.version(name)
    except metadata.PackageNotFoundError:
        return None


def provenance() -> dict:
    """This process's provenance. ``commit`` is None when the package is not run from a git checkout (a wheel)."""
    inside = _git("rev-parse", "--is-inside-work-tree") == "true"
    top = _git("rev-parse", "--show-toplevel") if inside else None
    package_dir = Path(__file__).resolve().parents[1]
    ours = inside and top is not None and (Path(top) / "torchrl_decimsap").resolve() == package_dir
    commit = _git("rev-parse", "HEAD") if ours else None
    dirty = bool(_git("status", "--porcelain", "--untracked-files=no")) if ours else None
    return {
        "time": datetime.now(timezone.utc).isoformat(timespec="seconds"),
        "commit": commit,
        "dirty": dirty,
        "versions": {"torchrl_decimsap": _version("torchrl_decimsap"), "python": platform.python_version(),
                     **{name: _version(name) for name in LIBRARIES}},
        "command": sys.argv,
        "host": socket.gethostname(),
    }


def record_start(run_dir: Path, resumed_at: int | None = None) -> dict:
    """Append this start's record to ``provenance.json`` (the first record on a fresh start) and return it."""
    path = Path(run_dir) / "provenance.json"
    records = json.loads(path.read_text()) if path.exists() and resumed_at is not None else []
    record = provenance()
    if resumed_at is not None:
        record["resumed_at_iteration"] = resumed_at
        if records:
            first = records[0]
            record["differs_from_start"] = [k for k in COMPARED if record[k] != first.get(k)]
    records.append(record)
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(records, indent=1))
    tmp.replace(path)
    return record


def summary_fields(record: dict) -> dict:
    """The flat fields logged with the hyperparameters (wandb config, the CSV logger's hparams)."""
    out = {"provenance/commit": record["commit"], "provenance/dirty": record["dirty"],
           "provenance/time": record["time"]}
    out.update({f"provenance/{k}": v for k, v in record["versions"].items()})
    return out


__all__ = ["provenance", "record_start", "summary_fields"]
