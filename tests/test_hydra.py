"""The Hydra app's configuration: every group choice composes, typos and bad values fail early (no training)."""

import shutil
import subprocess
import sys
from dataclasses import asdict
from pathlib import Path

import pytest
from hydra.errors import ConfigCompositionException, HydraException
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from torchrl_decimsap.config import TrainConfig
from torchrl_decimsap.hydra_config import CONF_DIR, GROUP_SCHEMAS, compose_config, load_config

COMPOSE_ERRORS = (ConfigCompositionException, HydraException, OmegaConfBaseException)
GROUPS = (*GROUP_SCHEMAS, "experiment")
CHOICES = [(g, f.stem) for g in GROUPS for f in sorted((CONF_DIR / g).glob("*.yaml"))]


def test_every_group_has_choices():
    for group in GROUPS:
        assert any(g == group for g, _ in CHOICES), group


def test_defaults():
    cfg = compose_config([])
    assert isinstance(cfg, TrainConfig)
    assert (cfg.env.layout, cfg.coordinator.strategy, cfg.algorithm.name) == ("landmarks3", "gcg", "ippo")
    assert (cfg.model.name, cfg.sampler.name, cfg.logger.name) == ("mlp", "uniform", "csv")
    assert cfg.env.max_steps == 250 and cfg.coordinator.messages == 30
    assert cfg.coordinator.temperature == pytest.approx(1 / 30)


@pytest.mark.parametrize("group,choice", CHOICES, ids=[f"{g}={c}" for g, c in CHOICES])
def test_every_choice_composes_and_validates(group, choice):
    cfg = compose_config([f"{group}={choice}"])
    assert isinstance(cfg, TrainConfig)
    if group == "env":
        assert cfg.env.layout == choice
    elif group == "coordinator":
        assert cfg.coordinator.strategy == choice
    elif group == "algorithm":
        assert cfg.algorithm.name == choice.removesuffix("_paper")
    elif group in ("model", "sampler", "logger"):
        assert getattr(cfg, group).name == choice


@pytest.mark.parametrize("name", ["ippo", "mappo"])
def test_paper_presets(name):
    cfg = compose_config([f"algorithm={name}_paper", "env=landmarks6"])
    a = cfg.algorithm
    assert a.name == name
    assert (a.frames_per_batch, a.minibatch_size, a.epochs, a.lr) == (60000, 10000, 30, 3e-4)
    assert (a.gamma, a.gae_lambda, a.clip_epsilon, a.entropy_coeff, a.kl_coeff, a.kl_target) == (
        0.99, 0.9, 0.3, 0.0, 0.2, 0.01
    )
    assert cfg.env.num_envs == 60 and cfg.env.layout == "landmarks6" and cfg.env.max_steps == 500
    assert a.frames_per_batch % cfg.env.num_envs == 0
    # the command line still wins over the preset
    assert compose_config([f"algorithm={name}_paper", "env.num_envs=120"]).env.num_envs == 120


def test_group_values():
    from torchrl_decimsap.training import build

    aligned = compose_config(["coordinator=aligned", "env.num_envs=2", "algorithm.frames_per_batch=32",
                              "algorithm.minibatch_size=16"])
    assert build(aligned).coordinator.strategy.p == pytest.approx(0.53846, abs=2e-5)  # 50 %-aligned by default
    with_p = compose_config(["coordinator=aligned", "coordinator.p=0.5", "env.num_envs=2",
                             "algorithm.frames_per_batch=32", "algorithm.minibatch_size=16"])
    assert build(with_p).coordinator.strategy.p == 0.5  # the README's own usage
    gru = compose_config(["model=gru"]).model
    assert (gru.hidden, gru.layers, gru.activation) == (64, 1, "tanh")
    lp = compose_config(["sampler=learning_progress"]).sampler
    assert (lp.eps, lp.window) == (0.4, 500)
    assert compose_config(["logger=wandb"]).logger.mode == "offline"


def test_root_overrides():
    cfg = compose_config(["coordinator=gcg", "beta=4"])
    assert cfg.coordinator.strategy == "gcg" and cfg.beta == 4.0 and isinstance(cfg.beta, float)
    cfg = compose_config(["env=landmarks6", "coordinator=aligned", "coordinator.target_alignment=0.5", "seed=3"])
    assert (cfg.env.layout, cfg.coordinator.strategy, cfg.coordinator.target_alignment, cfg.seed) == (
        "landmarks6", "aligned", 0.5, 3
    )


@pytest.mark.parametrize("override,key", [("coordinator.mesages=30", "mesages"), ("env.layuot=x", "layuot"),
                                          ("bta=4", "bta")])
def test_misspelt_key_fails_at_composition(override, key):
    with pytest.raises(COMPOSE_ERRORS) as info:
        compose_config([override])
    assert key in str(info.value)


def test_wrong_type_fails_at_composition():
    with pytest.raises(COMPOSE_ERRORS) as info:
        compose_config(["coordinator.messages=many"])
    assert "messages" in str(info.value)


@pytest.mark.parametrize(
    "group,text",
    [("coordinator", "defaults:\n  - base_gcg\n  - _self_\n\nmesages: 30\n"),
     ("env", "layout: landmarks3\nmesages: 30\n")],  # env yamls have no defaults list: typed by base_config
)
def test_misspelt_key_in_a_yaml_fails(tmp_path, group, text):
    conf = tmp_path / "conf"
    shutil.copytree(CONF_DIR, conf)
    (conf / group / "typo.yaml").write_text(text)
    with pytest.raises(COMPOSE_ERRORS) as info:
        compose_config([f"{group}=typo"], config_dir=conf)
    assert "mesages" in str(info.value)


def test_unknown_choice_lists_the_options():
    with pytest.raises(COMPOSE_ERRORS) as info:
        compose_config(["coordinator=foo"])
    message = str(info.value)
    assert "foo" in message and "gcg" in message and "independent" in message


@pytest.mark.parametrize(
    "override,field",
    [("beta=0", "beta"), ("env.layout=nowhere", "env.layout"),
     ("algorithm.frames_per_batch=1000", "algorithm.frames_per_batch"),
     ("coordinator.strategy=nope", "coordinator.strategy")],
)
def test_bad_value_fails_validation(override, field):
    with pytest.raises(ValueError, match=field.replace(".", r"\.")):
        compose_config([override])


def test_load_config_round_trip(tmp_path):
    cfg = compose_config(["env=landmarks6", "coordinator=aligned", "algorithm=mappo_paper", "beta=4", "seed=7"])
    path = tmp_path / "config.yaml"
    OmegaConf.save(OmegaConf.structured(cfg), path)
    loaded = load_config(path)
    assert isinstance(loaded, TrainConfig) and loaded == cfg and asdict(loaded) == asdict(cfg)
    # a run directory with Hydra's .hydra/config.yaml works too
    (tmp_path / "run" / ".hydra").mkdir(parents=True)
    shutil.copy(path, tmp_path / "run" / ".hydra" / "config.yaml")
    assert load_config(tmp_path / "run") == cfg


def test_load_config_rejects_unknown_keys(tmp_path):
    path = tmp_path / "config.yaml"
    path.write_text("coordinator:\n  mesages: 3\n")
    with pytest.raises(OmegaConfBaseException, match="mesages"):
        load_config(path)


def test_cli_prints_composed_config():
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run(
        [sys.executable, "-m", "torchrl_decimsap.train", "--cfg", "job", "coordinator=gcg", "beta=4"],
        cwd=root, capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert "beta: 4.0" in done.stdout and "strategy: gcg" in done.stdout


def test_cli_rejects_misspelt_key():
    root = Path(__file__).resolve().parents[1]
    done = subprocess.run(
        [sys.executable, "-m", "torchrl_decimsap.train", "--cfg", "job", "coordinator.mesages=30"],
        cwd=root, capture_output=True, text=True, timeout=120,
    )
    assert done.returncode != 0 and "mesages" in done.stderr


STUB_TRAINER = """
import sys, types
sys.modules["torchrl_decimsap.training.trainer"] = types.ModuleType("torchrl_decimsap.training.trainer")
def train(cfg):
    print("TRAIN", type(cfg).__name__, cfg.coordinator.strategy, cfg.beta, cfg.run_dir)
    return {"run_dir": cfg.run_dir, "final": {}, "summary": "SUMMARY"}
sys.modules["torchrl_decimsap.training.trainer"].train = train
from torchrl_decimsap.train import main
main()
"""


def test_main_hands_a_validated_config_and_the_run_dir_to_train(tmp_path):
    """main() with a stand-in trainer: a TrainConfig with run_dir set to Hydra's output dir."""
    run_dir = tmp_path / "run"
    done = subprocess.run(
        [sys.executable, "-c", STUB_TRAINER, "coordinator=independent", "beta=3", f"hydra.run.dir={run_dir}"],
        cwd=tmp_path, capture_output=True, text=True, timeout=120,
    )
    assert done.returncode == 0, done.stderr
    assert f"TRAIN TrainConfig independent 3.0 {run_dir}" in done.stdout and "SUMMARY" in done.stdout
    assert load_config(run_dir).coordinator.strategy == "independent"


@pytest.mark.parametrize("workers,threads,cores,jobs", [(1, 1, 2, 1), (0, 1, 2, 2), (1, 1, 16, 8), (3, 1, 16, 4),
                                                        (1, 2, 16, 4), (0, 0, 16, 1), (4, 1, 2, 1)])
def test_local_sweeps_run_as_many_jobs_as_the_cores_hold(workers, threads, cores, jobs):
    """n_jobs of the local launcher = cores // ((1 + workers) * threads), at least 1 (threads=0: one per core)."""
    from hydra import compose, initialize_config_dir

    from torchrl_decimsap.hydra_config import local_jobs

    assert local_jobs(workers, threads, cores) == jobs
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=["hydra/launcher=local", f"collector.workers={workers}",
                                           f"threads={threads}"], return_hydra_config=True)
    assert cfg.hydra.launcher.n_jobs == local_jobs(workers, threads)  # the launcher's value, on this machine


def test_reading_a_runs_config_does_not_import_hydra(tmp_path):
    """A run's config.yaml goes back to a TrainConfig with OmegaConf alone (resume, load_run, the analysis); Hydra
    is only for composing the command line."""
    import subprocess
    import sys

    from omegaconf import OmegaConf

    from torchrl_decimsap.config import TrainConfig
    from torchrl_decimsap.coordination import AlignedConfig

    (tmp_path / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.structured(
        TrainConfig(beta=4.0, coordinator=AlignedConfig(p=0.25)))))
    code = ("import sys\n"
            "class Block:\n"
            "    def find_spec(self, name, path=None, target=None):\n"
            "        if name == 'hydra' or name.startswith('hydra.'):\n"
            "            raise ImportError('hydra is blocked')\n"
            "sys.meta_path.insert(0, Block())\n"
            "from torchrl_decimsap.config_files import load_config\n"
            f"cfg = load_config({str(tmp_path)!r})\n"
            "print(cfg.beta, cfg.coordinator.strategy, cfg.coordinator.p, 'hydra' in sys.modules)\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert done.stdout.split() == ["4.0", "aligned", "0.25", "False"]
