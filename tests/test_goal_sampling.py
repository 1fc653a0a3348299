"""Goal sampling by learning progress in the report (analysis/goal_sampling.py): the sampler's state read from a
run's last checkpoint counts every training episode, survives the export, and the report's table says which goals
the agents trained on."""

import pytest
import torch
from fake_runs import fake_run
from test_runs import TINY

from torchrl_decimsap.analysis.export import export_runs, load_export
from torchrl_decimsap.analysis.goal_sampling import (goal_sampling_lines, individual_share_by_part,
                                                    practice_over_time_lines, sampled_alignment)
from torchrl_decimsap.analysis.runs import load_run_dir
from torchrl_decimsap.hydra_config import compose_config
from torchrl_decimsap.samplers import LearningProgressSampler
from torchrl_decimsap.training import train


def test_the_samplers_state_counts_every_training_episode_and_survives_the_export(tmp_path):
    lp = tmp_path / "sweep" / "0_lp"
    train(compose_config(TINY + [f"run_dir={lp}", "sampler=learning_progress", "sampler.window=2",
                                 "coordinator=independent"]))
    run = load_run_dir(lp)
    s = run.sampler
    episodes = sum(r.get("train/episodes") or 0 for r in run.rows)
    assert episodes > 10 and s["frames"] == run.frames
    assert [sum(c) for c in s["counts"]] == [episodes, episodes]  # every agent's every training episode
    assert all(sum(row) == pytest.approx(1.0) for row in s["share"] + s["probs"])
    assert min(min(row) for row in s["probs"]) >= 0.4 / 6 - 1e-9  # eps uniform under every goal
    back = load_export(export_runs([tmp_path / "sweep"], tmp_path / "out")[0][0]).sampler
    assert back["counts"] == s["counts"] and back["probs"][0][0] == pytest.approx(s["probs"][0][0], rel=1e-3)
    line = goal_sampling_lines([run])[-1]
    assert line.startswith("| 0_lp | ") and line.count("|") == 9
    logged = [sum(r[f"train/goal/{g}/share"] * r["train/episodes"] * 2 for g in ("100", "010", "001"))
              for r in run.train_rows() if r["train/episodes"]]  # the logged shares as counts of individual goals
    assert sum(logged) == pytest.approx(sum(sum(c[:3]) for c in s["counts"]))  # = the sampler's own counts
    uniform = tmp_path / "uniform"
    train(compose_config(TINY + [f"run_dir={uniform}"]))
    assert load_run_dir(uniform).sampler is None and goal_sampling_lines([load_run_dir(uniform)]) == []


def test_the_table_by_hand():
    """Two agents on 3 landmarks (goals 100, 010, 001, 110, 101, 011): the shares averaged over agents, the
    individual goals' share beside uniform's 0.5, the probabilities and learning progress from the sampler."""
    sampler = LearningProgressSampler(2, 6, eps=0.4, window=1)
    sampler.history[0, 0] = torch.tensor([0.0, 1.0])  # agent 0, goal 100: learning progress 1; all else 0
    sampler.counts[:] = 2
    run = fake_run("r", {}, strategy="independent", layout="landmarks3")
    counts = [[4, 2, 2, 0, 0, 0], [2, 2, 2, 2, 1, 1]]
    run.sampler = {"frames": 400, "counts": counts, "share": [[c / sum(row) for c in row] for row in counts],
                   "probs": sampler.probs().tolist(), "learning_progress": sampler.learning_progress().tolist()}
    assert goal_sampling_lines([run])[-1] == (
        "| r | independent | 0.0 M | 0.350 0.225 0.225 0.100 0.050 0.050 | 0.800 (0.500) | "
        "0.417 0.117 0.117 0.117 0.117 0.117 | 0.500 0.000 0.000 0.000 0.000 0.000 | 0.056 / 0.500 |")
    # from the end probabilities: agent 0 holds each cooperative goal with 0.4 / 6, agent 1 (uniform) with 1 / 6;
    # both the same one 3 x 1/15 x 1/6 = 1/30, some cooperative goal 1 - (1 - 1/5)(1 - 1/2) = 0.6: 1/18 = 0.056;
    # the measured alignment is the rows' 0.5
    assert sampled_alignment([[1 / 6] * 6] * 2, [3, 4, 5]) == pytest.approx(1 / 9)  # uniform: 3/36 over 3/4
    run.config["coordinator"]["strategy"] = "centralized"  # hands one goal to both: the probabilities do not say
    assert goal_sampling_lines([run])[-1].endswith("| n/a / 0.500 |")


def test_the_individual_goals_share_by_fifth_of_training():
    """Ten training rows of 3 landmarks, individual goals 0.8 of the episodes in the first two and 0.2 after:
    the fifths' means by hand; a run without the logged share (made before it) gets no row."""
    run = fake_run("r", {}, strategy="independent", layout="landmarks3")
    shares = [0.8] * 2 + [0.2] * 8
    run.rows = [{"iteration": i, "frames": 100 * (i + 1), "train/alignment": 0.1,
                 **{f"train/goal/{g}/share": s / 3 for g in ("100", "010", "001")},
                 **{f"train/goal/{g}/share": (1 - s) / 3 for g in ("110", "101", "011")}}
                for i, s in enumerate(shares)]
    assert individual_share_by_part(run) == pytest.approx([0.8, 0.2, 0.2, 0.2, 0.2])
    assert practice_over_time_lines([run])[-1] == (
        "| r | independent | 0.0 M | 0.800 | 0.200 | 0.200 | 0.200 | 0.200 | 0.500 |")
    for r in run.rows:
        del r["train/goal/100/share"]
    assert individual_share_by_part(run) is None and practice_over_time_lines([run]) == []
