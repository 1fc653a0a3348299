"""The PettingZoo ParallelEnv: API test, TorchRL's wrapper, reset options, goal rules, errors."""

import warnings

import numpy as np
import pytest
import torch
from pettingzoo.test import parallel_api_test
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import MarlGroupMapType

import torchrl_decimsap
from torchrl_decimsap.envs import NULL_ACTION, encode_action

from conftest import AT_LANDMARK3, FREE3

NULL = {"agent_0": NULL_ACTION, "agent_1": NULL_ACTION}


@pytest.mark.parametrize("layout", ["landmarks3", "landmarks6"])
def test_parallel_api(layout):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parallel_api_test(torchrl_decimsap.parallel_env(layout, seed=0, max_steps=100), num_cycles=300)


def test_torchrl_wrapper_runs_it():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = PettingZooWrapper(
            env=torchrl_decimsap.parallel_env("landmarks3", seed=0, max_steps=40),
            group_map=MarlGroupMapType.ALL_IN_ONE_GROUP,
        )
        td = env.rollout(100)
    assert td["next", "agents", "observation"].shape[-2:] == (2, 19)
    assert td["next", "done"][-1].all()


def test_reset_options_and_rewards():
    env = torchrl_decimsap.parallel_env("landmarks3", beta=4, seed=0)
    obs, infos = env.reset(options={"goals": ["100", "001"], "positions": [AT_LANDMARK3[0], FREE3],
                                    "headings": [0.0, 1.0]})
    assert env.goal_space.names[infos["agent_1"]["goal_index"]] == "001"
    assert env.state()[:3].tolist() == pytest.approx([47.0, 350.0, 0.0])
    obs, rew, term, trunc, infos = env.step(NULL)
    assert rew == {"agent_0": 0.25, "agent_1": 0.0}
    assert term == {"agent_0": True, "agent_1": False}
    assert infos["agent_0"]["touches"].tolist() == [True, False, False]
    assert env.agents == ["agent_1"]
    obs, rew, term, trunc, infos = env.step({"agent_1": encode_action(1, 0)})
    assert set(obs) == {"agent_1"} and rew == {"agent_1": 0.0}


def test_cooperative_goal_ends_everyone():
    env = torchrl_decimsap.parallel_env("landmarks3", seed=0)
    env.reset(options={"goals": [[1, 1, 0], [1, 1, 0]], "positions": [AT_LANDMARK3[0], AT_LANDMARK3[1]]})
    _, rew, term, _, _ = env.step(NULL)
    assert rew == {"agent_0": 1.0, "agent_1": 1.0} and all(term.values()) and env.agents == []


def test_truncation_and_uniform_goals():
    env = torchrl_decimsap.parallel_env("landmarks6", max_steps=3, goal_set="cooperative", seed=1)
    seen = set()
    for seed in range(20):
        _, infos = env.reset(seed=seed)
        seen |= {env.goal_space.names[i["goal_index"]] for i in infos.values()}
        for t in range(3):
            _, _, _, trunc, _ = env.step({a: NULL_ACTION for a in env.agents})
        assert all(trunc.values()) and env.agents == []
    assert all(name.count("1") == 2 for name in seen) and len(seen) > 8


def test_same_seed_same_episode():
    def run(seed):
        env = torchrl_decimsap.parallel_env("landmarks6", seed=0)
        obs, _ = env.reset(seed=seed)
        out = [obs["agent_0"]]
        rng = np.random.default_rng(0)
        while env.agents and len(out) < 50:
            obs, *_ = env.step({a: int(rng.integers(9)) for a in env.agents})
            out += [obs.get("agent_0", out[-1])]
        return np.stack(out)

    assert np.array_equal(run(3), run(3)) and not np.array_equal(run(3), run(4))


def test_render_rgb_array():
    env = torchrl_decimsap.parallel_env("landmarks6", render_mode="rgb_array", seed=0)
    env.reset()
    frame = env.render()
    assert frame.shape == (400, 400, 3) and frame.dtype == np.uint8


def test_bad_input():
    with pytest.raises(ValueError, match="beta must be > 0"):
        torchrl_decimsap.parallel_env("landmarks3", beta=0)
    with pytest.raises(ValueError, match="unknown layout"):
        torchrl_decimsap.parallel_env("room")
    env = torchrl_decimsap.parallel_env("landmarks3", goal_set="cooperative", seed=0)
    with pytest.raises(ValueError, match="'010' is not in the 'cooperative' goal set"):
        env.reset(options={"goals": ["010", "110"]})
    with pytest.raises(ValueError, match="one goal per agent"):
        env.reset(options={"goals": ["110"]})
    with pytest.raises(ValueError, match="outside the room"):
        env.reset(options={"positions": [[0.0, 0.0], [200.0, 200.0]]})
    with pytest.raises(ValueError, match="overlap"):
        env.reset(options={"positions": [[200.0, 200.0], [200.0, 220.0]]})
    env.reset()
    with pytest.raises(ValueError, match=r"action 9 of agent_0 is not in Discrete\(9\)"):
        env.step({"agent_0": 9, "agent_1": 0})
