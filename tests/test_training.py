"""The training app at tiny budgets: every combination runs and writes its outputs; seeding, resume, bad configs."""

import json

import pytest

from torchrl_decimsap.hydra_config import compose_config
from torchrl_decimsap.training import build, train
from torchrl_decimsap.training.logging import read_metrics

TINY = ["env.num_envs=4", "env.max_steps=10", "algorithm.frames_per_batch=32", "algorithm.minibatch_size=16",
        "algorithm.epochs=1", "total_frames=96", "eval_every=2", "eval_episodes=1", "eval_authors_steps=20", "checkpoint_every=1",
        "model.hidden=8", "logger=none", "progress=false",
        "collector.workers=0"]  # in-process; tests/test_collection.py trains through workers
COORDINATORS = ["independent", "aligned", "centralized", "both_goals", "gcg"]
ALGORITHMS = ["ippo", "mappo", "mappo_local"]
MODELS = ["mlp", "gru"]


def tiny(tmp_path, *overrides):
    return compose_config(TINY + [f"run_dir={tmp_path}"] + list(overrides))


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("algorithm", ALGORITHMS)
@pytest.mark.parametrize("coordinator", COORDINATORS)
def test_every_combination_writes_its_outputs(tmp_path, coordinator, algorithm, model):
    result = train(tiny(tmp_path, f"coordinator={coordinator}", f"algorithm={algorithm}", f"model={model}"))
    rows = read_metrics(tmp_path)
    assert [r["iteration"] for r in rows] == [1, 2, 3] and rows[-1]["frames"] == 96
    for key in ("frames", "wall_time_s", "train/alignment", "train/reward_normalized", "train/episode_length"):
        assert all(key in r for r in rows), key
    evals = [r for r in rows if "eval/reward_normalized" in r]
    assert [r["iteration"] for r in evals] == [2, 3]  # every 2 iterations and after the last
    for key in ("eval/reward_normalized", "eval/success_rate", "eval/episode_length", "eval/specialization",
                "eval/goal/110/reward", "train/goal/110/alignment"):
        assert key in evals[-1], key
    for name in ("config.yaml", "checkpoint.pt", "curves.png", "summary.json"):
        assert (tmp_path / name).exists(), name
    assert (tmp_path / "snapshots.pt").exists() == (coordinator == "gcg")
    assert (tmp_path / "gcg_matrices.png").exists() == (coordinator == "gcg")
    assert json.loads((tmp_path / "summary.json").read_text())["frames"] == 96
    assert result["final"]["eval/reward_normalized"] == evals[-1]["eval/reward_normalized"]


def test_beta_reaches_the_reward_function():
    c = build(compose_config(TINY + ["coordinator=gcg", "beta=4"]))
    rewards = c.env.transform[1].goal_space.rewards
    assert rewards[:3].tolist() == [0.25] * 3 and rewards[3:].tolist() == [1.0] * 3
    assert c.evaluator.goal_space.beta == 4.0


def test_same_seed_same_metrics(tmp_path):
    def run(path, seed):
        train(tiny(path, "coordinator=gcg", f"seed={seed}"))
        return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in read_metrics(path)]

    a, b, c = run(tmp_path / "a", 1), run(tmp_path / "b", 1), run(tmp_path / "c", 2)
    assert a == b and a != c


def test_killed_run_resumes_to_the_same_budget(tmp_path, monkeypatch):
    from torchrl_decimsap.learners import PPOLearner

    cfg = tiny(tmp_path, "coordinator=gcg", "total_frames=160")
    original, calls = PPOLearner.learn, {"n": 0}

    def dies_at_the_fourth(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 4:
            raise KeyboardInterrupt  # killed after the checkpoint of iteration 3
        return original(self, *args, **kwargs)

    monkeypatch.setattr(PPOLearner, "learn", dies_at_the_fourth)
    with pytest.raises(KeyboardInterrupt):
        train(cfg)
    assert not (tmp_path / "summary.json").exists()  # does not look complete
    before = read_metrics(tmp_path)
    assert [r["iteration"] for r in before] == [1, 2, 3]
    monkeypatch.setattr(PPOLearner, "learn", original)
    cfg.resume = True
    train(cfg)
    after = read_metrics(tmp_path)
    assert [r["iteration"] for r in after] == [1, 2, 3, 4, 5] and after[-1]["frames"] == 160
    assert after[:3] == before
    assert (tmp_path / "summary.json").exists()


def test_resume_finds_the_unfinished_run(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    cfg = compose_config(TINY + ["coordinator=independent", "run_dir=outputs/x/run"])
    (tmp_path / "outputs/x/run").mkdir(parents=True)
    from torchrl_decimsap.training.run_dir import find_unfinished_run

    assert find_unfinished_run(cfg) is None
    with pytest.raises(ValueError, match="no unfinished run with this config"):
        train(compose_config(TINY + ["coordinator=independent", "resume=true"]))


@pytest.mark.parametrize("override,match", [
    ("coordinator.target_alignment=0.01", "unreachable"),
    ("coordinator.messages=0", "messages"),
    ("coordinator.alpha=2.0", "alpha"),
    ("sampler=learning_progress", None),
])
def test_bad_configs_fail_before_writing_anything(tmp_path, override, match):
    overrides = [override] + (["coordinator=aligned"] if "target_alignment" in override else [])
    if match is None:  # a good config, for contrast
        train(tiny(tmp_path / "run", *overrides))
        assert (tmp_path / "run" / "summary.json").exists()
        return
    with pytest.raises(ValueError, match=match):  # refused when composed ...
        tiny(tmp_path / "run", *overrides)
    cfg = tiny(tmp_path / "run", *(["coordinator=aligned"] if "target_alignment" in override else []))
    key, value = override.split("=")
    section, name = key.split(".")
    setattr(getattr(cfg, section), name, type(getattr(getattr(cfg, section), name) or 0.0)(value))
    with pytest.raises(ValueError, match=match):  # ... and by train() when built in Python
        train(cfg)
    assert not (tmp_path / "run").exists()
