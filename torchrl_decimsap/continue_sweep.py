"""Continue a sweep on another machine from its committed exports (run directories do not survive the move).

    python -m torchrl_decimsap.continue_sweep --exports docs/results/main_6landmarks/ --code ../decimsap_study \\
        --export experiment=main_6landmarks hydra.sweep.dir=/scratch/main_6landmarks progress=false

The sweep's jobs are composed exactly as ``python -m torchrl_decimsap.train -m <overrides>`` composes them
(:func:`~torchrl_decimsap.hydra_callbacks.sweep_jobs`: the preset's ``hydra.sweeper.params``, Hydra's job order
and run-directory names). For each job, every check made before anything is written or run:

- ``skip``: ``<exports>/<name>.run.json.gz`` holds the job's run, finished (its config equals the job's, apart
  from the keys a resume may change), or ``<sweep dir>/<name>`` holds a complete run;
- ``unpack``: the sweep directory has no ``<name>`` but ``<exports>/in_progress/<name>.tar.gz`` does (written by
  ``analysis.export --archive-unfinished``): it is unpacked there and resumed from its last checkpoint;
- ``resume``: ``<sweep dir>/<name>`` holds the unfinished run;
- ``start``: nothing of the job exists anywhere.

An export of the job's name whose config differs from the job's (another study's run, or overrides that are
not the study's), or an unfinished export with neither its run directory nor its archive (starting again would
replace it), refuses the whole command. The remaining jobs then run one after the other, each as a
single run ``python -m torchrl_decimsap.train <the job's overrides> run_dir=<sweep dir>/<name> [resume=true]`` in
the ``--code`` checkout (a study keeps the commit it started at: a ``git worktree`` of that commit), which makes
the same run as the sweep's own job. A run that fails stops the command. ``--export`` exports each run into
``--exports`` as it ends (``analysis.export --archive-unfinished``; commit it at once); ``--dry-run`` prints the
plan only. Unlike ``train -m ... resume=true`` in an empty sweep folder, finished runs are not trained again.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tarfile
from dataclasses import dataclass
from pathlib import Path

from hydra import initialize_config_dir
from hydra.core.global_hydra import GlobalHydra
from hydra.types import RunMode
from omegaconf import OmegaConf

from .analysis.export import ARCHIVES, SUFFIX, ExportRefused, export_runs, read_record
from .hydra_callbacks import sweep_jobs
from .hydra_config import CONF_DIR, to_train_config, typed
from .training.run_dir import RunRefused, config_differences, run_state


@dataclass
class Job:
    name: str
    overrides: list[str]
    """The job's own command-line overrides (``hydra.*`` left out: they belong to the sweep)."""
    run_dir: Path
    action: str
    """``skip``, ``unpack``, ``resume`` or ``start``."""
    why: str

    def command(self, python: str = sys.executable) -> list[str]:
        resume = ["resume=true"] if self.action in ("unpack", "resume") else []
        return [python, "-m", "torchrl_decimsap.train", *self.overrides, f"run_dir={self.run_dir}", *resume]


def compose_sweep(overrides: list[str]) -> list[tuple[list[str], object, Path]]:
    """The jobs of ``train -m <overrides>``: (overrides, validated config, run directory) in Hydra's order."""
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3", job_name="train"):
        loader = GlobalHydra.instance().config_loader()
        config = loader.load_configuration("config", list(overrides), run_mode=RunMode.MULTIRUN)
        return sweep_jobs(config)


def _exported_config(record: dict):
    return to_train_config(typed(OmegaConf.create(record["config"])))


def plan_jobs(overrides: list[str], exports: str | Path) -> list[Job]:
    """What continuing the sweep does with each job (nothing is written); raises :class:`RunRefused`."""
    exports = Path(exports)
    if not exports.is_dir():
        raise RunRefused(f"--exports {exports} is not a folder (the study's exports, e.g. docs/results/<study>/)")
    bad = [o for o in overrides if o.split("=")[0].lstrip("+~") in ("run_dir", "resume", "overwrite")]
    if bad:
        raise RunRefused(f"{', '.join(bad)}: each job gets its own run_dir and resume; give the sweep's overrides only")
    jobs = []
    for job_overrides, cfg, run_dir in compose_sweep(overrides):
        name, run_dir = run_dir.name, run_dir.resolve()
        own = [o for o in job_overrides if not o.lstrip("+~").startswith("hydra.")]
        export, archive = exports / f"{name}{SUFFIX}", exports / ARCHIVES / f"{name}.tar.gz"
        state = run_state(run_dir)
        if export.exists():
            record = read_record(export)
            diffs = config_differences(_exported_config(record), cfg)
            if diffs:
                raise RunRefused(f"{export} is not this sweep's job {name}: its config differs in {', '.join(diffs)}; "
                                 f"give the study's own overrides, or another --exports folder")
            status = record["status"]
            if status["finished"] and status["total_frames"] >= cfg.total_frames:
                jobs.append(Job(name, own, run_dir, "skip", f"finished ({export})"))
                continue
            if status["finished"] and state == "empty":
                raise RunRefused(f"{export} finished at total_frames={status['total_frames']}, but the sweep asks "
                                 f"for {cfg.total_frames}: raising a finished run's budget needs its run directory "
                                 f"in the sweep folder (an export holds no checkpoint)")
            if state == "empty" and not archive.exists():
                raise RunRefused(f"{export} holds an unfinished run whose directory is neither in {run_dir.parent} "
                                 f"nor archived in {archive.parent}: starting it again would replace that export; "
                                 f"move the export away to start the job afresh")
        if state == "complete":
            jobs.append(Job(name, own, run_dir, "skip", f"complete in {run_dir}"))
        elif state == "unfinished":
            jobs.append(Job(name, own, run_dir, "resume", f"unfinished in {run_dir}"))
        elif archive.exists():
            jobs.append(Job(name, own, run_dir, "unpack", f"unfinished, archived in {archive}"))
        else:
            jobs.append(Job(name, own, run_dir, "start", "never ran"))
    return jobs


def unpack(job: Job, exports: Path) -> None:
    """Unpack the job's archive (one folder, ``<name>/``) into its sweep folder."""
    archive = exports / ARCHIVES / f"{job.name}.tar.gz"
    with tarfile.open(archive) as tar:
        names = tar.getnames()
        if not names or any(n.split("/")[0] != job.name for n in names):
            raise RunRefused(f"{archive} does not hold exactly the folder {job.name}/")
        job.run_dir.parent.mkdir(parents=True, exist_ok=True)
        tar.extractall(job.run_dir.parent, filter="data")


def continue_sweep(overrides: list[str], exports: str | Path, code: str | Path | None = None,
                   export: bool = False, dry_run: bool = False, python: str = sys.executable) -> list[Job]:
    """Plan every job, then run the remaining ones in order (see the module docstring); returns the plan."""
    exports = Path(exports)
    jobs = plan_jobs(overrides, exports)
    for job in jobs:
        print(f"{job.action:7s} {job.name}: {job.why}", flush=True)
    if dry_run:
        return jobs
    cwd = Path(code).resolve() if code is not None else None
    for job in jobs:
        if job.action == "skip":
            continue
        if job.action == "unpack":
            unpack(job, exports)
        print(f"run     {job.name}: {' '.join(job.command(python)[1:])}", flush=True)
        result = subprocess.run(job.command(python), cwd=cwd)
        if export and run_state(job.run_dir) != "empty":
            export_runs([job.run_dir], exports, archive=True)
        if result.returncode != 0:
            raise RunRefused(f"job {job.name} ended with status {result.returncode}; the jobs after it were not run")
    return jobs


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="python -m torchrl_decimsap.continue_sweep", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("overrides", nargs="+", help="the sweep's Hydra overrides (experiment=..., hydra.sweep.dir=...)")
    parser.add_argument("--exports", required=True, help="the study's exports (docs/results/<study>/)")
    parser.add_argument("--code", help="the checkout whose code trains the runs (default: this package's)")
    parser.add_argument("--export", action="store_true", help="export each run into --exports as it ends")
    parser.add_argument("--dry-run", action="store_true", help="print what each job would do, and stop")
    args = parser.parse_args(argv)
    if args.code is not None and not (Path(args.code) / "torchrl_decimsap").is_dir():
        parser.exit(2, f"error: --code {args.code} holds no torchrl_decimsap package (a checkout of this project)\n")
    try:
        continue_sweep(args.overrides, args.exports, args.code, args.export, args.dry_run)
    except (RunRefused, ExportRefused, ValueError) as error:
        parser.exit(1, f"error: {error}\n")


if __name__ == "__main__":
    main()
