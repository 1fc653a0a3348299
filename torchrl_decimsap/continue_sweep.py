"""Continue a sweep on another machine from its committed exports (run directories do not survive the move).

    python -m torchrl_decimsap.continue_sweep --exports docs/results/main_6landmarks/ --code ../decimsap_study \\
        --export experiment=main_6landmarks hydra.sweep.dir=/scratch/main_6landmarks progress=false

The sweep's jobs are composed by the ``--code`` checkout (the study's commit, e.g. a ``git worktree``; default:
the current directory's) exactly as ``python -m torchrl_decimsap.train -m <overrides>`` composes them there
(:func:`~torchrl_decimsap.hydra_callbacks.sweep_jobs`: the preset's ``hydra.sweeper.params``, Hydra's job order
and run-directory names; a relative ``hydra.sweep.dir`` is taken from that checkout, as ``train -m`` would). Each
job gets one action, and every check is made before any job is unpacked or run:

- ``skip``: ``<exports>/<prefix><name>.run.json.gz`` holds the job's run, finished at the job's budget, or
  ``<sweep dir>/<name>`` holds it complete (exported first with ``--export`` when its export is missing or behind);
- ``unpack``: the sweep directory holds nothing of the job but ``<exports>/in_progress/<prefix><name>.tar.gz``
  does (``analysis.export --archive-unfinished``): it is unpacked (into a temporary folder, then moved into
  place) and resumed from its last checkpoint;
- ``resume``: ``<sweep dir>/<name>`` holds the run unfinished (or complete, with the budget raised);
- ``start``: nothing of the job exists anywhere.

Refused, naming the job: an export or a run directory of the job's name whose config differs from the job's
(another study's run, or overrides that are not the study's); a run directory behind the job's export (resuming
it would replace the better export); an unfinished export with neither its run directory nor its archive (a fresh
start would replace it); a finished export below the job's budget without its run directory. The remaining jobs
then run one after the other, each as the single run ``python -m torchrl_decimsap.train <the job's overrides>
run_dir=<sweep dir>/<name> [resume=true]`` in the ``--code`` checkout: the run the sweep's own job makes. A run
that fails stops the command. ``--export`` exports each run into ``--exports`` as it ends, also when it fails or
is interrupted (``analysis.export --archive-unfinished``; commit it at once); ``--dry-run`` prints the plan only;
``--leave-out KEY=VALUE`` skips the jobs whose overrides hold it (jobs keep their sweep's names and numbers).
Each job is locked while it is unpacked, run and exported (:mod:`~torchrl_decimsap.training.job_lock`, a
``flock`` on ``<sweep dir>/.<name>.lock`` that its training process inherits) and planned again once its lock
is taken: a job that another ``continue_sweep`` holds is ``busy`` and passed over (not an error), one that
another process finished meanwhile is skipped, and one whose other chain died is resumed. So two chains over the
same sweep share its jobs (``bash docs/results/continue_studies.sh`` started twice); a run started by hand with
``train`` takes no lock (do not run one job twice at once that way).
Unlike ``train -m ... resume=true`` in an empty sweep folder, finished runs are not trained again.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tarfile
from dataclasses import dataclass, replace
from pathlib import Path

from omegaconf import OmegaConf

from .analysis.export import ARCHIVES, SUFFIX, ExportRefused, _identity, export_runs, read_record
from .analysis.runs import load_run_dir
from .config_files import to_train_config, typed
from .training import job_lock
from .training.run_dir import RunRefused, config_differences, plan, run_state

COMPOSE = """
import json, sys
from dataclasses import asdict
from pathlib import Path
from hydra import initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.types import RunMode
from torchrl_decimsap.hydra_callbacks import sweep_jobs
from torchrl_decimsap.hydra_config import CONF_DIR
with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3", job_name="train"):
    loader = GlobalHydra.instance().config_loader()
    jobs = sweep_jobs(loader.load_configuration("config", sys.argv[1:], run_mode=RunMode.MULTIRUN))
print("JOBS " + json.dumps([{"overrides": o, "config": asdict(c), "run_dir": str(Path(d).resolve())}
                            for o, c, d in jobs], default=str))
"""
"""Run by the ``--code`` checkout's Python: its own composition of the sweep (any commit with ``sweep_jobs``)."""


@dataclass
class Job:
    name: str
    overrides: list[str]
    """The job's own command-line overrides (``hydra.*`` left out: they belong to the sweep)."""
    run_dir: Path
    action: str
    """``skip``, ``busy`` (another process holds its lock), ``unpack``, ``resume`` or ``start``."""
    why: str
    export_after: bool = False
    """A ``skip`` of a complete run directory whose export is missing or behind: ``--export`` exports it."""

    def command(self, python: str = sys.executable) -> list[str]:
        resume = ["resume=true"] if self.action in ("unpack", "resume") else []
        return [python, "-m", "torchrl_decimsap.train", *self.overrides, f"run_dir={self.run_dir}", *resume]


def compose_sweep(overrides: list[str], code: str | Path | None = None) -> list[dict]:
    """The jobs of ``train -m <overrides>`` as the ``code`` checkout composes them: ``overrides``, ``config``
    (the validated config as a dict) and ``run_dir`` (absolute), in Hydra's order."""
    result = subprocess.run([sys.executable, "-c", COMPOSE, *overrides], cwd=code, capture_output=True, text=True)
    lines = [line for line in result.stdout.splitlines() if line.startswith("JOBS ")]
    if result.returncode != 0 or not lines:
        raise RunRefused(f"composing the sweep in {code or 'the current directory'} failed: "
                         f"{(result.stderr or result.stdout).strip()[-1500:]}")
    return json.loads(lines[-1][len("JOBS "):])


def _train_config(config: dict):
    return to_train_config(typed(OmegaConf.create(config)))


def plan_jobs(overrides: list[str], exports: str | Path, code: str | Path | None = None,
              prefix: str = "", leave_out: list[str] = ()) -> list[Job]:
    """What continuing the sweep does with each job (nothing is written); raises :class:`RunRefused`. A job whose
    own overrides hold one of ``leave_out`` (``algorithm=mappo_local``) is skipped, whatever its state."""
    exports = Path(exports)
    if not exports.is_dir():
        raise RunRefused(f"--exports {exports} is not a folder (the study's exports, e.g. docs/results/<study>/)")
    bad = [o for o in overrides if o.split("=")[0].lstrip("+~") in ("run_dir", "resume", "overwrite")]
    if bad:
        raise RunRefused(f"{', '.join(bad)}: each job gets its own run_dir and resume; give the sweep's overrides only")
    jobs = []
    for composed in compose_sweep(overrides, code):
        cfg, run_dir = _train_config(composed["config"]), Path(composed["run_dir"])
        name = run_dir.name
        own = [o for o in composed["overrides"] if not o.lstrip("+~").startswith("hydra.")]
        left = [o for o in leave_out if o in own]
        if left:
            jobs.append(Job(name, own, run_dir, "skip", f"left out ({', '.join(left)})"))
            continue
        export, archive = exports / f"{prefix}{name}{SUFFIX}", exports / ARCHIVES / f"{prefix}{name}.tar.gz"
        running = job_lock.holder(run_dir)
        if running is not None:  # its files are another process's, mid-run: not checked now
            jobs.append(Job(name, own, run_dir, "busy", f"held by {running} ({job_lock.lock_path(run_dir)})"))
            continue
        state = run_state(run_dir)
        record = read_record(export) if export.exists() else None
        if record is not None:
            diffs = config_differences(_train_config(record["config"]), cfg)
            if diffs:
                raise RunRefused(f"{export} is not this sweep's job {name}: its config differs in {', '.join(diffs)}; "
                                 f"give the study's own overrides, or another --exports folder")
        local = None
        if state != "empty":
            try:
                local = plan(replace(cfg, resume=True, run_dir=str(run_dir)), run_dir).kind  # checks the config
            except ValueError as error:
                raise RunRefused(f"job {name}: {error}") from None
            run = load_run_dir(run_dir)
            ours, theirs = _identity(run), (record or {}).get("identity")
            if ours is not None and theirs is not None and ours != theirs:
                raise RunRefused(f"{run_dir} holds another run than {export} (another first start); move one away")
            if record is not None and run.frames < record["status"]["frames"]:
                raise RunRefused(f"{run_dir} is behind its export ({run.frames:,} of {record['status']['frames']:,} "
                                 f"env steps): resuming it would replace the export; unpack {archive} in its place "
                                 f"(move the folder away first)")
        status = (record or {}).get("status") or {}
        done = status.get("finished") and (status.get("total_frames") or 0) >= cfg.total_frames
        if local == "complete":
            behind = not done
            jobs.append(Job(name, own, run_dir, "skip", f"complete in {run_dir}", export_after=behind))
        elif done:
            jobs.append(Job(name, own, run_dir, "skip", f"finished ({export})"))
        elif local == "resume":
            jobs.append(Job(name, own, run_dir, "resume", f"unfinished in {run_dir}"))
        elif status.get("finished"):
            raise RunRefused(f"{export} finished at total_frames={status.get('total_frames')}, but the sweep asks "
                             f"for {cfg.total_frames}: raising a finished run's budget needs its run directory "
                             f"in the sweep folder (an export holds no checkpoint)")
        elif archive.exists():
            if run_dir.exists() and any(run_dir.iterdir()):
                raise RunRefused(f"{run_dir} holds files but no run; {archive} would be unpacked there: move them away")
            jobs.append(Job(name, own, run_dir, "unpack", f"unfinished, archived in {archive}"))
        elif record is not None:
            raise RunRefused(f"{export} holds an unfinished run whose directory is neither in {run_dir.parent} "
                             f"nor archived in {archive.parent}: starting it again would replace that export; "
                             f"move the export away to start the job afresh")
        else:
            jobs.append(Job(name, own, run_dir, "start", "never ran"))
    return jobs


def unpack(job: Job, archive: Path) -> None:
    """Unpack ``archive`` (one folder, ``<name>/``) into the job's run directory: into a temporary folder
    beside it first, then moved into place, so an interrupted unpack leaves no half run directory."""
    parent = job.run_dir.parent
    staging = parent / f".{job.run_dir.name}.unpacking"
    with tarfile.open(archive) as tar:
        top = {n.split("/")[0] for n in tar.getnames()}
        if len(top) != 1:
            raise RunRefused(f"{archive} does not hold exactly one folder (it holds {sorted(top)})")
        shutil.rmtree(staging, ignore_errors=True)
        staging.mkdir(parents=True)
        tar.extractall(staging, filter="data")
    if job.run_dir.exists():
        job.run_dir.rmdir()  # an empty folder (the plan refuses one that holds files)
    os.replace(staging / top.pop(), job.run_dir)
    staging.rmdir()


def _export(job: Job, exports: Path, prefix: str) -> None:
    if run_state(job.run_dir) != "empty" and load_run_dir(job.run_dir).rows:
        export_runs([job.run_dir], exports, prefix=prefix, archive=True)


def _replanned(job: Job, overrides: list[str], exports: Path, code, prefix: str, leave_out: list[str] = ()) -> Job:
    """``job`` as the plan reads it now (another process may have finished or started it since the first plan)."""
    now = next(j for j in plan_jobs(overrides, exports, code, prefix, leave_out) if j.name == job.name)
    if now.action != job.action:
        print(f"{now.action:7s} {now.name}: {now.why} (planned: {job.action})", flush=True)
    return now


def _run(job: Job, exports: Path, export: bool, prefix: str, python: str, code) -> None:
    """Unpack (if archived), train and (with ``export``) export one job; its lock is held by the caller."""
    if job.action == "unpack":
        unpack(job, exports / ARCHIVES / f"{prefix}{job.name}.tar.gz")
    print(f"run     {job.name}: {' '.join(job.command(python)[1:])}", flush=True)
    child = subprocess.Popen(job.command(python), cwd=code, pass_fds=[job_lock.descriptor(job.run_dir)])
    try:
        returncode = child.wait()
    except KeyboardInterrupt:  # the child got the same Ctrl-C: let it close its files, then export
        returncode = child.wait()
        raise
    finally:
        if export:
            _export(job, exports, prefix)
    if returncode != 0:
        raise RunRefused(f"job {job.name} ended with status {returncode}; the jobs after it were not run")


def continue_sweep(overrides: list[str], exports: str | Path, code: str | Path | None = None,
                   export: bool = False, dry_run: bool = False, prefix: str = "",
                   python: str = sys.executable, leave_out: list[str] = ()) -> list[Job]:
    """Plan every job, then run the remaining ones in order (see the module docstring); returns the plan."""
    exports = Path(exports)
    jobs = plan_jobs(overrides, exports, code, prefix, leave_out)
    for job in jobs:
        print(f"{job.action:7s} {job.name}: {job.why}", flush=True)
    if dry_run:
        return jobs
    for job in jobs:
        if job.action == "skip":
            if export and job.export_after:
                _export(job, exports, prefix)
            continue
        if not job_lock.acquire(job.run_dir):  # also tried when planned busy: its holder may have ended since
            print(f"busy    {job.name}: another process runs it; passed over", flush=True)
            continue
        try:  # planned again under the lock: another process may have finished or started it since the plan
            now = _replanned(job, overrides, exports, code, prefix, leave_out)
            if now.action == "skip":
                if export and now.export_after:
                    _export(now, exports, prefix)
            else:
                _run(now, exports, export, prefix, python, code)
        finally:
            job_lock.release(job.run_dir)
    return jobs


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.continue_sweep", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("overrides", nargs="+", help="the sweep's Hydra overrides (experiment=..., hydra.sweep.dir=...)")
    parser.add_argument("--exports", required=True, help="the study's exports (docs/results/<study>/)")
    parser.add_argument("--code", help="the checkout that composes and trains the runs (default: the current directory)")
    parser.add_argument("--prefix", default="", help="the exports' --prefix, if they were exported with one")
    parser.add_argument("--export", action="store_true", help="export each run into --exports as it ends")
    parser.add_argument("--dry-run", action="store_true", help="print what each job would do, and stop")
    parser.add_argument("--leave-out", action="append", default=[], metavar="KEY=VALUE",
                        help="skip the jobs whose overrides hold KEY=VALUE (repeatable), e.g. algorithm=mappo_local")
    args = parser.parse_args(argv)
    if args.code is not None and not (Path(args.code) / "torchrl_decimsap").is_dir():
        parser.exit(2, f"error: --code {args.code} holds no torchrl_decimsap package (a checkout of this project)\n")
    try:
        continue_sweep(args.overrides, args.exports, args.code, args.export, args.dry_run, args.prefix,
                       leave_out=args.leave_out)
    except (RunRefused, ExportRefused, FileNotFoundError, ValueError) as error:
        parser.exit(1, f"error: {error}\n")


if __name__ == "__main__":
    main()
