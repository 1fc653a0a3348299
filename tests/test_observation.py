"""SPEC 2 observation layout and the reference point measured on the authors' environment."""

import math

import numpy as np
import pytest
import torch

import torchrl_decimsap
from torchrl_decimsap.envs import LandmarksEnv

REF_POS = [[127.30, 212.72], [50.92, 113.51]]
REF_HEADING = [6.0888, 0.0]
REF_DIST = [0.519306, 0.455694, 0.305740, 0.669260, 0.326764, 0.460319, 0.644799, 0.273025]
REF_ANGLE = [-1.376451, 1.765141, -2.947248, 0.194345, 2.604765, -1.252832, 0.539551, -2.032524]


def test_reference_observation():
    env = LandmarksEnv("landmarks3", num_envs=2, seed=0)
    td = env.place(REF_POS, headings=REF_HEADING)
    obs = td["agents", "observation"][1, 0]  # world 1 too: the shifted worlds see the same
    assert obs.shape == (16,)
    assert obs[0::2].tolist() == pytest.approx(REF_DIST, abs=1e-4)
    assert obs[1::2].tolist() == pytest.approx([a / math.pi for a in REF_ANGLE], abs=1e-4)
    assert torch.equal(td["agents", "observation"][0], td["agents", "observation"][1])


@pytest.mark.parametrize("layout,n_agents,size", [("landmarks3", 2, 16), ("landmarks6", 2, 22), ("landmarks6", 3, 24)])
def test_observation_sizes(layout, n_agents, size):
    env = LandmarksEnv(layout, num_envs=3, n_agents=n_agents, seed=1)
    obs = env.reset()["agents", "observation"]
    assert obs.shape == (3, n_agents, size)
    assert (obs[..., 1::2] >= -1).all() and (obs[..., 1::2] < 1).all()
    assert (obs[..., 0::2] >= 0).all()


def test_other_agent_is_seen_at_its_rim():
    env = LandmarksEnv("landmarks3", num_envs=1, seed=0)
    obs = env.place([[100.0, 200.0], [300.0, 200.0]], headings=[0.0, math.pi])["agents", "observation"][0]
    # 200 px between centres, minus the other agent's radius; dead ahead for both
    assert obs[0, 14].item() == pytest.approx(184 / 400, abs=1e-6)
    assert obs[1, 14].item() == pytest.approx(184 / 400, abs=1e-6)
    assert abs(obs[0, 15].item()) < 1e-6 and abs(obs[1, 15].item()) < 1e-6


def test_pettingzoo_sees_the_same():
    pz = torchrl_decimsap.parallel_env("landmarks3", seed=0)
    obs, _ = pz.reset(options={"positions": REF_POS, "headings": REF_HEADING, "goals": ["100", "011"]})
    env = LandmarksEnv("landmarks3", num_envs=1, seed=0)
    raw = env.place(REF_POS, headings=REF_HEADING)["agents", "observation"][0].numpy()
    np.testing.assert_allclose(obs["agent_0"][:16], raw[0], atol=1e-6)
    assert obs["agent_0"][16:].tolist() == [1, 0, 0] and obs["agent_1"][16:].tolist() == [0, 1, 1]
