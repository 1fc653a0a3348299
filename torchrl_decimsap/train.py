"""Hydra entry point: ``python -m torchrl_decimsap.train coordinator=gcg beta=4`` (or ``decimsap-train``).

Groups (``conf/``): env, coordinator, algorithm, model, sampler, logger, and optional experiment presets; ``beta``
and ``seed`` at the root. ``--cfg job`` prints the composed config, ``--help`` lists the choices; ``-m seed=0,1,2``
sweeps. The composed config is typed and validated (:mod:`torchrl_decimsap.hydra_config`) before training starts.
"""

from __future__ import annotations

import os

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from .hydra_config import to_train_config  # registers the schemas in the ConfigStore

CONFIG_PATH = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "conf")


@hydra.main(config_path=CONFIG_PATH, config_name="config", version_base="1.3")
def main(cfg: DictConfig):
    train_cfg = to_train_config(cfg)
    train_cfg.run_dir = train_cfg.run_dir or HydraConfig.get().runtime.output_dir

    from .training.trainer import train  # imported here so that --cfg job / --help work without it

    result = train(train_cfg)
    if isinstance(result, dict) and result.get("summary") is not None:
        print(result["summary"])
    return result


if __name__ == "__main__":
    main()
