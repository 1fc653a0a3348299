"""Hydra entry point: ``python -m torchrl_decimsap.train coordinator=gcg beta=4`` (or ``decimsap-train``).

Groups (``torchrl_decimsap/conf/``, shipped in the package): env, coordinator, algorithm, model, sampler,
logger, and optional experiment presets; ``beta`` and ``seed`` at the root. ``--cfg job`` prints the composed
config, ``--help`` lists the choices; ``-m seed=0,1,2`` sweeps. Before Hydra makes any directory, the callback of
:mod:`torchrl_decimsap.hydra_callbacks` validates the config (every job's, in a sweep) and picks the directory
of a resumed run; ``resume=true`` with the same overrides (and, for a sweep, the same ``hydra.sweep.dir``)
continues what was cut off.
"""

from __future__ import annotations

import hydra
from hydra.core.hydra_config import HydraConfig
from hydra.types import RunMode
from omegaconf import DictConfig

from .hydra_config import CONF_DIR, register_configs, to_train_config


@hydra.main(config_path=str(CONF_DIR), config_name="config", version_base="1.3")  # the package's own folder
def _main(cfg: DictConfig):
    train_cfg = to_train_config(cfg)
    train_cfg.run_dir = HydraConfig.get().runtime.output_dir

    from .training.run_dir import run_state
    from .training.trainer import train  # imported here so that --cfg job / --help work without it

    if HydraConfig.get().mode == RunMode.MULTIRUN and train_cfg.resume and run_state(train_cfg.run_dir) == "empty":
        train_cfg.resume = False  # a job of a resumed sweep that never ran: it starts now
    result = train(train_cfg)
    if isinstance(result, dict) and result.get("summary") is not None:
        print(result["summary"])
    return result


def main():
    """The app: the strategies registered so far (a user's entry script may register its own before calling this)
    join Hydra's config store, then Hydra composes the command line and runs :func:`_main`."""
    register_configs()
    return _main()


if __name__ == "__main__":
    main()
