"""Many worlds per process (worlds split over several pymunk spaces) and envs that can be copied and pickled."""

import copy
import pickle
import time

import pytest
import torch
from tensordict import TensorDict
from torchrl.envs import ParallelEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs

from conftest import AT_LANDMARK3, FREE3
from torchrl_decimsap.envs.world_state import save_state
from torchrl_decimsap import GoalConditioning, LandmarksEnv
from torchrl_decimsap.envs import world as world_module
from torchrl_decimsap.envs.layouts import get_layout
from torchrl_decimsap.envs.world import CHUNK_WORLDS, NULL_ACTION, LandmarksWorld

LAYOUT = get_layout("landmarks3")
BIG, STEPS = 4096, 30
B_COPY = 64


def forward_biased(gen, shape):
    """Random actions, mostly full-forward, so that agents hit walls, landmarks and each other."""
    return torch.where(torch.rand(shape, generator=gen) < 0.6, 7, torch.randint(9, shape, generator=gen))


def world_state(world):
    return world.positions.clone(), world.headings.clone(), world.velocities.clone()


# ------------------------------------------------------------------------------------------ many worlds
@pytest.fixture(scope="module")
def big_run():
    """4,096 worlds from random spawns, 30 steps of random actions: build time, and the trajectories."""
    tick = time.perf_counter()
    world = LandmarksWorld(LAYOUT, BIG, 2)
    build_s = time.perf_counter() - tick
    gen = torch.Generator().manual_seed(0)
    pos, head = world.sample_spawn(BIG, gen)
    world.reset(torch.arange(BIG), pos, head)
    actions = forward_biased(gen, (STEPS, BIG, 2))
    trajectory, step_s = [], []
    for t in range(STEPS):
        tick = time.perf_counter()
        touches = world.step(actions[t])
        step_s.append(time.perf_counter() - tick)
        trajectory.append((*world_state(world), touches))
    return dict(world=world, build_s=build_s, step_s=step_s, pos=pos, head=head, actions=actions,
                trajectory=trajectory)


def test_4096_worlds_build_and_step_in_linear_time(big_run):
    """One space for all worlds made building 4,096 worlds take 15 s and a step 555 ms (quadratic broad phase)."""
    world = big_run["world"]
    assert len(world.spaces) == BIG // CHUNK_WORLDS
    assert all(len(space.bodies) == CHUNK_WORLDS * 2 for space in world.spaces)
    assert big_run["build_s"] < 6.0  # about 0.5 s here; 15 s before
    assert sorted(big_run["step_s"])[STEPS // 2] < 0.15  # about 15 ms here; 555 ms before
    assert sum(int(touches.sum()) for *_, touches in big_run["trajectory"]) > 1000  # the runs below see touches


@pytest.mark.parametrize("k", [0, 1, 127, 128, 255, 256, 2047, BIG - 1])
def test_world_k_of_4096_steps_exactly_like_it_does_among_few(big_run, k):
    """World k, at slot i = k % CHUNK_WORLDS of its space, gives bit for bit what it gives at slot i of a world of
    i + 1 worlds whose other worlds do something else (for i = 0: the world alone). Different slots differ only
    by the rounding of their x shift (i * 1000 px)."""
    i = k % CHUNK_WORLDS
    gen = torch.Generator().manual_seed(100 + k)
    few = LandmarksWorld(LAYOUT, i + 1, 2)
    pos, head = few.sample_spawn(i + 1, gen)
    pos[i], head[i] = big_run["pos"][k], big_run["head"][k]
    few.reset(torch.arange(i + 1), pos, head)
    for t in range(STEPS):
        act = forward_biased(gen, (i + 1, 2))
        act[i] = big_run["actions"][t, k]
        touches = few.step(act)
        for got, want in zip((*world_state(few), touches), big_run["trajectory"][t]):
            assert torch.equal(got[i], want[k]), f"world {k} differs at step {t}"


def test_chunk_boundaries_do_not_leak():
    """Worlds 255 and 256 (the last of one space, the first of the next) and every other pair of neighbours only
    see their own landmarks; every agent reads back its own pose."""
    B = 2 * CHUNK_WORLDS + 4
    env = LandmarksEnv("landmarks3", num_envs=B, seed=0)
    assert len(env.world.spaces) == 3
    pos = torch.tensor(FREE3, dtype=torch.float64).expand(B, 2, 2).clone()
    pos[:, 1] = torch.tensor([200.0, 300.0])
    expected = torch.zeros(B, 2, 3, dtype=torch.bool)
    for b in range(0, B, 2):  # even worlds: agent 0 touches landmark (b // 2) % 3; odd worlds: nobody touches
        k = (b // 2) % 3
        pos[b, 0] = torch.tensor(AT_LANDMARK3[k])
        expected[b, 0, k] = True
    heading = torch.linspace(-3, 3, B * 2, dtype=torch.float64).reshape(B, 2)
    env.place(pos, headings=heading)
    for _ in range(3):
        td = env.step(TensorDict({"agents": {"action": torch.full((B, 2), NULL_ACTION)}}, batch_size=[B]))
        assert torch.equal(td["next", "agents", "touches"], expected)
        assert torch.equal(env.world.positions, pos) and torch.equal(env.world.headings, heading)
    assert expected[255].sum() == 0 and expected[256, 0, 2]  # the boundary pair: 255 quiet, 256 on landmark 2


# -------------------------------------------------------------------------------------------- pickling
def mid_episode(monkeypatch, transformed=False):
    """64 worlds over 3 spaces (chunks of 24), in mid-episode: random steps, episodes ended by the time limit and
    auto-reset, a partial reset by mask, and world 5 placed so that agent 0 rests on landmark 0 (a contact that
    lasts across the copy) while agent 1 is pushed into a wall."""
    monkeypatch.setattr(world_module, "CHUNK_WORLDS", 24)
    env = LandmarksEnv("landmarks3", num_envs=B_COPY, seed=3, max_steps=40)
    if transformed:
        env = TransformedEnv(env, GoalConditioning(goals=["011", "011"], seed=4))  # world 5 will not achieve it
    gen = torch.Generator().manual_seed(5)
    td = env.reset()
    base = env.base_env if transformed else env
    for t in range(75):
        if t == 60:  # a partial reset by mask
            td["_reset"] = (torch.arange(B_COPY) % 3 == 1).unsqueeze(-1)
            td = env.reset(td)
        if t == 70:  # world 5 placed by hand: a partial reset of the env (the goals, if any, stay as they were);
            # the next step only reads the actions from `td`
            base.place([AT_LANDMARK3[0], (200.0, 360.0)], headings=[0.0, 1.5708], env_ids=[5])
        act = forward_biased(gen, (B_COPY, 2))
        if t >= 70:
            act[5] = torch.tensor([NULL_ACTION, 7])  # agent 0 rests on landmark 0, agent 1 pushes into the wall
        td["agents", "action"] = act
        _, td = env.step_and_maybe_reset(td)
    world = base.world
    assert len(world.spaces) == 3
    assert world._in_contact[10, 0] > 0  # world 5, agent 0, landmark 0: in contact right now
    assert sum(len(s["arbiters"]) for s in save_state(world)["spaces"]) > 0  # solid contacts to carry over
    return env, td, gen


def run_both(a, b, td_a, td_b, gen, steps=20, scripted=True):
    """Step two envs with the same actions; every output must be equal. ``scripted``: in world 5 (as left by
    :func:`mid_episode`), agent 0 stays on landmark 0 for 3 steps, then leaves it (a copy that lost the contact
    state would report a touch forever or never)."""
    left = False
    for t in range(steps):
        act = forward_biased(gen, (B_COPY, 2))
        if scripted:
            act[5] = torch.tensor([NULL_ACTION if t < 3 else 7, 7])
        td_a["agents", "action"], td_b["agents", "action"] = act, act.clone()
        out_a, td_a = a.step_and_maybe_reset(td_a)
        out_b, td_b = b.step_and_maybe_reset(td_b)
        for key in out_a.keys(True, True):
            assert torch.equal(out_a[key], out_b[key]), f"{key} differs at step {t}"
        wa = (a.base_env if isinstance(a, TransformedEnv) else a).world
        wb = (b.base_env if isinstance(b, TransformedEnv) else b).world
        assert all(torch.equal(x, y) for x, y in zip(world_state(wa), world_state(wb)))
        if scripted and t < 3:
            assert out_a["next", "agents", "touches"][5, 0, 0]  # the lasting contact is still reported
        left |= not out_a["next", "agents", "touches"][5, 0, 0]
    assert left or not scripted
    return td_a, td_b


@pytest.mark.parametrize("how", ["deepcopy", "pickle"])
def test_copy_continues_exactly_like_the_original(monkeypatch, how):
    env, td, gen = mid_episode(monkeypatch)
    other = copy.deepcopy(env) if how == "deepcopy" else pickle.loads(pickle.dumps(env))
    assert other.world is not env.world and other._rng is not env._rng
    run_both(env, other, td, td.clone(), gen)
    # ... resets included: both draw the same spawns from their (copied) generators
    assert torch.equal(env.reset()["agents", "position"], other.reset()["agents", "position"])


def test_cached_contacts_and_clock_round_trip(monkeypatch):
    """The solver's warm start (cached solid contacts with their accumulated impulses, the space's stamp and
    last time step) comes back exactly, in the copy and in the re-seated original."""
    env, _, _ = mid_episode(monkeypatch)
    saved = save_state(env.world)
    other = pickle.loads(pickle.dumps(env))
    for world in (other.world, env.world):
        again = save_state(world)
        for a, b in zip(saved["spaces"], again["spaces"]):
            assert sorted(a["arbiters"]) == sorted(b["arbiters"])
            assert {**a, "arbiters": None} == {**b, "arbiters": None}
        assert (again["bodies"] == saved["bodies"]).all()


def test_copy_is_independent(monkeypatch):
    env, td, gen = mid_episode(monkeypatch)
    first, second = copy.deepcopy(env), copy.deepcopy(env)
    before = (*world_state(env.world), env._steps.clone(), env.world._in_contact.copy())
    td_first = td.clone()
    for _ in range(10):
        td_first["agents", "action"] = torch.full((B_COPY, 2), 7)
        _, td_first = first.step_and_maybe_reset(td_first)
    after = (*world_state(env.world), env._steps.clone())
    assert all(torch.equal(x, y) for x, y in zip(before[:4], after))
    assert (env.world._in_contact == before[4]).all()
    assert not torch.equal(first.world.positions, env.world.positions)
    run_both(env, second, td, td.clone(), gen)  # stepping `first` changed nothing the original will do


def test_goal_conditioned_stack_copies_and_pickles(monkeypatch):
    env, td, gen = mid_episode(monkeypatch, transformed=True)
    other = copy.deepcopy(env)
    td, _ = run_both(env, other, td, td.clone(), gen)
    again = pickle.loads(pickle.dumps(env))  # a second copy, later in the episode
    run_both(env, again, td, td.clone(), gen, steps=5, scripted=False)


def test_copies_pass_check_env_specs(monkeypatch):
    env, _, _ = mid_episode(monkeypatch)
    check_env_specs(copy.deepcopy(env))
    check_env_specs(pickle.loads(pickle.dumps(env)))


def test_saved_state_of_another_version_is_refused():
    world = LandmarksWorld(LAYOUT, 2, 2)
    state = world.__getstate__()
    state["version"] = 0
    with pytest.raises(ValueError, match="state version 0"):
        LandmarksWorld.__new__(LandmarksWorld).__setstate__(state)


@pytest.mark.filterwarnings("ignore:A lambda function was passed to ParallelEnv")
def test_parallel_env_from_a_constructor():
    env = ParallelEnv(2, lambda: LandmarksEnv("landmarks3", num_envs=4))
    try:
        td = env.rollout(5, break_when_any_done=False)
    finally:
        env.close()
    assert td["next", "agents", "observation"].shape == (2, 4, 5, 2, 16)
    assert torch.isfinite(td["next", "agents", "observation"]).all()
