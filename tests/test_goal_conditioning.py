"""SPEC 2 "Episodes" and SPEC 3 rewards through the TorchRL stack: LandmarksEnv + GoalConditioning; TorchRL's
conventions for per-agent ends (done spec, mask) and seeding (goal_conditioning's module docstring)."""

import pytest
import torch
from torchrl._utils import seed_generator
from torchrl.collectors import Collector
from torchrl.envs import ParallelEnv, TransformedEnv
from torchrl.envs.utils import check_env_specs, step_mdp

from torchrl_decimsap import GoalConditioning, LandmarksEnv, goal_env
from torchrl_decimsap.envs import NULL_ACTION, encode_action
from torchrl_decimsap.seeding import stream_seed

from conftest import AT_LANDMARK3, FREE3
from scripted import FixedActions, pin_spawn

PUSH = encode_action(1, 0)


def make(goals, positions, headings=None, beta=2.0, num_envs=1, **env_kwargs):
    env = TransformedEnv(
        LandmarksEnv("landmarks3", num_envs=num_envs, seed=0, **env_kwargs),
        GoalConditioning(beta=beta, goals=goals, seed=0),
    )
    td = env.base_env.place(positions, headings=headings)
    td = env.transform._reset(None, td)
    return env, td


def step(env, td, *agent_actions):
    td = td.clone()
    td["agents", "action"] = torch.tensor([agent_actions]).expand(env.batch_size[0], -1)
    out = env.step(td)
    return out["next"], step_mdp(out)


def test_cooperative_goal_pays_one_to_both_and_ends_the_episode():
    env, td = make(["110", "110"], [AT_LANDMARK3[0], AT_LANDMARK3[1]])
    nxt, _ = step(env, td, NULL_ACTION, NULL_ACTION)
    assert nxt["agents", "reward"].squeeze(-1).tolist() == [[1.0, 1.0]]
    assert nxt["agents", "terminated"].all() and nxt["terminated"].all() and nxt["done"].all()
    assert not nxt["truncated"].any()


def test_cooperative_goal_needs_the_other_landmark():
    env, td = make(["110", "110"], [AT_LANDMARK3[0], FREE3])
    nxt, _ = step(env, td, NULL_ACTION, NULL_ACTION)
    assert nxt["agents", "reward"].sum() == 0 and not nxt["done"].any()


@pytest.mark.parametrize("beta", [2.0, 4.0])
def test_individual_goal_pays_one_over_beta_to_its_agent_only(beta):
    env, td = make(["100", "001"], [AT_LANDMARK3[0], FREE3], beta=beta)
    nxt, _ = step(env, td, NULL_ACTION, NULL_ACTION)
    assert nxt["agents", "reward"].squeeze(-1).tolist() == [[1 / beta, 0.0]]
    assert nxt["agents", "terminated"].squeeze(-1).tolist() == [[True, False]]
    assert not nxt["terminated"].any()


def test_individual_goal_achieved_by_the_other_agent():
    env, td = make(["010", "001"], [FREE3, AT_LANDMARK3[1]])
    nxt, _ = step(env, td, NULL_ACTION, NULL_ACTION)
    assert nxt["agents", "reward"].squeeze(-1).tolist() == [[0.5, 0.0]]


def test_one_reward_per_agent_and_finished_agents_do_not_move():
    env, td = make(["100", "001"], [AT_LANDMARK3[0], FREE3], headings=[0.0, 0.0])
    total = torch.zeros(2)
    for t in range(20):  # agent 0 finishes on the first step, then pushes in vain
        nxt, td = step(env, td, NULL_ACTION if t == 0 else PUSH, PUSH)
        total += nxt["agents", "reward"][0, :, 0]
    assert total.tolist() == [0.5, 0.0]
    assert nxt["agents", "episode_reward"][0, :, 0].tolist() == [0.5, 0.0]
    pos = env.base_env.world.positions[0]
    assert pos[0].tolist() == pytest.approx(list(AT_LANDMARK3[0]))  # its pushes were nulled
    assert pos[1, 0].item() > FREE3[0] + 50  # the other agent drove on


def test_finished_agent_still_counts_as_touching():
    # agent 0 finishes "100" on step 1 and stays on landmark 0; agent 1 drives up to landmark 1 later
    start1 = (200.0, 120.0)
    env, td = make(["100", "110"], [AT_LANDMARK3[0], start1], headings=[0.0, -3.14159265 / 2])
    rewards = []
    for _ in range(40):
        nxt, td = step(env, td, NULL_ACTION, PUSH)
        rewards.append(nxt["agents", "reward"][0, :, 0].tolist())
        if nxt["done"].all():
            break
    assert rewards[0] == [0.5, 0.0]
    assert rewards[-1] == [0.0, 1.0] and len(rewards) > 3
    assert nxt["terminated"].all()


def test_finished_agent_is_still_an_obstacle():
    env, td = make(["100", "001"], [AT_LANDMARK3[0], (120.0, 350.0)], headings=[0.0, 3.14159265])
    for _ in range(30):
        nxt, td = step(env, td, PUSH, PUSH)
    assert nxt["agents", "terminated"][0, :, 0].tolist() == [True, False]
    assert env.base_env.world.positions[0, 1, 0].item() > AT_LANDMARK3[0][0] + 31  # stopped by agent 0


def test_truncation_at_the_time_limit():
    env, td = make(["110", "110"], [FREE3, (100.0, 100.0)], max_steps=5)
    for t in range(5):
        nxt, td = step(env, td, NULL_ACTION, NULL_ACTION)
        assert nxt["truncated"].item() == (t == 4) and nxt["done"].item() == (t == 4)
    assert nxt["agents", "done"].all() and not nxt["agents", "terminated"].any()


def test_goal_is_appended_to_the_observation():
    env, td = make(["011", "100"], [FREE3, (100.0, 100.0)])
    assert td["agents", "observation"].shape == (1, 2, 19)
    assert td["agents", "observation"][0, :, 16:].tolist() == [[0, 1, 1], [1, 0, 0]]
    assert td["agents", "goal_index"].tolist() == [[5, 0]]


def test_both_goals_observation():
    env = TransformedEnv(LandmarksEnv("landmarks6", num_envs=2, seed=0),
                         GoalConditioning(goals=["100000", "000011"], observe_other_goals=True))
    td = env.reset()
    assert td["agents", "observation"].shape == (2, 2, 22 + 12)
    g = td["agents", "observation"][0, :, 22:]
    assert g[0].tolist() == [1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1]
    assert g[1].tolist() == [0, 0, 0, 0, 1, 1, 1, 0, 0, 0, 0, 0]
    check_env_specs(env, seed=0)


@pytest.mark.parametrize("layout", ["landmarks3", "landmarks6"])
def test_check_env_specs(layout):
    check_env_specs(LandmarksEnv(layout, num_envs=3, seed=0), seed=0)
    check_env_specs(TransformedEnv(LandmarksEnv(layout, num_envs=3, seed=0), GoalConditioning(seed=0)), seed=0)


def test_uniform_goals_cover_the_goal_set_and_partial_resets_keep_other_goals():
    env = TransformedEnv(LandmarksEnv("landmarks3", num_envs=64, seed=0), GoalConditioning(goal_set="cooperative", seed=0))
    td = env.reset()
    goals = td["agents", "goal_index"]
    assert set(goals.flatten().tolist()) == {0, 1, 2}  # indices into the cooperative set
    mask = torch.zeros(64, 1, dtype=torch.bool)
    mask[:32] = True
    td.set("_reset", mask)
    new = env.reset(td)["agents", "goal_index"]
    assert torch.equal(new[32:], goals[32:])
    assert not torch.equal(new[:32], goals[:32])


def test_bad_goals():
    env = TransformedEnv(LandmarksEnv("landmarks3", num_envs=2, seed=0), GoalConditioning(goal_set="cooperative"))
    env.reset()
    with pytest.raises(ValueError, match="'100' is not in the 'cooperative' goal set"):
        env.transform.set_goals(["100", "110"])
    with pytest.raises(ValueError, match=r"shape \[n_agents=2\] or \[num_envs=2, n_agents=2\]"):
        env.transform.set_goals(["110", "110", "011"])
    with pytest.raises(ValueError, match="beta must be > 0"):
        GoalConditioning(beta=-1.0)


# ------------------------------------------------------------------- per-agent ends, TorchRL's conventions
EARLY_ENDS = [AT_LANDMARK3[0], AT_LANDMARK3[2]]
"""Spawns touching landmarks 0 and 2 (pin_spawn): goals 100, 001 and 101 end on step 0, the others run on."""

STACKS = {
    "conditioning": lambda seed=0, **kw: TransformedEnv(LandmarksEnv("landmarks3", seed=seed, **kw),
                                                         GoalConditioning(seed=seed)),
    "gcg": lambda seed=0, **kw: goal_env(LandmarksEnv("landmarks3", seed=seed, **kw), "gcg", seed=seed),
    "both_goals": lambda seed=0, **kw: goal_env(LandmarksEnv("landmarks3", seed=seed, **kw), "both_goals", seed=seed),
}
AGENT_ENDS = {("agents", "done"), ("agents", "terminated"), ("agents", "truncated")}


@pytest.mark.parametrize("stack", STACKS)
def test_per_agent_ends_are_done_entries_and_the_mask_an_observation(stack):
    env = STACKS[stack](num_envs=3, max_steps=20)
    assert set(env.done_keys) == {"done", "terminated", "truncated"} | AGENT_ENDS
    assert all(env.full_done_spec[k].shape == (3, 2, 1) for k in AGENT_ENDS)
    mask = env.observation_spec["agents", "mask"]
    assert mask.shape == (3, 2) and mask.dtype == torch.bool
    assert not AGENT_ENDS & set(env.observation_spec.keys(True))
    check_env_specs(env, seed=0)


def test_an_agents_last_step_is_live_and_its_done_stays_with_the_mask_off():
    env, td = make(["100", "001"], [AT_LANDMARK3[0], FREE3], max_steps=4)
    assert td["agents", "mask"].tolist() == [[True, True]] and not td["agents", "done"].any()
    for t in range(4):
        live = td["agents", "mask"].tolist()
        nxt, td = step(env, td, NULL_ACTION, NULL_ACTION)
        assert live == [[t == 0, True]]  # agent 0 acts on step 0, when it achieves its goal and is paid
        assert nxt["agents", "reward"].squeeze(-1).tolist() == [[0.5 if t == 0 else 0.0, 0.0]]
        assert nxt["agents", "terminated"].squeeze(-1).tolist() == [[True, False]]
        assert nxt["agents", "truncated"].squeeze(-1).tolist() == [[False, t == 3]]  # the time limit cuts agent 1
        assert nxt["agents", "done"].squeeze(-1).tolist() == [[True, t == 3]]
        assert torch.equal(nxt["agents", "mask"], ~nxt["agents", "done"].squeeze(-1))
        assert nxt["done"].item() == (t == 3)


@pytest.mark.parametrize("break_when_any_done", [False, True])
def test_rollouts_reset_a_world_on_its_root_done_only(break_when_any_done):
    # world 0: agent 0 ends at step 0, its world runs on to the time limit; world 1: both end at step 0
    env, td = make([["100", "001"], ["110", "110"]], [[AT_LANDMARK3[0], FREE3], [AT_LANDMARK3[0], AT_LANDMARK3[1]]],
                   num_envs=2, max_steps=5)
    out = env.rollout(5, FixedActions([[NULL_ACTION] * 2] * 2), tensordict=td, auto_reset=False,
                      break_when_any_done=break_when_any_done)
    if break_when_any_done:  # world 1's root done stops it, not agent 0's end in world 0
        assert out.batch_size == (2, 1)
        return
    assert out["step_count"][0].squeeze(-1).tolist() == [0, 1, 2, 3, 4]  # never reset
    assert out["agents", "mask"][0, :, 0].tolist() == [True, False, False, False, False]
    assert out["next", "agents", "done"][0, :, 0].all()
    assert out["step_count"][1, :2].squeeze(-1).tolist() == [0, 0]  # reset after its root done
    assert out["agents", "mask"][1, 1].all() and not out["agents", "done"][1, 1].any()


def test_a_collector_resets_worlds_on_their_root_done_only(monkeypatch):
    env = TransformedEnv(LandmarksEnv("landmarks3", num_envs=4, max_steps=5, seed=0),
                         GoalConditioning(goals=["100", "001"], seed=0))
    pin_spawn(monkeypatch, env, [AT_LANDMARK3[0], FREE3])  # agent 0 ends on step 0 of every episode
    collector = Collector(env, FixedActions([[NULL_ACTION] * 2] * 4), frames_per_batch=4 * 20, total_frames=4 * 20)
    batch = next(iter(collector))
    collector.shutdown()
    episode = lambda *x: torch.tensor(x * 4).expand(4, 20)  # noqa: E731  (per world, 4 episodes of 5 steps)
    assert torch.equal(batch["step_count"].squeeze(-1), episode(0, 1, 2, 3, 4))
    assert torch.equal(batch["agents", "mask"][..., 0], episode(True, False, False, False, False))
    assert batch["agents", "mask"][..., 1].all()
    assert torch.equal(batch["next", "agents", "truncated"][..., 1, 0], episode(False, False, False, False, True))
    assert not batch["next", "agents", "truncated"][..., 0, :].any()
    assert batch["next", "agents", "done"][..., 0, :].all()
    ends = batch["next", "agents", "done"] & batch["agents", "mask"].unsqueeze(-1)  # each agent's end, once
    assert batch["next", "agents", "episode_reward"][ends].tolist() == [0.5, 0.0] * 16


def test_partial_resets_keep_finished_agents_of_the_other_worlds(monkeypatch):
    env = TransformedEnv(LandmarksEnv("landmarks3", num_envs=32, max_steps=8, seed=0), GoalConditioning(seed=0))
    pin_spawn(monkeypatch, env, EARLY_ENDS)
    torch.manual_seed(0)
    out = env.rollout(40, break_when_any_done=False)
    done, mask, world_done = out["agents", "done"].squeeze(-1), out["agents", "mask"], out["next", "done"]
    assert torch.equal(mask, ~done)
    early = out["next", "agents", "done"].squeeze(-1) & mask & ~world_done  # an agent ends before its world
    assert early.sum() > 20
    restarted = torch.cat([torch.ones_like(world_done[:, :1]), world_done[:, :-1]], 1).squeeze(-1)
    assert torch.equal(out["step_count"].squeeze(-1) == 0, restarted)  # a world restarts after its root done only
    assert not done[restarted].any()  # ... and its agents with it


# ----------------------------------------------------------------------------------------------- seeding
def rollout(env, seed, steps=50):
    """Goals, positions and (gcg) messages of a random rollout after ``env.set_seed(seed)``."""
    env.set_seed(seed)
    torch.manual_seed(0)  # the random policy's draws
    agents = env.rollout(steps, break_when_any_done=False)["agents"]
    return [agents[k] for k in ("goal_index", "position", "message") if k in agents.keys()]


@pytest.mark.parametrize("stack", ["conditioning", "gcg"])
def test_set_seed_reaches_every_random_stream(stack):
    a = rollout(STACKS[stack](seed=0, num_envs=8, max_steps=10), 1)
    b = rollout(STACKS[stack](seed=5, num_envs=8, max_steps=10), 1)  # built with other seeds: set_seed decides
    c = rollout(STACKS[stack](seed=0, num_envs=8, max_steps=10), 2)
    assert len(a) == (3 if stack == "gcg" else 2)
    for x, y, z in zip(a, b, c):
        assert torch.equal(x, y) and not torch.equal(x, z)
    env = STACKS[stack](num_envs=8, max_steps=10)
    assert env.set_seed(1) == seed_generator(1) and env.set_seed(1, static_seed=True) == 1
    spawns = LandmarksEnv("landmarks3", num_envs=8, seed=stream_seed(1, "spawn")).reset()["agents", "position"]
    assert torch.equal(env.reset()["agents", "position"], spawns)  # derived from the seed by stream
    env.base_env.set_seed(1)  # the env alone: its spawns only, with the seed itself
    assert torch.equal(env.reset()["agents", "position"], LandmarksEnv("landmarks3", num_envs=8, seed=1).reset()[
        "agents", "position"])


def make_gcg_env():
    return goal_env(LandmarksEnv("landmarks3", num_envs=4, max_steps=10, seed=0), "gcg", seed=0)


def test_parallel_env_workers_get_their_own_seeds():
    env = ParallelEnv(2, make_gcg_env)
    try:
        env.set_seed(3)
        td = env.rollout(3, break_when_any_done=False)
        assert not torch.equal(td["agents", "goal_index"][0], td["agents", "goal_index"][1])
        assert not torch.equal(td["agents", "position"][0], td["agents", "position"][1])
    finally:
        env.close()


def test_a_wrong_shape_action_is_refused_clearly_through_the_stack():
    from torchrl.envs import TransformedEnv

    from torchrl_decimsap import GoalConditioning, LandmarksEnv

    env = TransformedEnv(LandmarksEnv("landmarks3", num_envs=2), GoalConditioning())
    td = env.reset()
    td["agents", "action"] = torch.zeros(2, 2, 9, dtype=torch.long)  # one-hot-shaped
    with pytest.raises(ValueError, match=r"has shape \(2, 2, 9\); expected one action index per agent"):
        env.step(td)
