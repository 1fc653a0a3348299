"""The app trains any env (issue 34 item 6): ``env._target_`` names a factory ``f(num_envs, device, seed,
max_steps, **kwargs)``, called for the learner's stack, once per collection worker with its share of the worlds and
once per evaluator; the README's command trains, evaluates, logs and resumes the shipped VMAS example; bad input
fails at composition, before any run directory exists, naming what is wrong; a config without ``_target_`` is
Cooperative Landmarks as before (the golden test's, tests/test_golden.py)."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch

pytest.importorskip("vmas")

from torchrl_decimsap import keys  # noqa: E402
from torchrl_decimsap.config import ConfigError, TrainConfig  # noqa: E402
from torchrl_decimsap.hydra_config import compose_config, load_config  # noqa: E402
from torchrl_decimsap.training import train  # noqa: E402
from torchrl_decimsap.training.components import build  # noqa: E402
from torchrl_decimsap.training.logging import read_metrics  # noqa: E402
from torchrl_decimsap.training.run_dir import config_differences  # noqa: E402

PLUGINS = Path(__file__).parent / "plugins"
ENV = {**os.environ, "PYTHONPATH": os.pathsep.join([str(PLUGINS), os.environ.get("PYTHONPATH", "")]),
       "OMP_NUM_THREADS": "1"}
TINY = ["env.num_envs=4", "env.max_steps=10", "algorithm.frames_per_batch=32", "algorithm.minibatch_size=16",
        "algorithm.epochs=1", "eval_every=2", "eval_episodes=1", "eval_authors_steps=20", "checkpoint_every=1",
        "model.hidden=8", "logger=none", "progress=false"]


@pytest.fixture
def plugins(monkeypatch):
    monkeypatch.syspath_prepend(str(PLUGINS))  # spawned collection workers inherit sys.path


def cli(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "torchrl_decimsap.train", *args], cwd=cwd, env=ENV,
                          capture_output=True, text=True, timeout=600)


def test_the_readme_command_trains_evaluates_logs_and_resumes_the_vmas_example(tmp_path):
    run = tmp_path / "run"
    args = ["env=vmas_targets", "coordinator=gcg", "beta=4", *TINY, f"hydra.run.dir={run}"]
    done = cli(tmp_path, *args, "total_frames=96")
    assert done.returncode == 0, done.stderr[-3000:]
    rows = read_metrics(run)
    assert [r["iteration"] for r in rows] == [1, 2, 3]
    evals = [r for r in rows if "eval/reward_normalized" in r]
    assert [r["iteration"] for r in evals] == [2, 3]  # the coordinated evaluation, on the factory's env
    assert all(len([k for k in r if k.startswith("eval/goal/") and k.endswith("/success_rate")]) == 6 for r in evals)
    assert not any("eval/reward_normalized_authors" in r for r in rows), "the authors' evaluation is off by default"
    assert "train/alignment" in rows[-1] and (run / "gcg_matrices.png").exists()
    cfg = load_config(run)
    assert cfg.env._target_ == "torchrl_decimsap.envs.vmas_targets.vmas_targets" and cfg.beta == 4.0
    assert cfg.env.kwargs["scenario"] == "simple_spread" and cfg.env.null_action == 0

    more = cli(tmp_path, *args, "total_frames=160", "resume=true")
    assert more.returncode == 0, more.stderr[-3000:]
    rows = read_metrics(run)
    assert [r["iteration"] for r in rows] == [1, 2, 3, 4, 5]  # continued, nothing lost or repeated
    assert json.loads((run / "summary.json").read_text())["frames"] == 160

    from torchrl_decimsap.analysis.report import main as report

    report([str(run), "--out", str(tmp_path / "report.md")])
    text = (tmp_path / "report.md").read_text()
    assert "| gcg | 1 | 1 of 1 |" in text


def test_the_factory_is_called_per_worker_share_and_per_evaluator(tmp_path, plugins, monkeypatch):
    calls = tmp_path / "calls.jsonl"
    monkeypatch.setenv("DECIMSAP_TEST_FACTORY_CALLS", str(calls))
    cfg = compose_config(["env=vmas_targets", "env._target_=user_worlds.recorded", "coordinator=centralized", *TINY,
                          "total_frames=64", "collector.workers=2", "eval_authors=true", f"run_dir={tmp_path / 'run'}"])
    train(cfg)
    got = [json.loads(line) for line in calls.read_text().splitlines()]
    here = os.getpid()
    workers = [c for c in got if c["pid"] != here]
    assert sorted(c["num_envs"] for c in workers) == [2, 2] and len({c["pid"] for c in workers}) == 2
    assert len({c["seed"] for c in workers}) == 2, "each worker has its own spawn stream"
    mine = sorted(c["num_envs"] for c in got if c["pid"] == here)
    assert mine == [1, 4, 6, 6]  # the validation's probe, the learner's stack, the coordinated and authors' evaluators
    assert all(0 <= c["seed"] < 2**32 and c["max_steps"] == 10 for c in got)
    rows = read_metrics(tmp_path / "run")
    assert "eval/reward_normalized_authors" in rows[-1], "asked for, the authors' evaluation runs on the factory env"


def goal_seeker(td):
    """Every agent pushes towards its goal's target (the n-th of a pair for agent n), along each axis (VMAS's nine
    discrete actions: 3 * x-choice + y-choice, with 0 none, 1 negative, 2 positive)."""
    from torchrl_decimsap.envs.vmas_targets import TARGETS

    goal = td.get(keys.GOAL).bool()  # [B, N, L]
    order = torch.where(goal, torch.arange(goal.shape[-1]), goal.shape[-1]).sort(-1).values  # goal targets first
    n = torch.arange(goal.shape[1]).expand(goal.shape[:2])
    pick = torch.where(goal.sum(-1) > 1, order.gather(-1, n.unsqueeze(-1)).squeeze(-1), order[..., 0])
    delta = torch.tensor(TARGETS)[pick] - td.get(keys.OBSERVATION)[..., :2]
    choice = torch.where(delta.abs() < 0.05, 0, torch.where(delta < 0, 1, 2))
    return td.set(keys.ACTION, 3 * choice[..., 0] + choice[..., 1])


def test_the_coordinated_evaluation_plays_the_factory_envs_goals(plugins):
    cfg = compose_config(["env=vmas_targets", "env.num_envs=4", "coordinator=centralized", "eval_episodes=8",
                          "logger=none"])
    c = build(cfg)
    assert type(c.evaluator.env.base_env).__name__ == "VmasEnv" and c.evaluator.env.batch_size == (6 * 8,)
    seeking = c.evaluator.run(goal_seeker)
    idle = c.evaluator.run(lambda td: td.set(keys.ACTION, torch.zeros(td.batch_size[0], 2, dtype=torch.long)))
    assert seeking["eval/reward_normalized_individual"] > 0.9, seeking
    assert seeking["eval/reward_normalized_cooperative"] > 0.8, seeking
    assert idle["eval/reward_normalized"] < 0.1, idle  # only an agent spawned on a target
    assert seeking["eval/episode_length"] < idle["eval/episode_length"] == pytest.approx(60, abs=3)
    again = c.evaluator.run(goal_seeker)
    assert again == seeking, "every evaluation plays the same start states"


@pytest.mark.parametrize("overrides,message", [
    (["env._target_=nowhere_to_be_found.make"], "module 'nowhere_to_be_found' does not import"),
    (["env._target_=user_worlds.NOT_CALLABLE"], "has no callable 'NOT_CALLABLE'"),
    (["env._target_=user_worlds.not_an_env"], "returned a dict, not a TorchRL env"),
    (["env._target_=user_worlds.twice_the_worlds"], r"batch \[2\] for num_envs=1"),
    (["env._target_=vmas_targets"], "is not a dotted path"),
    (["env.n_agents=3"], "has 2 agents in group 'agents' but env.n_agents=3"),
    (["env.n_targets=4"], "has 3 targets but env.n_targets=4"),
    (["env.n_targets=null"], "env.n_targets is null"),
    (["env.max_steps=null"], "env.max_steps is null"),
    (["env.achievement_key=agents.reached"], "reached"),
    (["env.null_action=9"], "null_action=9 is not an action"),
    (["env.kwargs.scenario=no_such_scenario"], "failed with"),
    (["population=4"], "population=4 with a factory env"),
])
def test_bad_factory_input_fails_at_composition_naming_it(overrides, message, plugins):
    with pytest.raises(ConfigError, match=message):
        compose_config(["env=vmas_targets", *overrides])


@pytest.mark.parametrize("overrides", [["+env.kwargs.scenario=simple_spread"], ["env.n_targets=3"],
                                       ["env.null_action=0"]])
def test_factory_settings_on_cooperative_landmarks_are_refused(overrides):
    with pytest.raises(ConfigError, match="apply to a factory env only"):
        compose_config(overrides)


def test_a_bad_target_on_the_command_line_makes_no_run_directory(tmp_path):
    run = tmp_path / "run"
    done = cli(tmp_path, "env=vmas_targets", "env._target_=user_worlds.not_an_env", f"hydra.run.dir={run}")
    assert done.returncode != 0 and "returned a dict, not a TorchRL env" in done.stderr
    assert not run.exists()


def test_the_authors_evaluation_default_means_the_same_for_old_configs():
    """Configs stored before ``eval_authors`` could be null say ``true``; on Cooperative Landmarks null means the
    same, so they resume; on a factory env null means off."""
    old, new = TrainConfig(eval_authors=True), TrainConfig()
    assert new.authors_evaluation and config_differences(old, new) == []
    assert config_differences(TrainConfig(eval_authors=False), new) == ["eval_authors: False -> True"]
    factory = compose_config(["env=vmas_targets"])
    assert not factory.authors_evaluation
