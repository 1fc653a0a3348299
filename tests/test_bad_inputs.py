"""Bad input is stopped before any output: every case runs through the app's own entry point (in process, as
``python -m torchrl_decimsap.train`` would; a few as real subprocesses) in an empty directory, must exit with an
error whose message names the key, the value or what is allowed, and must leave the directory empty (no
``outputs/`` or ``multirun/`` leftovers)."""

import subprocess
import sys

import pytest

from torchrl_decimsap.train import main

TINY = ["env.num_envs=4", "env.max_steps=10", "algorithm.frames_per_batch=32", "algorithm.minibatch_size=16",
        "algorithm.epochs=1", "total_frames=64", "eval_every=2", "eval_episodes=1", "eval_authors_steps=20", "model.hidden=8",
        "logger=none", "progress=false"]

BAD = [  # (overrides, a piece of the message)
    (["algorithm.max_grad_norm=-1"], "algorithm.max_grad_norm=-1.0 is not allowed; allowed: a finite number > 0.0, or null"),
    (["algorithm.critic_coeff=0"], "algorithm.critic_coeff=0.0 is not allowed"),
    (["seed=99999999999999999999999"], "seed=99999999999999999999999 is not allowed; allowed: a finite number >= 0 and <= 9223372036854775807"),
    (["seed=-1"], "seed=-1 is not allowed"),
    (["+misspelt.key=1"], "unknown config key(s) ['misspelt']"),
    (["+algorithm.lrr=0.1"], "unknown config key(s)"),
    (["beta=0"], "beta=0.0 is not allowed; allowed: a finite number > 0.0"),
    (["beta=nan"], "beta=nan is not allowed"),
    (["algorithm.lr=0"], "algorithm.lr=0.0 is not allowed"),
    (["algorithm.lr=-0.001"], "algorithm.lr=-0.001 is not allowed"),
    (["algorithm.epochs=0"], "algorithm.epochs=0 is not allowed"),
    (["algorithm.minibatch_size=64"], "algorithm.minibatch_size=64 is larger than algorithm.frames_per_batch=32"),
    (["algorithm.frames_per_batch=30", "algorithm.minibatch_size=10"], "must be a multiple of env.num_envs=4"),
    (["algorithm.gamma=1.5"], "algorithm.gamma=1.5 is not allowed; allowed: a finite number > 0.0 and <= 1.0"),
    (["algorithm.gae_lambda=-0.1"], "algorithm.gae_lambda=-0.1 is not allowed"),
    (["algorithm.clip_epsilon=0"], "algorithm.clip_epsilon=0.0 is not allowed"),
    (["algorithm.entropy_coeff=-0.01"], "algorithm.entropy_coeff=-0.01 is not allowed"),
    (["algorithm.kl_target=0"], "algorithm.kl_target=0.0 is not allowed"),
    (["eval_every=0"], "eval_every=0 is not allowed"),
    (["checkpoint_every=0"], "checkpoint_every=0 is not allowed"),
    (["eval_episodes=0"], "eval_episodes=0 is not allowed"),
    (["total_frames=0"], "total_frames=0 is not allowed"),
    (["threads=-1"], "threads=-1 is not allowed"),
    (["env.num_envs=0"], "env.num_envs=0 is not allowed"),
    (["env.max_steps=0"], "env.max_steps=0 is not allowed"),
    (["env.layout=nowhere"], "env.layout='nowhere' is not allowed; allowed: one of ['landmarks3', 'landmarks6'"),
    (["model.hidden=0"], "model.hidden=0 is not allowed"),
    (["model.activation=sigmoid"], "model.activation='sigmoid' is not allowed; allowed: one of ['elu', 'relu', 'tanh']"),
    (["sampler.eps=2"], "sampler.eps=2.0 is not allowed"),
    (["logger.mode=sometimes"], "logger.mode='sometimes' is not allowed; allowed: one of ['disabled', 'offline', 'online']"),
    (["device=gpu"], "device='gpu' is not allowed; allowed: a string matching"),
    (["coordinator.alpha=2"], "coordinator.alpha=2.0 is not allowed; allowed: a finite number > 0.0 and <= 1.0"),
    (["coordinator.messages=0"], "coordinator.messages=0 is not allowed"),
    (["coordinator.temperature=0"], "coordinator.temperature=0.0 is not allowed"),
    (["coordinator.schedule=sometimes"], "coordinator.schedule='sometimes' is not allowed"),
    (["coordinator=aligned", "coordinator.target_alignment=0.01"], "target_alignment 0.01 is unreachable"),
    (["coordinator=aligned", "coordinator.p=0.5", "coordinator.target_alignment=0.5"], "are both set"),
    (["coordinator=aligned", "coordinator.p=1.5"], "coordinator.p=1.5 is not allowed"),
    (["coordinator=gcg", "env.n_agents=1"], "gcg needs at least 2 agents"),
    (["env.goal_set=some"], "env.goal_set='some' is not allowed; allowed: one of ['all', 'cooperative', 'individual']"),
    (["resume=true", "overwrite=true"], "resume=true and overwrite=true contradict each other"),
    (["resume=true"], "resume=true: no unfinished run with this config under outputs/"),
    (["-m", "seed=0,1", "beta=2,0"], "job 1 (seed=0 beta=0): beta=0.0 is not allowed"),
    (["-m", "seed=0,1", "run_dir=here"], "run_dir is set, but each job of a sweep has its own directory"),
]


def run_app(monkeypatch, tmp_path, overrides):
    monkeypatch.chdir(tmp_path)
    multirun = [o for o in overrides if o == "-m"]
    monkeypatch.setattr(sys, "argv", ["train", *multirun, *TINY, *[o for o in overrides if o != "-m"]])
    main()


@pytest.mark.parametrize("overrides,message", BAD, ids=[" ".join(o) for o, _ in BAD])
def test_bad_input_fails_before_any_output(monkeypatch, tmp_path, overrides, message):
    with pytest.raises(SystemExit) as info:
        run_app(monkeypatch, tmp_path, overrides)
    assert info.value.code not in (0, None)
    assert message in str(info.value), str(info.value)
    assert list(tmp_path.iterdir()) == [], "an output directory was made"


def test_there_are_at_least_twenty_cases():
    assert len(BAD) >= 20


def test_misspelt_key_and_unknown_choice_fail_in_hydra_before_any_output(monkeypatch, tmp_path, capsys):
    for overrides, text in ((["coordinator.mesages=30"], "mesages"), (["coordinator=foo"], "gcg")):
        with pytest.raises(SystemExit):
            run_app(monkeypatch, tmp_path, overrides)
        assert text in capsys.readouterr().err
        assert list(tmp_path.iterdir()) == []


def test_the_readmes_aligned_usage_is_accepted(monkeypatch, tmp_path, capsys):
    """``coordinator=aligned coordinator.p=0.5`` (the README's usage) composes and trains."""
    run_app(monkeypatch, tmp_path, ["coordinator=aligned", "coordinator.p=0.5", "hydra.run.dir=run"])
    assert (tmp_path / "run" / "summary.json").exists()


@pytest.mark.parametrize("overrides,message", [
    (["algorithm.max_grad_norm=-1"], "error: algorithm.max_grad_norm=-1.0 is not allowed"),
    (["-m", "seed=0,1", "beta=2,-1"], "beta=-1.0 is not allowed"),
])
def test_bad_input_as_a_real_command(tmp_path, overrides, message):
    multirun = [o for o in overrides if o == "-m"]
    done = subprocess.run([sys.executable, "-m", "torchrl_decimsap.train", *multirun, *TINY,
                           *[o for o in overrides if o != "-m"]], cwd=tmp_path, capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 1 and message in done.stderr, done.stderr[-2000:]
    assert "Traceback" not in done.stderr
    assert list(tmp_path.iterdir()) == []
