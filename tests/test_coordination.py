"""SPEC 4 and 7: coordination strategies, the Goal-coordination game, samplers and measures."""

import math

import pytest
import torch
from tensordict import TensorDict

from torchrl_decimsap import GoalSpace
from torchrl_decimsap.coordination import (
    Aligned,
    GoalCoordinationGame,
    alignment_for_p,
    make_strategy,
    p_for_alignment,
)
from torchrl_decimsap.coordination.standin import play
from torchrl_decimsap.measures import alignment, message_entropy, per_goal_alignment, per_goal_reward, per_goal_share
from torchrl_decimsap.samplers import LearningProgressSampler, UniformSampler, make_sampler


def measured_alignment(strategy, n_landmarks, episodes=60_000, seed=0, **kwargs):
    gs = GoalSpace(n_landmarks)
    s = make_strategy(strategy, gs, 2, **kwargs)
    a = s.assign(episodes, UniformSampler(2, gs.n_goals), torch.Generator().manual_seed(seed))
    return alignment(a.goal_index, gs)


@pytest.mark.parametrize("n_landmarks,independent", [(6, 1 / 27), (3, 1 / 9)])
def test_measured_alignment_of_the_baselines(n_landmarks, independent):
    assert measured_alignment("independent", n_landmarks) == pytest.approx(independent, abs=0.01)
    assert measured_alignment("both_goals", n_landmarks) == pytest.approx(independent, abs=0.01)
    assert measured_alignment("centralized", n_landmarks) == 1.0
    assert measured_alignment("aligned", n_landmarks, target_alignment=0.5) == pytest.approx(0.5, abs=0.02)
    assert measured_alignment("aligned", n_landmarks, p=0.0) == pytest.approx(independent, abs=0.01)


def test_p_for_target_alignment():
    assert p_for_alignment(0.5, GoalSpace(3), 2) == pytest.approx(0.53846, abs=1e-5)
    assert p_for_alignment(0.5, GoalSpace(6), 2) == pytest.approx(0.54347, abs=2e-5)
    for p in (0.0, 0.3, 0.9, 1.0):
        assert p_for_alignment(alignment_for_p(p, GoalSpace(6), 2), GoalSpace(6), 2) == pytest.approx(p, abs=1e-9)
    assert Aligned(GoalSpace(6), 2, target_alignment=0.5).p == pytest.approx(0.54347, abs=2e-5)


def test_game_alone_reaches_alignment_on_cooperative_goals():
    gs = GoalSpace(6, goal_set="cooperative")
    for seed in range(5):
        curve = play(gs, updates=20, episodes=500, seed=seed, messages=30)
        assert max(curve) >= 0.95, (seed, curve)


def test_game_mechanics():
    gs = GoalSpace(3)
    game = GoalCoordinationGame(gs, 3, messages=8)
    # every agent: goal g <-> message g + 2, sharply
    for n in range(3):
        for g in range(gs.n_goals):
            game.matrices[n, g, g + 2] = 1.0
    a = game.assign(2000, UniformSampler(3, gs.n_goals), torch.Generator().manual_seed(0))
    assert a.is_leader.sum(-1).eq(1).all()  # one leader per episode
    assert (a.message == a.message[:, :1]).all()  # the leader's message reaches every follower
    leader_goal = a.goal_index[a.is_leader]
    assert torch.equal(a.message[:, 0], leader_goal + 2)
    assert (a.goal_index == leader_goal.unsqueeze(-1)).float().mean() > 0.99  # T = 1/30 is nearly greedy
    assert set(a.is_leader.float().argmax(-1).tolist()) == {0, 1, 2}


def test_follower_decodes_with_its_own_matrix():
    gs = GoalSpace(3)
    game = GoalCoordinationGame(gs, 2, messages=6)
    game.matrices[0, 0, 4] = 1.0  # agent 0 says message 4 for goal 0
    game.matrices[1, 0, 4] = 1.0  # agent 1 says message 4 for goal 0 ...
    game.matrices[1, 5, 4] = 2.0  # ... but hears goal 5 in message 4
    sampler = UniformSampler(2, gs.n_goals)
    sampler.probs = lambda: torch.tensor([[1.0, 0, 0, 0, 0, 0]] * 2)
    a = game.assign(500, sampler, torch.Generator().manual_seed(0))
    leader0 = a.is_leader[:, 0]
    assert (a.goal_index[leader0, 1] == 5).float().mean() > 0.99
    assert (a.goal_index[~leader0, 0] == 0).float().mean() > 0.99


def episodes(goal, message, reward):
    goal, message, reward = (torch.tensor(x) for x in (goal, message, reward))
    return TensorDict({"goal_index": goal, "message": message, "is_leader": torch.zeros_like(goal, dtype=torch.bool),
                       "episode_reward": reward.float()}, batch_size=goal.shape)


def test_matrix_update_rule():
    gs = GoalSpace(3)
    for keep in (False, True):
        game = GoalCoordinationGame(gs, 2, messages=6, alpha=0.1, keep_unvisited=keep, schedule="batch")
        game.matrices.fill_(0.5)
        game.update(episodes([[3, 3], [3, 1], [3, 3]], [[2, 2], [2, 2], [2, 2]], [[1, 1], [0, 0.5], [0, 0]]))
        # agent 0, cell [3, 2]: rewards 1, 0, 0 -> mean 1/3
        assert game.matrices[0, 3, 2].item() == pytest.approx(0.9 * 0.5 + 0.1 / 3)
        # agent 1: cell [3, 2] rewards 1, 0 -> 0.5; cell [1, 2] reward 0.5
        assert game.matrices[1, 3, 2].item() == pytest.approx(0.9 * 0.5 + 0.1 * 0.5)
        assert game.matrices[1, 1, 2].item() == pytest.approx(0.9 * 0.5 + 0.1 * 0.5)
        # a cell without data decays toward 0, or keeps its value
        assert game.matrices[0, 0, 0].item() == pytest.approx(0.5 if keep else 0.45)


def test_split_schedule_partitions_the_episodes_into_groups_every_epoch():
    """schedule=split: epochs x groups updates, each epoch's groups a partition of the batch's episodes; by hand,
    one episode rewarded 1 in cell [3, 2] with 1 group x 2 epochs gives 0.5 -> 0.55 -> 0.595."""
    gs = GoalSpace(3)
    game = GoalCoordinationGame(gs, 2, messages=6, alpha=0.1, groups=3, epochs=2)
    seen = []
    original = game.update_once
    game.update_once = lambda eps: (seen.append(eps.get("goal_index")[:, 0].tolist()), original(eps))
    goals = [[g, g] for g in [0, 1, 2, 3, 4, 5, 0]]  # 7 episodes, told apart by their rewards below
    game.update(episodes(goals, [[1, 1]] * 7, [[r, 0] for r in range(7)]), torch.Generator().manual_seed(0))
    seen_rewards = []
    game.update_once = lambda eps: (seen_rewards.append(eps.get("episode_reward")[:, 0].tolist()), original(eps))
    game.update(episodes(goals, [[1, 1]] * 7, [[r, 0] for r in range(7)]), torch.Generator().manual_seed(0))
    assert len(seen) == 6 and len(seen_rewards) == 6
    assert all(sorted(sum(seen_rewards[e * 3:(e + 1) * 3], [])) == list(range(7)) for e in range(2))
    assert [len(g) for g in seen_rewards[:3]] == [3, 2, 2] and seen_rewards[:3] != seen_rewards[3:]
    one = GoalCoordinationGame(gs, 2, messages=6, alpha=0.1, groups=1, epochs=2)
    one.matrices.fill_(0.5)
    one.update(episodes([[3, 3]], [[2, 2]], [[1, 1]]))
    assert one.matrices[0, 3, 2].item() == pytest.approx(0.595) and one.matrices[0, 0, 0].item() == pytest.approx(0.405)


def test_agreement():
    gs = GoalSpace(3)
    game = GoalCoordinationGame(gs, 2, messages=6)
    for n in range(2):
        for g in range(6):
            game.matrices[n, g, g] = 1.0
    assert game.agreement().tolist() == [1.0] * 6
    game.matrices[1, 0, 0] = 0.0
    game.matrices[1, 0, 5] = 1.0  # agent 1 says 5 for goal 0; agent 0 hears goal 5 in message 5
    assert game.agreement()[0].item() == 0.5


def test_measures_by_hand():
    gs = GoalSpace(3)
    goal = torch.tensor([[3, 3], [3, 4], [0, 1], [0, 5]])
    assert alignment(goal, gs) == pytest.approx(1 / 3)  # episodes 0, 1, 3 have a cooperative goal; 0 aligned
    pga = per_goal_alignment(goal, gs)
    assert pga["110"] == 0.5 and pga["101"] == 0.0 and pga["011"] == 0.0
    reward = torch.tensor([[1.0, 1.0], [0.0, 0.0], [0.5, 0.5], [0.5, 0.0]])
    pgr = per_goal_reward(goal, reward, gs)
    assert pgr["110"] == pytest.approx(2 / 3) and pgr["100"] == 0.5 and math.isnan(per_goal_reward(goal[:1], reward[:1], gs)["010"])
    share = per_goal_share(goal, gs)  # 8 goals held: "110" three times, "100" twice, "001" never
    assert share == pytest.approx({"100": 2 / 8, "010": 1 / 8, "001": 0.0, "110": 3 / 8, "101": 1 / 8, "011": 1 / 8})
    assert all(math.isnan(v) for v in per_goal_share(goal[:0], gs).values())
    assert message_entropy(torch.tensor([[1, 1], [1, 1], [2, 2], [2, 2]])) == pytest.approx(math.log(2))
    assert message_entropy(torch.tensor([[3, 3]] * 5)) == 0.0


def test_learning_progress_concentrates_on_changing_goals():
    gs = GoalSpace(3)
    sampler = LearningProgressSampler(2, gs.n_goals, eps=0.4, window=50)
    gen = torch.Generator().manual_seed(0)
    practice = torch.zeros(2, gs.n_goals)
    for step in range(12):
        goals = sampler.sample(300, gen)
        # competence on goals 0 and 3 grows with practice (noisy outcomes); the others are flat: mastered (1)
        # or out of reach (0)
        competence = torch.tensor([[0.0, 1.0, 0.0, 0.0, 1.0, 0.0]]).repeat(2, 1)
        competence[:, [0, 3]] = (practice[:, [0, 3]] / 3000).clamp(max=1.0)
        reward = (torch.rand(goals.shape, generator=gen) < competence.gather(1, goals.T).T).float()
        sampler.update(goals, reward)
        practice += torch.nn.functional.one_hot(goals, gs.n_goals).sum(0)
    p = sampler.probs()
    assert (p[:, [0, 3]].sum(-1) > 0.5).all(), p  # uniform would give 1/3
    assert torch.allclose(p.sum(-1), torch.ones(2))
    assert (p >= 0.4 / gs.n_goals - 1e-6).all()


def test_learning_progress_is_per_agent():
    sampler = LearningProgressSampler(2, 3, window=2)
    sampler.update(torch.tensor([[0, 1]] * 4), torch.tensor([[0.0, 1.0], [0.0, 1.0], [1.0, 1.0], [1.0, 1.0]]))
    assert sampler.learning_progress()[0].tolist() == [1.0, 0.0, 0.0]
    assert sampler.learning_progress()[1].tolist() == [0.0, 0.0, 0.0]  # agent 1's own data: flat on goal 1


def test_bad_input():
    gs = GoalSpace(6)
    with pytest.raises(ValueError, match="unknown coordination strategy 'consensus'; allowed: .*'gcg'"):
        make_strategy("consensus", gs, 2)
    with pytest.raises(ValueError, match=r"p must be in \[0, 1\], got 1.5"):
        make_strategy("aligned", gs, 2, p=1.5)
    with pytest.raises(ValueError, match="target_alignment 0.01 is unreachable.*0.03704"):
        make_strategy("aligned", gs, 2, target_alignment=0.01)
    with pytest.raises(ValueError, match="p .a probability. or target_alignment, not both"):
        make_strategy("aligned", gs, 2, p=0.5, target_alignment=0.5)
    assert make_strategy("aligned", gs, 2).p == pytest.approx(0.54347, abs=2e-5)  # neither: 50 %-aligned
    with pytest.raises(ValueError, match="messages \\(M\\) must be an integer >= 1, got 0"):
        make_strategy("gcg", gs, 2, messages=0)
    with pytest.raises(ValueError, match="temperature \\(T\\) must be > 0"):
        make_strategy("gcg", gs, 2, temperature=0.0)
    with pytest.raises(ValueError, match=r"alpha must be in \(0, 1\], got 1.5"):
        make_strategy("gcg", gs, 2, alpha=1.5)
    with pytest.raises(ValueError, match=r"alpha must be in \(0, 1\], got 0"):
        make_strategy("gcg", gs, 2, alpha=0)
    with pytest.warns(UserWarning, match="10 messages for 21 goals.*deadlock"):
        make_strategy("gcg", gs, 2, messages=10)
    with pytest.raises(ValueError, match="unknown goal sampler 'curious'"):
        make_sampler("curious", 2, 21)
    with pytest.raises(ValueError, match=r"eps must be in \[0, 1\]"):
        make_sampler("learning_progress", 2, 21, eps=2.0)


def test_initial_values_are_a_no_op_under_the_decay_and_optimistic_with_keep_unvisited():
    """Beyond the paper (issue 12 item 4): every cell starting at v. Under the authors' rule every cell, with data
    or without, moves as C <- (1 - alpha) C + alpha * mean, so a uniform start only adds a uniform constant, which
    the softmaxes ignore: the very same play. With keep_unvisited a cell keeps v until its owner plays it."""
    gs = GoalSpace(3, beta=2.0)
    assert play(gs, updates=6, episodes=200, seed=3, initial_value=1.0) == play(gs, updates=6, episodes=200, seed=3)
    games = [make_strategy("gcg", gs, 2, initial_value=v) for v in (0.0, 1.0)]
    sampler, gens = UniformSampler(2, gs.n_goals), [torch.Generator().manual_seed(0) for _ in games]
    for game, gen in zip(games, gens):
        a = game.assign(100, sampler, gen)
        game.update(TensorDict({"goal_index": a.goal_index, "message": a.message, "is_leader": a.is_leader,
                                "episode_reward": torch.rand(a.goal_index.shape, generator=gen)},
                               batch_size=a.goal_index.shape), gen)
    shift = games[1].matrices - games[0].matrices
    assert shift.max() - shift.min() < 1e-5 and shift.mean() == pytest.approx(0.9 ** 16, rel=1e-4)  # 4 x 4 updates
    keep = make_strategy("gcg", gs, 2, initial_value=1.0, keep_unvisited=True)
    episodes = TensorDict({"goal_index": torch.tensor([[0, 3]]), "message": torch.tensor([[5, 5]]),
                           "is_leader": torch.tensor([[True, False]]), "episode_reward": torch.tensor([[0.5, 0.0]])},
                          batch_size=[1, 2])
    keep.update_once(episodes)
    played = torch.zeros_like(keep.matrices, dtype=torch.bool)
    played[0, 0, 5] = played[1, 3, 5] = True
    assert (keep.matrices[~played] == 1.0).all()
    assert keep.matrices[0, 0, 5] == pytest.approx(0.95) and keep.matrices[1, 3, 5] == pytest.approx(0.9)
    with pytest.raises(ValueError, match="initial_value must be a finite number"):
        make_strategy("gcg", gs, 2, initial_value=float("nan"))


def test_a_branch_of_a_converged_game_at_another_temperature():
    """standin.branch: the control continues at the paper's T (a branch at that same T is the control exactly);
    on 6 landmarks with training's ~200 finished episodes per batch, T = 0.1 loses a converged game's alignment
    (docs/RESULTS.md, issue 12 item 4)."""
    from torchrl_decimsap.coordination.standin import branch

    gs = GoalSpace(6, beta=2.0)
    same = branch(gs, 1 / 30, updates=200, episodes=203, seed=0)
    assert same["branch"] == same["control"] >= 0.95
    hot = branch(gs, 0.1, updates=200, episodes=203, seed=0)
    assert hot["control"] == same["control"] and hot["branch"] < hot["control"] - 0.1


def test_the_standin_tables_game_temperature_is_the_one_asked_for_and_sets_beta_8s_ceiling(capsys):
    """``standin --temperatures``: each row plays the game at its temperature. At beta 8 an individual goal pays
    1/8, so its cells differ by at most 0.125 = 3.75 T at the paper's T = 1/30 and its messages stay noisy: the
    game alone ends near 0.76 on 6 landmarks (as study a' does in training, RESULTS.md), and a 4x colder game
    aligns it. A CLI that ignored the temperature would print equal rows."""
    import json

    from torchrl_decimsap.coordination.standin import main

    main(["--landmarks", "6", "--betas", "8", "--messages", "30", "--updates", "200", "--episodes", "203",
          "--seeds", "2", "--temperatures", str(1 / 30), str(1 / 120)])
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    paper, cold = [r for r in rows if r["goal_set"] == "all"]
    assert (paper["temperature"], cold["temperature"]) == (round(1 / 30, 6), round(1 / 120, 6))
    assert all(0.7 < a < 0.82 for a in paper["last_20_updates"]), paper
    assert all(a > 0.93 for a in cold["last_20_updates"]), cold


def test_the_standin_refuses_a_temperature_that_is_not_positive_before_playing(capsys):
    from torchrl_decimsap.coordination.standin import main

    with pytest.raises(SystemExit):
        main(["--temperatures", "0.03", "0"])
    captured = capsys.readouterr()
    assert captured.out == "" and "--temperatures [0.03, 0.0] is not allowed; allowed: numbers > 0" in captured.err

