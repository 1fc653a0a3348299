"""The ``decimsap`` command: every tool as a subcommand, each handing its arguments to the tool's own ``main``
untouched (Hydra's for ``train``: overrides, ``-m``, launchers), and every subcommand pointing at a real tool."""

import importlib
import json
import os
import subprocess
import sys

import pytest

from torchrl_decimsap.cli import COMMANDS, main

TINY = ["env.num_envs=4", "env.max_steps=10", "algorithm.frames_per_batch=32", "algorithm.minibatch_size=16",
        "algorithm.epochs=1", "total_frames=64", "eval_every=2", "eval_episodes=1", "eval_authors_steps=20",
        "model.hidden=8", "logger=none", "progress=false", "collector.workers=0"]
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def test_help_lists_every_subcommand(capsys):
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    out = capsys.readouterr().out
    assert all(name in out for name in COMMANDS)


@pytest.mark.parametrize("name", list(COMMANDS))
def test_every_subcommand_runs_a_tools_main(name):
    module = importlib.import_module(COMMANDS[name][0])
    assert callable(module.main)


def test_a_subcommand_hands_its_arguments_to_the_tool(capsys):
    with pytest.raises(SystemExit) as done:
        main(["report", "--help"])
    assert done.value.code == 0 and "--where" in capsys.readouterr().out  # the report's own options


def test_an_unknown_subcommand_names_the_choices(capsys):
    with pytest.raises(SystemExit) as done:
        main(["trian"])
    assert done.value.code == 2 and "choose from 'train'" in capsys.readouterr().err


def test_decimsap_train_passes_a_sweep_to_hydra_untouched(tmp_path):
    sweep = tmp_path / "sweep"
    done = subprocess.run([sys.executable, "-m", "torchrl_decimsap.cli", "train", "-m", "seed=0,1",
                           "coordinator=independent", *TINY, f"hydra.sweep.dir={sweep}"], cwd=tmp_path, env=ENV,
                          capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    runs = sorted(p.name for p in sweep.iterdir() if (p / "summary.json").exists())
    assert runs == ["0_independent_s0", "1_independent_s1"]
    assert json.loads((sweep / runs[1] / "summary.json").read_text())["frames"] == 64
