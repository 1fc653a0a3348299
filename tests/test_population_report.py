"""Populations (issue 13) in the report: the population table (first reaches, the worst group), the cross-play
table, the lexicon growth exponent, and an export that keeps the cross-play tables."""

import math

import pytest


def test_the_reports_population_table_reads_first_reaches_and_the_worst_group():
    from torchrl_decimsap.analysis.population_report import population_lines
    from torchrl_decimsap.analysis.runs import Run

    rows = [{"iteration": i, "frames": 1_000_000 * i, "train/alignment": 0.5 if i < 20 else 0.95,
             "gcg/shared_lexicon": 1.0 if i >= 25 else 0.5, "gcg/shared_lexicon_cooperative": 1.0 if i >= 12 else 0.0}
            for i in range(1, 41)]
    rows[-1].update({"eval/reward_normalized": 0.8, "eval/reward_normalized_worst_group": 0.6})
    run = Run("r", {"population": 4, "seed": 0}, rows, {}, method="gcg")
    plain = Run("p", {"population": None, "seed": 0}, rows, {}, method="default")
    assert population_lines({"default": [plain]}) == []
    line = population_lines({"gcg": [run], "default": [plain]})[-1]
    # alignment: the 10-row mean first reaches 0.9 at row 28 (rows 19-28: one at 0.5 and nine at 0.95 give 0.905)
    assert line == "| gcg | 4 | 0.800 +- 0.000 | 0.600 +- 0.000 | 1.000 +- 0.000 | 28.0 M | 25.0 M | 12.0 M |"


def _population_run(name, members, seed, lexicon_at, coordinated=None):
    from torchrl_decimsap.analysis.runs import Run

    rows = [{"iteration": i, "frames": 1_000_000 * i, "train/alignment": 1.0,
             "gcg/shared_lexicon": 1.0 if lexicon_at is not None and i >= lexicon_at else 0.5,
             "gcg/shared_lexicon_cooperative": 1.0 if lexicon_at is not None and i >= lexicon_at else 0.5}
            for i in range(1, 31)]
    cross = None
    if coordinated is not None:
        game = [[math.nan if i == j else 1.0 for j in range(members)] for i in range(members)]
        cross = {"members": members, "episodes_per_pair": 4, "coordinated": coordinated, "game": game,
                 "game_rows": "leader"}
    return Run(name, {"population": members, "seed": seed}, rows, {}, method=f"population={members}", finished=True,
               cross_play=cross)


def test_the_reports_cross_play_table_takes_off_diagonal_cells_and_the_worst_pair(tmp_path):
    from torchrl_decimsap.analysis.population_report import cross_play_lines

    nan = math.nan
    a = _population_run("a", 3, 0, 5, [[nan, 1.0, 0.5], [1.0, nan, 1.0], [0.9, 1.0, nan]])  # mean 0.9, worst 0.5
    b = _population_run("b", 3, 1, 5, [[0.0, 1.0, 1.0], [1.0, 0.0, 1.0], [1.0, 0.7, 0.0]])  # the diagonal ignored
    lines = cross_play_lines({"population=3": [a, b], "none": [_population_run("c", 2, 0, 5)]}, tmp_path)
    row = next(line for line in lines if line.startswith("| population=3 "))
    assert row == "| population=3 | 3 | 2 | 0.925 +- 0.025 | 0.600 +- 0.100 | 1.000 +- 0.000 | 1.000 +- 0.000 |"
    assert not any(line.startswith("| none ") for line in lines)  # no cross-play table: no row
    assert (tmp_path / "cross_play_a.png").stat().st_size > 1000 and (tmp_path / "cross_play_b.png").exists()
    assert cross_play_lines({"none": [_population_run("c", 2, 0, 5)]}) == []


def test_the_reports_lexicon_growth_fits_the_exponent_of_the_median_time():
    from torchrl_decimsap.analysis.population_report import growth_exponent, lexicon_growth_lines

    assert growth_exponent([2, 4, 8], [1.0, 2 ** 1.5, 4 ** 1.5]) == pytest.approx(1.5)
    assert growth_exponent([2, 4, 8], [1.0, 4.0, math.inf]) == pytest.approx(2.0)  # never reached: left out
    assert math.isnan(growth_exponent([2, 4], [1.0, math.inf]))
    groups = {"population=2": [_population_run(f"2_{s}", 2, s, at) for s, at in enumerate((2, 3, 4))],
              "population=8": [_population_run(f"8_{s}", 8, s, at) for s, at in enumerate((10, 12, None))]}
    rows = [line for line in lexicon_growth_lines(groups) if line.startswith("| all goals")]
    # medians 3 M and 12 M (the seed that never shares counts as beyond its run): k = log 4 / log 4 = 1
    assert rows == ["| all goals | 3.0 M | 12.0 M | 1.00 |"]
    assert lexicon_growth_lines({"population=2": groups["population=2"]}) == []
    for r in groups["population=8"]:  # unfinished runs are left out: their "never" is not beyond the budget
        r.finished = False
    assert lexicon_growth_lines(groups) == []


def test_an_export_keeps_the_cross_play_tables(tmp_path):
    import json

    import yaml

    from torchrl_decimsap.analysis.export import export_runs, load_export
    from torchrl_decimsap.analysis.runs import load_run_dir

    run_dir = tmp_path / "sweep" / "0_gcg_p2_s0"
    run_dir.mkdir(parents=True)
    (run_dir / "config.yaml").write_text(yaml.safe_dump({"population": 2, "seed": 0, "total_frames": 2}))
    (run_dir / "metrics.jsonl").write_text(json.dumps({"iteration": 1, "frames": 2, "train/alignment": 1.0}) + "\n")
    table = {"members": 2, "episodes_per_pair": 4, "coordinated": [[math.nan, 0.123456], [1.0, math.nan]],
             "game": [[math.nan, 1.0], [0.5, math.nan]], "game_rows": "leader"}
    (run_dir / "cross_play.json").write_text(json.dumps(table))
    assert load_run_dir(run_dir).cross_play["coordinated"][0][1] == 0.123456
    (path, _), = export_runs([tmp_path / "sweep"], tmp_path / "out")
    back = load_export(path).cross_play
    assert back["coordinated"][0][1] == 0.1235 and back["game"][1][0] == 0.5 and back["game_rows"] == "leader"
    assert math.isnan(back["coordinated"][0][0]) and math.isnan(back["game"][1][1])
