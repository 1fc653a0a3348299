"""Populations: the population path with the slots' own members matches the default one (the default against
the code before populations: tests/test_golden.py), members learn only from the steps they played, groups are drawn
uniformly, every coordinator runs with a population, and the game spreads one lexicon through a population."""

import json

import pytest
import torch

from torchrl_decimsap import keys
from torchrl_decimsap.hydra_config import compose_config
from torchrl_decimsap.population import MemberDraw, ordered_groups
from torchrl_decimsap.training import build, train
from torchrl_decimsap.training.logging import read_metrics

TINY = ["env.num_envs=4", "env.max_steps=10", "algorithm.frames_per_batch=32", "algorithm.minibatch_size=16",
        "algorithm.epochs=1", "total_frames=96", "eval_every=2", "eval_episodes=1", "eval_authors_steps=20",
        "checkpoint_every=1", "model.hidden=8", "logger=none", "progress=false", "collector.workers=0"]


def rows(path):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in read_metrics(path)]


@pytest.mark.parametrize("coordinator", ["gcg", "centralized"])
def test_the_population_path_with_the_slots_members_matches_the_default(tmp_path, monkeypatch, coordinator):
    """population=2 with member n always in slot n (no draw) runs the population code (routed networks, per-member
    Adam, standardisation, samplers and matrices per member) and must learn what the default learns. Clipping is
    off: per-member clipping differs from the default's joint one by design. (independent draws its goals in
    another order with members, so its trajectory differs by construction.)"""
    over = TINY + [f"coordinator={coordinator}", "algorithm.max_grad_norm=null", "total_frames=160"]
    train(compose_config(over + [f"run_dir={tmp_path / 'default'}"]))
    import torchrl_decimsap.training.components as components

    monkeypatch.setattr(components, "MemberDraw", lambda p, n: MemberDraw(p, n, uniform=False))
    train(compose_config(over + ["population=2", f"run_dir={tmp_path / 'population'}"]))
    a, b = rows(tmp_path / "default"), rows(tmp_path / "population")
    assert len(a) == len(b) == 5
    compared = 0
    for ra, rb in zip(a, b):
        for k, v in ra.items():
            if k.startswith(("train/", "ppo/", "gcg/")) and isinstance(v, float) and v == v:
                assert rb[k] == pytest.approx(v, rel=1e-4, abs=1e-6), (ra["iteration"], k)
                compared += 1
    assert compared > 60
    wa = torch.load(tmp_path / "default" / "checkpoint.pt", weights_only=False)["learner"]
    wb = torch.load(tmp_path / "population" / "checkpoint.pt", weights_only=False)["learner"]
    params = [k for k in wa if "params" in k and wa[k].is_floating_point()]
    assert params and all(torch.allclose(wa[k], wb[k], atol=1e-5) for k in params)


@pytest.mark.parametrize("coordinator", ["independent", "aligned", "centralized", "both_goals", "gcg"])
def test_a_population_of_4_trains_with_every_coordinator(tmp_path, coordinator):
    result = train(compose_config(TINY + [f"coordinator={coordinator}", "population=4", f"run_dir={tmp_path}"]))
    last = rows(tmp_path)[-1]
    groups = [k for k in last if k.startswith("eval/group/")]
    assert len(groups) == 8  # 12 ordered pairs, capped at eval_groups=8
    per_group = [last[k] for k in groups]
    assert last["eval/reward_normalized"] == pytest.approx(sum(per_group) / 8, abs=1e-6)
    assert last["eval/reward_normalized_worst_group"] == min(per_group)
    pairs = {k: v for k, v in last.items() if k.startswith("train/pair/")}
    assert all(v is None or 0 <= v <= 1 for v in pairs.values())  # NaN (no such episode) is written as null
    assert set(pairs) == {f"train/pair/{a}-{b}/alignment" for a in range(4) for b in range(a + 1, 4)}
    assert (tmp_path / "summary.json").exists() and result["final"]["eval/reward_normalized"] == last["eval/reward_normalized"]
    table = json.loads((tmp_path / "cross_play.json").read_text())
    assert (tmp_path / "cross_play.png").exists() and len(table["coordinated"]) == 4
    assert json.loads((tmp_path / "summary.json").read_text())["cross_play"]["game"].keys() == {"mean", "worst"}
    assert table["game_rows"] == ("leader" if coordinator == "gcg" else "slot 0 member")
    roles = json.loads((tmp_path / "roles.json").read_text())  # the 3 cooperative goals of 3 landmarks
    assert sorted(roles["goals"]) == ["011", "101", "110"] and len(roles["goals"]["110"]["success"]) == 4
    if coordinator == "gcg":
        snapshots = torch.load(tmp_path / "snapshots.pt", weights_only=False)["snapshots"]
        assert snapshots[-1].shape[0] == 4  # one matrix per member
        assert 0 <= last["gcg/shared_lexicon"] <= last["gcg/shared_message"] <= 1
        assert 0 <= last["gcg/shared_lexicon_cooperative"] <= 1


def _collect(c, steps=16):
    with torch.no_grad():
        batch = c.env.rollout(steps, c.policy, break_when_any_done=False, auto_reset=True)
    c.coordinator.update(batch)
    return batch


def _member_rows(learner, member):
    return {n: p.detach()[member].clone() for n, p in learner.loss.named_parameters()}


def test_a_member_that_never_played_keeps_its_weights_and_optimiser_state():
    c = build(compose_config(TINY + ["coordinator=gcg", "population=4", "env.num_envs=8"]))
    c.coordinator.draw = MemberDraw(3, 2)  # members 0-2 only (the spec still says 4 members)
    batch = _collect(c)
    assert set(batch.get(keys.MEMBER).unique().tolist()) == {0, 1, 2}
    before = {m: _member_rows(c.learner, m) for m in range(4)}
    c.learner.learn(batch, c.ppo_generator)
    after = {m: _member_rows(c.learner, m) for m in range(4)}
    assert all(torch.equal(before[3][n], after[3][n]) for n in before[3])
    for m in range(3):
        assert any(not torch.equal(before[m][n], after[m][n]) for n in before[m]), m
    steps = [s["step"] for s in c.learner.optimizer.state.values()]
    assert steps and all(float(s[3]) == 0 and (s[:3] > 0).all() for s in steps)
    c.coordinator.draw = MemberDraw(4, 2)
    batch = _collect(c, 48)  # now member 3 plays too, and moves
    c.learner.learn(batch, c.ppo_generator)
    assert any(not torch.equal(before[3][n], _member_rows(c.learner, 3)[n]) for n in before[3])


def test_a_members_update_depends_only_on_its_own_steps():
    """Two learners from the same weights learn from the same batch, except that member 2's rewards differ:
    members 0, 1 and 3 must move exactly alike (a joint clipping norm, a per-slot standardisation or a shared
    optimiser step would couple them; clipping is made active), member 2 differently."""
    cfg = compose_config(TINY + ["coordinator=independent", "population=4", "env.num_envs=8",
                                 "algorithm.max_grad_norm=0.01"])
    c, twin = build(cfg), build(cfg).learner  # the same seed: the same initial weights
    batch = _collect(c, 24)
    played = batch.get(keys.MEMBER)
    assert set(played.unique().tolist()) == {0, 1, 2, 3}
    other = batch.clone()
    reward = other.get(("next", *keys.REWARD))
    mine = (played == 2).unsqueeze(-1)
    other.set(("next", *keys.REWARD), torch.where(mine, reward + torch.rand_like(reward), reward))
    g1, g2 = torch.Generator().manual_seed(0), torch.Generator().manual_seed(0)
    c.learner.learn(batch, g1)
    twin.learn(other, g2)
    for m in (0, 1, 3):
        a, b = _member_rows(c.learner, m), _member_rows(twin, m)
        assert all(torch.allclose(a[n], b[n], atol=1e-7) for n in a), m
    a, b = _member_rows(c.learner, 2), _member_rows(twin, 2)
    assert any(not torch.allclose(a[n], b[n], atol=1e-6) for n in a)


def test_the_evaluation_plays_its_groups_in_goal_group_episode_order():
    c = build(compose_config(TINY + ["population=3", "eval_episodes=2", "eval_groups=4"]))
    ev = c.evaluator
    groups = ev.groups.tolist()  # a fixed sample of 4 of the 6 ordered pairs, in lexicographic order
    assert len(groups) == 4 and groups == [list(g) for g in sorted(set(map(tuple, groups)))] and all(a != b for a, b in groups)
    td = ev.env.reset()
    G, K = ev.goal_space.n_goals, len(ev.groups)
    assert td.get(keys.MEMBER).tolist() == ev.groups.repeat_interleave(2, 0).repeat(G, 1).tolist()
    assert td.get(keys.GOAL_INDEX)[:, 0].tolist() == torch.arange(G).repeat_interleave(K * 2).tolist()
    group_reward = ev.world_group.float()  # world of group k scores k
    out = ev._per_group(group_reward, ev.n_agents * ev.goal_space.rewards, "eval/")
    best = float((ev.n_agents * ev.goal_space.rewards).sum())
    for k, group in enumerate(ev.groups.tolist()):
        assert out[f"eval/group/{group[0]}-{group[1]}/reward_normalized"] == pytest.approx(k * G / best)
    assert out["eval/reward_normalized_worst_group"] == 0.0


def test_a_population_run_resumes_exactly_at_a_checkpoint(tmp_path, monkeypatch):
    from torchrl_decimsap.learners import PPOLearner

    over = TINY + ["coordinator=gcg", "population=4", "total_frames=160", "checkpoint_every=2"]
    train(compose_config(over + [f"run_dir={tmp_path / 'whole'}"]))
    original, calls = PPOLearner.learn, {"n": 0}

    def dies(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == 3:
            raise KeyboardInterrupt
        return original(self, *args, **kwargs)

    monkeypatch.setattr(PPOLearner, "learn", dies)
    with pytest.raises(KeyboardInterrupt):
        train(compose_config(over + [f"run_dir={tmp_path / 'cut'}"]))
    monkeypatch.setattr(PPOLearner, "learn", original)
    state = torch.load(tmp_path / "cut" / "checkpoint.pt", weights_only=False)
    assert state["coordinator"]["strategy.matrices"].shape[0] == 4 and state["coordinator"]["member"].shape == (4, 2)
    train(compose_config(over + [f"run_dir={tmp_path / 'cut'}", "resume=true"]))
    a, b = rows(tmp_path / "whole"), rows(tmp_path / "cut")
    assert [r["iteration"] for r in b] == [1, 2, 3, 4, 5] and a[:2] == b[:2]


@pytest.mark.parametrize("coordinator", ["centralized", "gcg"])
def test_cross_play_tables_put_each_pairs_episodes_in_its_cell(monkeypatch, coordinator):
    """Episodes score their best reward exactly when member 0 plays slot 0, else 0: the coordinated table must be 1
    on row 0 and 0 elsewhere; the game table too without a leader, and with gcg's leader drawn uniformly among the
    slots, about 0.5 on the leader-0 row and on the follower-0 column."""
    import torchrl_decimsap.training.cross_play as cp
    import torchrl_decimsap.training.evaluation as evaluation

    def scripted(env, policy, max_steps, goal_hot, **kwargs):
        members, conditioning = env.transform[-1].members, env.transform[0]
        best = conditioning.goal_space.reward(torch.as_tensor(conditioning._fixed_goals)).sum(-1)
        B = env.batch_size[0]
        return (torch.where(members[:, 0] == 0, best, torch.zeros_like(best)), torch.zeros(B, dtype=torch.bool),
                torch.zeros(B), torch.full((B, 2), -1))

    monkeypatch.setattr(cp, "play_episodes", scripted)
    monkeypatch.setattr(evaluation, "play_episodes", scripted)
    cfg = compose_config(TINY + [f"coordinator={coordinator}", "population=3", "eval_episodes=20"])
    table = cp.cross_play(cfg, build(cfg))
    coordinated, game = torch.tensor(table["coordinated"]), torch.tensor(table["game"])
    off = ~torch.eye(3, dtype=torch.bool)
    assert coordinated.diagonal().isnan().all() and game.diagonal().isnan().all()
    slot0 = torch.zeros(3, 3)
    slot0[0] = 1.0
    assert torch.allclose(coordinated[off], slot0[off])
    if coordinator == "centralized":
        assert torch.allclose(game[off], slot0[off])
    else:  # the leader is in slot 0 half of the time
        expected = torch.zeros(3, 3)
        expected[0], expected[:, 0] = 0.5, 0.5
        assert torch.allclose(game[off], expected[off], atol=0.15), game


@pytest.mark.parametrize("overrides", [["algorithm=mappo", "sampler=learning_progress", "population=3"],
                                       ["collector.workers=1", "population=3"]])
def test_a_population_trains_with_a_ctde_critic_and_through_collection_workers(tmp_path, overrides):
    """CTDE critics read the arena's agents and route to their members; workers draw members and carry them."""
    train(compose_config(TINY + ["coordinator=gcg", *overrides, f"run_dir={tmp_path}"]))
    last = rows(tmp_path)[-1]
    assert len([k for k in last if k.startswith("eval/group/")]) == 6 and last["frames"] == 96
    state = torch.load(tmp_path / "checkpoint.pt", weights_only=False)
    assert state["coordinator"]["strategy.matrices"].shape[0] == 3
    steps = [s["step"] for s in state["optimizer"]["state"].values()]
    assert steps and all(len(s) == 3 for s in steps)  # per-member Adam state


def test_goal_env_builds_a_population_stack_for_python_users():
    from torchrl.envs.utils import check_env_specs

    from torchrl_decimsap.envs import LandmarksEnv
    from torchrl_decimsap.transforms import goal_env

    env = goal_env(LandmarksEnv("landmarks3", num_envs=8, seed=0), "gcg", seed=0, population=5)
    check_env_specs(env)
    batch = env.rollout(300, break_when_any_done=False)
    members = batch.get(keys.MEMBER)
    assert members.max() < 5 and len(members.unique()) == 5 and env.transform[0].strategy.matrices.shape[0] == 5
    env.transform[0].update(batch)


def test_specialization_is_per_member_with_a_population_and_groups_share_the_authors_worlds():
    cfg = compose_config(TINY + ["population=2", "eval_episodes=3"])
    ev = build(cfg).evaluator  # groups (0, 1) and (1, 0)
    owners = ev.groups[ev.world_group]  # [W, 2]: the member of each slot in each world
    coop = ev.goal_space.goal_set_indices("cooperative")
    landmark = torch.full(owners.shape, -1)
    on_coop = torch.isin(ev.world_goal, coop).unsqueeze(-1).expand_as(owners)
    landmark[on_coop] = torch.where(owners == 0, 0, 1)[on_coop]  # member 0 always ends on landmark 0, member 1 on 1
    assert ev._specialization(landmark) == 1.0  # pooled per slot it would read 0.5
    from torchrl_decimsap.training.authors_evaluation import authors_evaluator

    authors = authors_evaluator(compose_config(TINY + ["population=4", "eval_episodes=10"]), ev.goal_space, False,
                                ordered_groups(4, 2, 8, torch.Generator().manual_seed(0)))
    counts = torch.bincount(authors.world_group, minlength=8)
    assert counts.max() - counts.min() <= 1 and counts.sum() == ev.goal_space.n_goals * 10
