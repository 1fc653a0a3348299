"""Populations (issue 13) without training: the member draw, the strategies and the game with members, the samplers,
the lexicon and pair measures, per-member Adam (the report's population tables: ``test_population_report.py``)."""

import math

import pytest
import torch
from tensordict import TensorDict

from torchrl_decimsap import keys
from torchrl_decimsap.coordination.standin import play_population
from torchrl_decimsap.goals import GoalSpace
from torchrl_decimsap.population import MemberDraw, ordered_groups
from torchrl_decimsap.samplers import GoalSampler
from torchrl_decimsap.transforms import GoalCoordinator


def test_groups_are_drawn_uniformly_from_the_population():
    gen = torch.Generator().manual_seed(0)
    for P, N in ((4, 2), (5, 3)):
        draws = MemberDraw(P, N)(60_000, gen)
        assert (draws.sort(-1).values.diff(dim=-1) != 0).all()  # distinct members in a world
        codes = (draws * torch.tensor([P**k for k in range(N)])).sum(-1)
        counts = torch.bincount(codes, minlength=P**N).float()
        seen = counts[counts > 0]
        expected = 60_000 / len(ordered_groups(P, N, 10**6))
        assert len(seen) == len(ordered_groups(P, N, 10**6))
        chi2 = float(((seen - expected) ** 2 / expected).sum())
        assert chi2 < len(seen) + 5 * (2 * len(seen)) ** 0.5  # mean dof, 5 standard deviations
    assert torch.equal(MemberDraw(4, 2, uniform=False)(3), torch.tensor([[0, 1]] * 3))


class OneGoalPerMember(GoalSampler):
    """Member m always draws goal m: the goals show whose sampler a slot drew from."""

    def probs(self):
        return torch.eye(self.n_agents, self.n_goals)


@pytest.mark.parametrize("strategy", ["independent", "centralized", "gcg"])
def test_slots_draw_from_their_members_samplers(strategy):
    space = GoalSpace(3)
    from torchrl_decimsap.coordination import make_strategy

    game = make_strategy(strategy, space, 2, n_members=4)
    gen = torch.Generator().manual_seed(0)
    members = MemberDraw(4, 2)(500, gen)
    a = game.assign(500, OneGoalPerMember(4, space.n_goals), gen, members)
    if strategy == "independent":
        assert torch.equal(a.goal_index, members)
    elif strategy == "centralized":  # one slot's member chose for both
        assert ((a.goal_index[:, 0] == members[:, 0]) | (a.goal_index[:, 0] == members[:, 1])).all()
        assert (a.goal_index[:, 0] == a.goal_index[:, 1]).all()
    else:  # the leader's goal is its member's
        leader = a.is_leader.float().argmax(-1)
        assert torch.equal(a.goal_index.gather(1, leader[:, None]), members.gather(1, leader[:, None]))


def test_followers_decode_with_their_members_matrices():
    space = GoalSpace(3, goal_set="cooperative")
    from torchrl_decimsap.coordination import make_strategy

    game = make_strategy("gcg", space, 2, n_members=3, messages=5, temperature=1e-4)
    G = space.n_goals
    gen = torch.Generator().manual_seed(0)
    game.matrices.copy_(torch.rand(game.matrices.shape, generator=gen) * 10)  # distinct matrices, near-greedy draws
    assert len({tuple(game.matrices[m].argmax(-2).tolist()) for m in range(3)}) == 3  # members read differently
    members = MemberDraw(3, 2)(300, gen)
    a = game.assign(300, OneGoalPerMember(3, G), gen, members)
    best_goal = game.matrices.argmax(-2)  # [member, message]
    follower = (~a.is_leader).float().argmax(-1)
    expected = best_goal[members.gather(1, follower[:, None]).squeeze(-1), a.message[:, 0]]
    assert torch.equal(a.goal_index.gather(1, follower[:, None]).squeeze(-1), expected)


@pytest.mark.parametrize("population", [4, 8])
def test_the_game_spreads_one_lexicon_through_a_population(population):
    """The game alone (stand-in reward: 1 when both hold the same cooperative goal), members drawn per episode:
    every member ends with the same best message for every goal, which every member reads back."""
    space = GoalSpace(3, goal_set="cooperative")
    run = play_population(space, population, updates=40, episodes=500, seed=0)
    assert run[0]["shared_lexicon"] < 1
    assert run[-1]["shared_lexicon"] == 1.0 and run[-1]["agreement"] == 1.0 and run[-1]["alignment"] > 0.95


def test_a_game_whose_matrices_learn_from_slots_instead_of_members_never_shares_a_lexicon(monkeypatch):
    """Control for the test above: if the update credited the slots' matrices (0 and 1) instead of the members',
    members 2 and above would never learn and the lexicon would not be shared."""
    import torchrl_decimsap.coordination.standin as standin

    def slots_learn(*args, **kwargs):
        game = make_strategy(*args, **kwargs)
        game.population = False  # update_once then credits the slots' rows 0 and 1
        return game

    make_strategy = standin.make_strategy
    monkeypatch.setattr(standin, "make_strategy", slots_learn)
    run = play_population(GoalSpace(3, goal_set="cooperative"), 4, updates=40, episodes=500, seed=0)
    assert run[-1]["shared_lexicon"] < 1


def test_a_members_sampler_is_fed_only_with_the_episodes_it_played():
    from torchrl_decimsap.samplers import LearningProgressSampler

    s = LearningProgressSampler(4, 3, window=2)
    goal = torch.tensor([[0, 0], [0, 0], [0, 0]])
    reward = torch.tensor([[1.0, 0.0], [1.0, 0.0], [1.0, 0.0]])
    members = torch.tensor([[0, 1], [0, 2], [3, 1]])  # member 0 played slot 0 twice, member 1 slot 1 twice, ...
    s.update(goal, reward, members)
    assert s.counts[:, 0].tolist() == [2, 2, 1, 1] and (s.counts[:, 1:] == 0).all()
    assert s.history[0, 0].tolist() == [0, 0, 1, 1] and s.history[1, 0].tolist() == [0, 0, 0, 0]
    assert s.history[3, 0, -1] == 1 and s.history[2, 0, -1] == 0


def test_pair_alignment_counts_only_episodes_with_a_cooperative_goal():
    import math

    from torchrl_decimsap.measures import pair_alignment

    space = GoalSpace(3)
    ind, coop = int(space.goal_set_indices("individual")[0]), int(space.goal_set_indices("cooperative")[0])
    goal = torch.tensor([[coop, coop], [ind, ind], [ind, ind], [coop, ind]])  # individual-only episodes not counted
    members = torch.tensor([[0, 1], [1, 0], [0, 2], [1, 0]])
    out = pair_alignment(goal, members, space, 3)
    assert out["0-1"] == 0.5 and math.isnan(out["0-2"]) and math.isnan(out["1-2"])


@pytest.mark.parametrize("strategy", ["independent", "centralized"])
def test_the_coordinator_hands_its_drawn_members_to_the_strategy(strategy):
    """On the env: the members written at reset are those whose samplers gave the goals."""
    from torchrl_decimsap.coordination import make_strategy
    from torchrl_decimsap.envs import LandmarksEnv
    from torchrl_decimsap.transforms import goal_env

    space = GoalSpace(3)
    coordinator = GoalCoordinator(make_strategy(strategy, space, 2, n_members=4), OneGoalPerMember(4, space.n_goals),
                                  num_envs=64, seed=0, draw=MemberDraw(4, 2))
    td = goal_env(LandmarksEnv("landmarks3", num_envs=64), coordinator).reset()
    member, goal = td.get(keys.MEMBER), td.get(keys.GOAL_INDEX)
    assert (member.sort(-1).values.diff(dim=-1) != 0).all() and len(member.unique()) == 4
    if strategy == "independent":
        assert torch.equal(goal, member)
    else:
        assert ((goal == member[:, :1]) | (goal == member[:, 1:])).all(-1).all() and (goal[:, 0] == goal[:, 1]).all()


def test_a_member_absent_from_a_group_of_episodes_keeps_its_matrix():
    """The decay of cells without data applies to the members that played: a member absent from every episode of
    an update is untouched (without populations, both agents play every episode and the rule is unchanged)."""
    from torchrl_decimsap.coordination import make_strategy

    space = GoalSpace(3, goal_set="cooperative")
    game = make_strategy("gcg", space, 2, n_members=4, schedule="batch")
    game.matrices.fill_(0.5)
    episodes = TensorDict({"goal_index": torch.tensor([[0, 0]]), "message": torch.tensor([[3, 3]]),
                           "is_leader": torch.tensor([[True, False]]), "episode_reward": torch.tensor([[1.0, 1.0]]),
                           "member": torch.tensor([[2, 0]])}, batch_size=[1, 2])
    game.update(episodes)
    assert (game.matrices[[1, 3]] == 0.5).all()  # absent: unchanged
    for m in (0, 2):  # present: the played cell moves toward 1, every other cell decays toward 0
        assert game.matrices[m, 0, 3] == pytest.approx(0.55) and game.matrices[m, 1, 0] == pytest.approx(0.45)


def test_the_lexicon_measures_on_hand_made_matrices():
    from torchrl_decimsap.coordination import make_strategy

    space = GoalSpace(3)  # goals 0-2 individual, 3-5 cooperative
    game = make_strategy("gcg", space, 2, n_members=3, messages=6)
    for m in range(3):
        game.matrices[m] = torch.eye(6)  # goal g <-> message g for everyone
    game.matrices[1, 0], game.matrices[1, 2] = torch.eye(6)[2], torch.eye(6)[0]  # member 1 swaps two individual goals
    out = game.lexicon()
    assert out == pytest.approx({"shared_message": 4 / 6, "shared_lexicon": 4 / 6, "shared_lexicon_cooperative": 1.0})
    # member 2 still sends message 5 for goal 5 but reads message 5 as goal 0: goal 5 is not understood by all
    game.matrices[2, 0, 0], game.matrices[2, 0, 5], game.matrices[2, 5, 5] = 3.0, 2.0, 1.5
    assert game.matrices[2].argmax(-1)[[0, 5]].tolist() == [0, 5] and game.matrices[2].argmax(-2)[5] == 0
    out = game.lexicon()
    assert out == pytest.approx({"shared_message": 4 / 6, "shared_lexicon": 3 / 6, "shared_lexicon_cooperative": 2 / 3})


def test_member_adam_is_torch_adam_per_member_bit_for_bit():
    """Each member's rows follow torch.optim.Adam on that member alone, bitwise, over steps where different
    members play; a member that does not play keeps its rows, moments and step count."""
    from torchrl_decimsap.learners.member_adam import MemberAdam

    gen = torch.Generator().manual_seed(0)
    stacked = torch.nn.Parameter(torch.randn(3, 4, 5, generator=gen))
    alone = [torch.nn.Parameter(stacked.detach()[m].clone()) for m in range(3)]
    ours = MemberAdam([stacked], 3, lr=0.01)
    theirs = [torch.optim.Adam([a], lr=0.01) for a in alone]
    for t in range(30):
        played = torch.tensor([True, t % 2 == 0, t % 3 == 0])
        grad = torch.randn(3, 4, 5, generator=gen)
        stacked.grad = grad * played[:, None, None]
        ours.step(played)
        for m in range(3):
            if played[m]:
                alone[m].grad = grad[m].clone()
                theirs[m].step()
    for m in range(3):
        assert torch.equal(stacked.detach()[m], alone[m].detach()), m
    assert ours.state[stacked]["step"].tolist() == [30, 15, 10]


def test_a_sampler_written_for_the_old_two_argument_update_still_works_without_a_population():
    from torchrl_decimsap.coordination import make_strategy
    from torchrl_decimsap.envs import LandmarksEnv
    from torchrl_decimsap.samplers import UniformSampler
    from torchrl_decimsap.transforms import goal_env

    seen = []

    class Old(UniformSampler):
        def update(self, goal_index, reward):  # the signature before populations
            seen.append(goal_index.shape[0])

    space = GoalSpace(3)
    coordinator = GoalCoordinator(make_strategy("independent", space, 2), Old(2, space.n_goals), 4, seed=0)
    env = goal_env(LandmarksEnv("landmarks3", num_envs=4, max_steps=5, seed=0), coordinator)
    coordinator.update(env.rollout(12, break_when_any_done=False))
    assert seen and seen[0] > 0


def test_a_coordinator_refuses_a_draw_without_a_population_strategy_and_the_reverse():
    from torchrl_decimsap.coordination import make_strategy
    from torchrl_decimsap.samplers import UniformSampler

    space = GoalSpace(3)
    with pytest.raises(ValueError, match="population needs both"):
        GoalCoordinator(make_strategy("gcg", space, 2), UniformSampler(2, space.n_goals), 8, draw=MemberDraw(2, 2))
    with pytest.raises(ValueError, match="population needs both"):
        GoalCoordinator(make_strategy("gcg", space, 2, n_members=4), UniformSampler(4, space.n_goals), 8)
