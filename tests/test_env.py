"""LandmarksEnv: touches, spawn rules, seeding, partial resets, time limit, bad input."""

import pytest
import torch
from torchrl.envs.utils import step_mdp

from torchrl_decimsap import LandmarksEnv, Landmark, Layout
from torchrl_decimsap.envs.geometry import box_gaps
from torchrl_decimsap.envs.layouts import AGENT_RADIUS, SPAWN_RANGE, TOUCH_MARGIN
from torchrl_decimsap.envs import world as world_module
from torchrl_decimsap.envs.world import encode_action


@pytest.mark.parametrize("chunk_size", [None, 3])
def test_touches_at_any_substep_match_geometry(monkeypatch, chunk_size):
    """Record every sub-step's positions and compare the env's touches with gaps <= 2.5 px at any of them.

    With ``chunk_size=3`` the 8 worlds live in 3 pymunk spaces (3 + 3 + 2 worlds)."""
    if chunk_size is not None:
        monkeypatch.setattr(world_module, "CHUNK_WORLDS", chunk_size)
    env = LandmarksEnv("landmarks6", num_envs=8, seed=3)
    world = env.world
    assert len(world.spaces) == (1 if chunk_size is None else 3)
    substeps = {}  # chunk -> the positions of its agents after each of its sub-steps

    def recorder(c, original):
        bodies = world._bodies[world._chunks[c].start * 2:world._chunks[c].stop * 2]

        def recording_step(dt):
            original(dt)
            substeps.setdefault(c, []).append(torch.tensor([list(b.position) for b in bodies], dtype=torch.float64))

        return recording_step

    for c, space in enumerate(world.spaces):
        space.step = recorder(c, space.step)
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
        pos = torch.cat([torch.stack(substeps[c]) for c in sorted(substeps)], 1) - offsets  # [10, B*N, 2]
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


# ------------------------------------------------------------------------------------------ bad input at step
def _state(env):
    return env.world.positions.clone(), env.world.headings.clone(), env._steps.clone()


def _assert_unchanged(env, before):
    after = _state(env)
    assert all(torch.equal(a, b) for a, b in zip(before, after))


@pytest.mark.parametrize("value", [9, -1, 100])
def test_out_of_range_actions_are_refused_before_any_physics(value):
    env = LandmarksEnv("landmarks3", num_envs=3, seed=0)
    td = env.reset()
    td = step_mdp(env.step(td.set(("agents", "action"), torch.full((3, 2), 7))))  # moving, so physics would show
    before = _state(env)
    action = torch.full((3, 2), 4)
    action[1, 0] = value
    action[2, 1] = value
    td["agents", "action"] = action
    with pytest.raises(ValueError, match=rf"action {value} of agent 0 in world 1 is out of range \(2 bad of 6\): "
                                         r"actions must be integers in 0\.\.8"):
        env.step(td)
    _assert_unchanged(env, before)


def test_out_of_range_action_is_refused_through_goal_conditioning():
    from torchrl.envs import TransformedEnv

    from torchrl_decimsap import GoalConditioning

    env = TransformedEnv(LandmarksEnv("landmarks3", num_envs=2, seed=0), GoalConditioning(seed=0))
    td = env.reset()
    before = _state(env.base_env)
    td["agents", "action"] = torch.tensor([[4, 4], [4, 9]])
    with pytest.raises(ValueError, match="action 9 of agent 1 in world 1 is out of range"):
        env.step(td)
    _assert_unchanged(env.base_env, before)


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64, torch.bool])
def test_float_and_bool_actions_are_refused(dtype):
    env = LandmarksEnv("landmarks3", num_envs=2, seed=0)
    td = env.reset()
    before = _state(env)
    td["agents", "action"] = torch.ones(2, 2, dtype=dtype)
    with pytest.raises(ValueError, match=rf"action must hold integer categorical indices in 0\.\.8, got dtype {dtype}"):
        env.step(td)
    _assert_unchanged(env, before)


def test_wrong_shape_actions_are_refused():
    from tensordict import TensorDict

    env = LandmarksEnv("landmarks3", num_envs=2, seed=0)
    td = env.reset()
    before = _state(env)
    td["agents", "action"] = torch.nn.functional.one_hot(torch.full((2, 2), 4), 9).float()
    with pytest.raises(ValueError, match=r"action must have shape \[num_envs=2, n_agents=2\] or \[2, 2, 1\], "
                                         r"got \[2, 2, 9\] \(one-hot actions are not accepted: pass action.argmax"):
        env.step(td)
    flat = TensorDict({"agents": {"action": torch.full((2, 4), 4)}}, batch_size=[2])  # B * N * 2 entries
    with pytest.raises(ValueError, match=r"action must have shape \[num_envs=2, n_agents=2\] or \[2, 2, 1\], "
                                         r"got \[2, 4\]$"):
        env.step(flat)
    _assert_unchanged(env, before)


def test_boundary_actions_and_integer_dtypes_are_accepted():
    """Actions 0 (back, turn left) and 8 (forward, turn right) work; [B, N, 1] and any integer dtype give the same
    step as [B, N] long."""
    start = [[100.0, 200.0], [300.0, 200.0]]
    action = torch.tensor([[0, 8], [8, 0]])
    outs = []
    for a in [action, action.unsqueeze(-1), action.to(torch.uint8), action.to(torch.int8)]:
        env = LandmarksEnv("landmarks3", num_envs=2, seed=0)
        td = env.place(start, headings=[0.0, 0.0])
        td["agents", "action"] = a
        outs.append(env.step(td))
    pos = [o["next", "agents", "position"] for o in outs]
    assert all(torch.equal(p, pos[0]) for p in pos[1:])
    dx = pos[0][..., 0] - torch.tensor(start)[:, 0]
    assert (dx[[0, 1], [0, 1]] < 0).all() and (dx[[0, 1], [1, 0]] > 0).all()  # 0 backs off, 8 pushes forward
    heading = outs[0]["next", "agents", "heading"][..., 0]
    assert (heading[[0, 1], [0, 1]] < 0).all() and (heading[[0, 1], [1, 0]] > 0).all()  # 0 turns -, 8 turns +


# ------------------------------------------------------------------------------------ bad input at placement
def test_non_finite_placement_is_refused():
    env = LandmarksEnv("landmarks3", num_envs=2, seed=0)
    env.place([[100.0, 100.0], [200.0, 200.0]])
    before = _state(env)
    nan, inf = float("nan"), float("inf")
    with pytest.raises(ValueError, match=r"agent 1 of world 0 at \[nan, 100.0\] has a non-finite position: "
                                         r"coordinates must be finite numbers"):
        env.place([[100.0, 100.0], [nan, 100.0]])
    with pytest.raises(ValueError, match=r"agent 0 of world 0 at \[inf, 100.0\] has a non-finite position"):
        env.place([[inf, 100.0], [200.0, 200.0]])
    with pytest.raises(ValueError, match=r"agent 0 of world 0 has a non-finite heading inf: "
                                         r"headings must be finite \(radians\)"):
        env.place([[100.0, 100.0], [200.0, 200.0]], headings=[inf, 0.0])
    with pytest.raises(ValueError, match=r"agent 1 of world 1 has a non-finite heading nan"):
        env.place([[100.0, 100.0], [200.0, 200.0]], headings=[[0.0, 0.0], [0.0, nan]])
    _assert_unchanged(env, before)


def test_non_finite_reset_keys_are_refused():
    env = LandmarksEnv("landmarks3", num_envs=3, seed=0)
    td = env.reset()
    before = _state(env)
    pos = torch.tensor([[100.0, 100.0], [200.0, 200.0]]).expand(3, 2, 2).clone()
    pos[2, 0, 1] = float("nan")
    td["agents", "spawn_position"] = pos
    td["_reset"] = torch.tensor([[False], [True], [True]])
    with pytest.raises(ValueError, match=r"agent 0 of world 2 at \[100.0, nan\] has a non-finite position"):
        env.reset(td.clone())
    td["agents", "spawn_position"][2, 0, 1] = 100.0
    td["agents", "spawn_heading"] = torch.tensor([[0.0, 0.0], [0.0, float("-inf")], [0.0, 0.0]])
    with pytest.raises(ValueError, match=r"agent 1 of world 1 has a non-finite heading -inf"):
        env.reset(td.clone())
    td["agents", "spawn_heading"] = torch.zeros(3, 2, 2)
    with pytest.raises(ValueError, match=r"spawn_heading must have shape \[num_envs=3, n_agents=2\] or \[3, 2, 1\], "
                                         r"got \(3, 2, 2\)"):
        env.reset(td.clone())
    _assert_unchanged(env, before)
    td["agents", "spawn_heading"] = torch.zeros(3, 2, 1)
    td["agents", "spawn_position"][0] = float("nan")  # world 0 is not reset: its row is not used
    out = env.reset(td)
    assert out["agents", "position"][1:].tolist() == [[[100.0, 100.0], [200.0, 200.0]]] * 2
