"""The coordinated evaluation (SPEC 6) checked by value: scripted episodes whose every measure is computed by hand.

landmarks3, goal order 100, 010, 001, 110, 101, 011 (indices 0..5; 0-2 individual, 3-5 cooperative). World w of
the evaluator plays goal w // E, episode w % E.
"""

import math

import pytest
import torch

from scripted import A, DRIVE0, FORWARD, FREE, FREE2, FREE3, NULL, PI, FixedActions, pin_spawn
from torchrl_decimsap.goals import GoalSpace
from torchrl_decimsap.training.evaluation import CoordinatedEvaluator

# ----------------------------------------------------------------------------- a scripted evaluation run
# 2 agents, beta 2 (individual goal: 0.5 per agent, best group reward 1; cooperative: 1 per agent, best 2),
# E = 2 episodes per goal, time limit 6. Per world: (agent 0 pose, agent 1 pose), which agents drive forward.
# "A[k]": touching landmark k from step 1; "D": DRIVE0 facing -x, pushing forward, touches landmark 0 at step 3.
SCRIPT = [
    # goal 100 (individual, landmark 0)
    ((A[0], FREE), ()),        # e0: agent 0 touches L0 at step 1 -> both agents 0.5: group 1, success, length 1
    ((FREE, DRIVE0), (1,)),    # e1: agent 1 reaches L0 at step 3 -> group 1, success, length 3
    # goal 010 (individual, landmark 1)
    ((FREE, FREE2), ()),       # e0: nobody moves -> group 0, failure, length 6 (time limit)
    ((A[1], FREE), ()),        # e1: group 1, success, length 1
    # goal 001 (individual, landmark 2)
    ((FREE, FREE2), ()),       # e0: group 0, failure, length 6
    ((FREE, A[0]), ()),        # e1: touching the wrong landmark -> group 0, failure, length 6
    # goal 110 (cooperative, landmarks 0 and 1)
    ((A[0], A[1]), ()),        # e0: both touched at step 1 -> each agent 1: group 2, success, length 1;
    #                                agent 0 ended at L0, agent 1 at L1
    ((A[1], DRIVE0), (1,)),    # e1: L1 from step 1, L0 from step 3 -> group 2, success, length 3; agent 0 at L1,
    #                                agent 1 at L0
    # goal 101 (cooperative, landmarks 0 and 2)
    ((A[0], A[2]), ()),        # e0: group 2, success, length 1; agent 0 at L0, agent 1 at L2
    ((A[0], FREE), ()),        # e1: only L0 touched -> group 0, failure, length 6
    # goal 011 (cooperative, landmarks 1 and 2)
    ((A[1], A[0]), ()),        # e0: L0 + L1 is not the goal -> group 0, failure, length 6
    ((A[2], A[1]), ()),        # e1: group 2, success, length 1; agent 0 at L2, agent 1 at L1
]

# Per goal (means over its 2 episodes):
#   group reward  100: (1+1)/2 = 1    010: (0+1)/2 = 0.5  001: 0   110: 2   101: (2+0)/2 = 1   011: (0+2)/2 = 1
#   success       1, 0.5, 0, 1, 0.5, 0.5
#   length        (1+3)/2 = 2, (6+1)/2 = 3.5, 6, (1+3)/2 = 2, (1+6)/2 = 3.5, (6+1)/2 = 3.5
#   best group    1, 1, 1, 2, 2, 2     (N * reward of the goal: 2 * 0.5, 2 * 1)
# reward_normalized = mean group / mean best = (1 + 0.5 + 0 + 2 + 1 + 1) / (1 + 1 + 1 + 2 + 2 + 2) = 5.5 / 9
#   individual: 1.5 / 3 = 0.5;  cooperative: 4 / 6
# success_rate = 3.5 / 6;  episode_length = (2 + 3.5 + 6 + 2 + 3.5 + 3.5) / 6 = 20.5 / 6;  reward = 5.5 / 6
# specialization (cooperative goals; per agent, over its successful episodes, the share at its most frequent
#   landmark): 110: agent 0 ended at [L0, L1] -> 1/2, agent 1 at [L1, L0] -> 1/2;
#   101: agent 0 [L0] -> 1 (the failed episode does not count), agent 1 [L2] -> 1;
#   011: agent 0 [L2] -> 1, agent 1 [L1] -> 1.  Mean of the six shares: 5 / 6.
EXPECTED = {
    "eval/reward": 5.5 / 6,
    "eval/reward_normalized": 5.5 / 9,
    "eval/reward_normalized_individual": 0.5,
    "eval/reward_normalized_cooperative": 4 / 6,
    "eval/success_rate": 3.5 / 6,
    "eval/episode_length": 20.5 / 6,
    "eval/specialization": 5 / 6,
}
PER_GOAL = {  # name: (group reward, success rate, episode length)
    "100": (1.0, 1.0, 2.0), "010": (0.5, 0.5, 3.5), "001": (0.0, 0.0, 6.0),
    "110": (2.0, 1.0, 2.0), "101": (1.0, 0.5, 3.5), "011": (1.0, 0.5, 3.5),
}


def scripted_evaluator(monkeypatch, script, n_agents=2, beta=2.0, episodes=2, max_steps=6):
    gs = GoalSpace(3, beta=beta)
    ev = CoordinatedEvaluator("landmarks3", n_agents, gs, episodes=episodes, max_steps=max_steps, seed=0)
    positions = [list(poses) for poses, _ in script]
    headings = [[PI if movers and n in movers else 0.0 for n in range(n_agents)] for _, movers in script]
    actions = [[FORWARD if n in movers else NULL for n in range(n_agents)] for _, movers in script]
    pin_spawn(monkeypatch, ev.env, positions, headings)
    return ev, FixedActions(actions)


def test_scripted_episodes_give_the_hand_computed_measures(monkeypatch):
    """Every overall and per-goal measure of the scripted run equals the hand computation above."""
    ev, policy = scripted_evaluator(monkeypatch, SCRIPT)
    out = ev.run(policy)
    for key, value in EXPECTED.items():
        assert out[key] == pytest.approx(value, abs=1e-6), key
    for name, (reward, success, length) in PER_GOAL.items():
        assert out[f"eval/goal/{name}/reward"] == pytest.approx(reward, abs=1e-6), name
        assert out[f"eval/goal/{name}/success_rate"] == pytest.approx(success, abs=1e-6), name
        assert out[f"eval/goal/{name}/episode_length"] == pytest.approx(length, abs=1e-6), name
    # the same episodes again: every evaluation starts from the same states and nothing carries over
    assert ev.run(policy, deterministic=True, prefix="x/")["x/reward_normalized"] == pytest.approx(5.5 / 9)


def test_beta_scales_the_individual_rewards_and_their_best(monkeypatch):
    """beta = 4: an individual goal pays 0.25 per agent, best group reward 0.5. Group rewards per goal:
    0.5, 0.25, 0, 2, 1, 1; best 0.5, 0.5, 0.5, 2, 2, 2.
    reward_normalized = 4.75 / 7.5; individual 0.75 / 1.5 = 0.5; cooperative 4 / 6 (unchanged)."""
    ev, policy = scripted_evaluator(monkeypatch, SCRIPT, beta=4.0)
    out = ev.run(policy)
    assert out["eval/reward_normalized"] == pytest.approx(4.75 / 7.5, abs=1e-6)
    assert out["eval/reward_normalized_individual"] == pytest.approx(0.5, abs=1e-6)
    assert out["eval/reward_normalized_cooperative"] == pytest.approx(4 / 6, abs=1e-6)
    assert out["eval/goal/100/reward"] == pytest.approx(0.5, abs=1e-6)
    assert out["eval/success_rate"] == pytest.approx(3.5 / 6, abs=1e-6)


def test_success_needs_every_agent_to_achieve_its_goal(monkeypatch):
    """Success = every agent achieved its goal (all, not any). The coordinated evaluation gives everyone the same
    goal, so here the agents' goals are overridden: agent 0 holds 100, agent 1 holds 010, in every world (E = 1).
    Agent 0 touches L0 from step 1 and agent 1 stays free: agent 0 gets 0.5 at step 1, agent 1 nothing, and the
    episode runs to the time limit 3. Every world: group reward 0.5, success False, length 3.
    reward_normalized = 6 * 0.5 / (3 * 1 + 3 * 2) = 1/3; success_rate 0 (any() would give 1)."""
    script = [((A[0], FREE), ())] * 6
    ev, policy = scripted_evaluator(monkeypatch, script, episodes=1, max_steps=3)
    ev.env.transform.set_goals(torch.tensor([[0, 1]] * 6))
    out = ev.run(policy)
    assert out["eval/success_rate"] == 0.0
    assert out["eval/reward_normalized"] == pytest.approx(1 / 3, abs=1e-6)
    assert out["eval/episode_length"] == 3.0


def test_three_agents(monkeypatch):
    """3 agents, beta 2, E = 1, time limit 4: best group reward 1.5 (individual), 3 (cooperative).
    100: agent 0 at L0 -> all three get 0.5: group 1.5, length 1;  010: nobody -> 0, length 4;
    001: agent 2 at L2 -> 1.5, length 1;  110: agents 0, 1 at L0, L1 -> all three get 1: group 3, length 1;
    101: only L2 touched -> 0, length 4;  011: agents 1, 2 at L1, L2 -> 3, length 1.
    reward_normalized = (1.5 + 0 + 1.5 + 3 + 0 + 3) / (3 * 1.5 + 3 * 3) = 9 / 13.5 = 2/3;
    individual 3 / 4.5 = 2/3; cooperative 6 / 9 = 2/3; success 4/6; length (1 + 4 + 1 + 1 + 4 + 1) / 6 = 2."""
    script = [
        ((A[0], FREE, FREE2), ()), ((FREE, FREE2, FREE3), ()), ((FREE, FREE2, A[2]), ()),
        ((A[0], A[1], FREE), ()), ((FREE, FREE2, A[2]), ()), ((FREE, A[1], A[2]), ()),
    ]
    ev, policy = scripted_evaluator(monkeypatch, script, n_agents=3, episodes=1, max_steps=4)
    out = ev.run(policy)
    assert out["eval/reward_normalized"] == pytest.approx(2 / 3, abs=1e-6)
    assert out["eval/reward_normalized_individual"] == pytest.approx(2 / 3, abs=1e-6)
    assert out["eval/reward_normalized_cooperative"] == pytest.approx(2 / 3, abs=1e-6)
    assert out["eval/success_rate"] == pytest.approx(4 / 6, abs=1e-6)
    assert out["eval/episode_length"] == pytest.approx(2.0, abs=1e-6)
    assert out["eval/goal/110/reward"] == pytest.approx(3.0, abs=1e-6)


# --------------------------------------------------------------------- _measures / _specialization directly
def make_evaluator(n_agents, episodes, beta=2.0):
    return CoordinatedEvaluator("landmarks3", n_agents, GoalSpace(3, beta=beta), episodes=episodes, max_steps=5)


def test_measures_from_hand_made_outcomes():
    """3 agents, beta 4 (best group reward: 3 * 0.25 = 0.75 individual, 3 cooperative), E = 2. Per goal, the two
    episodes' group rewards / successes / lengths:
        100: 0.75, 0 / T, F / 1, 6      -> mean reward 0.375, success 0.5, length 3.5
        010: 0.75, 0.75 / T, T / 2, 4   -> 0.75, 1, 3
        001: 0, 0 / F, F / 6, 6         -> 0, 0, 6
        110: 3, 0 / T, F / 3, 6         -> 1.5, 0.5, 4.5
        101: 3, 3 / T, T / 2, 2         -> 3, 1, 2
        011: 3, 0 / T, F / 5, 6         -> 1.5, 0.5, 5.5
    reward_normalized = (0.375 + 0.75 + 0 + 1.5 + 3 + 1.5) / (3 * 0.75 + 3 * 3) = 7.125 / 11.25 = 0.63333
    (normalising by N alone would give 7.125 / 18; the mean of per-goal ratios would give 0.58333);
    individual 1.125 / 2.25 = 0.5; cooperative 6 / 9; success 3.5 / 6; length 24.5 / 6; reward 7.125 / 6.
    Landmarks where agents succeeded (-1: no success): 110 e0 (1, 0, 0); 101 e0 (0, 2, 2), e1 (2, 0, 0);
    011 e0 (1, 2, 2). Shares: 110: 1, 1, 1; 101: 1/2, 1/2, 1/2; 011: 1, 1, 1 -> specialization 7.5 / 9."""
    ev = make_evaluator(3, 2, beta=4.0)
    group = torch.tensor([0.75, 0, 0.75, 0.75, 0, 0, 3, 0, 3, 3, 3, 0])
    success = torch.tensor([1, 0, 1, 1, 0, 0, 1, 0, 1, 1, 1, 0], dtype=torch.bool)
    length = torch.tensor([1, 6, 2, 4, 6, 6, 3, 6, 2, 2, 5, 6], dtype=torch.float)
    landmark = torch.full((12, 3), -1)
    landmark[6] = torch.tensor([1, 0, 0])
    landmark[8], landmark[9] = torch.tensor([0, 2, 2]), torch.tensor([2, 0, 0])
    landmark[10] = torch.tensor([1, 2, 2])
    out = ev._measures(group, success, length, landmark, "e/")
    expected = {
        "e/reward": 7.125 / 6, "e/reward_normalized": 7.125 / 11.25, "e/reward_normalized_individual": 0.5,
        "e/reward_normalized_cooperative": 6 / 9, "e/success_rate": 3.5 / 6, "e/episode_length": 24.5 / 6,
        "e/specialization": 7.5 / 9,
        "e/goal/100/reward": 0.375, "e/goal/100/success_rate": 0.5, "e/goal/100/episode_length": 3.5,
        "e/goal/010/reward": 0.75, "e/goal/010/success_rate": 1.0, "e/goal/010/episode_length": 3.0,
        "e/goal/001/reward": 0.0, "e/goal/001/success_rate": 0.0, "e/goal/001/episode_length": 6.0,
        "e/goal/110/reward": 1.5, "e/goal/110/success_rate": 0.5, "e/goal/110/episode_length": 4.5,
        "e/goal/101/reward": 3.0, "e/goal/101/success_rate": 1.0, "e/goal/101/episode_length": 2.0,
        "e/goal/011/reward": 1.5, "e/goal/011/success_rate": 0.5, "e/goal/011/episode_length": 5.5,
    }
    assert set(out) == set(expected)
    for key, value in expected.items():
        assert out[key] == pytest.approx(value, abs=1e-6), key


def test_specialization_counts_only_successes_on_cooperative_goals():
    """3 agents, E = 4; -1 marks an episode in which the agent did not succeed. Individual goals (rows 0-11) are
    filled with landmark 2 and must be ignored. Cooperative goals:
        110: agent 0 [0, 0, 0, 1] -> 3/4;  agent 1 [1, 1, 1, 0] -> 3/4;  agent 2 never succeeded -> no share
        101: agent 0 [0, -, -, -] -> 1;    agent 1 [2, 2, -, -] -> 1;    agent 2 [-, -, 2, 0] -> 1/2
        011: agent 0 [1, 2, 1, 2] -> 1/2;  agent 1 [2, 1, 2, 1] -> 1/2;  agent 2 never -> no share
    specialization = (3/4 + 3/4 + 1 + 1 + 1/2 + 1/2 + 1/2) / 7 = 5 / 7.
    Counting a non-success as landmark 0 would make agent 2 of 110 score 1 and agent 0 of 101 score 1 from 4
    episodes; counting individual goals would add nine shares of 1."""
    ev = make_evaluator(3, 4)
    landmark = torch.full((24, 3), 2)
    landmark[12:16] = torch.tensor([[0, 1, -1], [0, 1, -1], [0, 1, -1], [1, 0, -1]])
    landmark[16:20] = torch.tensor([[0, 2, -1], [-1, 2, -1], [-1, -1, 2], [-1, -1, 0]])
    landmark[20:24] = torch.tensor([[1, 2, -1], [2, 1, -1], [1, 2, -1], [2, 1, -1]])
    assert ev._specialization(landmark) == pytest.approx(5 / 7, abs=1e-9)


def test_specialization_is_nan_without_any_cooperative_success():
    """No agent succeeded on a cooperative goal: no share to average, NaN (not 0, not 1)."""
    ev = make_evaluator(2, 2)
    landmark = torch.full((12, 2), -1)
    landmark[:6] = 0  # successes on individual goals do not count
    assert math.isnan(ev._specialization(landmark))


def test_specialization_of_a_seven_to_three_split():
    """SPEC 6's example: on goal 110 agent 0 ends 7 times at L0 and 3 times at L1 -> 0.7, agent 1 the other way
    round -> 0.7; goal 101: 10 successes, agent 0 always at L2, agent 1 always at L0 -> 1, 1; goal 011: no success
    (goal_set cooperative: 3 goals, indices 0-2). Mean of the four shares: (0.7 + 0.7 + 1 + 1) / 4 = 0.85."""
    ev = CoordinatedEvaluator("landmarks3", 2, GoalSpace(3, goal_set="cooperative"), episodes=10, max_steps=5)
    landmark = torch.full((30, 2), -1)
    landmark[:10, 0] = torch.tensor([0] * 7 + [1] * 3)
    landmark[:10, 1] = torch.tensor([1] * 7 + [0] * 3)
    landmark[10:20, 0], landmark[10:20, 1] = 2, 0
    assert ev._specialization(landmark) == pytest.approx(0.85, abs=1e-9)


def test_an_agent_that_shares_a_success_without_touching_is_not_at_landmark_0():
    """goal_landmark: agent 0 touches L1 (goal 011), agent 1 touches L0 only (not a goal landmark), agent 2
    touches nothing -> 1, -1, -1 (an all-False row read by argmax would say landmark 0)."""
    from torchrl_decimsap.training.evaluation import goal_landmark

    touches = torch.tensor([[[False, True, False], [True, False, False], [False, False, False]]])
    goal_hot = torch.tensor([[[False, True, True]]])
    assert goal_landmark(touches, goal_hot).tolist() == [[1, -1, -1]]
