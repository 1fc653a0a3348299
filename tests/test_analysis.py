"""Reproduction tools: statistics against hand-computed values, presets, a joblib multirun turned into a report."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from torchrl_decimsap.analysis.report import Run, at_fraction, load_runs, parse_where, write_report
from torchrl_decimsap.analysis.statistics import interval_estimates, iqm
from torchrl_decimsap.hydra_config import compose_config

PRESETS = ["main_6landmarks", "main_3landmarks", "gcg_schedules", "cooperative_only", "both_goals_ctde", "recurrent",
           "learning_progress", "beta", "messages", "population"]


def test_iqm_and_intervals_by_hand():
    scores = np.array([0.1, 0.2, 0.3, 0.4, 0.9])
    assert iqm(scores) == pytest.approx(0.3)  # 25 % trimmed from each end: mean of 0.2, 0.3, 0.4
    assert iqm(np.array([1.0, 2.0, 3.0, 4.0])) == pytest.approx(2.5)  # mean of 2, 3
    est = interval_estimates({"a": scores, "b": np.array([0.5, 0.5, 0.5])}, reps=500)
    a = est["a"]
    assert a["runs"] == 5 and a["mean"] == pytest.approx(0.38) and a["std"] == pytest.approx(np.std(scores))
    assert 0.1 <= a["iqm_low"] <= a["iqm"] <= a["iqm_high"] <= 0.9
    assert est["b"]["iqm"] == est["b"]["iqm_low"] == est["b"]["iqm_high"] == 0.5


@pytest.mark.parametrize("preset", PRESETS)
def test_presets_compose(preset):
    cfg = compose_config([f"experiment={preset}"])
    assert cfg.threads == 1 and cfg.logger.group == preset


@pytest.mark.parametrize("preset", PRESETS)
def test_a_presets_sweep_folder_is_its_own_so_that_resume_finds_it(preset):
    """The preset's stable ``hydra.sweep.dir`` must win over the root config's dated one (the root's values come
    before the experiment's in the defaults list), or ``-m experiment=<preset> resume=true`` would start afresh."""
    from hydra import compose, initialize_config_dir
    from omegaconf import OmegaConf

    from torchrl_decimsap.hydra_config import CONF_DIR, register_configs

    register_configs()
    with initialize_config_dir(config_dir=str(CONF_DIR), version_base="1.3"):
        cfg = compose("config", overrides=[f"experiment={preset}"], return_hydra_config=True)
    assert OmegaConf.to_container(cfg.hydra.sweep)["dir"] == f"multirun/{preset}"


def test_joblib_multirun_and_report(tmp_path):
    tiny = ["env.num_envs=4", "env.max_steps=10", "algorithm.frames_per_batch=32", "algorithm.minibatch_size=16",
            "algorithm.epochs=1", "total_frames=64", "eval_every=1", "eval_episodes=1", "eval_authors_steps=20",
            "model.hidden=8", "logger=none", "progress=false"]
    cmd = [sys.executable, "-m", "torchrl_decimsap.train", "-m", "experiment=main_3landmarks",
           "coordinator=gcg,independent", "seed=0,1", f"hydra.sweep.dir={tmp_path}", *tiny]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "joblib" in (tmp_path / "multirun.yaml").read_text()
    runs = load_runs(tmp_path)
    assert sorted(r.method for r in runs) == ["coordinator=gcg"] * 2 + ["coordinator=independent"] * 2
    report = write_report([tmp_path], tmp_path / "report.md", reps=100)
    text = report.read_text()
    assert "| coordinator=gcg | 2 |" in text and "| coordinator=independent | 2 |" in text
    assert "| method | alignment 25 % |" in text
    for fig in ("curves.png", "specialization.png", "coevolution_coordinator_gcg.png",
                "coevolution_coordinator_independent.png"):
        assert (tmp_path / "report_figures" / fig).stat().st_size > 1000, fig
    for label in ("early", "middle", "end"):  # the game's matrices for every gcg seed
        assert len(list((tmp_path / "report_figures").glob(f"gcg_matrices_*_{label}.png"))) == 2, label
    assert text.count("coordinator=gcg, seed ") == 2
    # a filter keeps the matching runs only, and then nothing varies but the seed
    only = write_report([tmp_path], tmp_path / "gcg.md", reps=100, where=["coordinator=gcg"])
    assert "| gcg | 2 |" in only.read_text() and "independent" not in only.read_text()
    with pytest.raises(FileNotFoundError, match="matching"):
        load_runs(tmp_path, where=["beta=7"])


def test_values_over_time_by_hand():
    rows = [{"frames": f, "train/alignment": a} for f, a in ((10, 0.0), (20, 0.2), (30, float("nan")), (40, 0.6))]
    run = Run(Path("."), {}, rows, {})
    assert at_fraction(run, "train/alignment", 0.5, n=10) == pytest.approx(0.1)  # rows up to 20 env steps
    assert at_fraction(run, "train/alignment", 1.0, n=2) == pytest.approx(0.4)  # NaN skipped: 0.2 and 0.6
    assert math.isnan(at_fraction(run, "train/alignment", 0.1))


def test_report_filter_errors():
    with pytest.raises(ValueError, match="FIELD one of"):
        parse_where(["temperature=1"])
    with pytest.raises(ValueError, match="FIELD=VALUE"):
        parse_where(["beta"])
    assert parse_where(["beta=4", "schedule=minibatch"]) == {"beta": "4", "schedule": "minibatch"}


def test_report_needs_runs(tmp_path):
    with pytest.raises(FileNotFoundError, match="no run"):
        load_runs(tmp_path)
    (tmp_path / "run").mkdir()
    (tmp_path / "run" / "config.yaml").write_text("seed: 0\n")  # started, killed before its first row: skipped
    with pytest.raises(FileNotFoundError, match="no run"):
        load_runs(tmp_path)
    with pytest.raises(FileNotFoundError, match="no such folder"):
        load_runs(tmp_path / "missing")


def test_slurm_launcher_config_composes():
    cmd = [sys.executable, "-m", "torchrl_decimsap.train", "experiment=main_6landmarks", "hydra/launcher=slurm",
           "--cfg", "hydra"]
    done = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr[-2000:]
    assert "SlurmLauncher" in done.stdout and "cpus_per_task: 2" in done.stdout


def test_methods_are_named_by_any_key_that_differs():
    """A sweep over alpha (a gcg-only key) and the strategy: gcg runs are told apart by coordinator.alpha, the
    independent run (which has no alpha) by its strategy alone; the seed and bookkeeping never name a method."""
    from torchrl_decimsap.analysis.runs import method_keys

    gcg = lambda alpha, seed: {"coordinator": {"strategy": "gcg", "alpha": alpha, "messages": 30},  # noqa: E731
                               "seed": seed, "threads": seed, "algorithm": {"lr": 0.001}}
    independent = {"coordinator": {"strategy": "independent"}, "seed": 0, "algorithm": {"lr": 0.001}}
    assert method_keys([gcg(0.1, 0), gcg(0.05, 1), independent]) == ["coordinator", "coordinator.alpha"]
    assert method_keys([gcg(0.1, 0), gcg(0.1, 1)]) == []
    lr = [dict(gcg(0.1, 0), algorithm={"lr": 0.001}), dict(gcg(0.1, 1), algorithm={"lr": 0.0003})]
    assert method_keys(lr) == ["algorithm.lr"]
    assert parse_where(["coordinator.alpha=0.05"]) == {"coordinator.alpha": "0.05"}
    with pytest.raises(ValueError, match="coordinator.alfa"):
        parse_where(["coordinator.alfa=0.05"])


def test_curves_of_a_method_are_compared_at_the_same_env_steps():
    """Seeds read from a run directory (every row) and from an export (every 10th training row), or cut off at
    different points, are averaged at the env steps every seed logged; a missing value (None) is NaN there."""
    from torchrl_decimsap.analysis.method_plots import _aligned

    every = {f: float(f) for f in range(1, 31)}
    tenth = {f: 2.0 * f for f in (1, 10, 20, 30)}
    short = {f: None if f == 10 else 0.0 for f in range(1, 16)}
    frames, values = _aligned([every, tenth, short])
    assert frames.tolist() == [1, 10]
    assert values[:2].tolist() == [[1.0, 10.0], [2.0, 20.0]] and values[2, 0] == 0.0 and math.isnan(values[2, 1])


def _fake_run(name, authors, strategy="gcg", layout="landmarks6", seed=0, provenance=None):
    """A finished run of 400 env steps by hand: an evaluation every 100 env steps (ours: 0.5, 0.6, 0.7, 0.8), the
    authors' measure (SPEC 6) only where ``authors`` has a value (``{frames: value}``), as the trainer logs it."""
    rows = [{"iteration": i, "frames": 100 * i, "train/alignment": 0.5, "eval/reward_normalized": 0.4 + 0.1 * i}
            for i in range(1, 5)]
    for r in rows:
        if r["frames"] in authors:
            r["eval/reward_normalized_authors"] = authors[r["frames"]]
    config = {"seed": seed, "total_frames": 400, "beta": 2.0, "coordinator": {"strategy": strategy},
              "env": {"layout": layout, "goal_set": "all", "n_agents": 2}}
    return Run(Path(name), config, rows, {"frames": 400, "wall_time_s": 1.0}, method=strategy,
               provenance=provenance or [])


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

    gcg = [_fake_run("s0", {100: 0.90, 300: 0.92, 400: 0.91}, seed=0),  # reaches 0.9144 at 300, final 0.91
           _fake_run("s1", {100: 0.95, 400: 0.93}, seed=1),  # at 100, final 0.93
           _fake_run("s2", {100: 0.80, 400: 0.85}, seed=2)]  # never: max 0.85, final 0.85
    assert first_reach(gcg[0], 0.9144) == (300, 0.92) and first_reach(gcg[2], 0.9144) == (None, 0.85)
    assert first_reach(gcg[0], 0.90) == (100, 0.92)  # at least the value: equal counts
    half = [_fake_run("h0", {400: 0.95}, "centralized", seed=0), _fake_run("h1", {}, "centralized", seed=1),
            _fake_run("h2", {400: 0.90}, "centralized", seed=2)]  # one seed without the measure
    first, never = first_reach(half[1], 0.9)
    assert first is None and math.isnan(never)
    three = _fake_run("t0", {}, layout="landmarks3")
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
    clean = [_fake_run(f"s{i}", {}, provenance=[start(a)]) for i in range(3)]
    assert provenance_line(clean) == "Code: all 3 runs at commit aaaaaaa."
    mixed = clean[:2] + [_fake_run("s2", {}, provenance=[start(a), start(b, True)])]
    assert provenance_line(mixed) == (
        "Code: commit aaaaaaa (3 runs), commit bbbbbbb (1 run); resumed at another commit than started: "
        "s2 (aaaaaaa -> bbbbbbb); **from a modified work tree**: 1 of 3 runs (not reproducible from the commit "
        "alone).")
    unknown = provenance_line(clean[:1] + [_fake_run("x", {})])
    assert unknown == ("Code: commit aaaaaaa (1 run), commit unknown (no git checkout or no provenance) (1 run); "
                       "work tree state unknown for 1 run.")


def test_report_with_the_paper_columns(tmp_path):
    """A report on run directories written by hand (6 landmarks, beta 2): the paper's columns, the commit line and
    the figure of the authors' measure."""
    import json

    import yaml

    from torchrl_decimsap.training.logging import write_metrics

    commit = "c" * 40
    runs = [_fake_run("0_gcg_s0", {100: 0.90, 300: 0.92, 400: 0.91}, seed=0),
            _fake_run("1_gcg_s1", {100: 0.95, 400: 0.93}, seed=1),
            _fake_run("2_independent_s0", {400: 0.80}, "independent", seed=0)]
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

    assert first_reach(_fake_run("a", {100: 0.91434, 200: 0.91436}, seed=0), 0.9144)[0] == 200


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


def test_a_methods_interval_does_not_depend_on_the_methods_beside_it():
    """The report's final table and its orderings over the budget estimate different sets of methods: the same
    scores must give the same interval in both."""
    a = np.array([0.1, 0.5, 0.6, 0.9, 0.95])
    alone = interval_estimates({"a": a}, reps=300)["a"]
    beside = interval_estimates({"z": np.array([0.2, 0.3, 0.9, 0.4]), "a": a}, reps=300)["a"]
    assert (alone["iqm_low"], alone["iqm_high"]) == (beside["iqm_low"], beside["iqm_high"])


def test_the_report_says_which_runs_are_branches_of_what():
    """A branch's rows up to its branch are its source's: the report names the source, env step and changes."""
    from torchrl_decimsap.analysis.report import branches_lines

    plain = _fake_run("s0", {}, provenance=[{"commit": "a" * 40}])
    record = {"run": "/x/sweep/4_gcg_s4", "iteration": 5, "frames": 160, "changes": ["algorithm.lr: 0.001 -> 0.003"],
              "reseed": 1}
    branched = _fake_run("b0", {}, provenance=[{"commit": "a" * 40}, {"commit": "a" * 40, "branched_from": record}])
    branched.method = "lr=0.003"  # the report names a branch's method by its changed keys
    assert branches_lines([plain]) == []
    assert branches_lines([plain, branched])[-1] == (
        "- b0: from 4_gcg_s4 at 160 env steps (algorithm.lr: 0.001 -> 0.003, reseed 1)")
    replicate = _fake_run("b1", {}, provenance=[{"commit": "a" * 40}, {"commit": "a" * 40, "branched_from": record}])
    assert branches_lines([plain, branched])[-1].startswith("- b0: ")  # another method's seed 0: nothing shared
    replicate.method = "lr=0.003"
    assert branches_lines([branched, replicate])[-1] == (
        "- lr=0.003: b0, b1 share seed 0 and are counted as 2 seeds in its intervals, although they share their "
        "history up to the branch")


def test_a_branch_named_as_its_source_is_not_read_as_the_same_run():
    """A branch copies its source's provenance (first start, seed) and may keep its folder's name: both are read,
    while one run found twice (its folder and its export) is still read once."""
    import warnings

    from torchrl_decimsap.analysis.runs import _one_per_run

    start = {"commit": "a" * 40, "time": "2026-12-15T01:00:00", "host": "vm"}
    source = _fake_run("15_gcg_s3", {}, provenance=[start])
    record = {"run": "/x/sweep/15_gcg_s3", "iteration": 5, "frames": 160, "changes": ["algorithm.lr: 0.001 -> 0.003"],
              "reseed": 0}
    branch = _fake_run("15_gcg_s3", {}, provenance=[start, {**start, "branched_from": record}])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert _one_per_run([source, branch]) == [source, branch]
    again = _fake_run("15_gcg_s3", {}, provenance=[start, {**start, "branched_from": record}])
    again.source = "export"
    with pytest.warns(UserWarning, match="hold the same run"):
        assert _one_per_run([again, branch, source]) == [branch, source]
