"""SPEC 3: goal enumeration, goal sets, achievement and rewards (GoalSpace, pure torch)."""

import pytest
import torch

from torchrl_decimsap import GoalSpace


def touches(*per_agent, n_landmarks=3):
    t = torch.zeros(len(per_agent), n_landmarks, dtype=torch.bool)
    for n, ks in enumerate(per_agent):
        t[n, list(ks)] = True
    return t


def test_enumeration_three_landmarks():
    gs = GoalSpace(3)
    assert gs.names == ["100", "010", "001", "110", "101", "011"]
    assert gs.is_cooperative.tolist() == [False] * 3 + [True] * 3


def test_enumeration_six_landmarks_and_goal_sets():
    gs = GoalSpace(6)
    assert gs.n_goals == 21
    assert gs.names[:7] == ["100000", "010000", "001000", "000100", "000010", "000001", "110000"]
    assert gs.names[-1] == "000011" and len(set(gs.names)) == 21
    coop = GoalSpace(6, goal_set="cooperative")
    assert coop.n_goals == 15 and coop.names == gs.names[6:] and coop.is_cooperative.all()
    ind = GoalSpace(6, goal_set="individual")
    assert ind.names == gs.names[:6]
    assert gs.goal_set_indices("cooperative").tolist() == list(range(6, 21))


def test_cooperative_goal_needs_both_landmarks_on_the_same_step_by_two_agents():
    gs = GoalSpace(3)
    g = gs.as_index(["110", "110"])
    assert gs.achieved_by(g, touches([0], [1])).tolist() == [True, True]
    assert gs.achieved_by(g, touches([1], [0])).tolist() == [True, True]
    assert gs.achieved_by(g, touches([0], [])).tolist() == [False, False]
    assert gs.achieved_by(g, touches([0], [2])).tolist() == [False, False]
    # one agent on both landmarks (not possible in the paper's layouts) does not make it cooperative
    assert gs.achieved_by(g, touches([0, 1], [])).tolist() == [False, False]


def test_individual_goal_by_any_agent():
    gs = GoalSpace(3)
    g = gs.as_index(["010", "001"])
    assert gs.achieved_by(g, touches([], [1])).tolist() == [True, False]
    assert gs.achieved_by(g, touches([2], [1])).tolist() == [True, True]


def test_batched_achievement():
    gs = GoalSpace(3)
    t = torch.stack([touches([0], [1]), touches([2], [])])  # [B=2, N=2, L]
    g = gs.as_index([["110", "100"], ["001", "101"]])
    assert gs.achieved_by(g, t).tolist() == [[True, True], [True, False]]


def test_goals_up_to_the_number_of_agents():
    gs = GoalSpace(4, max_goal_size=3)
    assert gs.n_goals == 4 + 6 + 4 and gs.names[-1] == "0111"
    g = gs.as_index(["1110"] * 3)
    assert gs.achieved_by(g, touches([0], [1], [2], n_landmarks=4)).all()
    assert not gs.achieved_by(g, touches([0], [1], [], n_landmarks=4)).any()
    assert not gs.achieved_by(g, touches([0, 1], [2], [], n_landmarks=4)).any()


@pytest.mark.parametrize("beta", [1.0, 2.0, 4.0, 8.0])
def test_rewards(beta):
    gs = GoalSpace(6, beta=beta)
    assert gs.reward(gs.as_index("100000")).item() == pytest.approx(1 / beta)
    assert gs.reward(gs.as_index("010001")).item() == 1.0


def test_goal_formats_agree():
    gs = GoalSpace(3)
    assert gs.as_index(["011", "100"]).tolist() == [5, 0]
    assert gs.as_index(torch.tensor([[0.0, 1, 1], [1, 0, 0]])).tolist() == [5, 0]
    assert gs.as_index([5, 0]).tolist() == [5, 0]


def test_bad_input():
    with pytest.raises(ValueError, match="beta must be > 0"):
        GoalSpace(3, beta=0)
    with pytest.raises(ValueError, match="unknown goal_set 'pairs'.*allowed"):
        GoalSpace(3, goal_set="pairs")
    with pytest.raises(ValueError, match="'100' is not in the 'cooperative' goal set"):
        GoalSpace(3, goal_set="cooperative").as_index(["100", "110"])
    with pytest.raises(ValueError, match=r"goal \[1, 1, 1\] is not in the 'all' goal set"):
        GoalSpace(3).as_index(torch.tensor([[1.0, 1, 1]]))
    with pytest.raises(ValueError, match="goal index 6 is not in"):
        GoalSpace(3).as_index([0, 6])
    with pytest.raises(ValueError, match="last dimension 3"):
        GoalSpace(3).as_index(torch.ones(2, 4))
