"""Misread goals of the Goal-coordination game by what they pay (analysis/misreadings.py, issue 12 item 4)."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch
from tensordict import TensorDict

from torchrl_decimsap.analysis import misreadings as mr
from torchrl_decimsap.analysis import report
from torchrl_decimsap.coordination import make_strategy
from torchrl_decimsap.coordination.standin import standin_reward
from torchrl_decimsap.goals import GoalSpace
from torchrl_decimsap.measures import alignment
from torchrl_decimsap.samplers import UniformSampler

SAMPLE = Path(__file__).parent / "data" / "export_sample"
GS3 = GoalSpace(3, beta=2.0)  # names: 100 010 001 110 101 011


def kind(goal: str, read: str, gs: GoalSpace = GS3) -> str:
    return mr.misreading_kind(gs, gs.names.index(goal), gs.names.index(read))


def test_kinds_follow_what_each_agent_is_paid():
    assert kind("100", "010") == "neutral"  # both reach their own landmark, 1/beta each, as when aligned
    assert kind("100", "110") == "risky follower" and kind("001", "101") == "risky follower"
    assert kind("100", "011") == "costly"  # the follower needs two agents on 1 and 2; the leader is on 0
    assert kind("110", "010") == "timid follower" and kind("011", "001") == "timid follower"
    assert kind("110", "001") == "costly" and kind("110", "101") == "costly"
    gs6 = GoalSpace(6)
    assert kind("000001", "010001", gs6) == "risky follower" and kind("000001", "001010", gs6) == "costly"
    with pytest.raises(ValueError, match="read as itself"):
        kind("110", "110")


def conventions(n: int = 2, messages: int = 8) -> torch.Tensor:
    """Every owner sends message g for goal g and reads message g as goal g, each cell at its goal's reward."""
    C = torch.zeros(n, GS3.n_goals, messages)
    for g in range(GS3.n_goals):
        C[:, g, g] = float(GS3.rewards[g])
    return C


def test_the_misread_cells_of_constructed_matrices_and_the_alignment_they_give():
    C = conventions()
    assert mr.misreadings(C, GS3) == [] and mr.greedy_alignment(C, GS3) == 1.0
    C[0, 0, 7] = 0.6  # leader 0 sends message 7 for "100" ...
    C[1, 3, 7] = 0.9  # ... which follower 1 reads as "110": a risky follower
    C[1, 5] = 0.0  # agent 1 was never paid on "011": as a leader its best message is 0, read by follower 0 as
    # "100" (unrewarded); as a follower it reads leader 0's message 5 for "011" as "100" (its column is all 0)
    found = mr.misreadings(C, GS3)
    assert [(f["leader"], f["follower"], f["goal"], f["read"], f["message"], f["kind"]) for f in found] == [
        (0, 1, "100", "110", 7, "risky follower"), (0, 1, "011", "100", 5, "costly"),
        (1, 0, "011", "100", 0, "unrewarded")]
    assert found[0]["leader_value"] == pytest.approx(0.6) and found[0]["read_value"] == pytest.approx(0.9)
    assert found[0]["aligned_value"] == 0.0 and found[1]["leader_value"] == 1.0 and found[2]["leader_value"] == 0
    assert mr.kind_counts(found) == {"neutral": 0, "risky follower": 1, "timid follower": 0, "costly": 1,
                                     "unrewarded": 1}
    # counted episodes: leader 0 on its 3 cooperative goals ("110", "101" aligned, "011" not) and on "100" read
    # as "110" (not); leader 1 on its 3 ("011" not): 4 of 7
    assert mr.greedy_alignment(C, GS3) == pytest.approx(4 / 7)


def test_neutral_misreadings_lower_agreement_but_not_alignment():
    C = conventions()
    C[1, 0, 1], C[1, 1, 0] = 0.7, 0.7  # agent 1 swaps messages 0 and 1 of "100" and "010", as leader and follower
    found = mr.misreadings(C, GS3)
    assert [(f["leader"], f["goal"], f["read"]) for f in found] == [
        (0, "100", "010"), (0, "010", "100"), (1, "100", "010"), (1, "010", "100")]
    assert {f["kind"] for f in found} == {"neutral"} and mr.greedy_alignment(C, GS3) == 1.0
    with pytest.raises(ValueError, match="owners, 6 goals"):
        mr.misreadings(C[0], GS3)


def settled_game(gs: GoalSpace, gen: torch.Generator):
    """The stand-in game (SPEC 5's rule, rewards from the goals alone) after 30 updates of 500 episodes."""
    game, sampler = make_strategy("gcg", gs, 2), UniformSampler(2, gs.n_goals)
    for _ in range(30):
        a = game.assign(500, sampler, gen)
        game.update(TensorDict({"goal_index": a.goal_index, "message": a.message, "is_leader": a.is_leader,
                                "episode_reward": standin_reward(a.goal_index, gs)}, batch_size=a.goal_index.shape),
                    gen)
    return game, sampler


@pytest.mark.parametrize("seed", [1, 2])
def test_greedy_alignment_is_the_alignment_the_game_then_plays(seed):
    """The stand-in game on 6 landmarks settles below full alignment for these seeds (unrewarded cooperative
    goals); the alignment of the episodes it then hands out is the one its matrices' misreadings give."""
    gs, gen = GoalSpace(6, beta=2.0), torch.Generator().manual_seed(seed)
    game, sampler = settled_game(gs, gen)
    greedy = mr.greedy_alignment(game.matrices, gs)
    assert greedy < 0.95  # a real shortfall, so that the match below means something
    played = alignment(game.assign(20000, sampler, gen).goal_index, gs)
    assert played == pytest.approx(greedy, abs=0.02)
    assert mr.kind_counts(mr.misreadings(game.matrices, gs))["unrewarded"] > 0


@pytest.mark.parametrize("beta", [2.0, 8.0])
def test_played_alignment_is_the_alignment_the_softmax_game_gives_also_where_greedy_is_not(beta):
    """At beta 8 an individual goal's cells differ by at most 1/8 (3.75 T): its messages are not near-certain,
    and the alignment the game then hands out is well below the greedy value; the played (softmax) value
    matches it at both betas, and equals the greedy one as the temperature goes to 0."""
    gs, gen = GoalSpace(6, beta=beta), torch.Generator().manual_seed(1)
    game, sampler = settled_game(gs, gen)
    measured = alignment(game.assign(40000, sampler, gen).goal_index, gs)
    greedy, played = mr.greedy_alignment(game.matrices, gs), mr.played_alignment(game.matrices, gs, game.temperature)
    assert played == pytest.approx(measured, abs=0.01)
    if beta == 8.0:
        assert greedy - measured > 0.1  # where the two differ, the softmax one is the game's
    assert mr.played_alignment(game.matrices, gs, 1e-4) == pytest.approx(greedy, abs=1e-3)  # ties split


def test_unread_goals_are_the_goals_no_message_decodes_to():
    """With as many messages as goals (6), follower 1 reading "100" from messages 0 and 3 leaves "110" unread:
    leader 0's "110" (message 3) is misread, and no message is left to give it (the paper's deadlock)."""
    C = conventions(messages=GS3.n_goals)
    assert mr.unread_goals(C, GS3) == [[], []]
    C[1, 0, 3] = 0.4  # follower 1 reads message 3 as "100" (its "110" cell 1.0 -> 0.3 below); as a leader it
    C[1, 3, 3] = 0.3  # still sends message 0 for "100" (0.5 > 0.4) and 3 for "110"
    assert mr.unread_goals(C, GS3) == [[], ["110"]]
    assert [(f["leader"], f["goal"], f["read"]) for f in mr.misreadings(C, GS3)] == [(0, "110", "100")]
    assert mr.unread_cell(mr.unread_goals(C, GS3)) == "0 / 1 (follower 1: 110)"
    wider = conventions(messages=8)  # two free messages: reading "100" from message 6 too leaves every goal read
    wider[1, 0, 6] = 0.4
    assert mr.unread_goals(wider, GS3) == [[], []] and mr.unread_cell([[], []]) == "0 / 0"


def test_the_report_and_the_cli_list_each_gcg_runs_misreadings(tmp_path, capsys):
    report.main([str(SAMPLE), "--out", str(tmp_path / "report.md"), "--reps", "20"])
    text = (tmp_path / "report.md").read_text()
    table = text[text.index("Misread goals at the end"):].split("\n\n")[1].splitlines()
    assert table[0].startswith("| run | env steps | cells | misread | neutral |")
    assert table[0].endswith("| unread goals | examples |") and all(line.count(" | ") == 11 for line in table[2:])
    assert sorted(line.split(" | ")[0] for line in table[2:]) == ["| 0_gcg_s0", "| 1_gcg_s1"]  # gcg runs only
    mr.main([str(SAMPLE / "0_gcg_s0.run.json.gz"), str(SAMPLE / "2_independent_s0.run.json.gz")])
    out = capsys.readouterr().out
    assert "0_gcg_s0 at " in out and "misread cells" in out and "2_independent_s0: no gcg snapshot" in out
    assert ", played 0." in out or ", played 1." in out
    assert "unread goals per follower " in out
    with pytest.raises(SystemExit) as stop:
        mr.main([str(tmp_path / "missing")])
    assert stop.value.code == 2
