"""Two studies side by side (analysis/compare_studies.py; the paper's claim 4): gaps to a reference method with
bootstrap intervals, which study's gap is smaller only where they separate, and the training each needs."""

from pathlib import Path

import numpy as np
import pytest

from torchrl_decimsap.analysis.compare_studies import _smaller, compare_lines, gap_interval
from torchrl_decimsap.analysis.report import Run


def _run(study, method, seed, curve, total=1000):
    """A finished run whose evaluation (ours) at 100, 200, ... env steps follows ``curve``."""
    rows = [{"iteration": i, "frames": 100 * i, "train/alignment": 0.5, "eval/reward_normalized": v}
            for i, v in enumerate(curve, 1)]
    config = {"seed": seed, "total_frames": 100 * len(curve), "coordinator": {"strategy": method}}
    return Run(Path(f"{study}_{method}_{seed}"), config, rows, {"frames": 100 * len(curve), "wall_time_s": 1.0},
               method=method, provenance=[])


def test_the_gap_interval_by_hand():
    a, b = np.array([0.9, 0.92, 0.94]), np.array([0.5, 0.5, 0.5])
    gap, low, high = gap_interval(a, b, reps=500)
    assert gap == pytest.approx(0.42)  # at 3 seeds the IQM is the mean
    assert 0.9 - 0.5 <= low <= gap <= high <= 0.94 - 0.5  # within the range the resamples can reach
    assert gap_interval(a, np.array([]))[0] != gap_interval(a, np.array([]))[0]  # NaN without values
    assert gap_interval(b, a, reps=500)[0] == pytest.approx(-0.42)
    outliers = np.array([0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 10.0, 10.0])  # IQM 1 (a quarter trimmed at each end), mean 3
    assert gap_interval(outliers, np.zeros(3), reps=200)[0] == pytest.approx(1.0)


def test_which_gap_is_smaller_only_where_the_intervals_separate():
    names = ("six", "three")
    assert _smaller((0.4, 0.3, 0.5), (0.1, 0.05, 0.2), names) == "**smaller in three**"
    assert _smaller((0.1, 0.05, 0.2), (0.4, 0.3, 0.5), names) == "**larger in three**"
    assert _smaller((0.4, 0.3, 0.5), (0.25, 0.2, 0.3), names) == "not separated"  # touching
    assert _smaller((-0.4, -0.5, -0.3), (-0.1, -0.2, -0.05), names) == "**smaller in three**"  # below the reference
    assert _smaller((0.4, 0.3, 0.5), (-0.1, -0.2, 0.0), names) == "separated, not by size"
    assert _smaller((0.4, 0.3, 0.5), (float("nan"),) * 3, names) == "n/a"
    assert _smaller((0.3, 0.3, 0.4996), (0.55, 0.5, 0.6), names) == "not separated"  # 0.4996 prints 0.500
    assert _smaller((-0.1, -0.2, -0.05), (-0.4, -0.5, -0.3), names) == "**larger in three**"  # further below
    assert _smaller((0.4, 0.3, 0.5), (0.1, 0.05, 0.2), names, seeds=2) == "n/a (2 seeds; 3 needed)"


def test_two_studies_side_by_side():
    """'six': independent far below the others, everyone slow; 'three': gaps small, 10x faster to 0.9."""
    slow = lambda top: [0.2] * 49 + [top]  # noqa: E731  first >= 0.9 at 5,000 env steps
    fast = lambda top: [0.2] * 4 + [top] * 46  # noqa: E731  ... at 500
    six = {"independent": [_run("six", "independent", s, [0.3 + 0.01 * s] * 50) for s in range(3)],
           "gcg": [_run("six", "gcg", s, slow(0.95 + 0.01 * s)) for s in range(3)]}
    three = {"independent": [_run("three", "independent", s, fast(0.90 + 0.01 * s)) for s in range(3)],
             "gcg": [_run("three", "gcg", s, fast(0.95 + 0.01 * s)) for s in range(3)],
             "centralized": [_run("three", "centralized", s, fast(1.0)) for s in range(3)]}
    lines = compare_lines({"six": six, "three": three}, reps=300)
    text = "\n".join(lines)
    assert "Methods in both: independent, gcg" in text
    assert not any(line.startswith("| centralized") for line in lines)  # only the shared methods get rows
    gap = next(line for line in lines if line.startswith("| gcg | +"))
    cells = gap.split(" | ")
    assert cells[1].startswith("+0.650") and cells[2].startswith("+0.050") and cells[3] == "**smaller in three**"
    assert cells[4:] == ["n/a", "n/a", "n/a (0 seeds; 3 needed) |"]  # no authors' measure logged
    reach = [line for line in lines if line.startswith("| ")][-2:]
    assert reach[0] == ("| independent | > 5,000 (seed 0: never, seed 1: never, seed 2: never) | 500 (seed 0: 500, "
                        "seed 1: 500, seed 2: 500) | n/a |")
    assert reach[1].startswith("| gcg | 5,000 (seed 0: 5,000") and reach[1].endswith("| 10.0 |")
    assert "Only in three (left out): centralized." in text


def test_a_median_beyond_the_runs_is_a_lower_bound():
    """2 of 4 seeds reach 0.9 at 500 and 600 env steps, 2 never within their 5,000: the median is at least
    (600 + 5,000) / 2, not the run's length."""
    from torchrl_decimsap.analysis.compare_studies import _reach_cell

    runs = [_run("s", "gcg", 0, [0.2] * 4 + [0.95] * 46), _run("s", "gcg", 1, [0.2] * 5 + [0.95] * 45),
            _run("s", "gcg", 2, [0.2] * 50), _run("s", "gcg", 3, [0.2] * 50)]
    cell, value = _reach_cell(runs, 0.9)
    assert cell.startswith("> 2,800 (seed 0: 500, seed 1: 600, seed 2: never") and value != value


def test_the_command_refuses_a_bad_threshold_before_reading(tmp_path, capsys):
    from torchrl_decimsap.analysis.compare_studies import main

    with pytest.raises(SystemExit):
        main([str(tmp_path / "a"), str(tmp_path / "b"), "--threshold", "1.5"])
    assert "allowed: a value in (0, 1]" in capsys.readouterr().err


def _run_dir(folder, name, method, seed, beta, curve):
    """A finished run directory (config.yaml, metrics.jsonl, summary.json) evaluated at 100, 200, ... env steps."""
    import json

    import yaml

    path = folder / name
    path.mkdir(parents=True)
    config = {"seed": seed, "beta": beta, "total_frames": 100 * len(curve), "coordinator": {"strategy": method}}
    (path / "config.yaml").write_text(yaml.safe_dump(config))
    rows = [{"iteration": i, "frames": 100 * i, "train/alignment": 0.5, "eval/reward_normalized": v}
            for i, v in enumerate(curve, 1)]
    (path / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    (path / "summary.json").write_text(json.dumps({"frames": 100 * len(curve), "wall_time_s": 1.0}))


def test_a_study_read_from_two_folders_with_a_filter(tmp_path, capsys):
    """Study e's gcg runs live in study c's folder beside other betas: --also-second reads them into the second
    study and --where keeps beta 2 only (a beta-4 run there, far lower, would change the gap and the seed count)."""
    from torchrl_decimsap.analysis.compare_studies import main

    for s in range(3):
        _run_dir(tmp_path / "six", f"{2 * s}_independent_s{s}", "independent", s, 2.0, [0.3] * 10)
        _run_dir(tmp_path / "six", f"{2 * s + 1}_gcg_s{s}", "gcg", s, 2.0, [0.9] * 10)
        _run_dir(tmp_path / "three", f"{s}_independent_s{s}", "independent", s, 2.0, [0.8] * 10)
        _run_dir(tmp_path / "beta", f"{2 * s}_gcg_s{s}", "gcg", s, 2.0, [0.9] * 10)
        _run_dir(tmp_path / "beta", f"{2 * s + 1}_gcg_s{s}", "gcg", s, 4.0, [0.1] * 10)
    out = tmp_path / "compare.md"
    main([str(tmp_path / "six"), str(tmp_path / "three"), "--also-second", str(tmp_path / "beta"),
          "--where", "beta=2", "--reps", "200", "--out", str(out)])
    text = out.read_text()
    assert f"Runs of three: {(tmp_path / 'three').as_posix()}, {(tmp_path / 'beta').as_posix()} (where beta=2)." in text
    assert "Methods in both: independent, gcg" in text
    final = next(line for line in text.splitlines() if line.startswith("| gcg | 0.900"))
    assert final.split(" | ")[2] == "0.900 [0.900, 0.900] (3)"  # three seeds, none at beta 4
    gap = next(line for line in text.splitlines() if line.startswith("| gcg | +"))
    assert gap.split(" | ")[1:3] == ["+0.600 [+0.600, +0.600]", "+0.100 [+0.100, +0.100]"]
    main([str(tmp_path / "six"), str(tmp_path / "three"), "--reps", "200"])  # without the extra folder: no gcg
    assert "Methods in both: independent;" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        main([str(tmp_path / "nowhere"), str(tmp_path / "three"), "--where", "bta=2"])
    assert "--where 'bta=2'" in capsys.readouterr().err  # the filter is refused before any folder is read
