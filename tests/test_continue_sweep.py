"""Continuing a sweep on "another machine" from its exports (torchrl_decimsap.continue_sweep): finished runs are
not trained again, an archived unfinished run resumes from its checkpoint, a job that never ran starts, and an
export of another config refuses the whole command before anything is written."""

import shutil

import pytest
from test_runs import TINY, kill_at

from torchrl_decimsap import continue_sweep as cs
from torchrl_decimsap.analysis import export
from torchrl_decimsap.analysis.export import load_export, read_record
from torchrl_decimsap.hydra_config import compose_config
from torchrl_decimsap.training import train
from torchrl_decimsap.training.logging import read_metrics
from torchrl_decimsap.training.run_dir import RunRefused

BUDGET = ["total_frames=320", "checkpoint_every=3", "coordinator=gcg"]  # 10 iterations of 32 frames
KILLED_AT = 8  # rows 1-7 written, checkpoint after iteration 6


def sweep_overrides(sweep_dir):
    return [*TINY, *BUDGET, "seed=0,1,2", f"hydra.sweep.dir={sweep_dir}"]


@pytest.fixture(scope="module")
def study(tmp_path_factory):
    """The first machine: seed 0 finished, seed 1 killed during iteration 8, seed 2 never started; exported
    with --archive-unfinished. Run directories named as the sweep names them (``<job>_gcg_s<seed>``)."""
    first = tmp_path_factory.mktemp("first_machine")
    train(compose_config([*TINY, *BUDGET, "seed=0", f"run_dir={first / '0_gcg_s0'}"]))
    with pytest.MonkeyPatch.context() as mp:
        kill_at(mp, KILLED_AT)
        with pytest.raises(KeyboardInterrupt):
            train(compose_config([*TINY, *BUDGET, "seed=1", f"run_dir={first / '1_gcg_s1'}"]))
    exports = tmp_path_factory.mktemp("exports")
    export.main([str(first), "--out", str(exports), "--archive-unfinished"])
    return first, exports


def test_the_plan_skips_finished_unpacks_archived_and_starts_the_rest(study, tmp_path):
    _, exports = study
    sweep_dir = tmp_path / "second_machine"
    jobs = cs.continue_sweep(sweep_overrides(sweep_dir), exports, dry_run=True)
    assert [(j.name, j.action) for j in jobs] == [("0_gcg_s0", "skip"), ("1_gcg_s1", "unpack"), ("2_gcg_s2", "start")]
    assert jobs[1].command()[-2:] == [f"run_dir={sweep_dir.resolve() / '1_gcg_s1'}", "resume=true"]
    assert "seed=2" in jobs[2].command() and "resume=true" not in jobs[2].command()
    assert not any(o.startswith("hydra.") for j in jobs for o in j.overrides)
    assert not sweep_dir.exists()  # a dry run writes nothing


def test_an_export_of_another_config_refuses_before_anything_is_written(study, tmp_path):
    _, exports = study
    other = tmp_path / "exports"
    shutil.copytree(exports, other)
    sweep_dir = tmp_path / "second_machine"
    with pytest.raises(RunRefused, match=r"0_gcg_s0.*beta: 2.0 -> 4.0"):
        cs.continue_sweep([*sweep_overrides(sweep_dir), "beta=4"], other)
    assert not sweep_dir.exists()
    (other / export.ARCHIVES / "1_gcg_s1.tar.gz").unlink()  # an unfinished export with nothing to resume from
    with pytest.raises(RunRefused, match="1_gcg_s1.*would replace that export"):
        cs.continue_sweep(sweep_overrides(sweep_dir), other)
    assert not sweep_dir.exists()
    with pytest.raises(RunRefused, match="run_dir"):
        cs.continue_sweep([*sweep_overrides(sweep_dir), f"run_dir={tmp_path}"], other)
    assert not sweep_dir.exists()


def test_the_sweep_continues_elsewhere_without_training_finished_runs_again(study, tmp_path, monkeypatch):
    first, exports = study
    exports_copy = tmp_path / "exports"
    shutil.copytree(exports, exports_copy)
    sweep_dir = tmp_path / "second_machine"
    killed = read_metrics(first / "1_gcg_s1")
    assert len(killed) == KILLED_AT - 1
    monkeypatch.setenv("OMP_NUM_THREADS", "1")
    cs.main([*sweep_overrides(sweep_dir), "--exports", str(exports_copy), "--export"])
    assert not (sweep_dir / "0_gcg_s0").exists()  # finished on the first machine: not trained again
    resumed = read_metrics(sweep_dir / "1_gcg_s1")
    assert [r["iteration"] for r in resumed] == list(range(1, 11))
    same = lambda rows: [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows[:6]]  # noqa: E731
    assert same(resumed) == same(killed)  # rows up to the checkpoint are the first machine's
    assert len(read_record(exports_copy / "1_gcg_s1.run.json.gz")["provenance"]["starts"]) == 2  # start + resume
    for name in ("1_gcg_s1", "2_gcg_s2"):
        run = load_export(exports_copy / f"{name}{export.SUFFIX}")
        assert run.finished and run.rows[-1]["frames"] == 320
    assert not (exports_copy / export.ARCHIVES / "1_gcg_s1.tar.gz").exists()  # superseded once finished
    # run again: every job is now finished in the exports, nothing runs
    jobs = cs.continue_sweep(sweep_overrides(sweep_dir), exports_copy, python="false")
    assert [j.action for j in jobs] == ["skip"] * 3
