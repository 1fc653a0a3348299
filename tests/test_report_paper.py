"""The report against the paper (SPEC 6, 8): the paper's reference values, the authors' measure and the env steps
at which a run first reaches the paper's value, by hand; the commit line."""

import math

import numpy as np
import pytest

from fake_runs import fake_run

from torchrl_decimsap.analysis.report import Run, write_report
from torchrl_decimsap.hydra_config import compose_config


def test_paper_reference_for_six_landmarks_beta_2_only():
    """SPEC 8: the paper's final values (authors' measure) for 6 landmarks, beta 2; none for 3 landmarks, another
    beta, cooperative goals only, or an aligned baseline at another target than its default 50 %."""
    from dataclasses import asdict

    from torchrl_decimsap.analysis.paper import paper_cell, paper_reference

    ref = lambda *o: paper_reference(asdict(compose_config(list(o))))  # noqa: E731
    assert ref("experiment=main_6landmarks", "coordinator=gcg") == (0.9144, 0.0044, 42_600_000)
    assert ref("experiment=main_6landmarks", "coordinator=independent") == (0.8277, 0.0436, 42_600_000)
    assert ref("experiment=main_6landmarks", "coordinator=centralized") == (0.9166, None, 42_600_000)
    assert ref("experiment=main_6landmarks", "coordinator=aligned") == (0.9133, 0.0027, 42_600_000)
    assert ref("experiment=main_6landmarks", "coordinator=aligned", "coordinator.target_alignment=0.5") is not None
    assert ref("experiment=main_6landmarks", "coordinator=gcg", "population=4") is None
    assert ref("experiment=main_6landmarks", "coordinator=aligned", "coordinator.p=0.5") is None
    assert ref("experiment=main_6landmarks", "coordinator=aligned", "coordinator.target_alignment=0.8") is None
    assert ref("experiment=main_3landmarks", "coordinator=gcg") is None
    assert ref("experiment=main_6landmarks", "coordinator=gcg", "beta=8") is None
    assert ref("experiment=main_6landmarks", "coordinator=gcg", "env.goal_set=cooperative") is None
    assert ref("experiment=main_6landmarks", "coordinator=both_goals") is None
    assert ref("experiment=main_6landmarks", "coordinator=gcg", "algorithm=ippo_paper") is not None
    for other in ("algorithm=mappo", "model=gru", "sampler=learning_progress", "eval_authors_steps=1000",
                  "eval_deterministic=true", "coordinator.messages=21", "env.n_agents=3"):
        assert ref("experiment=main_6landmarks", "coordinator=gcg", other) is None, other  # not comparable
    assert paper_cell((0.9144, 0.0044, 42_600_000)) == "0.9144 +- 0.0044 at 42.6 M"
    assert paper_cell((0.9166, None, 42_600_000)) == "0.9166 at 42.6 M" and paper_cell(None) == "n/a"


def test_authors_measure_and_first_reach_by_hand():
    """The method table's final authors' measure (the last value logged, NaN-safe) and, against the paper's gcg
    mean 0.9144, the env steps at which each seed first reaches it."""
    from torchrl_decimsap.analysis.paper import first_reach
    from torchrl_decimsap.analysis.report import method_table, table_lines

    gcg = [fake_run("s0", {100: 0.90, 300: 0.92, 400: 0.91}, seed=0),  # reaches 0.9144 at 300, final 0.91
           fake_run("s1", {100: 0.95, 400: 0.93}, seed=1),  # at 100, final 0.93
           fake_run("s2", {100: 0.80, 400: 0.85}, seed=2)]  # never: max 0.85, final 0.85
    assert first_reach(gcg[0], 0.9144) == (300, 0.92) and first_reach(gcg[2], 0.9144) == (None, 0.85)
    assert first_reach(gcg[0], 0.90) == (100, 0.92)  # at least the value: equal counts
    half = [fake_run("h0", {400: 0.95}, "centralized", seed=0), fake_run("h1", {}, "centralized", seed=1),
            fake_run("h2", {400: 0.90}, "centralized", seed=2)]  # one seed without the measure
    first, never = first_reach(half[1], 0.9)
    assert first is None and math.isnan(never)
    three = fake_run("t0", {}, layout="landmarks3")
    three.method = "gcg 3 landmarks"
    groups = {"gcg": gcg, "centralized": half, "gcg 3 landmarks": [three]}
    table = method_table(groups, reps=200)
    row = table["gcg"]
    finals = np.array([0.91, 0.93, 0.85])
    assert row["authors_runs"] == 3 and row["authors_mean"] == pytest.approx(finals.mean())
    assert row["authors_std"] == pytest.approx(finals.std()) and row["authors_iqm"] == pytest.approx(finals.mean())
    assert row["mean"] == pytest.approx(0.8)  # ours, beside it, unchanged
    assert row["paper"] == (0.9144, 0.0044, 42_600_000)
    assert row["first_reach"] == [(0, 300, 0.92), (1, 100, 0.95), (2, None, 0.85)]
    assert table["centralized"]["authors_runs"] == 2
    assert table["centralized"]["authors_mean"] == pytest.approx(0.925)
    none = table["gcg 3 landmarks"]
    assert none["authors_runs"] == 0 and math.isnan(none["authors_mean"]) and none["paper"] is None
    lines = table_lines(table)
    assert "| authors' measure: IQM [95 % CI] | mean +- std | paper (authors' measure) |" in lines[0]
    assert lines[0].endswith("| first reaches the paper's value |")
    assert all(line.count("|") == lines[0].count("|") for line in lines)
    gcg_line, central_line, none_line = lines[2:]
    assert gcg_line.startswith("| gcg | 3 | 3 of 3 | 0.800 [0.800, 0.800] | 0.800 +- 0.000 |")
    assert "| 0.897 [0.850, 0.930] | 0.897 +- 0.034 | 0.9144 +- 0.0044 at 42.6 M |" in gcg_line
    assert gcg_line.endswith("| median 300 (seed 0: 300, seed 1: 100, seed 2: not reached (max 0.850)) |")
    assert "(2 of 3 runs) | 0.925 +- 0.025 | 0.9166 at 42.6 M |" in central_line  # reach 0.9166: seed 0 only
    assert central_line.endswith("| median not reached (seed 0: 400, seed 1: not logged, seed 2: not reached "
                                 "(max 0.900)) |")
    assert "| 0.800 +- 0.000 | n/a | n/a | n/a |" in none_line and none_line.endswith("| n/a |")
    # no method with a reference: no paper columns
    alone = table_lines(method_table({"gcg 3 landmarks": groups["gcg 3 landmarks"]}, reps=50))
    assert "paper" not in alone[0] and alone[1].count("---") == 11 and " n/a | n/a | " in alone[2]


def test_commit_line_by_hand():
    """The code the runs were made with (provenance.json): one commit, several, a resume at another commit, a
    modified work tree, no provenance."""
    from torchrl_decimsap.analysis.report import provenance_line

    a, b = "a" * 7 + "1" * 33, "b" * 7 + "2" * 33
    start = lambda commit, dirty=False: {"commit": commit, "dirty": dirty, "time": "t"}  # noqa: E731
    clean = [fake_run(f"s{i}", {}, provenance=[start(a)]) for i in range(3)]
    assert provenance_line(clean) == "Code: all 3 runs at commit aaaaaaa."
    mixed = clean[:2] + [fake_run("s2", {}, provenance=[start(a), start(b, True)])]
    assert provenance_line(mixed) == (
        "Code: commit aaaaaaa (3 runs), commit bbbbbbb (1 run); resumed at another commit than started: "
        "s2 (aaaaaaa -> bbbbbbb); **from a modified work tree**: 1 of 3 runs (not reproducible from the commit "
        "alone).")
    unknown = provenance_line(clean[:1] + [fake_run("x", {})])
    assert unknown == ("Code: commit aaaaaaa (1 run), commit unknown (no git checkout or no provenance) (1 run); "
                       "work tree state unknown for 1 run.")


def test_report_with_the_paper_columns(tmp_path):
    """A report on run directories written by hand (6 landmarks, beta 2): the paper's columns, the commit line and
    the figure of the authors' measure."""
    import json

    import yaml

    from torchrl_decimsap.training.logging import write_metrics

    commit = "c" * 40
    runs = [fake_run("0_gcg_s0", {100: 0.90, 300: 0.92, 400: 0.91}, seed=0),
            fake_run("1_gcg_s1", {100: 0.95, 400: 0.93}, seed=1),
            fake_run("2_independent_s0", {400: 0.80}, "independent", seed=0)]
    for r in runs:
        d = tmp_path / r.name
        d.mkdir()
        (d / "config.yaml").write_text(yaml.safe_dump(r.config))
        write_metrics(d, r.rows)
        (d / "summary.json").write_text(json.dumps(r.summary))
        (d / "provenance.json").write_text(json.dumps([{"commit": commit, "dirty": False, "time": r.name}]))
    text = write_report([tmp_path], tmp_path / "report.md", reps=100).read_text()
    assert ("| coordinator=gcg | 2 | 2 of 2 | 0.800 [0.800, 0.800] | 0.800 +- 0.000 | 0.920 [0.910, 0.930] | "
            "0.920 +- 0.010 | 0.9144 +- 0.0044 at 42.6 M |") in text
    assert "| median 200 (seed 0: 300, seed 1: 100) |" in text
    assert "| 0.800 [0.800, 0.800] | 0.800 +- 0.000 | 0.8277 +- 0.0436 at 42.6 M |" in text
    assert "| median not reached (seed 0: not reached (max 0.800)) |" in text
    assert "Code: all 3 runs at commit ccccccc." in text
    assert (tmp_path / "report_figures" / "curves_authors.png").stat().st_size > 1000


def test_first_reach_compares_at_the_papers_four_digits():
    """0.91436 is 0.9144 to the paper's (and the export's) 4 significant digits: it reaches gcg's 0.9144, read
    from a run directory as from an export; 0.91434 does not."""
    from torchrl_decimsap.analysis.paper import first_reach

    assert first_reach(fake_run("a", {100: 0.91434, 200: 0.91436}, seed=0), 0.9144)[0] == 200


def test_the_authors_measure_from_the_episode_counts_alone_by_hand():
    """3 landmarks, beta 2 (constant 1.5): 10 counted episodes per individual goal (group reward 1 each when
    solved) and 5 per cooperative goal (2 each) give (30 + 30) / 45 / 1.5 = 0.889 if every episode was solved; a
    logged 0.8 then missed 0.089; with equal counts the value is 1."""
    from torchrl_decimsap.analysis.authors_speed import authors_if_solved, authors_speed_lines
    from torchrl_decimsap.goals import GoalSpace

    names = GoalSpace(3).names
    def run(counts, measure, seed):
        row = {"iteration": 1, "frames": 100, "eval/reward_normalized_authors": measure,
               **{f"eval/goal/{g}/authors_episodes": c for g, c in zip(names, counts)}}
        config = {"seed": seed, "beta": 2.0, "env": {"layout": "landmarks3", "goal_set": "all", "n_agents": 2}}
        return Run(f"r{seed}", config, [{"iteration": 0, "frames": 0}, row], {}, method="gcg")

    slow = authors_if_solved(run([10, 10, 10, 5, 5, 5], 0.8, 0))
    assert slow["if_solved"] == pytest.approx(60 / 45 / 1.5) and slow["cooperative_share"] == pytest.approx(1 / 3)
    assert slow["individual"] == 10 and slow["cooperative"] == 5 and slow["measure"] == 0.8
    assert authors_if_solved(run([7] * 6, 1.0, 1))["if_solved"] == pytest.approx(1.0)
    row = authors_speed_lines({"gcg": [run([10, 10, 10, 5, 5, 5], 0.8, 0), run([7] * 6, 1.0, 1)]})[-1]
    assert row == "| gcg | 2 | 0.900 +- 0.100 | 0.944 +- 0.056 | 0.044 +- 0.044 | 0.417 +- 0.083 | 8 +- 2 | 6 +- 1 |"
    later = run([10, 10, 10, 5, 5, 5], 0.8, 3)  # an earlier evaluation with other counts: the last one counts
    later.rows.insert(1, {"iteration": 1, "frames": 50, "eval/reward_normalized_authors": 1.0,
                          **{f"eval/goal/{g}/authors_episodes": 7 for g in names}})
    last = authors_if_solved(later)
    assert last["frames"] == 100 and last["measure"] == 0.8 and last["if_solved"] == pytest.approx(60 / 45 / 1.5)
    only_cooperative = run([10, 10, 10, 5, 5, 5], 0.8, 4)
    only_cooperative.config["env"]["goal_set"] = "cooperative"
    for g in names[:3]:  # a cooperative-only goal set: no individual goal evaluated
        del only_cooperative.rows[-1][f"eval/goal/{g}/authors_episodes"]
    assert authors_speed_lines({"c": [only_cooperative]})[-1].endswith("| n/a | 5 +- 0 |")
    no_counts = Run("n", run([1] * 6, 1.0, 2).config, [{"iteration": 1, "frames": 1}], {}, method="x")
    assert authors_if_solved(no_counts) is None and authors_speed_lines({"x": [no_counts]}) == []
