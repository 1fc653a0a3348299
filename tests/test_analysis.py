"""Reproduction tools: statistics against hand-computed values, a joblib multirun turned into a report, the report's
filters, method names, curves and branches."""

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from fake_runs import fake_run

from torchrl_decimsap.analysis.report import Run, at_fraction, load_runs, parse_where, write_report
from torchrl_decimsap.analysis.statistics import interval_estimates, iqm



def test_iqm_and_intervals_by_hand():
    scores = np.array([0.1, 0.2, 0.3, 0.4, 0.9])
    assert iqm(scores) == pytest.approx(0.3)  # 25 % trimmed from each end: mean of 0.2, 0.3, 0.4
    assert iqm(np.array([1.0, 2.0, 3.0, 4.0])) == pytest.approx(2.5)  # mean of 2, 3
    est = interval_estimates({"a": scores, "b": np.array([0.5, 0.5, 0.5])}, reps=500)
    a = est["a"]
    assert a["runs"] == 5 and a["mean"] == pytest.approx(0.38) and a["std"] == pytest.approx(np.std(scores))
    assert 0.1 <= a["iqm_low"] <= a["iqm"] <= a["iqm_high"] <= 0.9
    assert est["b"]["iqm"] == est["b"]["iqm_low"] == est["b"]["iqm_high"] == 0.5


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

    plain = fake_run("s0", {}, provenance=[{"commit": "a" * 40}])
    record = {"run": "/x/sweep/4_gcg_s4", "iteration": 5, "frames": 160, "changes": ["algorithm.lr: 0.001 -> 0.003"],
              "reseed": 1}
    branched = fake_run("b0", {}, provenance=[{"commit": "a" * 40}, {"commit": "a" * 40, "branched_from": record}])
    branched.method = "lr=0.003"  # the report names a branch's method by its changed keys
    assert branches_lines([plain]) == []
    assert branches_lines([plain, branched])[-1] == (
        "- b0: from 4_gcg_s4 at 160 env steps (algorithm.lr: 0.001 -> 0.003, reseed 1)")
    replicate = fake_run("b1", {}, provenance=[{"commit": "a" * 40}, {"commit": "a" * 40, "branched_from": record}])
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
    source = fake_run("15_gcg_s3", {}, provenance=[start])
    record = {"run": "/x/sweep/15_gcg_s3", "iteration": 5, "frames": 160, "changes": ["algorithm.lr: 0.001 -> 0.003"],
              "reseed": 0}
    branch = fake_run("15_gcg_s3", {}, provenance=[start, {**start, "branched_from": record}])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert _one_per_run([source, branch]) == [source, branch]
    again = fake_run("15_gcg_s3", {}, provenance=[start, {**start, "branched_from": record}])
    again.source = "export"
    with pytest.warns(UserWarning, match="hold the same run"):
        assert _one_per_run([again, branch, source]) == [branch, source]

