"""The record of one exported run (:mod:`.export`): what a ``.run.json.gz`` file holds, written and read back.

A file ``<prefix><run dir name>.run.json.gz`` is gzip-compressed JSON (:data:`FORMAT`,
version :data:`VERSION`) holding

- ``name``, ``source`` (the run directory it was exported from), ``identity`` (the first start's time and host,
  and a digest of the config: what tells this run from another of the same name);
- ``config``: the run's resolved ``config.yaml``;
- ``provenance``: ``commits`` (the git commit of each start and resume, each once), ``dirty`` (any start from a
  modified tree; null when unknown) and ``starts`` (every record of ``provenance.json``);
- ``status``: ``finished`` (``summary.json`` written and ``total_frames`` reached), ``frames`` reached,
  ``total_frames``, ``iterations``, ``wall_time_s``; and ``summary`` (``summary.json``, null when unfinished);
- ``eval``: EVERY evaluation row (``iteration``, ``frames``, ``wall_time_s`` and every ``eval/...`` key);
- ``train``: every ``stride``-th training row (iteration 1, every iteration that is a multiple of ``stride``, and
  the last row) with every other key (``train/...``, ``ppo/...``, the strategy's, ``wall_time_s``);
- ``aggregates``: what the report takes over training rows, computed from every row (:data:`.aggregates.AGGREGATES`);
- ``coevolution``: at the kept training rows, the trailing mean over 10 iterations of each ``train/goal/...`` key
  (the report's co-evolution figure), from every row;
- ``snapshots``: the strategy's snapshots (gcg: matrices ``[agents, goals, messages]``) at the first, 25 %, 50 %,
  75 % and last of those kept (``index`` among ``count``), with their ``iteration`` and ``frames``; null if none;
- ``cross_play``: a population run's ``cross_play.json`` (null cells on the diagonal); null without one.
- ``roles``: a population run's ``roles.json`` (who takes which landmark of each cooperative goal; null cells on
  the diagonal); null without one (and absent from older exports).
- ``sampler``: the goal sampler's state at the run's last checkpoint (:mod:`.goal_sampling`: counts, shares,
  probabilities, learning progress per agent and goal); absent for a uniform sampler (and from older exports).

Tables of rows are column-wise (``{"columns": {key: [value per row]}}``, null where a row has no value or NaN);
every float of the rows, aggregates, curves, summary and snapshots is rounded to 4 significant digits (the config
and provenance are kept as they are). The file is byte-for-byte the same when a run is exported again unchanged.
"""

from __future__ import annotations

import gzip
import io
import json
import math
from pathlib import Path

import torch

from .aggregates import SMOOTH, aggregates, coevolution, coevolution_keys, snapshots
from .run import Run

FORMAT = "torchrl_decimsap/run-export"
VERSION = 1
SUFFIX = ".run.json.gz"
STRIDE = 10
DIGITS = 4
POINTS = (0.0, 0.25, 0.5, 0.75, 1.0)
"""Where the snapshots are kept: fractions of the list of snapshots the run kept."""
COUNTERS = ("iteration", "frames", "wall_time_s")




def round_sig(value, digits: int = DIGITS):
    """Floats (also inside lists and dicts) to ``digits`` significant digits; NaN and infinities to None; other
    values as they are."""
    if isinstance(value, float):
        return float(f"{value:.{digits}g}") if math.isfinite(value) else None
    if isinstance(value, dict):
        return {k: round_sig(v, digits) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [round_sig(v, digits) for v in value]
    return value


def _columns(rows: list[dict], keys: list[str]) -> dict:
    return {"rows": len(rows), "columns": {k: [round_sig(r.get(k)) for r in rows] for k in keys}}


def _rows(table: dict) -> list[dict]:
    columns = table["columns"]
    return [{k: v[i] for k, v in columns.items()} for i in range(table["rows"])]


def kept_training_rows(rows: list[dict], stride: int = STRIDE) -> list[int]:
    """Indices of the training rows an export keeps: the first, every iteration that is a multiple of ``stride``,
    and the last."""
    last = len(rows) - 1
    return [i for i, r in enumerate(rows) if i in (0, last) or r["iteration"] % stride == 0]


def snapshot_points(count: int) -> list[int]:
    """Which of ``count`` snapshots an export keeps (:data:`POINTS`: first, 25 %, 50 %, 75 %, last)."""
    return sorted({min(count - 1, int(p * count)) if p < 1 else count - 1 for p in POINTS}) if count else []


def _identity(run: Run) -> dict | None:
    """What tells one run from another whatever its path: its first start (time, host), its config (what a
    resume may not change: seed included, bookkeeping and ``total_frames`` aside) and, for a branch
    (``python -m torchrl_decimsap.branch``, which copies its source's first start), its branch records: a branch
    that changed only free keys or reseeded is not its source."""
    import hashlib

    from ..training.run_dir import FREE_KEYS
    from ..validation import flatten

    if not run.provenance:
        return None
    first = run.provenance[0]
    learned = {k: v for k, v in flatten(run.config).items() if k.split(".")[0] not in FREE_KEYS and k != "total_frames"}
    digest = hashlib.sha256(json.dumps(learned, sort_keys=True, default=str).encode()).hexdigest()[:16]
    identity = {"started": first.get("time"), "host": first.get("host"), "config": digest}
    if run.branches:  # only then: the identities of the exports made before branches existed stay as they were
        identity["branches"] = hashlib.sha256(run.branches_key.encode()).hexdigest()[:16]
    return identity


def export_record(run: Run, stride: int = STRIDE, name: str | None = None) -> dict:
    """The export of ``run`` (a run directory, every row) as a JSON-able dict."""
    rows = run.rows
    evals = [r for r in rows if any(k.startswith("eval/") for k in r)]
    eval_keys = [k for k in COUNTERS if any(k in r for r in evals)]
    eval_keys += [k for k in dict.fromkeys(k for r in evals for k in r) if k.startswith("eval/")]
    train = run.train_rows() or rows
    kept = kept_training_rows(train, stride)
    train_keys = list(dict.fromkeys(k for r in train for k in r if not k.startswith("eval/")))
    curves = {"iteration": [train[i]["iteration"] for i in kept], "frames": [train[i]["frames"] for i in kept]}
    for key in coevolution_keys(run):
        values = coevolution(run, key)[1]
        curves[key] = round_sig([float(values[i]) for i in kept])
    record = snapshots(run)
    matrices = None
    if record is not None:
        try:
            points = snapshot_points(len(record["snapshots"]))
            matrices = {"count": len(record["snapshots"]), "index": points,
                        "iteration": [record["iteration"][i] for i in points],
                        "frames": [record["frames"][i] for i in points],
                        "values": [round_sig(torch.as_tensor(record["snapshots"][i]).double().tolist())
                                   for i in points]}
        except (TypeError, ValueError, RuntimeError):  # a strategy's snapshot that is no tensor: not kept
            matrices = None
    last = rows[-1] if rows else {}
    return {
        "format": FORMAT, "version": VERSION, "name": name or run.name, "source": str(run.path),
        "identity": _identity(run),
        "config": run.config,
        "provenance": {"commits": run.commits, "dirty": run.dirty, "starts": run.provenance},
        "status": {"finished": run.finished, "frames": run.frames, "total_frames": run.total_frames,
                   "iterations": last.get("iteration", 0), "wall_time_s": round_sig(run.wall_time)},
        "summary": round_sig(run.summary) if run.summary else None,
        "eval": _columns(evals, eval_keys),
        "train": {"stride": stride, **_columns([train[i] for i in kept], train_keys)},
        "aggregates": round_sig(aggregates(run)),
        "coevolution": {"window": SMOOTH, "columns": curves},
        "snapshots": matrices,
        "cross_play": round_sig(run.cross_play),
        "roles": round_sig(run.roles),
        **({"sampler": round_sig(run.sampler)} if run.sampler is not None else {}),  # older exports stay as they were
    }


def dumps(record: dict) -> bytes:
    """The file's bytes: compact JSON, gzip without a time stamp (the same run gives the same bytes)."""
    buffer = io.BytesIO()
    with gzip.GzipFile(filename="", mode="wb", fileobj=buffer, mtime=0, compresslevel=9) as f:
        f.write(json.dumps(record, separators=(",", ":"), allow_nan=False).encode())
    return buffer.getvalue()


def read_record(path: str | Path) -> dict:
    """The record of an export file; a ``ValueError`` naming the file when it is not one."""
    try:
        with gzip.open(path, "rt") as f:
            record = json.load(f)
    except (OSError, EOFError, ValueError) as e:
        raise ValueError(f"{path}: not a readable export (a gzip-compressed JSON *{SUFFIX} file of format "
                         f"{FORMAT!r}): {e}") from e
    if not isinstance(record, dict) or record.get("format") != FORMAT:
        got = record.get("format") if isinstance(record, dict) else type(record).__name__
        raise ValueError(f"{path} is not an export of this package (format {got!r}; expected {FORMAT!r})")
    if record.get("version", 0) > VERSION:
        raise ValueError(f"{path}: export version {record['version']} is newer than this package reads ({VERSION})")
    return record


def load_export(path: str | Path) -> Run:
    """The run held by an export file, as the report reads it: every evaluation row and the kept training
    rows, merged by iteration, with the export's aggregates, co-evolution curves and snapshots."""
    record = read_record(path)
    merged: dict[int, dict] = {}
    for row in _rows(record["train"]) + _rows(record["eval"]):
        merged.setdefault(row["iteration"], {}).update(row)
    rows = [merged[i] for i in sorted(merged)]
    matrices = record.get("snapshots")
    if matrices is not None:
        matrices = {"count": matrices["count"], "index": matrices["index"], "iteration": matrices["iteration"],
                    "frames": matrices["frames"],
                    "snapshots": [torch.tensor(v, dtype=torch.float32) for v in matrices["values"]]}
    return Run(Path(path), record["config"], rows, record.get("summary") or {},
               finished=record["status"]["finished"], provenance=record["provenance"]["starts"], source="export",
               name=record["name"], stride=record["train"]["stride"], aggregates=record.get("aggregates") or {},
               smoothed=record["coevolution"]["columns"], matrices=matrices,
               cross_play=_nan_cells(record.get("cross_play")), roles=_nan_roles(record.get("roles")),
               sampler=record.get("sampler"))


def _nan_cells(table: dict | None) -> dict | None:
    """A cross-play table read back: its null cells (the diagonal) as NaN, as in ``cross_play.json``."""
    if table is None:
        return None
    return {k: [[float("nan") if v is None else v for v in row] for row in value]
            if k in ("coordinated", "game") else value for k, value in table.items()}


def _nan_roles(table: dict | None) -> dict | None:
    """A roles table read back: its null cells as NaN, as in ``roles.json``."""
    if table is None:
        return None
    nan = lambda rows: [[float("nan") if v is None else v for v in row] for row in rows]  # noqa: E731
    cells = ("success", "same_landmark", "preference", "length", "length_success")
    return {**table, "goals": {g: {k: nan(v) if k in cells else v
                                   for k, v in t.items()} for g, t in table["goals"].items()}}
