"""Hydra callback that checks a run or a whole sweep before Hydra creates any directory.

Hydra calls ``on_run_start`` / ``on_multirun_start`` before it makes the run or sweep directory, so this is
where bad input is stopped (the config's values, keys that belong to no section) and where ``resume=true``
picks its directory:

- a single run: ``run_dir=<path>`` becomes Hydra's run directory; with ``resume=true`` and a run directory made
  from a pattern (the default ``outputs/<date>/<time>_...``), the newest unfinished run with the same config
  under the pattern's fixed root (``outputs/``) becomes the run directory, and finding none is an error;
- a sweep: every job's config is composed and checked; a sweep directory that holds runs is refused unless
  ``resume=true`` (then each job continues its own run, is skipped when complete, or starts when it never ran,
  and a job whose stored config differs is refused) or ``overwrite=true``.

Registered in ``conf/config.yaml`` under ``hydra.callbacks``.
"""

from __future__ import annotations

from pathlib import Path

from hydra.core.global_hydra import GlobalHydra
from hydra.experimental.callback import Callback
from omegaconf import DictConfig, OmegaConf, open_dict, read_write

from .config import TrainConfig


class RunRefused(SystemExit):
    """Ends the command with status 1, printing only its message; nothing has been written.

    A ``SystemExit``, because Hydra 1.3 turns any ``Exception`` raised by a callback into a warning and goes on.
    """

    def __init__(self, message: str):
        super().__init__(f"error: {message}")
        self.message = message

    def __str__(self) -> str:
        return self.message


def task_config(cfg: DictConfig) -> TrainConfig:
    """The validated :class:`TrainConfig` of a composed config that still holds its ``hydra`` node."""
    from .hydra_config import to_train_config

    task = OmegaConf.masked_copy(cfg, [k for k in cfg.keys() if k != "hydra"])
    return to_train_config(task)


def _refuse(error: Exception, where: str = "") -> RunRefused:
    return RunRefused(f"{where}{error}")


def _search_root(pattern: str) -> Path | None:
    """The fixed part of a run-directory pattern (``outputs`` of ``outputs/${now:...}/...``), or None."""
    if "${" not in pattern:
        return None
    head = pattern.split("${", 1)[0]
    return Path(head if head.endswith("/") else str(Path(head).parent) or ".")


def _stops_on_error(hook):
    """Any error in a hook ends the command (Hydra would only warn and go on to make the directories)."""

    def wrapped(self, config: DictConfig, **kwargs) -> None:
        try:
            hook(self, config, **kwargs)
        except RunRefused:
            raise
        except Exception as error:  # noqa: BLE001
            raise RunRefused(f"{type(error).__name__}: {error}") from error

    return wrapped


class PrepareRuns(Callback):
    @_stops_on_error
    def on_run_start(self, config: DictConfig, **kwargs) -> None:
        from .training.run_dir import find_unfinished_run, plan

        try:
            cfg = task_config(config)
        except ValueError as error:
            raise _refuse(error) from None
        pattern = OmegaConf.to_container(config.hydra.run, resolve=False)["dir"]
        target = Path(cfg.run_dir) if cfg.run_dir else Path(str(config.hydra.run.dir))  # resolves ${now:...} once
        if cfg.resume and not cfg.run_dir and _search_root(pattern) is not None:
            root = _search_root(pattern)
            target = find_unfinished_run(cfg, roots=(root,))
            if target is None:
                raise RunRefused(f"resume=true: no unfinished run with this config under {root}/ (complete runs are "
                                 f"not resumed); name one with run_dir=<path>, or drop resume=true to start a new run")
        try:
            plan(cfg, target)
        except ValueError as error:
            raise _refuse(error) from None
        with read_write(config.hydra.run):
            config.hydra.run.dir = str(target)

    @_stops_on_error
    def on_multirun_start(self, config: DictConfig, **kwargs) -> None:
        from .training.run_dir import plan, run_state

        sweep_dir = Path(str(config.hydra.sweep.dir))
        with read_write(config.hydra.sweep):
            config.hydra.sweep.dir = str(sweep_dir)  # resolved once: every job lands in the same folder
        jobs = sweep_jobs(config)
        held = []
        for index, (overrides, cfg, job_dir) in enumerate(jobs):
            where = f"job {index} ({job_dir.name}): "
            if cfg.run_dir:
                raise RunRefused(f"{where}run_dir is set, but each job of a sweep has its own directory under "
                                 f"hydra.sweep.dir; set hydra.sweep.dir instead")
            if cfg.resume:
                try:
                    if run_state(job_dir) != "empty":
                        plan(cfg, job_dir)
                except ValueError as error:
                    raise _refuse(error, where) from None
            elif run_state(job_dir) != "empty" and not cfg.overwrite:
                held.append(str(job_dir))
        if held:
            raise RunRefused(f"the sweep directory {sweep_dir} already holds runs of this sweep ({', '.join(held[:4])}"
                             f"{', ...' if len(held) > 4 else ''}); resume=true continues them (finished ones are "
                             f"skipped), overwrite=true starts them again, or set another hydra.sweep.dir")


def sweep_jobs(config: DictConfig) -> list[tuple[list[str], TrainConfig, Path]]:
    """Every job of a sweep as (its overrides, its validated config, its directory), in Hydra's job order.

    The jobs are split from ``hydra.sweeper.params`` and the command line as Hydra's basic sweeper does, and
    composed by Hydra's own config loader (as the launcher will), so a bad value fails here, before any job runs.
    """
    from hydra._internal.core_plugins.basic_sweeper import BasicSweeper
    from hydra.core.override_parser.overrides_parser import OverridesParser

    params = [f"{k}={v}" for k, v in (config.hydra.sweeper.get("params") or {}).items()]
    arguments = params + list(OmegaConf.to_container(config.hydra.overrides.task, resolve=False))
    loader = GlobalHydra.instance().config_loader()
    overrides = OverridesParser.create(config_loader=loader).parse_overrides(arguments)
    batches = BasicSweeper.split_arguments(overrides, None)[0]
    varying = [i for i in range(len(batches[0])) if len({b[i] for b in batches}) > 1] if batches else []
    jobs = []
    for index, job in enumerate(batches):
        name = " ".join(job[i] for i in varying) or " ".join(job)
        try:
            job_config = loader.load_sweep_config(config, list(job))
            cfg = task_config(job_config)
        except Exception as error:  # noqa: BLE001 - composition and validation errors alike, named per job
            raise _refuse(error, f"job {index} ({name}): ") from None
        with open_dict(job_config):
            job_config.hydra.job.num = index
            job_config.hydra.job.id = f"{job_config.hydra.job.name}_{index}"
        subdir = str(job_config.hydra.sweep.subdir)
        jobs.append((list(job), cfg, Path(str(config.hydra.sweep.dir)) / subdir))
    return jobs


__all__ = ["PrepareRuns", "RunRefused", "sweep_jobs", "task_config"]
