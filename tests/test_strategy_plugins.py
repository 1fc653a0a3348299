"""A strategy brings its own config: keys of another strategy fail at composition, and a strategy from outside
the package (tests/plugins/toy_strategy.py, named by import path) gets its parameters from Hydra, runs in the
training loop through its hooks, and is rebuilt from a saved config by a process that never imported it."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from torchrl_decimsap.hydra_config import compose_config

PLUGINS = Path(__file__).parent / "plugins"
TINY = ["env.num_envs=4", "env.max_steps=10", "algorithm.frames_per_batch=32", "algorithm.minibatch_size=16",
        "algorithm.epochs=1", "total_frames=96", "eval_every=1", "eval_episodes=1", "eval_authors_steps=20", "model.hidden=8",
        "logger=none", "progress=false"]
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(PLUGINS), os.environ.get("PYTHONPATH", "")]),
       "OMP_NUM_THREADS": "1"}
ENTRY = "import toy_strategy\nfrom torchrl_decimsap.train import main\nmain()\n"  # the user's own entry script


@pytest.mark.parametrize("overrides,key", [(["coordinator=independent", "coordinator.messages=21"], "messages"),
                                           (["coordinator=centralized", "coordinator.p=0.5"], "p"),
                                           (["coordinator=aligned", "coordinator.alpha=0.5"], "alpha")])
def test_a_key_of_another_strategy_fails_at_composition(overrides, key):
    with pytest.raises(Exception, match=f"Could not override 'coordinator.{key}'"):
        compose_config(overrides)


def test_each_strategy_has_its_own_config_class():
    from torchrl_decimsap.coordination import AlignedConfig, GcgConfig, IndependentConfig

    assert type(compose_config(["coordinator=gcg"]).coordinator) is GcgConfig
    assert type(compose_config(["coordinator=aligned", "coordinator.p=0.3"]).coordinator) is AlignedConfig
    assert type(compose_config(["coordinator=independent"]).coordinator) is IndependentConfig


def test_the_split_follows_the_learner_unless_set():
    from torchrl_decimsap.training import build

    small = ["env.num_envs=4", "algorithm.frames_per_batch=64", "algorithm.minibatch_size=16", "algorithm.epochs=3"]
    game = build(compose_config(small + ["coordinator=gcg"])).coordinator.strategy
    assert (game.groups, game.epochs) == (4, 3)
    game = build(compose_config(small + ["coordinator=gcg", "coordinator.groups=2"])).coordinator.strategy
    assert (game.groups, game.epochs) == (2, 3)


def run(tmp_path, *overrides, entry=ENTRY):
    return subprocess.run([sys.executable, "-c", entry, *TINY, *overrides], cwd=tmp_path, env=ENV,
                          capture_output=True, text=True, timeout=300)


def test_an_outside_strategy_runs_from_the_command_line_with_its_parameters(tmp_path):
    done = run(tmp_path, "coordinator=toy", "coordinator.goal=4", "env.max_steps=4", "hydra.run.dir=run")
    assert done.returncode == 0, done.stderr[-3000:]
    run_dir = tmp_path / "run"
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines()]
    assert [r["toy/updates"] for r in rows] == [1.0, 2.0, 3.0]  # its update and measures hooks ran every batch
    assert [r["train/alignment"] for r in rows] == [1.0] * 3  # goal 4 (101) for everyone, in every batch
    assert [r["train/goal/101/alignment"] for r in rows] == [1.0] * 3
    assert (run_dir / "toy.txt").read_text() == "1 2 3"  # snapshots kept at every evaluation, figures at the end
    assert torch.load(run_dir / "snapshots.pt", weights_only=False)["snapshots"][-1] == 3
    # a process that never imported the plugin rebuilds it from the saved config (as a collection worker would)
    code = ("from torchrl_decimsap.hydra_config import load_config\nfrom torchrl_decimsap.training import load_run\n"
            "c = load_run('run')\nprint(type(c.coordinator.strategy).__name__, int(c.coordinator.strategy.updates),"
            " load_config('run').coordinator.goal)")
    again = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=ENV, capture_output=True, text=True,
                           timeout=120)
    assert again.returncode == 0, again.stderr[-3000:]
    assert again.stdout.split() == ["Fixed", "3", "4"]


@pytest.mark.parametrize("overrides,message", [
    (["coordinator=toy", "coordinator.goal=-1"], "coordinator.goal=-1 is not allowed"),
    (["coordinator=toy", "coordinator.goal=6"], "toy: goal 6 is not one of the 6 goals"),
    (["coordinator=toy", "coordinator.messages=3"], "Could not override 'coordinator.messages'"),
])
def test_an_outside_strategys_parameters_are_validated_before_any_output(tmp_path, overrides, message):
    done = run(tmp_path, *overrides)
    assert done.returncode == 1 and message in done.stderr, done.stderr[-3000:]
    assert list(tmp_path.iterdir()) == []
