"""The package surface: exports, the env configs, the demo and the benchmark entry point."""

import json

import torchrl_decimsap
from torchrl_decimsap import bench, demo
from torchrl_decimsap.envs import LandmarksEnv
from torchrl_decimsap.hydra_config import compose_config


def test_env_configs_build_envs():
    for name in ("landmarks3", "landmarks6"):
        cfg = compose_config([f"env={name}"]).env
        env = LandmarksEnv(cfg.layout, num_envs=2, n_agents=cfg.n_agents, max_steps=cfg.max_steps)
        assert env.layout.name == name and env.max_steps == {"landmarks3": 250, "landmarks6": 500}[name]


def test_bench_env_prints_json_lines(capsys):
    bench.main(["env", "--layout", "landmarks3", "--num-envs", "4", "--seconds", "0.2", "--in-process"])
    row = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for key in ("layout", "num_envs", "n_agents", "env_steps_per_s", "agent_steps_per_s", "peak_rss_mb"):
        assert key in row
    assert row["env_steps_per_s"] > 0 and row["num_envs"] == 4


def test_demo_writes_a_gif(tmp_path, capsys):
    demo.main(["--out", str(tmp_path), "--seconds", "0.2"])
    assert (tmp_path / "episode_landmarks3.gif").stat().st_size > 1000
    assert "env_steps_per_s" in capsys.readouterr().out


def test_top_level_exports():
    for name in ("LandmarksEnv", "GoalSpace", "GoalConditioning", "parallel_env", "Layout", "register_layout"):
        assert hasattr(torchrl_decimsap, name)


def test_the_training_benchmark_runs_at_a_tiny_size():
    """Not a timed test: the benchmark's code paths (end to end, env alone, learner alone) still run."""
    from torchrl_decimsap.bench import bench_train

    out = bench_train("default", 1, ["env.num_envs=4", "algorithm.frames_per_batch=32",
                                     "algorithm.minibatch_size=16", "algorithm.epochs=1", "model.hidden=8"])
    for key in ("env_steps_per_s", "env_alone_steps_per_s", "learner_alone_steps_per_s", "fraction_of_min"):
        assert out[key] > 0, key
