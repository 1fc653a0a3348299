"""Runs a researcher can trust (Python API): resume keeps every row once, refuses another config, never loses
data of an unfinished run; provenance; independent random streams; hyperparameters to the loggers;
``load_policy``."""

import json

import pytest
import torch

from torchrl_decimsap.hydra_config import compose_config
from torchrl_decimsap.training import load_policy, load_run, train
from torchrl_decimsap.training.logging import read_metrics

TINY = ["env.num_envs=4", "env.max_steps=10", "algorithm.frames_per_batch=32", "algorithm.minibatch_size=16",
        "algorithm.epochs=1", "total_frames=160", "eval_every=2", "eval_episodes=1", "eval_authors_steps=20", "checkpoint_every=2",
        "model.hidden=8", "logger=none", "progress=false",
        "collector.workers=0"]  # in-process: these test the run's bookkeeping (tests/test_collection.py: workers)


def tiny(path, *overrides):
    return compose_config(TINY + [f"run_dir={path}"] + list(overrides))


def learning_rows(path):
    """The rows without wall time (which differs between any two runs)."""
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in read_metrics(path)]


def kill_at(monkeypatch, iteration):
    """Make the learner die (as a SIGKILL would, between two rows) at its ``iteration``-th call."""
    from torchrl_decimsap.learners import PPOLearner

    original, calls = PPOLearner.learn, {"n": 0}

    def dies(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == iteration:
            raise KeyboardInterrupt
        return original(self, *args, **kwargs)

    monkeypatch.setattr(PPOLearner, "learn", dies)
    return lambda: monkeypatch.setattr(PPOLearner, "learn", original)


@pytest.fixture
def unfinished(tmp_path, monkeypatch):
    """A gcg run killed during iteration 4 (checkpoints at 2: rows 1-3 written, the checkpoint at 2)."""
    restore = kill_at(monkeypatch, 4)
    with pytest.raises(KeyboardInterrupt):
        train(tiny(tmp_path / "run", "coordinator=gcg"))
    restore()
    return tmp_path / "run"


def test_resume_rewrites_nothing_before_the_checkpoint_and_loses_nothing(unfinished):
    before = read_metrics(unfinished)
    assert [r["iteration"] for r in before] == [1, 2, 3] and not (unfinished / "summary.json").exists()
    train(tiny(unfinished, "coordinator=gcg", "resume=true"))
    after = read_metrics(unfinished)
    assert [r["iteration"] for r in after] == [1, 2, 3, 4, 5]  # row 3 (after the checkpoint) recomputed once
    assert after[:2] == before[:2] and after[-1]["frames"] == 160
    assert json.loads((unfinished / "summary.json").read_text())["frames"] == 160
    records = json.loads((unfinished / "provenance.json").read_text())
    assert len(records) == 2 and records[1]["resumed_at_iteration"] == 2
    assert records[1]["differs_from_start"] == []


def test_resume_is_exact_when_the_kill_falls_on_a_checkpoint(tmp_path, monkeypatch):
    """Killed right after the checkpoint of iteration 2, the resumed run's rows up to that checkpoint are the
    uninterrupted run's rows; later ones differ only because the episodes in flight restart."""
    whole = tmp_path / "whole"
    train(tiny(whole, "coordinator=gcg"))
    restore = kill_at(monkeypatch, 3)
    with pytest.raises(KeyboardInterrupt):
        train(tiny(tmp_path / "cut", "coordinator=gcg"))
    restore()
    train(tiny(tmp_path / "cut", "coordinator=gcg", "resume=true"))
    a, b = learning_rows(whole), learning_rows(tmp_path / "cut")
    assert [r["iteration"] for r in b] == [1, 2, 3, 4, 5] and a[:2] == b[:2]
    assert [r["frames"] for r in a] == [r["frames"] for r in b]


def test_a_truncated_last_line_is_tolerated(unfinished):
    with (unfinished / "metrics.jsonl").open("a") as f:
        f.write('{"iteration": 4, "fra')  # killed mid-write
    assert [r["iteration"] for r in read_metrics(unfinished)] == [1, 2, 3]
    train(tiny(unfinished, "coordinator=gcg", "resume=true"))
    assert [r["iteration"] for r in read_metrics(unfinished)] == [1, 2, 3, 4, 5]


@pytest.mark.parametrize("override,key", [("beta=4", "beta: 2.0 -> 4.0"), ("model.hidden=16", "model.hidden: 8 -> 16"),
                                          ("total_frames=96", "total_frames: 160 -> 96"),
                                          ("coordinator=independent", "coordinator.strategy: 'gcg' -> 'independent'")])
def test_resume_under_another_config_is_refused_before_anything_is_written(unfinished, override, key):
    files = {p.name: p.read_bytes() for p in unfinished.iterdir() if p.is_file()}
    with pytest.raises(ValueError, match="the config differs") as info:
        train(tiny(unfinished, "coordinator=gcg", "resume=true", override))
    assert key in str(info.value)
    assert {p.name: p.read_bytes() for p in unfinished.iterdir() if p.is_file()} == files


def test_resume_may_change_what_does_not_change_learning_and_extend_the_budget(unfinished):
    train(tiny(unfinished, "coordinator=gcg", "resume=true", "threads=1", "progress=true", "logger=csv",
               "total_frames=224"))
    rows = read_metrics(unfinished)
    assert [r["iteration"] for r in rows] == list(range(1, 8)) and rows[-1]["frames"] == 224
    assert compose_config(["total_frames=1"]).total_frames == 1  # (sanity of the override syntax)
    from torchrl_decimsap.hydra_config import load_config

    assert load_config(unfinished / "config.yaml").total_frames == 224  # the stored budget is the new one
    assert load_config(unfinished / "config.yaml").logger.name == "none"  # the rest is the run's own


def test_a_complete_run_can_be_extended(tmp_path):
    train(tiny(tmp_path, "coordinator=independent"))
    again = train(tiny(tmp_path, "coordinator=independent", "resume=true"))
    assert again["summary"].startswith("already complete")
    train(tiny(tmp_path, "coordinator=independent", "resume=true", "total_frames=224"))
    rows = read_metrics(tmp_path)
    assert [r["iteration"] for r in rows] == list(range(1, 8))
    assert json.loads((tmp_path / "summary.json").read_text())["frames"] == 224


def test_a_directory_holding_a_run_is_refused_without_resume_and_kept(unfinished):
    files = {p.name: p.read_bytes() for p in unfinished.iterdir() if p.is_file()}
    with pytest.raises(ValueError, match="holds an unfinished run; resume=true continues it, overwrite=true"):
        train(tiny(unfinished, "coordinator=gcg"))
    assert {p.name: p.read_bytes() for p in unfinished.iterdir() if p.is_file()} == files
    train(tiny(unfinished, "coordinator=gcg", "overwrite=true"))  # asked for: starts again
    assert [r["iteration"] for r in read_metrics(unfinished)] == [1, 2, 3, 4, 5]
    assert len(json.loads((unfinished / "provenance.json").read_text())) == 1
    with pytest.raises(ValueError, match="holds a complete run"):
        train(tiny(unfinished, "coordinator=gcg"))


def test_resume_with_nothing_there_is_an_error(tmp_path):
    with pytest.raises(ValueError, match="holds no run to resume"):
        train(tiny(tmp_path / "nothing", "resume=true"))
    assert not (tmp_path / "nothing").exists()


def test_evaluation_settings_do_not_change_training(tmp_path):
    """The evaluation draws from its own stream, inside a fork of torch's generator."""
    train(tiny(tmp_path / "a", "coordinator=gcg", "eval_every=1", "eval_episodes=1"))
    train(tiny(tmp_path / "b", "coordinator=gcg", "eval_every=3", "eval_episodes=2"))
    strip = lambda rows: [{k: v for k, v in r.items() if not k.startswith("eval/")} for r in rows]  # noqa: E731
    a, b = strip(learning_rows(tmp_path / "a")), strip(learning_rows(tmp_path / "b"))
    assert a == b and len(a) == 5


def test_streams_are_independent():
    from torchrl_decimsap.seeding import STREAMS, stream_seed

    seeds = {stream_seed(0, s) for s in STREAMS}
    assert len(seeds) == len(STREAMS) and all(0 <= s < 2**63 for s in seeds)
    assert stream_seed(2**63 - 1, "ppo") == stream_seed(2**63 - 1, "ppo") != stream_seed(0, "ppo")
    from torchrl_decimsap.training import build

    c = build(compose_config(TINY + ["coordinator=gcg"]))  # the spawn and goal generators run different streams
    draws = [torch.rand(4, generator=g) for g in (c.env.base_env._rng, c.env.transform[1]._rng,
                                                   c.coordinator._rng, c.ppo_generator)]
    assert all(not torch.equal(draws[i], draws[j]) for i in range(4) for j in range(i))


def test_provenance_records_the_code(tmp_path):
    train(tiny(tmp_path, "coordinator=independent"))
    record = json.loads((tmp_path / "provenance.json").read_text())[0]
    assert len(record["commit"]) == 40 and isinstance(record["dirty"], bool)  # this is a git checkout
    assert record["versions"]["torch"] == torch.__version__ and record["versions"]["torchrl"]


def test_a_resume_under_other_code_says_so(unfinished):
    path = unfinished / "provenance.json"
    records = json.loads(path.read_text())
    records[0]["commit"] = "0" * 40
    path.write_text(json.dumps(records))
    train(tiny(unfinished, "coordinator=gcg", "resume=true"))
    assert json.loads(path.read_text())[1]["differs_from_start"] == ["commit"]


def test_hyperparameters_reach_the_loggers(tmp_path, monkeypatch):
    train(tiny(tmp_path / "csv", "coordinator=gcg", "beta=4", "logger=csv"))
    hparams = next((tmp_path / "csv" / "csv" / "texts").glob("hparams*")).read_text()
    assert "beta: 4.0" in hparams and "coordinator.strategy: gcg" in hparams and "provenance/commit" in hparams
    seen = {}

    class FakeWandb:
        def __init__(self, **kwargs):
            seen.update(kwargs)

        def log_scalar(self, *args, **kwargs):
            pass

    import torchrl.record.loggers.wandb as wandb_module

    monkeypatch.setattr(wandb_module, "WandbLogger", FakeWandb)
    train(tiny(tmp_path / "wandb", "coordinator=gcg", "beta=4", "seed=3", "logger=wandb", "logger.group=g"))
    assert seen["exp_name"] == "gcg_landmarks3_b4.0_s3" and seen["group"] == "g"
    assert seen["config"]["beta"] == 4.0 and seen["config"]["coordinator.strategy"] == "gcg"
    assert seen["config"]["provenance/torchrl"]


def test_load_policy_gives_back_the_trained_policy(tmp_path):
    """The loaded actor is the last checkpoint's: the run's own evaluator gives the final evaluation again."""
    train(tiny(tmp_path, "coordinator=gcg"))
    policy = load_policy(tmp_path)
    final = [r for r in read_metrics(tmp_path) if "eval/reward_normalized" in r][-1]
    again = load_run(tmp_path).evaluator.run(policy)
    assert again["eval/reward_normalized"] == final["eval/reward_normalized"]
    assert again["eval/episode_length"] == final["eval/episode_length"]
    state = torch.load(tmp_path / "checkpoint.pt", weights_only=False)["learner"]
    actor_params = [v for k, v in state.items() if "actor_network_params" in k]
    assert actor_params and any(torch.equal(p.detach(), v) for p in policy.parameters() for v in actor_params)
    from torchrl_decimsap.envs.render import record_episode

    assert record_episode(load_run(tmp_path).env, policy, tmp_path / "episode.gif").stat().st_size > 0
