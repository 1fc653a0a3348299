"""GoalCoordinator on the env stack: specs, alignment, partial resets, seeding, checkpoints, evaluation."""

import pytest
import torch
from torchrl.collectors import Collector
from torchrl.envs.utils import check_env_specs

from torchrl_decimsap import GoalCoordinator, GoalSpace, LandmarksEnv, goal_env
from torchrl_decimsap.measures import finished_episodes, training_measures

STRATEGIES = [("independent", {}), ("aligned", {"target_alignment": 0.5}), ("centralized", {}),
              ("both_goals", {}), ("gcg", {})]


def make(strategy="gcg", num_envs=8, max_steps=20, seed=0, layout="landmarks3", **kwargs):
    return goal_env(LandmarksEnv(layout, num_envs=num_envs, seed=seed, max_steps=max_steps), strategy, seed=seed,
                    **kwargs)


@pytest.mark.parametrize("strategy,kwargs", STRATEGIES)
def test_check_env_specs(strategy, kwargs):
    env = make(strategy, num_envs=3, **kwargs)
    check_env_specs(env, seed=0)
    td = env.reset()
    assert set(td["agents"].keys()) >= {"goal", "goal_index", "message", "is_leader", "observation"}
    assert td["agents", "observation"].shape[-1] == (22 if strategy == "both_goals" else 19)


def test_alignment_through_the_stack():
    for strategy, want in (("independent", 1 / 9), ("centralized", 1.0)):
        env = make(strategy, num_envs=64, max_steps=2)
        m = training_measures(env.rollout(200, break_when_any_done=False), env.transform[0].goal_space)
        assert m["train/episodes"] == 64 * 100
        assert m["train/alignment"] == pytest.approx(want, abs=0.02)


def test_gcg_roles_and_messages_are_per_world():
    td = make("gcg", num_envs=32).reset()
    assert td["agents", "is_leader"].sum(-1).eq(1).all()
    msg = td["agents", "message"]
    assert (msg == msg[:, :1]).all() and (msg >= 0).all() and (msg < 30).all()
    assert (make("independent").reset()["agents", "message"] == -1).all()


def test_partial_reset_leaves_other_worlds_alone():
    env = make("gcg", num_envs=16)
    td = env.reset()
    before = {k: td["agents", k].clone() for k in ("goal_index", "message", "is_leader")}
    mask = torch.zeros(16, 1, dtype=torch.bool)
    mask[::2] = True
    td["_reset"] = mask
    after = env.reset(td)
    for k, v in before.items():
        assert torch.equal(after["agents", k][1::2], v[1::2]), k
    assert not torch.equal(after["agents", "message"][::2], before["message"][::2])
    assert torch.equal(env.transform[1].episodes.goal_index, after["agents", "goal_index"])


def rollout(env, steps, seed=0):
    torch.manual_seed(seed)  # random actions: goals can end episodes early
    return env.rollout(steps, break_when_any_done=False)


def test_same_seed_same_goals():
    a = rollout(make("aligned", seed=3, target_alignment=0.5), 60)
    b = rollout(make("aligned", seed=3, target_alignment=0.5), 60)
    c = rollout(make("aligned", seed=4, target_alignment=0.5), 60)
    assert torch.equal(a["agents", "goal_index"], b["agents", "goal_index"])
    assert not torch.equal(a["agents", "goal_index"], c["agents", "goal_index"])


def test_state_dict_round_trip():
    env = make("gcg", sampler="learning_progress", sampler_kwargs={"window": 5})
    coord = env.transform[0]
    coord.strategy.matrices.uniform_(generator=torch.Generator().manual_seed(0))
    batch = rollout(env, 100)
    coord.update(batch)
    assert coord.sampler.counts.sum() == 2 * finished_episodes(batch).batch_size[0] >= 2 * 8 * 5
    state = coord.state_dict()
    fresh = make("gcg", sampler="learning_progress", sampler_kwargs={"window": 5}, seed=9).transform[0]
    fresh.load_state_dict(state)
    assert torch.equal(fresh.strategy.matrices, coord.strategy.matrices)
    assert torch.equal(fresh.sampler.history, coord.sampler.history)
    gen_a, gen_b = coord.strategy.assign(50, coord.sampler, coord._rng), fresh.strategy.assign(50, fresh.sampler, fresh._rng)
    assert torch.equal(gen_a.goal_index, gen_b.goal_index) and torch.equal(gen_a.message, gen_b.message)


def test_collector_batches_count_cut_episodes_when_they_finish():
    env = make("independent", num_envs=4, max_steps=7)
    collector = Collector(env, policy=None, frames_per_batch=4 * 5, total_frames=4 * 5 * 7)
    counted = 0
    for batch in collector:
        eps = finished_episodes(batch)
        counted += eps.batch_size[0]
    collector.shutdown()
    assert counted == 4 * 5  # 35 steps per world, one episode every 7


def test_the_games_schedule_runs_from_the_coordinator_alone():
    """The default split schedule: coordinator.update(batch), no learner, makes epochs x groups updates."""
    env = make("gcg", num_envs=8, max_steps=5)
    coord = env.transform[0]
    assert coord.strategy.schedule == "split" and (coord.strategy.groups, coord.strategy.epochs) == (4, 4)
    calls = []
    original = coord.strategy.update_once
    coord.strategy.update_once = lambda eps: (calls.append(eps.batch_size[0]), original(eps))
    coord.strategy.matrices.fill_(1.0)  # random actions earn nothing, so every update decays the matrices
    batch = rollout(env, 20)
    coord.update(batch)
    finished = int(batch["next", "done"].sum())
    assert len(calls) == 16 and sum(calls) == 4 * finished
    assert (coord.strategy.matrices < 0.9**15).all()


def test_coordinator_shape_mismatch():
    coord = GoalCoordinator.make("independent", GoalSpace(3), n_agents=2, num_envs=4)
    with pytest.raises(ValueError, match=r"coordinator built for 4 worlds of 2 agents, the env.s group .agents. has shape \[8, 2\] \(8 worlds of 2 agents\)"):
        goal_env(LandmarksEnv("landmarks3", num_envs=8), coord).reset()


def test_episode_reward_at_the_end_of_an_episode_survives_the_auto_reset():
    env = make("independent", num_envs=64, max_steps=40)
    torch.manual_seed(0)
    batch = env.rollout(100, break_when_any_done=False)  # auto-resets finished worlds
    nxt = batch["next"]
    total = nxt["agents", "reward"].sum()
    at_done = nxt["agents", "episode_reward"][nxt["done"].squeeze(-1)].sum()
    unfinished = nxt["agents", "episode_reward"][:, -1][~nxt["done"][:, -1].squeeze(-1)].sum()
    assert total > 0 and torch.isclose(total, at_done + unfinished)


def test_one_owner_for_the_goals():
    """In the stack the coordinator owns and writes the goals; GoalConditioning only reads them (it declares
    nothing about goals); standing alone, GoalConditioning owns them."""
    from torchrl.envs import TransformedEnv

    from torchrl_decimsap.transforms import GoalConditioning

    env = make("gcg", num_envs=4, max_steps=5)
    conditioning = env.transform[1]
    td = env.reset()
    assert not conditioning.owns_goals
    assert torch.equal(td["agents", "goal_index"], env.transform[0].goal_index)
    assert torch.equal(conditioning.episodes.goal_index, env.transform[0].goal_index)
    check_env_specs(env)
    alone = TransformedEnv(LandmarksEnv("landmarks3", num_envs=4), GoalConditioning(goals=[3, 3]))
    assert alone.transform.owns_goals and (alone.reset()["agents", "goal_index"] == 3).all()
    check_env_specs(alone)
