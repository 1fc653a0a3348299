"""SPEC 2 "Episodes" and SPEC 3 rewards through the TorchRL stack: LandmarksEnv + GoalConditioning."""

import pytest
import torch
from torchrl.envs import TransformedEnv
from torchrl.envs.utils import check_env_specs, step_mdp

from torchrl_decimsap import GoalConditioning, LandmarksEnv
from torchrl_decimsap.envs import NULL_ACTION, encode_action

from conftest import AT_LANDMARK3, FREE3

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
