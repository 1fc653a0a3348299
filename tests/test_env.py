"""LandmarksEnv: touches, spawn rules, seeding, partial resets, time limit, bad input."""

import pytest
import torch
from torchrl.envs.utils import step_mdp

from torchrl_decimsap import LandmarksEnv, Landmark, Layout
from torchrl_decimsap.envs.geometry import box_gaps
from torchrl_decimsap.envs.layouts import AGENT_RADIUS, SPAWN_RANGE, TOUCH_MARGIN
from torchrl_decimsap.envs.world import encode_action


def test_touches_at_any_substep_match_geometry():
    """Record every sub-step's positions and compare the env's touches with gaps <= 2.5 px at any of them."""
    env = LandmarksEnv("landmarks6", num_envs=8, seed=3)
    world = env.world
    substeps, original = [], world.space.step

    def recording_step(dt):
        original(dt)
        substeps.append(torch.tensor([list(b.position) for b in world._bodies], dtype=torch.float64))

    world.space.step = recording_step
    env.reset()
    g = torch.Generator().manual_seed(0)
    offsets = world._offset_xy.expand(-1, 2, -1).reshape(-1, 2)
    n_touch = 0
    for _ in range(400):
        force = torch.where(torch.rand(8, 2, generator=g) < 0.8, 1, 0)  # mostly forward, so walls get hit
        turn = torch.randint(-1, 2, (8, 2), generator=g)
        td = env.reset() if _ % 150 == 0 else None
        substeps.clear()
        touches = world.step(encode_action(force, turn))
        pos = torch.stack(substeps) - offsets  # [10, B*N, 2]
        gaps = box_gaps(pos, world.boxes[4:]) - AGENT_RADIUS  # [10, B*N, L]
        expected = (gaps <= TOUCH_MARGIN).any(0).reshape(8, 2, -1)
        assert torch.equal(touches, expected)
        n_touch += int(expected.sum())
    assert n_touch > 50  # the comparison saw many touches


def test_spawn_rules():
    env = LandmarksEnv("landmarks3", num_envs=512, seed=0)
    td = env.reset()
    pos = td["agents", "position"].double()
    lo, hi = SPAWN_RANGE
    assert (pos >= lo).all() and (pos <= hi).all()
    assert ((pos[:, 0] - pos[:, 1]).norm(dim=-1) >= 2 * AGENT_RADIUS).all()
    assert (box_gaps(pos, env.world.boxes[4:]) - AGENT_RADIUS > TOUCH_MARGIN).all()
    heading = td["agents", "heading"]
    assert heading.min() < -3.0 and heading.max() > 3.0
    assert not td["agents", "touches"].any()


def test_crowded_custom_layout_still_spawns_validly():
    layout = Layout("pillar", (Landmark((200, 200), (200, 200), (255, 0, 0)),), max_steps=50)
    env = LandmarksEnv(layout, num_envs=64, n_agents=3, seed=0)
    pos = env.reset()["agents", "position"].double()
    assert (box_gaps(pos, env.world.boxes[4:]) - AGENT_RADIUS > TOUCH_MARGIN).all()


def rollout(env, steps, seed):
    torch.manual_seed(seed)
    return env.rollout(steps, break_when_any_done=False)


def test_same_seed_same_trajectories():
    a = rollout(LandmarksEnv("landmarks6", num_envs=4, seed=7, max_steps=30), 70, seed=1)
    b = rollout(LandmarksEnv("landmarks6", num_envs=4, seed=7, max_steps=30), 70, seed=1)
    c = rollout(LandmarksEnv("landmarks6", num_envs=4, seed=8, max_steps=30), 70, seed=1)
    assert torch.equal(a["next", "agents", "observation"], b["next", "agents", "observation"])
    assert torch.equal(a["next", "agents", "touches"], b["next", "agents", "touches"])
    assert not torch.equal(a["agents", "observation"][:, 0], c["agents", "observation"][:, 0])


def test_set_seed_restarts_the_spawn_sequence():
    env = LandmarksEnv("landmarks3", num_envs=2)
    env.set_seed(5)
    first = env.reset()["agents", "position"]
    env.set_seed(5)
    assert torch.equal(env.reset()["agents", "position"], first)


def test_partial_reset_leaves_the_other_worlds_alone():
    a = LandmarksEnv("landmarks3", num_envs=3, seed=0)
    b = LandmarksEnv("landmarks3", num_envs=3, seed=0)
    ta, tb = a.reset(), b.reset()
    g = torch.Generator().manual_seed(0)
    for t in range(60):
        act = torch.randint(9, (3, 2), generator=g)
        ta["agents", "action"], tb["agents", "action"] = act, act.clone()
        ta, tb = step_mdp(a.step(ta)), step_mdp(b.step(tb))
        if t == 20:
            ta["_reset"] = torch.tensor([[True], [False], [False]])
            before = ta["agents", "position"].clone()
            ta = a.reset(ta)
            assert not torch.equal(ta["agents", "position"][0], before[0])
            assert torch.equal(ta["agents", "position"][1:], before[1:])
            assert a._steps.tolist() == [0, 21, 21]
    assert torch.equal(ta["agents", "observation"][1:], tb["agents", "observation"][1:])
    assert not torch.equal(ta["agents", "observation"][0], tb["agents", "observation"][0])


def test_time_limit_is_configurable():
    env = LandmarksEnv("landmarks6", num_envs=2, max_steps=7, seed=0)
    assert LandmarksEnv("landmarks6").max_steps == 500 and LandmarksEnv("landmarks3").max_steps == 250
    td = rollout(env, 7, seed=0)
    assert td["next", "truncated"][:, -1].all() and not td["next", "truncated"][:, :-1].any()


def test_placement_and_its_errors():
    env = LandmarksEnv("landmarks3", num_envs=2, seed=0)
    td = env.place([[100.0, 100.0], [200.0, 200.0]], headings=[0.5, -0.5])
    assert td["agents", "position"][1].tolist() == [[100.0, 100.0], [200.0, 200.0]]
    assert td["agents", "heading"][0, :, 0].tolist() == pytest.approx([0.5, -0.5])
    td = env.place([[300.0, 300.0], [100.0, 300.0]], env_ids=[1])
    assert td["agents", "position"][0].tolist() == [[100.0, 100.0], [200.0, 200.0]]
    assert td["agents", "position"][1].tolist() == [[300.0, 300.0], [100.0, 300.0]]
    with pytest.raises(ValueError, match=r"outside the room: centres must lie in \[21.0, 379.0\]"):
        env.place([[10.0, 100.0], [200.0, 200.0]])
    with pytest.raises(ValueError, match="overlap: centres must be at least 32.0 apart"):
        env.place([[100.0, 100.0], [110.0, 100.0]])
    with pytest.raises(ValueError, match="overlaps landmark 0"):
        env.place([[40.0, 350.0], [200.0, 200.0]])
    with pytest.raises(ValueError, match=r"positions must have shape \[n_agents=2, 2\] or \[num_envs=2, n_agents=2, 2\], got \[1, 1, 2\]"):
        env.place([[[1.0, 2.0]]])


def test_bad_construction():
    with pytest.raises(ValueError, match="unknown layout 'landmarks4'; known layouts: .*'landmarks3', 'landmarks6'"):
        LandmarksEnv("landmarks4")
    with pytest.raises(ValueError, match="n_agents must be an integer >= 1, got 0"):
        LandmarksEnv("landmarks3", n_agents=0)
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1"):
        LandmarksEnv("landmarks3", num_envs=0)
    with pytest.raises(ValueError, match="landmarks 0 .* and 1 .* overlap"):
        Layout("bad", (Landmark((100, 100), (50, 50)), Landmark((120, 120), (50, 50))))


def test_one_agent_and_many_agents():
    for n in (1, 4):
        env = LandmarksEnv("landmarks6", num_envs=2, n_agents=n, seed=0)
        td = rollout(env, 5, seed=0)
        assert td["next", "agents", "observation"].shape == (2, 5, n, 2 * (4 + 6 + n - 1))
