"""Roles in the cooperative goals of a population (training/roles.py): who stands on which landmark, by hand."""

import math

import pytest
import torch
from tensordict import TensorDict

from torchrl_decimsap import keys
from torchrl_decimsap.analysis.roles_report import failing_cells, failing_pairs, fixed_role_cells, role_lines
from torchrl_decimsap.training.roles import _play, main_landmarks, role_tables


def test_the_landmark_an_agent_stood_on_most_among_its_goals():
    goal = torch.tensor([[[1, 1, 0]] * 2] * 3, dtype=torch.bool)  # goal "110" for both agents of 3 worlds
    steps_on = torch.tensor([[[5., 2., 0.], [1., 7., 9.]],     # agent 1 stood longest on landmark 2: not a goal one
                             [[0., 0., 4.], [3., 3., 0.]],     # agent 0 on no goal landmark; agent 1: a tie
                             [[0., 0., 0.], [0., 1., 0.]]])
    assert main_landmarks(steps_on, goal).tolist() == [[0, 1], [-1, 0], [-1, 1]]


def test_role_tables_by_hand():
    """3 members; member 0 always takes landmark 0, members 1 and 2 always landmark 2 of goal "101"."""
    members = torch.tensor([[0, 1], [0, 1], [1, 0], [1, 2], [1, 2], [2, 1], [0, 2]])
    take = {0: 0, 1: 2, 2: 2}
    landmark = members.clone().apply_(lambda m: take[m])
    landmark[6, 1] = -1  # member 2 touched no goal landmark in the last episode
    success = torch.tensor([True, True, True, False, False, False, False])
    nowhere = role_tables(members[:1], torch.tensor([[-1, -1]]), success[:1], [0, 2], 3)
    assert nowhere["same_landmark"][0][1] == 0.0  # two agents on no landmark did not take the same one
    t = role_tables(members, landmark, success, [0, 2], 3, length=torch.tensor([10., 20, 30, 50, 60, 50, 50]))
    assert t["length"][0][1] == 15.0 and t["length"][1][2] == 55.0 and math.isnan(t["length"][2][0])
    # over the successful episodes only: pair 0-1 both (15), pair 1-0 its one (30), pair 1-2 none
    assert t["length_success"][0][1] == 15.0 and t["length_success"][1][0] == 30.0
    assert math.isnan(t["length_success"][1][2])
    assert "length" not in role_tables(members, landmark, success, [0, 2], 3)
    s, same = torch.tensor(t["success"]), torch.tensor(t["same_landmark"])
    assert s[0, 1] == 1.0 and s[1, 0] == 1.0 and s[1, 2] == 0.0 and s[2, 1] == 0.0 and s[0, 2] == 0.0
    assert same[1, 2] == 1.0 and same[2, 1] == 1.0 and same[0, 1] == 0.0 and same[0, 2] == 0.0
    assert math.isnan(s[2, 0]) and math.isnan(same[0, 0])  # no episode of that pair; the diagonal
    pref = torch.tensor(t["preference"])
    assert pref[0].tolist() == [1.0, 0.0] and pref[1].tolist() == [0.0, 1.0]
    assert pref[2].tolist() == pytest.approx([0.0, 0.75])  # 4 episodes, one on neither landmark
    assert failing_pairs({"goals": {"101": t}}) == [("101", 0, 2, 0.0, 0.0), ("101", 1, 2, 0.0, 1.0),
                                                    ("101", 2, 1, 0.0, 1.0)]


class _ScriptedEnv:
    """2 worlds, 2 agents, 3 landmarks: world 0 ends at step 2 (a success), world 1 never; touches scripted."""

    batch_size = torch.Size([2])

    def __init__(self):
        self.t = 0
        self.touches = [  # [worlds, agents, landmarks] per step
            [[[1, 0, 0], [0, 1, 0]], [[1, 0, 0], [1, 0, 0]]],
            [[[1, 0, 0], [0, 1, 0]], [[0, 1, 0], [1, 0, 0]]],
            *[[[[0, 1, 0], [1, 0, 0]], [[0, 1, 0], [0, 1, 0]]]] * 3,  # world 0 is done: these must not count
            [[[0, 1, 0], [1, 0, 0]], [[0, 1, 0], [0, 1, 0]]]]

    def reset(self):
        self.t = 0
        return TensorDict({}, batch_size=[2])

    def step(self, td):
        touches = torch.tensor(self.touches[self.t], dtype=torch.bool)
        self.t += 1
        done = torch.tensor([[self.t >= 2], [False]])
        nxt = TensorDict({keys.TOUCHES: touches, keys.DONE: done,
                          keys.AGENT_TERMINATED: torch.tensor([[[self.t >= 2], [self.t >= 2]], [[False], [False]]])},
                         batch_size=[2])
        return td.set("next", nxt)


def test_steps_on_landmarks_count_until_each_world_is_done():
    goal = torch.tensor([[[1, 1, 0]] * 2] * 2, dtype=torch.bool)
    landmark, success, length = _play(_ScriptedEnv(), lambda td: td, 6, goal)
    # world 0: agent 0 on landmark 0 for its 2 steps (not the 4 on landmark 1 after it ended), agent 1 on landmark 1
    # world 1 (6 steps): agent 0 on landmark 0 once, landmark 1 five times; agent 1 on landmark 0 twice, 1 four times
    assert landmark.tolist() == [[0, 1], [1, 1]] and success.tolist() == [True, False]
    assert length.tolist() == [2.0, 6.0]  # world 1 never ended: the step limit


def test_the_reports_roles_table_names_the_failing_pairs():
    from pathlib import Path

    from torchrl_decimsap.analysis.report import Run

    nan = float("nan")
    table = {"members": 2, "episodes_per_pair": 10, "goals": {
        "110": {"landmarks": [0, 1], "success": [[nan, 0.1], [0.9, nan]], "same_landmark": [[nan, 0.8], [0.0, nan]],
                "preference": [[1.0, 0.0], [0.5, 0.5]]},
        "011": {"landmarks": [1, 2], "success": [[nan, 1.0], [1.0, nan]], "same_landmark": [[nan, 0.0], [0.0, nan]],
                "preference": [[1.0, 0.0], [0.0, 1.0]]}}}
    run = Run(Path("r0"), {"seed": 3, "population": 2}, [], {}, method="population=2", roles=table)
    lines = role_lines({"population=2": [run], "none": [Run(Path("r1"), {"seed": 0}, [], {}, method="none")]})
    # goal 110: the pair fails in one slot order; both members end on landmark 0 in >= 0.8 of their episodes? member
    # 1 does not (0.5): failing, no fixed role. Goal 011: both hold a fixed role, on different landmarks.
    row = lambda lines: next(line for line in lines if line.startswith("| r0 "))  # noqa: E731
    assert row(lines) == "| r0 | population=2 | 3 | 10 | 2 | 1 | 0 | 0 | 110: 0-1 | n/a | n/a | n/a |"  # no lengths
    table["goals"]["110"]["preference"][1] = [0.85, 0.1]
    assert row(role_lines({"population=2": [run]})) == ("| r0 | population=2 | 3 | 10 | 2 | 1 | 1 | 1 | 110: 0-1 | "
                                                        "n/a | n/a | n/a |")
    table["goals"]["011"]["preference"][1] = [0.9, 0.1]  # now also the same fixed role in 011, which succeeds
    assert fixed_role_cells(table) == {("110", 0, 1), ("011", 0, 1)} and failing_cells(table) == {("110", 0, 1)}
    assert role_lines({"none": [Run(Path("r1"), {"seed": 0}, [], {}, method="none")]}) == []


def test_episode_length_by_how_a_pair_holds_its_roles():
    """3 members in goal "110": 0 fixed on landmark 0, 1 fixed on landmark 1, 2 flexible; 3 fixed on landmark 0.
    Each pair's cell is the mean of its two slot orders, and each kind averages its own cells only."""
    from pathlib import Path

    from torchrl_decimsap.analysis.report import Run
    from torchrl_decimsap.analysis.roles_report import length_by_role, role_kind

    nan = float("nan")
    assert role_kind([0.9, 0.1], [0.0, 0.8]) == "complementary" and role_kind([0.9, 0.1], [0.85, 0.1]) == "same"
    assert role_kind([0.9, 0.1], [0.5, 0.5]) == "flexible" and role_kind([0.5, 0.5], [0.5, 0.5]) == "flexible"
    length = [[nan, 20, 40, 100], [30, nan, 60, 26], [40, 70, nan, 50], [100, 24, 50, nan]]
    table = {"members": 4, "episodes_per_pair": 5, "goals": {"110": {
        "landmarks": [0, 1], "success": [[nan, 1, 1, 0], [1, nan, 1, 1], [1, 0.25, nan, 1], [0, 1, 1, nan]],
        "same_landmark": [[0.0] * 4] * 4, "preference": [[1.0, 0.0], [0.0, 0.9], [0.5, 0.5], [0.95, 0.0]],
        "length": length, "length_success": [[nan, 20, 40, nan], [30, nan, 40, 26], [30, 50, nan, 50],
                                             [nan, 22, 50, nan]]}}}
    by_kind = length_by_role(table)
    # complementary: 0-1 (25), 1-3 (25); flexible: 0-2 (40), 1-2 (65), 2-3 (50); same: 0-3 (100)
    assert by_kind["complementary"] == (25.0, 2) and by_kind["same"] == (100.0, 1)
    assert by_kind["flexible"] == (pytest.approx(155 / 3), 3)
    # successful episodes: 0-3 never succeeded (no cell), 1-3 has 24, 0-2 35, and 1-2 (40 x 1 + 50 x 0.25) / 1.25
    # = 42, its order 2-1 weighing a quarter as it succeeded in a quarter of its episodes
    assert length_by_role(table, key="length_success") == {
        "complementary": (24.5, 2), "flexible": (pytest.approx(127 / 3), 3),
        "same": (pytest.approx(float("nan"), nan_ok=True), 0)}
    del table["goals"]["110"]["length"]
    assert all(n == 0 for _, n in length_by_role(table).values())
    table["goals"]["110"]["length"] = length
    run = Run(Path("r0"), {"seed": 3, "population": 4}, [], {}, method="population=4", roles=table)
    assert next(line for line in role_lines({"p": [run]}) if line.startswith("| r0 ")).endswith(
        "| 25.0 / 24.5 (2) | 51.7 / 42.3 (3) | 100.0 / n/a (1) |")


def test_roles_routes_each_worlds_members_to_its_landmarks(monkeypatch):
    """With the episodes scripted by member (member 0 stands on the goal's first landmark, the others on its
    second), each member's preference and each pair's same-landmark share must come out per member, whatever its
    slot: a slot-order or world-order mix-up breaks it."""
    import torchrl_decimsap.training.roles as roles_module
    from torchrl_decimsap.hydra_config import compose_config
    from torchrl_decimsap.training import build

    def scripted(env, policy, max_steps, goal_hot):
        members = env.transform[-1].members
        first = goal_hot[0, 0].nonzero().flatten()
        landmark = torch.where(members == 0, first[0], first[1])
        return landmark, landmark[:, 0] != landmark[:, 1], (10 * members[:, 0] + members[:, 1]).float()

    monkeypatch.setattr(roles_module, "_play", scripted)
    tiny = ["env.num_envs=4", "env.max_steps=10", "model.hidden=8", "logger=none", "progress=false",
            "collector.workers=0", "population=3", "coordinator=gcg"]
    cfg = compose_config(tiny)
    table = roles_module.roles(cfg, build(cfg), episodes=2)
    assert sorted(table["goals"]) == ["011", "101", "110"] and table["episodes_per_pair"] == 2
    for t in table["goals"].values():
        assert t["preference"] == [[1.0, 0.0], [0.0, 1.0], [0.0, 1.0]]
        same, success = torch.tensor(t["same_landmark"]), torch.tensor(t["success"])
        assert same[1, 2] == same[2, 1] == 1.0 and same[0, 1] == same[2, 0] == 0.0
        assert success[0, 2] == success[1, 0] == 1.0 and success[1, 2] == 0.0
        assert t["length"][2][1] == 21.0 and t["length"][1][2] == 12.0  # each pair's own episodes


def test_roles_of_a_pair_without_a_population(monkeypatch):
    """population=None: the two agents are members 0 and 1 in their own slots; with both scripted onto the goal's
    second landmark the pair (0, 1) fails every goal with the same fixed role, and (1, 0) was never played."""
    import torchrl_decimsap.training.roles as roles_module
    from torchrl_decimsap.hydra_config import compose_config
    from torchrl_decimsap.training import build

    def scripted(env, policy, max_steps, goal_hot):
        assert type(env.transform).__name__ == "GoalConditioning"  # no FixedMembers appended
        second = goal_hot[0, 0].nonzero().flatten()[1]
        landmark = torch.full((env.batch_size[0], 2), int(second))
        return landmark, torch.zeros(env.batch_size[0], dtype=torch.bool), torch.full((env.batch_size[0],), 10.0)

    monkeypatch.setattr(roles_module, "_play", scripted)
    cfg = compose_config(["env.num_envs=4", "env.max_steps=10", "model.hidden=8", "logger=none", "progress=false",
                          "collector.workers=0", "coordinator=gcg"])
    table = roles_module.roles(cfg, build(cfg), episodes=3)
    assert table["members"] == 2 and sorted(table["goals"]) == ["011", "101", "110"]
    for t in table["goals"].values():
        assert t["preference"] == [[0.0, 1.0], [0.0, 1.0]]
        assert t["success"][0][1] == 0.0 and t["same_landmark"][0][1] == 1.0
        assert t["success"][1][0] != t["success"][1][0]  # NaN: agent 1 never plays slot 0
    assert [(g, a, b) for g, a, b, _, _ in failing_pairs(table)] == [("110", 0, 1), ("101", 0, 1), ("011", 0, 1)]
    assert fixed_role_cells(table) == {("110", 0, 1), ("101", 0, 1), ("011", 0, 1)}
