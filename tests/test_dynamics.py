"""SPEC 2 dynamics, measured on the authors' environment, reproduced within 1 %."""

import math

import pytest
import torch

from torchrl_decimsap.envs import LandmarksEnv, NULL_ACTION, encode_action

PUSH = encode_action(1, 0)
NULL = NULL_ACTION


def actions(*per_agent):
    return torch.tensor([per_agent])


def x_displacements(world, action, steps, agent=0):
    out, x = [], world.positions[0, agent, 0].item()
    for _ in range(steps):
        world.step(action)
        nx = world.positions[0, agent, 0].item()
        out.append(nx - x)
        x = nx
    return out


def test_displacement_from_rest_and_terminal_speed(open_world):
    world = open_world([[100.0, 2000.0]])
    d = x_displacements(world, actions(PUSH), 100)
    for got, want in zip(d[:5], [0.863, 1.731, 2.512, 3.215, 3.848]):
        assert got == pytest.approx(want, rel=0.01)
    assert d[29] == pytest.approx(9.133, rel=0.01)
    assert d[-1] == pytest.approx(9.541, rel=0.01)


def test_force_along_heading(open_world):
    world = open_world([[2000.0, 2000.0]], headings=[math.pi / 2])
    world.step(actions(PUSH))
    dx, dy = (world.positions[0, 0] - torch.tensor([2000.0, 2000.0], dtype=torch.float64)).tolist()
    assert dy == pytest.approx(0.863, rel=0.01) and abs(dx) < 1e-9


def test_turn_per_step_and_stop_on_release(open_world):
    world = open_world([[2000.0, 2000.0]])
    for turn, sign in ((1, 1), (-1, -1)):
        h = world.headings[0, 0].item()
        world.step(actions(encode_action(0, turn)))
        assert world.headings[0, 0].item() - h == pytest.approx(sign * 0.28624, rel=0.01)
        h = world.headings[0, 0].item()
        world.step(actions(NULL))
        assert world.headings[0, 0].item() == pytest.approx(h, abs=1e-12)


def test_coasting(open_world):
    world = open_world([[100.0, 2000.0]])
    x_displacements(world, actions(PUSH), 100)  # top speed
    coast = x_displacements(world, actions(NULL), 300)
    for a, b in zip(coast[:10], coast[1:11]):
        assert b / a == pytest.approx(0.9, rel=0.01)
    assert sum(coast) == pytest.approx(86.8, rel=0.01)


def test_wall_to_wall_in_47_steps():
    env = LandmarksEnv("landmarks3", num_envs=1, n_agents=1, seed=0)
    env.place([[21.0, 200.0]], headings=[0.0])  # touching the left wall, facing right
    start = env.world.positions[0, 0, 0].item()
    travelled = []
    for _ in range(48):
        env.world.step(actions(PUSH))
        travelled.append(env.world.positions[0, 0, 0].item() - start)
    assert travelled[45] < 357 <= travelled[46]


def test_head_on_split(open_world):
    world = open_world([[100.0, 2000.0], [200.0, 2000.0]])
    for t in range(60):
        world.step(actions(PUSH if t < 8 else NULL, NULL))
        v = world.velocities[0, :, 0]
        if v[1] > 0:
            break
    share = v / v.sum()
    assert share[0].item() == pytest.approx(0.375, rel=0.01)
    assert share[1].item() == pytest.approx(0.625, rel=0.01)
