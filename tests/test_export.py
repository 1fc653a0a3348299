"""Exports of runs (torchrl_decimsap.analysis.export): what a file holds (every evaluation row, every 10th training
row, 4 significant digits, finished or not, the commit, the matrices at a few points), that re-exporting touches
its own file only, and that the report reads exports to the same numbers as the run directories."""

import gzip
import json
import math
import shutil
import tarfile
from pathlib import Path

import pytest
import torch
from test_runs import TINY, kill_at  # the tiny in-process runs (collector.workers=0) of the run bookkeeping tests

from torchrl_decimsap.analysis import export, report
from torchrl_decimsap.analysis.export import ExportRefused, export_runs, load_export, read_record, round_sig
from torchrl_decimsap.analysis.aggregates import _mean_last, at_fraction, final, snapshots
from torchrl_decimsap.analysis.runs import by_method, load_run_dir, load_runs
from torchrl_decimsap.hydra_config import compose_config
from torchrl_decimsap.training import train
from torchrl_decimsap.training.logging import read_metrics

SAMPLE = Path(__file__).parent / "data" / "export_sample"
# 25 iterations of 32 frames, an evaluation (and gcg snapshot) every 4 iterations and at the end
SWEEP = ["algorithm.frames_per_batch=32", "algorithm.minibatch_size=16", "total_frames=800", "eval_every=4",
         "checkpoint_every=5", "coordinator=gcg"]
KILLED_AT = 13  # the unfinished run dies during iteration 13: rows 1-12 written


def tiny(path, *overrides):
    return compose_config(TINY + SWEEP + [f"run_dir={path}"] + list(overrides))


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    """Three gcg seeds in a sweep folder: seeds 0 and 1 finished, seed 2 killed during iteration 13."""
    root = tmp_path_factory.mktemp("sweep")
    for seed in (0, 1):
        train(tiny(root / f"{seed}_gcg_s{seed}", f"seed={seed}"))
    with pytest.MonkeyPatch.context() as mp:
        kill_at(mp, KILLED_AT)
        with pytest.raises(KeyboardInterrupt):
            train(tiny(root / "2_gcg_s2", "seed=2"))
    return root


@pytest.fixture(scope="module")
def exported(sweep, tmp_path_factory):
    out = tmp_path_factory.mktemp("exports")
    export.main([str(sweep), "--out", str(out)])
    return out


def r4(value: float) -> float:
    """``value`` to 4 significant digits, NaN kept NaN (an export holds null)."""
    out = round_sig(value)
    return float("nan") if out is None else out


def floats(values):
    return [v for v in values if isinstance(v, float)]


def test_round_sig_by_hand():
    assert round_sig(0.123456) == 0.1235 and round_sig(123456.7) == 123500.0 and round_sig(1.23456e-7) == 1.235e-07
    assert round_sig(-2.71828) == -2.718 and round_sig(1.0) == 1.0 and round_sig(0.0) == 0.0
    assert round_sig(3) == 3 and round_sig(True) is True and round_sig(None) is None and round_sig("a") == "a"
    assert round_sig(float("nan")) is None and round_sig(float("inf")) is None
    assert round_sig({"a": [0.33333333, {"b": 2.0 / 3}]}) == {"a": [0.3333, {"b": 0.6667}]}


def test_export_holds_every_eval_row_every_10th_training_row_rounded(sweep, exported):
    assert sorted(p.name for p in exported.iterdir()) == [f"{s}_gcg_s{s}.run.json.gz" for s in range(3)]
    rows = read_metrics(sweep / "0_gcg_s0")
    record = read_record(exported / "0_gcg_s0.run.json.gz")
    assert record["config"] == load_run_dir(sweep / "0_gcg_s0").config  # the resolved config, unrounded
    evals = [r for r in rows if "eval/reward_normalized" in r]
    assert [r["iteration"] for r in evals] == [4, 8, 12, 16, 20, 24, 25]
    table = record["eval"]["columns"]
    assert table["iteration"] == [r["iteration"] for r in evals] and table["frames"] == [r["frames"] for r in evals]
    eval_keys = [k for k in rows[-1] if k.startswith("eval/")]
    assert len(eval_keys) > 10 and set(table) == {"iteration", "frames", "wall_time_s", *eval_keys}
    for key in eval_keys:  # every evaluation, every key, to 4 significant digits
        assert table[key] == [round_sig(r.get(key)) for r in evals], key
    train_table = record["train"]["columns"]
    assert record["train"]["stride"] == 10 and train_table["iteration"] == [1, 10, 20, 25]  # first, every 10th, last
    assert not any(k.startswith("eval/") for k in train_table) and "train/alignment" in train_table
    by_iteration = {r["iteration"]: r for r in rows}
    for key in ("train/alignment", "train/reward_normalized", "ppo/loss_objective", "gcg/agreement", "wall_time_s"):
        assert train_table[key] == [round_sig(by_iteration[i][key]) for i in train_table["iteration"]], key
    everything = floats(v for t in (table, train_table) for col in t.values() for v in col)
    assert all(v == float(f"{v:.4g}") for v in everything)
    assert any(float(f"{r[k]:.4g}") != r[k] for r in rows for k in r if isinstance(r[k], float))  # it did round
    assert record["status"] == {"finished": True, "frames": 800, "total_frames": 800, "iterations": 25,
                                "wall_time_s": round_sig(rows[-1]["wall_time_s"])}


def test_export_marks_unfinished_runs_and_keeps_the_commit(sweep, exported):
    record = read_record(exported / "2_gcg_s2.run.json.gz")
    assert not (sweep / "2_gcg_s2" / "summary.json").exists()
    assert record["status"]["finished"] is False and record["summary"] is None
    assert record["status"]["frames"] == (KILLED_AT - 1) * 32 and record["status"]["total_frames"] == 800
    assert record["train"]["columns"]["iteration"] == [1, 10, 12]
    assert record["eval"]["columns"]["iteration"] == [4, 8, 12]
    assert read_record(exported / "1_gcg_s1.run.json.gz")["status"]["finished"] is True
    starts = json.loads((sweep / "0_gcg_s0" / "provenance.json").read_text())
    prov = read_record(exported / "0_gcg_s0.run.json.gz")["provenance"]
    assert prov["starts"] == starts and prov["dirty"] == starts[0]["dirty"]
    assert prov["commits"] == [starts[0]["commit"]] if starts[0]["commit"] else prov["commits"] == []
    if starts[0]["commit"] is None:
        pytest.skip("not run from a git checkout: no commit to export")
    assert len(prov["commits"][0]) == 40 and int(prov["commits"][0], 16) >= 0


def test_export_keeps_the_matrices_at_five_points(sweep, exported):
    kept = torch.load(sweep / "0_gcg_s0" / "snapshots.pt", weights_only=False)
    record = read_record(exported / "0_gcg_s0.run.json.gz")["snapshots"]
    assert len(kept["snapshots"]) == 7 and record["count"] == 7
    assert record["index"] == [0, 1, 3, 5, 6]  # first, 25 %, 50 %, 75 %, last of the 7 kept
    assert record["frames"] == [kept["frames"][i] for i in record["index"]]
    for i, values in zip(record["index"], record["values"]):
        assert values == round_sig(kept["snapshots"][i].double().tolist())
    loaded = snapshots(load_export(exported / "0_gcg_s0.run.json.gz"))
    assert torch.allclose(loaded["snapshots"][-1], kept["snapshots"][-1], rtol=5e-4, atol=1e-30)


def test_a_branch_does_not_overwrite_its_sources_export(sweep, tmp_path):
    """A reseeded branch keeps its source's first start and config: its branch record tells the two apart, so
    exported under the source's name into the source's folder it is refused, while it re-exports onto itself."""
    out = tmp_path / "exports"
    export_runs([sweep / "0_gcg_s0"], out)
    source_bytes = (out / "0_gcg_s0.run.json.gz").read_bytes()
    branch = tmp_path / "branches" / "0_gcg_s0"
    shutil.copytree(sweep / "0_gcg_s0", branch)
    provenance = json.loads((branch / "provenance.json").read_text())
    record = {"run": str(sweep / "0_gcg_s0"), "iteration": 25, "frames": 800, "changes": [], "reseed": 1}
    (branch / "provenance.json").write_text(json.dumps(provenance + [{**provenance[-1], "branched_from": record}]))
    with pytest.raises(ExportRefused, match="holds another run"):
        export_runs([branch], out)
    assert (out / "0_gcg_s0.run.json.gz").read_bytes() == source_bytes
    export_runs([branch], tmp_path / "branch_exports")
    export_runs([branch], tmp_path / "branch_exports")  # its own export again: the same run
    assert "branches" in read_record(tmp_path / "branch_exports" / "0_gcg_s0.run.json.gz")["identity"]
    assert "branches" not in read_record(out / "0_gcg_s0.run.json.gz")["identity"]  # older identities unchanged


def test_reexport_overwrites_its_own_file_only(sweep, tmp_path):
    export_runs([sweep], tmp_path)
    (tmp_path / "notes.md").write_text("kept")
    shutil.copy(tmp_path / "1_gcg_s1.run.json.gz", tmp_path / "other_study.run.json.gz")
    before = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in tmp_path.iterdir()}
    export_runs([sweep / "0_gcg_s0"], tmp_path)  # one run again: the same bytes, every other file untouched
    after = {p.name: (p.read_bytes(), p.stat().st_mtime_ns) for p in tmp_path.iterdir()}
    assert set(after) == set(before) and after["0_gcg_s0.run.json.gz"][0] == before["0_gcg_s0.run.json.gz"][0]
    assert all(after[n] == before[n] for n in before if n != "0_gcg_s0.run.json.gz")
    # a file holding another run is not overwritten (unless forced), nor do two runs get one file
    shutil.copy(tmp_path / "1_gcg_s1.run.json.gz", tmp_path / "0_gcg_s0.run.json.gz")
    with pytest.raises(ExportRefused, match="holds another run"):
        export_runs([sweep / "0_gcg_s0"], tmp_path)
    assert (tmp_path / "0_gcg_s0.run.json.gz").read_bytes() == (tmp_path / "1_gcg_s1.run.json.gz").read_bytes()
    export_runs([sweep / "0_gcg_s0"], tmp_path, force=True)
    assert (tmp_path / "0_gcg_s0.run.json.gz").read_bytes() == before["0_gcg_s0.run.json.gz"][0]
    shutil.copytree(sweep / "1_gcg_s1", tmp_path / "elsewhere" / "0_gcg_s0")
    with pytest.raises(ExportRefused, match="both be exported"):
        export_runs([sweep / "0_gcg_s0", tmp_path / "elsewhere"], tmp_path / "new")
    assert not (tmp_path / "new").exists()


def test_report_reads_exports_to_the_same_numbers(sweep, exported, tmp_path):
    from_dirs, from_exports = load_runs(sweep), load_runs(exported)
    assert [(r.name, r.finished, r.frames, r.source) for r in from_dirs] == [
        ("0_gcg_s0", True, 800, "run"), ("1_gcg_s1", True, 800, "run"), ("2_gcg_s2", False, 384, "run")]
    assert [(r.name, r.finished, r.frames, r.source) for r in from_exports] == [
        (r.name, r.finished, r.frames, "export") for r in from_dirs]
    with pytest.warns(UserWarning, match="hold the same run"):  # a run found twice is read once, from its folder
        both = load_runs(exported, sweep)
    assert [(r.name, r.source) for r in both] == [(r.name, "run") for r in from_dirs]
    for a, b in zip(from_dirs, from_exports):  # per run: the final values, to 4 significant digits
        assert b.rows[-1]["iteration"] == a.rows[-1]["iteration"]
        for key in ("eval/reward_normalized", "eval/specialization", "eval/success_rate", "train/alignment",
                    "train/reward_normalized", "eval/reward_normalized_authors", "train/reward_normalized_authors"):
            assert final(b, key) == pytest.approx(r4(final(a, key)), nan_ok=True), (a.name, key)
        assert _mean_last(b, "train/alignment") == pytest.approx(r4(_mean_last(a, "train/alignment")), nan_ok=True)
        for f in (0.25, 0.5, 0.75, 1.0):
            assert at_fraction(b, "train/alignment", f) == pytest.approx(
                r4(at_fraction(a, "train/alignment", f)), nan_ok=True)
    # the authors' measure (SPEC 6) at every 4th evaluation (iteration 16) and at the end, in exports as in dirs
    authors = [(r["iteration"], r["eval/reward_normalized_authors"]) for r in from_dirs[0].rows
               if "eval/reward_normalized_authors" in r]
    assert [i for i, _ in authors] == [16, 25] and math.isfinite(final(from_dirs[0], "eval/reward_normalized_authors"))
    assert [(r["iteration"], r["eval/reward_normalized_authors"]) for r in from_exports[0].rows
            if r.get("eval/reward_normalized_authors") is not None] == [(i, r4(v)) for i, v in authors]
    assert math.isnan(final(from_exports[2], "eval/reward_normalized_authors"))  # killed before iteration 16
    # the report's tables: the same numbers up to the rounding
    table_dirs = report.method_table(by_method(from_dirs), reps=200)
    table_exports = report.method_table(by_method(from_exports), reps=200)
    assert list(table_dirs) == list(table_exports) == ["gcg", "gcg (unfinished)"]
    for m, row in table_dirs.items():
        for key, value in row.items():
            if isinstance(value, float) and not math.isnan(value):
                assert table_exports[m][key] == pytest.approx(value, rel=1e-3, abs=1e-6), (m, key)
            else:
                assert table_exports[m][key] == value or math.isnan(table_exports[m][key]), (m, key)
    over_dirs = report.over_time_values(by_method(from_dirs))
    over_exports = report.over_time_values(by_method(from_exports))
    for m in over_dirs:
        assert over_exports[m] == pytest.approx(over_dirs[m], rel=1e-3, abs=1e-6, nan_ok=True)
    # the report itself, from run directories and from exports: the same tables and figures
    texts = {}
    for name, root in (("dirs", sweep), ("exports", exported)):
        out = report.write_report([root], tmp_path / name / "report.md", reps=200)
        texts[name] = out.read_text()
        figures = out.parent / "report_figures"
        for fig in ("curves.png", "curves_authors.png", "specialization.png", "coevolution_gcg.png",
                    "coevolution_gcg__unfinished.png"):
            assert (figures / fig).stat().st_size > 1000, (name, fig)
        for label in ("early", "middle", "end"):
            assert len(list(figures.glob(f"gcg_matrices_*_{label}.png"))) == 3, (name, label)
    for text in texts.values():
        assert "| gcg | 2 | 2 of 3 |" in text
        assert "| gcg (unfinished) | 1 | **unfinished**: 1 of 3 at 384 of 800 env steps |" in text
        assert "Seeds finished per method: gcg: 2 of 3." in text and "- 2_gcg_s2 (gcg, seed 2): 384 of 800" in text
    table = lambda text: [line for line in text.splitlines() if line.startswith("| gcg")]  # noqa: E731
    assert table(texts["dirs"]) == table(texts["exports"])
    assert "read from exports" in texts["exports"] and "read from exports" not in texts["dirs"]


def test_report_runs_on_the_committed_sample_of_an_export(tmp_path, capsys):
    """tests/data/export_sample/: three exports of tiny runs (gcg seeds 0 and 1, seed 1 unfinished; independent
    seed 0) in the committed format; the report CLI reads them."""
    files = sorted(SAMPLE.glob("*.run.json.gz"))
    assert len(files) == 3 and sum(p.stat().st_size for p in files) < 20_000
    report.main([str(SAMPLE), "--out", str(tmp_path / "report.md"), "--reps", "50"])
    assert f"report: {tmp_path / 'report.md'}" in capsys.readouterr().out
    text = (tmp_path / "report.md").read_text()
    assert "# Report: 3 runs, 2 methods" in text and "3 of the runs are read from exports" in text
    assert "| coordinator=gcg | 1 | 1 of 2 |" in text and "| coordinator=independent | 1 | 1 of 1 |" in text
    assert "| coordinator=gcg (unfinished) | 1 | **unfinished**: 1 of 2 at" in text
    figures = tmp_path / "report_figures"
    # the authors' measure beside ours (n/a where the run stopped before it was evaluated), no paper columns (3
    # landmarks), the commit the sample was made with
    assert "| authors' measure: IQM [95 % CI] | mean +- std |" in text and "first reaches" not in text
    assert "| coordinator=gcg | 1 | 1 of 2 | 0.000 [0.000, 0.000] | 0.000 +- 0.000 | 0.000 [0.000, 0.000] | " in text
    assert "| 0.000 [0.000, 0.000] | 0.000 +- 0.000 | n/a | n/a | 0.111 +- 0.000 |" in text  # the unfinished seed
    assert ("Code: all 3 runs at commit 7daae1b; **from a modified work tree**: 3 of 3 runs (not reproducible from "
            "the commit alone).") in text
    for fig in ("curves.png", "curves_authors.png", "specialization.png", "coevolution_coordinator_gcg.png",
                "coevolution_coordinator_independent.png", "gcg_matrices_0_gcg_s0_middle.png"):
        assert (figures / fig).stat().st_size > 1000, fig
    with gzip.open(files[0], "rt") as f:  # the committed format is the one this package writes
        assert json.load(f)["version"] == export.VERSION


def test_an_unfinished_run_archived_resumes_elsewhere_and_its_archive_goes_once_finished(sweep, tmp_path):
    """--archive-unfinished packs the killed run's directory (no figures); unpacked on "another machine" it resumes
    from its last checkpoint to the same rows as the original; a finished run's stale archive is removed."""
    out = tmp_path / "exports"
    (out / export.ARCHIVES).mkdir(parents=True)
    stale = out / export.ARCHIVES / "0_gcg_s0.tar.gz"
    stale.write_bytes(b"an archive of seed 0 from before it finished")
    export.main([str(sweep), "--out", str(out), "--archive-unfinished"])
    assert sorted(p.name for p in (out / export.ARCHIVES).iterdir()) == ["2_gcg_s2.tar.gz"]
    elsewhere = tmp_path / "elsewhere"
    with tarfile.open(out / export.ARCHIVES / "2_gcg_s2.tar.gz") as tar:
        assert not [n for n in tar.getnames() if n.endswith(".png")]
        tar.extractall(elsewhere, filter="data")
    run_dir = elsewhere / "2_gcg_s2"
    before = read_metrics(run_dir)
    assert len(before) == KILLED_AT - 1
    train(tiny(run_dir, "seed=2", "resume=true"))
    after = read_metrics(run_dir)
    assert after[-1]["frames"] == 800 and [r["iteration"] for r in after] == list(range(1, 26))
    checkpointed = 10  # checkpoint_every=5: the resume restarts after iteration 10
    same = lambda rows: [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows[:checkpointed]]  # noqa: E731
    assert same(after) == same(before)
    # the authors' evaluation keeps its schedule across the resume: every 4th of the evaluations (every 4
    # iterations) and the last
    assert [r["iteration"] for r in after if r.get("eval/reward_normalized_authors") is not None] == [16, 25]
    export.main([str(elsewhere), "--out", str(out), "--archive-unfinished", "--force"])
    assert not (out / export.ARCHIVES / "2_gcg_s2.tar.gz").exists()


def test_the_report_names_a_file_that_is_not_an_export(tmp_path, capsys):
    bad = tmp_path / f"broken{export.SUFFIX}"
    bad.write_bytes(b"not gzip")
    with pytest.raises(SystemExit) as exit_:
        report.main([str(bad), "--out", str(tmp_path / "r.md")])
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert str(bad) in err and "not a readable export" in err and export.FORMAT in err
    assert not (tmp_path / "r.md").exists()
