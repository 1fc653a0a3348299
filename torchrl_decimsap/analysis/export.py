"""A compact export of runs, to commit with a study (run directories do not survive a change of machine).

    python -m torchrl_decimsap.analysis.export multirun/main_6landmarks --out docs/results/main_6landmarks/
    python -m torchrl_decimsap.analysis.report docs/results/main_6landmarks/     # the report, from the exports

Each source is a run directory or a folder holding some (a Hydra sweep folder); every run in it, finished or
not, becomes one file ``<out>/<prefix><run dir name>.run.json.gz`` (the record: :mod:`.run_record`).
Exporting a run writes its own file only (atomically) and never deletes another; it refuses to overwrite a file
that holds another run (another ``identity``) unless ``--force``, and two runs of one name in one call.

``--archive-unfinished`` also packs each unfinished run's directory (figures left out: checkpoint, metrics,
config, provenance, snapshots) into ``<out>/in_progress/<name>.tar.gz``, so that a study cut off by the end of a
session resumes on another machine: unpack it into the sweep folder and run the sweep again with
``resume=true``. Once the run is finished, exporting it again removes its own archive, which it supersedes.
"""

from __future__ import annotations

import argparse
import os
import tarfile
from pathlib import Path

from . import run_record
from .run_record import (FORMAT, STRIDE, SUFFIX, VERSION, _identity, dumps, export_record, kept_training_rows,
                         load_export, read_record, round_sig, snapshot_points)
from .runs import Run, load_run_dir, run_dirs

ARCHIVES = "in_progress"
"""The folder (under ``--out``) of the unfinished runs' archived directories."""


class ExportRefused(RuntimeError):
    """An export that would overwrite another run's file, or give two runs one file."""


def _write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


def archive_unfinished(run: Run, out: Path, name: str) -> Path | None:
    """``out/in_progress/<name>.tar.gz``: an unfinished run's directory without its figures, to resume it
    elsewhere (returned); for a finished run, its archive (if any) is removed and None returned."""
    path = out / ARCHIVES / f"{name}.tar.gz"
    if run.finished:
        path.unlink(missing_ok=True)
        return None
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(path.name + ".tmp")
    with tarfile.open(tmp, "w:gz") as tar:
        tar.add(run.path, arcname=name, filter=lambda info: None if info.name.endswith(".png") else info)
    os.replace(tmp, path)
    return path


def export_runs(sources: list[str | Path], out: str | Path, stride: int = STRIDE, prefix: str = "",
                force: bool = False, archive: bool = False) -> list[tuple[Path, dict]]:
    """Export every run under ``sources`` into ``out``; returns each file with its record. Every check (no
    run, two runs for one file, a file of another run) is made before anything is written. ``archive``: also
    :func:`archive_unfinished` each run."""
    out = Path(out)
    dirs = []
    for source in sources:
        found = run_dirs(source) if Path(source).is_dir() else []
        if not found:
            raise FileNotFoundError(f"{source}: no run directory (a folder with config.yaml and metrics.jsonl)")
        dirs += found
    names: dict[str, Path] = {}
    for d in dirs:
        name = prefix + d.name
        if name in names and names[name].resolve() != d.resolve():
            raise ExportRefused(f"{names[name]} and {d} would both be exported as {name}{SUFFIX}; export them "
                                f"into separate --out folders or tell them apart with --prefix")
        names[name] = d
    plans = []
    for name, d in names.items():
        run = load_run_dir(d)
        if not run.rows:
            print(f"skipped {d}: no row yet")
            continue
        path = out / f"{name}{SUFFIX}"
        if path.exists() and not force:
            try:
                old = read_record(path).get("identity")
            except ValueError as e:
                raise ExportRefused(f"{path} exists and is not a readable export ({e}); --force overwrites it") from e
            new = _identity(run)
            if old is not None and new is not None and old != new:
                raise ExportRefused(f"{path} holds another run ({old}) than {d} ({new}); --force overwrites "
                                    f"it, --prefix names this one apart")
        plans.append((path, run, name))
    out.mkdir(parents=True, exist_ok=True)
    done = []
    for path, run, name in plans:
        record = export_record(run, stride, name)
        _write(path, dumps(record))
        if archive:
            archive_unfinished(run, out, name)
        done.append((path, record))
    return done


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.analysis.export", description=__doc__ + "\n" + run_record.__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("sources", nargs="+", help="run directories, or folders holding some (a sweep folder)")
    parser.add_argument("--out", required=True, help="the folder of the exports (docs/results/<study>/)")
    parser.add_argument("--stride", type=int, default=STRIDE, help="keep every STRIDE-th training row (default 10)")
    parser.add_argument("--prefix", default="", help="prepended to each file's name (runs of several sweeps)")
    parser.add_argument("--force", action="store_true", help="overwrite a file that holds another run")
    parser.add_argument("--archive-unfinished", action="store_true",
                        help="also pack each unfinished run's directory into OUT/in_progress/ (to resume elsewhere)")
    args = parser.parse_args(argv)
    if args.stride < 1:
        parser.error("--stride must be at least 1")
    try:
        done = export_runs(args.sources, args.out, args.stride, args.prefix, args.force, args.archive_unfinished)
    except (FileNotFoundError, ExportRefused) as e:
        parser.exit(2, f"error: {e}\n")
    total = 0
    for path, record in done:
        size, status = path.stat().st_size, record["status"]
        total += size
        state = ("finished" if status["finished"] else
                 f"UNFINISHED at {status['frames']:,} of {status['total_frames'] or 0:,} env steps")
        print(f"{path}: {state}; {record['eval']['rows']} eval rows, {record['train']['rows']} training rows; "
              f"{size / 1024:.1f} KiB")
    print(f"{len(done)} runs exported to {args.out}: {total / 1024:.1f} KiB")


if __name__ == "__main__":
    main()


__all__ = ["ARCHIVES", "ExportRefused", "archive_unfinished", "FORMAT", "SUFFIX", "VERSION", "dumps", "export_record", "export_runs",
           "kept_training_rows", "load_export", "read_record", "round_sig", "snapshot_points"]
