"""The experiment presets: each composes, sweeps into its own folder (so that resume finds it), and the SLURM launcher's config composes."""

import subprocess
import sys

import pytest

from torchrl_decimsap.hydra_config import CONF_DIR, compose_config

PRESETS = sorted(p.stem for p in (CONF_DIR / "experiment").glob("*.yaml") if p.stem != "default")
"""Every shipped preset (``default.yaml`` is the empty template)."""


def test_the_presets_are_found():
    assert {"main_6landmarks", "main_3landmarks", "population", "vmas_targets"} <= set(PRESETS)


@pytest.mark.parametrize("preset", PRESETS)
def test_presets_compose(preset):
    cfg = compose_config([f"experiment={preset}"])
    assert cfg.threads == 1 and cfg.logger.group == preset


@pytest.mark.parametrize("preset", PRESETS)
def test_a_presets_sweep_folder_is_its_own_so_that_resume_finds_it(preset):
    """The preset's stable ``hydra.sweep.dir`` must win over the root config's dated one (the root's values come
    before the experiment's in the defaults list), or ``-m experiment=<preset> resume=true`` would start afresh."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from torchrl_decimsap.hydra_config import CONF_DIR, register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=[f"experiment={preset}"], return_hydra_config=True)
    assert OmegaConf.to_container(cfg.hydra.sweep)["dir"] == f"multirun/{preset}"


def test_slurm_launcher_config_composes():
    cmd = [sys.executable, "-m", "torchrl_decimsap.train", "experiment=main_6landmarks", "hydra/launcher=slurm",
           "--cfg", "hydra"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "SlurmLauncher" in done.stdout and "cpus_per_task: 2" in done.stdout
