"""The package as a user gets it from a wheel: configs inside, training from any directory, no source tree needed.

The wheel is built from this checkout and installed without dependencies into a scratch target directory (this
virtualenv provides them); the training then runs from an unrelated temporary directory with the scratch
directory first on the path, and the test checks that the package imported is the scratch one (an editable
install of the checkout would otherwise answer).
"""

import json
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
TINY = ["env.num_envs=4", "env.max_steps=10", "algorithm.frames_per_batch=32", "algorithm.minibatch_size=16",
        "algorithm.epochs=1", "total_frames=64", "eval_every=2", "eval_episodes=1", "eval_authors_steps=20", "model.hidden=8",
        "logger=none", "progress=false"]


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    dist, target = tmp_path_factory.mktemp("dist"), tmp_path_factory.mktemp("scratch")
    source = tmp_path_factory.mktemp("source") / "torchrl_decimsap"  # a clean copy: no stale build/ folder
    shutil.copytree(ROOT, source, ignore=shutil.ignore_patterns(
        ".git", ".venv", "build", "outputs", "multirun", "runs", "*.egg-info", "__pycache__", ".pytest_cache"))
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(pip + ["wheel", str(source), "--no-deps", "--no-build-isolation", "-w", str(dist)],
                   check=True, cwd=dist, timeout=300)
    wheel = next(dist.glob("torchrl_decimsap-*.whl"))
    subprocess.run(pip + ["install", "--no-deps", "--target", str(target), str(wheel)], check=True, cwd=dist,
                   timeout=300)
    return wheel, target


def _env(target: Path) -> dict:
    return {**os.environ, "PYTHONPATH": str(target), "OMP_NUM_THREADS": "1"}


def test_wheel_ships_the_configs(installed):
    wheel, _ = installed
    names = zipfile.ZipFile(wheel).namelist()
    for conf in ("config.yaml", "coordinator/gcg.yaml", "experiment/main_6landmarks.yaml",
                 "hydra/launcher/local.yaml"):
        assert f"torchrl_decimsap/conf/{conf}" in names, conf


def test_imported_package_is_the_installed_one(installed, tmp_path):
    _, target = installed
    code = "import torchrl_decimsap, torchrl_decimsap.hydra_config as h; print(torchrl_decimsap.__file__); print(h.CONF_DIR)"
    done = subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=_env(target), capture_output=True,
                          text=True, timeout=120, check=True)
    package_file, conf_dir = done.stdout.split()
    assert Path(package_file).resolve().is_relative_to(target.resolve()), package_file
    assert Path(conf_dir).resolve().is_relative_to(target.resolve()) and (Path(conf_dir) / "config.yaml").exists()


@pytest.mark.parametrize("entry", ["module", "script"])
def test_training_runs_from_the_wheel_in_an_unrelated_directory(installed, tmp_path, entry):
    _, target = installed
    command = ([sys.executable, "-m", "torchrl_decimsap.train"] if entry == "module"
               else [sys.executable, str(target / "bin" / "decimsap-train")])
    done = subprocess.run(command + TINY + ["coordinator=independent", "hydra.run.dir=run"], cwd=tmp_path,
                          env=_env(target), capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["frames"] == 64
    record = json.loads((tmp_path / "run" / "provenance.json").read_text())[0]
    assert record["commit"] is None and record["versions"]["torchrl_decimsap"]  # not from a checkout: no commit


def test_the_decimsap_command_from_the_wheel_lists_every_subcommand(installed, tmp_path):
    from torchrl_decimsap.cli import COMMANDS

    _, target = installed
    done = subprocess.run([sys.executable, str(target / "bin" / "decimsap"), "--help"], cwd=tmp_path,
                          env=_env(target), capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-3000:]
    assert all(name in done.stdout for name in COMMANDS)
