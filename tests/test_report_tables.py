"""The report's tables beside the method table: pairwise orderings (only where the 95 % CIs of the IQM do not
overlap, at enough seeds) and a row per run."""

from pathlib import Path

import pytest

from torchrl_decimsap.analysis.orderings import ordering, ordering_lines
from torchrl_decimsap.analysis.report import Run, method_table


def _row(low, high, runs=3, authors=None, finished=True, paper=None, alignment=None):
    """A method_table row by hand: our interval [low, high], the authors' and the alignment's
    ``(low, high, runs)`` or none."""
    nan = (float("nan"), float("nan"), 0)
    row = {"runs": runs, "iqm": (low + high) / 2, "iqm_low": low, "iqm_high": high, "finished": finished,
           "paper": paper}
    for prefix, (a_low, a_high, a_runs) in (("authors_", authors or nan), ("alignment_", alignment or nan)):
        row.update({prefix + "runs": a_runs, prefix + "iqm": (a_low + a_high) / 2, prefix + "iqm_low": a_low,
                    prefix + "iqm_high": a_high})
    return row


def test_an_ordering_only_where_the_intervals_do_not_overlap():
    low, high = _row(0.70, 0.80), _row(0.85, 0.95)
    assert ordering("a", low, "b", high) == "**a < b**"
    assert ordering("b", high, "a", low) == "**a < b**"  # the lower one is named first, whichever is given first
    assert ordering("a", _row(0.70, 0.86), "b", high) == "not separated at 3 seeds"  # overlapping
    assert ordering("a", _row(0.70, 0.85), "b", high) == "not separated at 3 seeds"  # touching is not separated
    # touching as printed (3 decimals) is not separated either: 0.9996 reads 1.000
    assert ordering("a", _row(0.956, 0.9996), "b", _row(1.0, 1.0)) == "not separated at 3 seeds"
    assert ordering("a", _row(0.956, 0.9994), "b", _row(1.0, 1.0)) == "**a < b**"  # 0.999 < 1.000
    assert ordering("a", _row(0.70, 0.80, runs=5), "b", high) == "**a < b**"  # 5 against 3 seeds
    assert ordering("a", _row(0.70, 0.80, runs=2), "b", high) == "n/a (2 / 3 seeds; 3 needed)"  # too few seeds
    assert ordering("a", _row(0.70, 0.80, runs=2), "b", high, min_seeds=2) == "**a < b**"
    # the authors' measure is judged on its own intervals and on the runs that logged it
    a = _row(0.70, 0.80, authors=(0.90, 0.95, 3))
    b = _row(0.85, 0.95, authors=(0.80, 0.85, 3))
    assert ordering("a", a, "b", b) == "**a < b**" and ordering("a", a, "b", b, "authors") == "**b < a**"
    assert ordering("a", a, "b", _row(0.85, 0.95, authors=(0.1, 0.2, 2)), "authors").startswith("n/a (3 / 2")
    assert ordering("a", a, "b", _row(0.85, 0.95), "authors").startswith("n/a (3 / 0")  # never logged
    # and the training alignment on its own intervals too
    a, b = _row(0.70, 0.80, alignment=(0.95, 1.0, 3)), _row(0.85, 0.95, alignment=(0.4, 0.6, 3))
    assert ordering("a", a, "b", b, "alignment") == "**b < a**" and ordering("a", a, "b", b) == "**a < b**"


def test_separated_pairs_at_five_seeds():
    """5 seeds apart: their verdict names both seed counts only when they differ."""
    assert ordering("a", _row(0.1, 0.9, runs=5), "b", _row(0.5, 0.6, runs=5)) == "not separated at 5 seeds"
    assert ordering("a", _row(0.1, 0.9, runs=5), "b", _row(0.5, 0.6, runs=4)) == "not separated at 5 / 4 seeds"


def _run(name, finals, seed, strategy, alignment=0.5, training=None):
    rows = [{"iteration": 1, "frames": 100, "train/alignment": alignment, "eval/reward_normalized": finals,
             "train/reward_normalized": training}]
    config = {"seed": seed, "total_frames": 100, "beta": 2.0, "coordinator": {"strategy": strategy},
              "env": {"layout": "landmarks3", "goal_set": "all", "n_agents": 2}}
    return Run(Path(name), config, rows, {"frames": 100, "wall_time_s": 1.0}, method=strategy, provenance=[])


def test_the_report_lines_from_real_intervals():
    """Through method_table's bootstrap: 3 seeds far apart are ordered, 3 seeds that interleave are not, and an
    unfinished group takes no part."""
    groups = {"low": [_run(f"l{s}", 0.30 + 0.01 * s, s, "independent", 0.04 + 0.01 * s, 0.5 - 0.1 * s)
                      for s in range(3)],  # training reward 0.5, 0.4, 0.3: interleaves with mixed's, below high's
              "high": [_run(f"h{s}", 0.90 + 0.01 * s, s, "centralized", 1.0, 0.9 + 0.01 * s) for s in range(3)],
              "mixed": [_run(f"m{s}", v, s, "gcg", a) for s, (v, a) in enumerate(((0.29, 0.9), (0.95, 1.0),
                                                                                   (0.6, 0.97)))]}
    table = method_table(groups, reps=200)
    assert table["low"]["alignment_runs"] == 3 and table["low"]["authors_runs"] == 0  # counted per measure
    table["late"] = {**table["high"], "finished": False}
    lines = ordering_lines(table)
    body = {line.split(" | ")[0][2:]: line for line in lines if line.startswith("| ") and " vs " in line}
    assert set(body) == {"low vs high", "low vs mixed", "high vs mixed"}  # the unfinished group is left out
    assert "paper" not in lines[3] and "training alignment" in lines[3] and "training reward" in lines[3]
    cells = {pair: line.split(" | ") for pair, line in body.items()}  # pair, ours, its intervals, authors', ...
    assert cells["low vs high"][1] == "**low < high**" and cells["low vs high"][5] == "**low < high**"
    assert cells["low vs mixed"][1] == "not separated at 3 seeds" and cells["low vs mixed"][5] == "**low < mixed**"
    # alignment 1, 1, 1 against 0.90, 0.97, 1.00: the intervals touch at 1, so not separated
    assert cells["high vs mixed"][1] == "not separated at 3 seeds" and cells["high vs mixed"][5].startswith(
        "not separated at 3 seeds")
    # at 3 seeds the IQM is the mean (a quarter of 3 trims nothing)
    assert cells["low vs mixed"][6].startswith("0.050 [0.040, 0.060] / 0.957 [0.900, 1.000]")
    assert body["low vs high"].count("n/a (0 / 0 seeds; 3 needed)") == 1  # no authors' measure logged
    # the training reward on its own intervals: low 0.3-0.5 below high 0.90-0.92; mixed logged none (None): n/a
    assert cells["low vs high"][7] == "**low < high**"
    assert cells["low vs high"][8].startswith("0.400 [0.300, 0.500] / 0.910 [0.900, 0.920]")
    assert cells["low vs mixed"][7] == "n/a (3 / 0 seeds; 3 needed)" and table["mixed"]["training_runs"] == 0
    assert ordering_lines({"low": table["low"], "late": table["late"]}) == []  # one finished method: no table


def test_a_row_per_run_by_hand():
    """The per-run table: final values, the first env steps of the paper's value (SPEC 8, 6 landmarks gcg 0.9144)
    and of alignment >= 0.9 over 10 logged rows, an unfinished run marked, ordered by method then seed."""
    from torchrl_decimsap.analysis.per_run import per_run_lines, run_row

    def run(name, seed, alignments, authors, finished=True):
        rows = [{"iteration": i, "frames": 100 * i, "train/alignment": a, "eval/reward_normalized": 0.5 + 0.01 * i,
                 "gcg/agreement": 0.25} for i, a in enumerate(alignments, 1)]
        for r in rows:
            if r["frames"] in authors:
                r["eval/reward_normalized_authors"] = authors[r["frames"]]
        config = {"seed": seed, "total_frames": 100 * len(rows) + (0 if finished else 1), "beta": 2.0,
                  "coordinator": {"strategy": "gcg"}, "env": {"layout": "landmarks6", "goal_set": "all", "n_agents": 2}}
        return Run(Path(name), config, rows, {"frames": 100 * len(rows), "wall_time_s": 7.0} if finished else {},
                   method="gcg", finished=finished, provenance=[])

    # alignment: 0.5 for 10 rows, then 1.0: the 10-row mean reaches 0.9 at row 18 (8 of 10 at 1.0), not at row 11
    s0 = run("s0", 0, [0.5] * 10 + [1.0] * 20, {1000: 0.90, 2000: 0.914, 3000: 0.95})
    s1 = run("s1", 1, [0.5] * 12, {1200: 0.80}, finished=False)
    row = run_row(s0)
    assert row["eval"] == pytest.approx(0.80) and row["authors"] == pytest.approx(0.95)
    assert row["first_reach"] == (3000, 0.95) and row["aligned_at"] == 1800
    assert row["alignment"] == pytest.approx(1.0)  # the last 20 iterations
    assert run_row(s1)["aligned_at"] is None and run_row(s1)["first_reach"] == (None, 0.80)
    lines = per_run_lines([s1, s0])
    assert lines[5].startswith("| s0 | gcg | 0 | 3,000 | 0.800 | 0.950 | 3,000 | 1.000 | 1,800 | 0.250 | 7 |")
    assert lines[6].startswith("| s1 | gcg | 1 | 1,200 (**unfinished**) | 0.620 | 0.800 | not reached (max 0.800) "
                               "| 0.500 | never | 0.250 |")
    assert all(line.count("|") == lines[3].count("|") for line in lines[3:])


def test_orderings_over_the_budget_behind_early_then_caught_up():
    """'slow' is below 'fast' up to half of the budget and equal at the end: ordered at 10-50 %, not at 100 %."""
    from torchrl_decimsap.analysis.orderings import over_time_lines, short_names

    def run(name, seed, strategy, values):  # an evaluation at 100, 200, ..., 1000 env steps
        rows = [{"iteration": i, "frames": 100 * i, "train/alignment": 0.5, "eval/reward_normalized": v}
                for i, v in enumerate(values, 1)]
        config = {"seed": seed, "total_frames": 1000, "beta": 2.0, "coordinator": {"strategy": strategy},
                  "env": {"layout": "landmarks3", "goal_set": "all", "n_agents": 2}}
        return Run(Path(name), config, rows, {"frames": 1000, "wall_time_s": 1.0}, method=strategy, provenance=[])

    fast = [run(f"f{s}", s, "centralized", [0.9 + 0.01 * s] * 10) for s in range(3)]
    slow = [run(f"s{s}", s, "gcg", [0.2 + 0.01 * s] * 5 + [0.9 + 0.01 * s] * 5) for s in range(3)]
    lines = over_time_lines({"coordinator=centralized": fast, "coordinator=gcg": slow}, reps=200)
    row = lines[-1].split(" | ")
    assert row[0] == "| centralized vs gcg"
    assert row[1:4] == ["**gcg < centralized**"] * 3  # ours at 10 %, 25 %, 50 %
    assert row[4] == "not separated at 3 seeds"  # ours at 100 %
    assert row[5:] == ["n/a (0 / 0 seeds; 3 needed)"] * 3 + ["n/a (0 / 0 seeds; 3 needed) |"]  # no authors' measure
    unfinished = [run("u", 0, "gcg", [0.5] * 3)]
    unfinished[0].finished = False
    assert over_time_lines({"a": fast, "b (unfinished)": unfinished}) == []
    assert short_names(["coordinator=gcg", "coordinator=independent"]) == {"coordinator=gcg": "gcg",
                                                                          "coordinator=independent": "independent"}
    assert short_names(["beta=2.0, coordinator=gcg", "beta=4.0, coordinator=gcg"])["beta=2.0, coordinator=gcg"] \
        == "beta=2.0, coordinator=gcg"  # several keys: as they are
    assert short_names(["population=2", "population=4"])["population=2"] == "population=2"


def test_a_missing_value_is_not_a_verdict_and_the_chance_of_separation():
    from torchrl_decimsap.analysis.orderings import chance_of_separation

    nan = float("nan")
    assert ordering("a", _row(nan, nan), "b", _row(0.5, 0.6)) == "n/a (a run without the value)"
    assert chance_of_separation(3) == pytest.approx(0.1) and chance_of_separation(5) == pytest.approx(2 / 252)
