"""The game alone with the solved reward (coordination/standin.py, docs/COORDINATION.md (f)): the payoffs of
policies that solve every goal, under which the paper's risky follower pays."""

import pytest
import torch

from torchrl_decimsap import GoalSpace
from torchrl_decimsap.coordination.standin import play


def test_the_solved_reward_pays_the_risky_follower_and_follows_spec_3s_touch_rule():
    """standin.solved_reward: policies that solve every goal with fixed roles (agent i takes the i-th landmark
    of a cooperative goal). The follower (agent 1, landmark 1 of "110") that reads the leader's individual "100"
    as "110" is paid 1 (the leader's finished body keeps touching landmark 0), reading it right pays 0.5; with
    the leader on "010" the same reading pays nothing (both on landmark 1). The plain stand-in pays neither."""
    from torchrl_decimsap.coordination.standin import solved_reward, standin_reward

    gs = GoalSpace(3, beta=2.0)

    def paid(reward, a, b, **kw):
        return reward(torch.tensor([[gs.names.index(a), gs.names.index(b)]]), gs, **kw)[0].tolist()

    assert paid(solved_reward, "100", "110") == [0.5, 1.0] and paid(standin_reward, "100", "110") == [0.5, 0.0]
    assert paid(solved_reward, "100", "100") == [0.5, 0.5]
    assert paid(solved_reward, "010", "110") == [0.5, 0.0]
    assert paid(solved_reward, "110", "110") == [1.0, 1.0]
    assert paid(solved_reward, "110", "010") == [1.0, 0.5]  # the timid follower: the leader is paid, it gets 0.5
    assert paid(solved_reward, "001", "011") == [0.5, 0.0] and paid(solved_reward, "010", "011") == [0.5, 1.0]
    roles = torch.ones(gs.n_goals, dtype=torch.long)  # swapped roles: agent 1 takes the first landmark
    assert paid(solved_reward, "010", "110", roles=roles) == [0.5, 1.0]
    assert paid(solved_reward, "100", "110", roles=roles) == [0.5, 0.0]


def test_with_the_risky_followers_payoffs_the_game_alone_loses_alignment_and_more_at_higher_beta():
    """The game alone (3 landmarks, M = 30, the paper's T) aligns under the plain stand-in, which pays a
    cooperative goal only when shared; under the solved reward the misreadings pay, so it settles well below
    1 (docs/RESULTS.md, the main job), lower at beta 4 than at 2 (the paper's claim 5), and lower still when the
    cooperative goals pay only late (coop_ramp: the followers learn to read every message as an individual
    goal first)."""
    def last10(beta, seeds=3, **kw):
        runs = [play(GoalSpace(3, beta=beta), updates=100, episodes=200, seed=s, messages=30, **kw) for s in range(seeds)]
        return [sum(r[-10:]) / 10 for r in runs]

    plain, solved = last10(2.0, reward="standin"), last10(2.0, reward="solved")
    assert min(plain) >= 0.95 and max(solved) < 0.85, (plain, solved)
    assert sum(last10(4.0, reward="solved")) / 3 < sum(solved) / 3 - 0.1
    assert sum(last10(2.0, reward="solved", coop_ramp=50)) / 3 < sum(solved) / 3 - 0.2


def test_the_standin_refuses_a_negative_coop_ramp_and_an_unknown_reward_before_playing(capsys):
    from torchrl_decimsap.coordination.standin import main

    with pytest.raises(SystemExit):
        main(["--coop-ramp", "-1"])
    assert "--coop-ramp -1 is not allowed; allowed: 0 (off) or a number of updates > 0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["--reward", "shared"])
    assert "invalid choice: 'shared'" in capsys.readouterr().err


def test_the_standin_cli_plays_the_solved_reward_and_counts_its_risky_followers(capsys):
    """``standin --reward solved``: the all-goals rows are played with the solved reward (a CLI that ignored it
    would align as the plain stand-in does) and say which misreadings the end matrices hold."""
    import json

    from torchrl_decimsap.coordination.standin import main

    main(["--landmarks", "3", "--betas", "4", "--messages", "30", "--updates", "60", "--episodes", "200",
          "--seeds", "2", "--reward", "solved"])
    row = [json.loads(line) for line in capsys.readouterr().out.splitlines()][-1]
    assert row["goal_set"] == "all" and row["reward"] == "solved"
    assert max(row["last_20_updates"]) < 0.9 and row["misread_cells"]["risky follower"] > 0, row
