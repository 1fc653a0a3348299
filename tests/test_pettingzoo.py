"""The PettingZoo ParallelEnv: PettingZoo's API, seed and render tests, stepping after the end, reset options,
goal rules, errors (wrapped by TorchRL and SuperSuit: ``test_pettingzoo_wrappers.py``)."""

import warnings

import numpy as np
import pytest
import torch
from gymnasium.utils.env_checker import data_equivalence
from pettingzoo.test import parallel_api_test, parallel_seed_test, render_test, seed_test

import torchrl_decimsap
from torchrl_decimsap.envs import NULL_ACTION, encode_action
from torchrl_decimsap.envs.pettingzoo import env as aec_env

from conftest import AT_LANDMARK3, FREE3

NULL = {"agent_0": NULL_ACTION, "agent_1": NULL_ACTION}


@pytest.mark.parametrize("layout", ["landmarks3", "landmarks6"])
def test_parallel_api(layout):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        parallel_api_test(torchrl_decimsap.parallel_env(layout, seed=0, max_steps=100), num_cycles=300)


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


def test_aec_api():
    from pettingzoo.test import api_test

    from torchrl_decimsap.envs.pettingzoo import env as aec_env

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        api_test(aec_env("landmarks3", seed=0, max_steps=50), num_cycles=100)


def test_non_finite_reset_options_are_refused():
    env = torchrl_decimsap.parallel_env("landmarks3", seed=0)
    env.reset(options={"positions": [[100.0, 100.0], FREE3], "headings": [0.5, 1.0]})
    before = env.state()
    with pytest.raises(ValueError, match=r"agent 0 of world 0 at \[nan, 100.0\] has a non-finite position: "
                                         r"coordinates must be finite numbers"):
        env.reset(options={"positions": [[float("nan"), 100.0], FREE3]})
    with pytest.raises(ValueError, match=r"agent 1 of world 0 has a non-finite heading inf: "
                                         r"headings must be finite \(radians\)"):
        env.reset(options={"headings": [0.0, float("inf")]})  # without positions too
    with pytest.raises(ValueError, match=r"agent 1 of world 0 has a non-finite heading nan"):
        env.reset(options={"positions": [[100.0, 100.0], FREE3], "headings": [0.0, float("nan")]})
    assert np.array_equal(env.state(), before)


@pytest.mark.parametrize(
    "actions, message",
    [
        ({"agent_0": 9, "agent_1": 0}, r"action 9 of agent_0 is not in Discrete\(9\): actions are integers in 0\.\.8"),
        ({"agent_0": 4, "agent_1": -1}, r"action -1 of agent_1 is not in Discrete\(9\)"),
        ({"agent_0": np.int64(100), "agent_1": 0}, r"action 100 of agent_0 is not in Discrete\(9\)"),
        ({"agent_0": 3.0, "agent_1": 0}, r"action 3\.0 of agent_0 is not in Discrete\(9\): .*\(not bools or floats\)"),
        ({"agent_0": np.float32(3.0), "agent_1": 0}, r"action (np\.float32\()?3\.0\)? of agent_0 is not in"),
        ({"agent_0": True, "agent_1": 0}, r"action True of agent_0 is not in Discrete\(9\)"),
        ({"agent_0": np.array([1, 2]), "agent_1": 0}, r"action ndarray of shape \[2\] of agent_0 is not in"),
        ({"agent_0": None, "agent_1": 0}, r"action None of agent_0 is not in"),
        ({"agent_0": 4, "agent_1": 4, "agent_7": 4},
         r"unknown agent\(s\) \['agent_7'\]; possible agents: \['agent_0', 'agent_1'\]"),
        ({"agent_0": 4}, r"no action for live agent\(s\) \['agent_1'\]: step\(\) needs one for each of"),
        ([4, 4], r"step\(\) takes a dict \{agent: action\}, got list"),
    ],
)
def test_bad_actions_are_refused_before_any_physics(actions, message):
    env = torchrl_decimsap.parallel_env("landmarks3", seed=0)
    env.reset(seed=0)
    env.step({"agent_0": 7, "agent_1": 7})  # moving, so a physics step would show
    before, steps = env.state(), env._steps
    with pytest.raises(ValueError, match=message):
        env.step(actions)
    assert np.array_equal(env.state(), before) and env._steps == steps and env.agents == ["agent_0", "agent_1"]


def test_boundary_and_integer_typed_actions_are_accepted():
    env = torchrl_decimsap.parallel_env("landmarks3", seed=0)
    env.reset(options={"positions": [[100.0, 200.0], [300.0, 200.0]], "headings": [0.0, 0.0]})
    env.step({"agent_0": 0, "agent_1": np.int64(8)})
    x0, x1 = env.state()[0], env.state()[5]
    assert x0 < 100.0 and x1 > 300.0  # 0 backs off, 8 pushes forward
    env.step({"agent_0": np.uint8(8), "agent_1": np.array(0, dtype=np.int8)})
    env.step({"agent_0": torch.tensor(4), "agent_1": np.int32(4)})
    # a finished agent's action is accepted and ignored (TorchRL's wrapper sends one for every agent)
    env.reset(options={"goals": ["100", "001"], "positions": [AT_LANDMARK3[0], FREE3]})
    env.step(NULL)
    assert env.agents == ["agent_1"]
    env.step({"agent_0": 8, "agent_1": NULL_ACTION})
    assert env.state()[:2].tolist() == pytest.approx([47.0, 350.0])


# ------------------------------------------------------------------------ PettingZoo's own test functions
@pytest.mark.parametrize("layout", ["landmarks3", "landmarks6"])
def test_pettingzoo_seed_tests(layout):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        seed_test(lambda: aec_env(layout, max_steps=60), num_cycles=100)
        parallel_seed_test(lambda: torchrl_decimsap.parallel_env(layout, max_steps=60), num_cycles=100)


def test_same_seed_same_whole_episode():
    """What parallel_seed_test means, over a whole episode (pettingzoo 1.27's stops after one step: it tests
    ``any(terminations)`` on the dict's keys), with every returned value compared, and a different seed differs."""

    def episode(seed):
        env = torchrl_decimsap.parallel_env("landmarks3", max_steps=80)
        out = [env.reset(seed=seed)]
        for i, agent in enumerate(env.agents):
            env.action_space(agent).seed(42 + i)
        while env.agents:
            out.append(env.step({a: env.action_space(a).sample() for a in env.agents}))
        return out

    first = episode(42)
    assert len(first) == 81 and data_equivalence(first, episode(42))
    assert not data_equivalence(first, episode(43))


def test_each_agent_has_its_own_spaces():
    env = torchrl_decimsap.parallel_env("landmarks3", seed=0)
    a0, a1 = env.action_space("agent_0"), env.action_space("agent_1")
    assert a0 is env.action_space("agent_0") and a0 is not a1 and a0 == a1
    assert env.observation_space("agent_0") is not env.observation_space("agent_1")
    a0.seed(1), a1.seed(1)
    assert [a0.sample() for _ in range(20)] == [a1.sample() for _ in range(20)]



def test_pettingzoo_render_test(agg):
    """render_test builds the AEC env with render_mode="human" and then each mode of metadata["render_modes"]."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        render_test(lambda render_mode=None: aec_env("landmarks3", seed=0, render_mode=render_mode))


def test_human_mode_without_display_warns_once_and_shows_nothing(monkeypatch, agg):
    from torchrl_decimsap.envs import render

    assert not render.FrameWindow.available()
    drawn = []
    monkeypatch.setattr(render, "render_world", lambda *a, **k: drawn.append(1))
    env = torchrl_decimsap.parallel_env("landmarks3", render_mode="human", seed=0)
    with pytest.warns(UserWarning, match="render_mode='human' needs a display") as record:
        env.reset()
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no second warning
        env.step(NULL)
        assert env.render() is None
    env.close()
    assert len(record) == 1 and drawn == []  # nothing is drawn when nothing can be shown


def test_human_mode_shows_every_frame_in_a_window(monkeypatch, agg):
    """With a window (the Agg backend standing in for a display), reset and each step draw the current frame."""
    from torchrl_decimsap.envs import render

    plt = agg

    monkeypatch.setattr(render.FrameWindow, "available", staticmethod(lambda: True))
    before = set(plt.get_fignums())
    env = torchrl_decimsap.parallel_env("landmarks3", render_mode="human", seed=0)
    mirror = torchrl_decimsap.parallel_env("landmarks3", render_mode="rgb_array", seed=0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # Agg: "FigureCanvasAgg is non-interactive, and thus cannot be shown"
        for e in (env, mirror):
            e.reset(seed=3)
        window = env._window
        assert window.is_open and np.array_equal(window._image.get_array(), mirror.render())
        for e in (env, mirror):
            e.step({"agent_0": 7, "agent_1": 2})
        assert env.render() is None
        assert np.array_equal(window._image.get_array(), mirror.render())
    assert len(set(plt.get_fignums()) - before) == 1  # one window, reused
    env.close()
    assert not window.is_open and set(plt.get_fignums()) == before


def test_render_without_mode_warns_and_returns_none():
    env = torchrl_decimsap.parallel_env("landmarks3", seed=0)
    env.reset()
    with pytest.warns(UserWarning, match="without specifying any render mode"):
        assert env.render() is None
    with pytest.raises(ValueError, match="allowed: None, 'human', 'rgb_array'"):
        torchrl_decimsap.parallel_env("landmarks3", render_mode="ansi")


# ------------------------------------------------------------------------------- stepping after the end
@pytest.mark.parametrize("end", ["terminated", "truncated"])
def test_step_after_the_end_returns_empty_dicts(end):
    env = torchrl_decimsap.parallel_env("landmarks3", seed=0, max_steps=3)
    if end == "terminated":  # a shared goal achieved on the first step
        env.reset(options={"goals": ["110", "110"], "positions": [AT_LANDMARK3[0], AT_LANDMARK3[1]]})
        env.step(NULL)
    else:
        env.reset(seed=0, options={"goals": ["001", "001"]})
        for _ in range(3):
            env.step({"agent_0": 7, "agent_1": 7})
    assert env.agents == []
    state = env.state()
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert env.step({}) == ({}, {}, {}, {}, {})
        # actions for finished agents are ignored here too (TorchRL's wrapper sends one for every agent)
        assert env.step({"agent_0": 8, "agent_1": 8}) == ({}, {}, {}, {}, {})
    assert env.agents == [] and np.array_equal(env.state(), state)
    with pytest.raises(ValueError, match="unknown agent"):  # a wrong call is still an error
        env.step({"agent_9": 4})
    obs, _ = env.reset()
    assert env.agents == ["agent_0", "agent_1"] and set(obs) == set(env.agents)


def test_step_before_reset_is_an_error():
    env = torchrl_decimsap.parallel_env("landmarks3", seed=0)
    with pytest.raises(RuntimeError, match=r"step\(\) called before reset\(\)"):
        env.step({})
