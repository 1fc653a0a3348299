"""Continuing a sweep on "another machine" from its exports (torchrl_decimsap.continue_sweep): finished runs are
not trained again, an archived unfinished run resumes from its checkpoint, a job that never ran starts; the plan
comes from the --code checkout's own composition; anything that could replace a better export or mix configs
refuses the whole command before any job is unpacked or run."""

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from test_runs import TINY, kill_at

import torchrl_decimsap
from torchrl_decimsap import continue_sweep as cs
from torchrl_decimsap.analysis import export
from torchrl_decimsap.analysis.export import load_export, read_record
from torchrl_decimsap.hydra_config import compose_config
from torchrl_decimsap.training import train
from torchrl_decimsap.training.logging import read_metrics
from torchrl_decimsap.training.run_dir import RunRefused

BUDGET = ["total_frames=320", "checkpoint_every=3", "coordinator=gcg"]  # 10 iterations of 32 frames
KILLED_AT = 8  # rows 1-7 written, checkpoint after iteration 6


def sweep_overrides(sweep_dir, *more):
    return [*TINY, *BUDGET, "seed=0,1,2", f"hydra.sweep.dir={sweep_dir}", *more]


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


@pytest.fixture
def composed_once(monkeypatch):
    """Each distinct composition made once (a composition is a fresh Python process, about 5 s): for the tests
    of the plan's refusals and of a failing job, not of the composition itself."""
    real, memo = cs.compose_sweep, {}

    def compose(overrides, code=None):
        key = (tuple(overrides), code)
        if key not in memo:
            memo[key] = real(overrides, code)
        return memo[key]

    monkeypatch.setattr(cs, "compose_sweep", compose)


@pytest.fixture
def exports_copy(study, tmp_path):
    shutil.copytree(study[1], tmp_path / "exports")
    return tmp_path / "exports"


def test_the_jobs_are_composed_by_the_code_checkout(study, tmp_path):
    """Another commit's run-directory names and a relative sweep folder, both taken from --code, as `train -m`
    run there would: nothing of the exports matches those names, so every job starts."""
    code = tmp_path / "study_checkout"
    shutil.copytree(Path(torchrl_decimsap.__file__).parent, code / "torchrl_decimsap",
                    ignore=shutil.ignore_patterns("__pycache__"))
    conf = code / "torchrl_decimsap" / "conf" / "config.yaml"
    pattern = "${hydra.job.num}_${coordinator.strategy}_s${seed}"
    assert pattern in conf.read_text()
    conf.write_text(conf.read_text().replace(pattern, "job${hydra.job.num}-seed${seed}"))
    jobs = cs.continue_sweep(sweep_overrides("multirun/moved"), study[1], code=code, dry_run=True)
    assert [(j.run_dir, j.action) for j in jobs] == [
        (code.resolve() / "multirun" / "moved" / f"job{s}-seed{s}", "start") for s in range(3)]


def test_what_could_replace_an_export_or_mix_configs_refuses_before_any_job_runs(study, exports_copy, tmp_path,
                                                                                  composed_once):
    first, _ = study
    sweep_dir = tmp_path / "second_machine"

    def refused(match, *more, exports=exports_copy):
        with pytest.raises(RunRefused, match=match):
            cs.continue_sweep(sweep_overrides(sweep_dir, *more), exports, python="false")
        assert not (sweep_dir / "1_gcg_s1").exists()  # the archive was not unpacked

    refused(r"0_gcg_s0.*beta: 2.0 -> 4.0", "beta=4")  # the exports are another config's
    refused("run_dir", f"run_dir={tmp_path}")
    # the last job's folder holds a run of another config: refused before job 1 is unpacked
    other = sweep_dir / "2_gcg_s2"
    train(compose_config([*TINY, *BUDGET, "seed=2", "beta=4", "total_frames=32", f"run_dir={other}"]))
    refused(r"2_gcg_s2.*beta: 4.0 -> 2.0")
    shutil.rmtree(other)
    # a copy of seed 1 behind its export (3 of its 7 rows): resuming it would replace the better export
    behind = sweep_dir / "1_gcg_s1"
    shutil.copytree(first / "1_gcg_s1", behind)
    metrics = behind / "metrics.jsonl"
    metrics.write_text("".join(metrics.read_text().splitlines(keepends=True)[:3]))
    with pytest.raises(RunRefused, match="behind its export"):
        cs.continue_sweep(sweep_overrides(sweep_dir), exports_copy, python="false")
    shutil.rmtree(behind)
    # an unfinished export with nothing to resume from
    (exports_copy / export.ARCHIVES / "1_gcg_s1.tar.gz").unlink()
    refused("1_gcg_s1.*would replace that export")
    assert not sweep_dir.exists() or not any(sweep_dir.iterdir())


def test_the_plan_then_a_failing_job_stops_the_sweep_and_is_exported_as_it_stands(study, exports_copy, tmp_path,
                                                                                    composed_once):
    sweep_dir = tmp_path / "second_machine"
    jobs = cs.continue_sweep(sweep_overrides(sweep_dir), exports_copy, dry_run=True)
    assert [(j.name, j.action) for j in jobs] == [("0_gcg_s0", "skip"), ("1_gcg_s1", "unpack"), ("2_gcg_s2", "start")]
    assert jobs[1].command()[-2:] == [f"run_dir={sweep_dir.resolve() / '1_gcg_s1'}", "resume=true"]
    assert "seed=2" in jobs[2].command() and "resume=true" not in jobs[2].command()
    assert not any(o.startswith("hydra.") for j in jobs for o in j.overrides)
    assert not sweep_dir.exists()  # a dry run writes nothing
    before = read_record(exports_copy / "1_gcg_s1.run.json.gz")
    with pytest.raises(RunRefused, match="1_gcg_s1 ended with status 1; the jobs after it were not run"):
        cs.continue_sweep(sweep_overrides(sweep_dir), exports_copy, export=True, python="false")
    assert (sweep_dir / "1_gcg_s1" / "checkpoint.pt").exists()  # unpacked, moved into place
    assert not [p for p in sweep_dir.iterdir() if p.name.startswith(".")]  # no staging folder left
    assert not (sweep_dir / "2_gcg_s2").exists()
    after = read_record(exports_copy / "1_gcg_s1.run.json.gz")
    assert after["source"] == str((sweep_dir / "1_gcg_s1").resolve())  # re-exported from where it was unpacked
    assert {k: v for k, v in after.items() if k != "source"} == {k: v for k, v in before.items() if k != "source"}


def test_left_out_jobs_are_skipped_whatever_their_state(study, exports_copy, tmp_path, composed_once):
    """--leave-out seed=1: the archived job is neither unpacked nor run, the others go on as planned."""
    sweep_dir = tmp_path / "second_machine"
    jobs = cs.continue_sweep(sweep_overrides(sweep_dir), exports_copy, dry_run=True, leave_out=["seed=1"])
    assert [(j.name, j.action) for j in jobs] == [("0_gcg_s0", "skip"), ("1_gcg_s1", "skip"), ("2_gcg_s2", "start")]
    assert jobs[1].why == "left out (seed=1)"
    with pytest.raises(RunRefused, match="2_gcg_s2 ended with status 1"):  # the next job, not the left-out one
        cs.continue_sweep(sweep_overrides(sweep_dir), exports_copy, export=True, python="false", leave_out=["seed=1"])
    assert not (sweep_dir / "1_gcg_s1").exists()


def test_the_sweep_continues_elsewhere_without_training_finished_runs_again(study, exports_copy, tmp_path,
                                                                          composed_once):
    first, _ = study
    sweep_dir = tmp_path / "second_machine"
    killed = read_metrics(first / "1_gcg_s1")
    assert len(killed) == KILLED_AT - 1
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
    # run again: every job is now finished, nothing runs (a run would fail: python="false")
    jobs = cs.continue_sweep(sweep_overrides(sweep_dir), exports_copy, python="false")
    assert [j.action for j in jobs] == ["skip"] * 3
    # a complete local run whose export went missing is skipped, and exported again with --export
    (exports_copy / "2_gcg_s2.run.json.gz").unlink()
    jobs = cs.continue_sweep(sweep_overrides(sweep_dir), exports_copy, export=True, python="false")
    assert jobs[2].action == "skip" and load_export(exports_copy / "2_gcg_s2.run.json.gz").finished


def test_a_job_finished_meanwhile_by_another_process_is_skipped_at_its_turn(study, exports_copy, tmp_path,
                                                                           composed_once, monkeypatch):
    """The plan says "start" for seed 2; while seed 1 runs, another process finishes seed 2 in the sweep
    directory: at its turn seed 2 is planned again and skipped (started again, its run_dir would be refused)."""
    sweep_dir = tmp_path / "second_machine"
    ran = []

    class Meanwhile:
        def __init__(self, command, cwd=None, pass_fds=()):
            ran.append(next(c for c in command if c.startswith("seed=")))
            if ran[-1] == "seed=1":  # "another process" trains seed 2 as the sweep would
                train(compose_config([*TINY, *BUDGET, "seed=2", f"run_dir={sweep_dir / '2_gcg_s2'}"]))

        def wait(self):
            return 0

    from types import SimpleNamespace

    monkeypatch.setattr(cs, "subprocess", SimpleNamespace(run=subprocess.run, Popen=Meanwhile))  # composing runs
    jobs = cs.continue_sweep(sweep_overrides(sweep_dir), exports_copy)
    assert [j.action for j in jobs] == ["skip", "unpack", "start"]  # the first plan
    assert ran == ["seed=1"]  # seed 2 was not run again


def test_two_chains_share_the_jobs_and_never_train_one_twice(study, exports_copy, tmp_path, composed_once,
                                                              monkeypatch):
    """While this chain trains seed 1 (its lock held), a second chain over the same sweep passes seed 1 over as
    busy and takes seed 2; back in the first chain, seed 2 is then planned again under its lock and skipped."""
    from torchrl_decimsap.training import job_lock

    sweep_dir = tmp_path / "second_machine"
    ran, second, inherited = [], [], []

    class Child:
        def __init__(self, command, cwd=None, pass_fds=()):
            seed = next(c for c in command if c.startswith("seed="))
            ran.append(seed)
            run_dir = Path(next(c for c in command if c.startswith("run_dir=")).split("=", 1)[1])
            inherited.append(list(pass_fds) == [job_lock.descriptor(run_dir)])  # the child holds the lock too
            if seed == "seed=1":  # another chain starts meanwhile (another process: its own lock registry)
                with monkeypatch.context() as other:
                    other.setattr(job_lock, "_held", {})
                    second.extend(cs.continue_sweep(sweep_overrides(sweep_dir), exports_copy))
            resume = [c for c in command if c == "resume=true"]
            train(compose_config([*TINY, *BUDGET, seed, f"run_dir={run_dir}", *resume]))

        def wait(self):
            return 0

    from types import SimpleNamespace

    monkeypatch.setattr(cs, "subprocess", SimpleNamespace(run=subprocess.run, Popen=Child))
    jobs = cs.continue_sweep(sweep_overrides(sweep_dir), exports_copy)
    assert [j.action for j in jobs] == ["skip", "unpack", "start"]
    assert [j.action for j in second] == ["skip", "busy", "start"]  # the second chain's plan
    assert second[1].why.startswith(f"held by process {os.getpid()} on ")
    assert ran == ["seed=1", "seed=2"] and all(inherited)  # seed 2 by the second chain; the first skipped it
    assert {p.name for p in sweep_dir.iterdir()} == {"1_gcg_s1", "2_gcg_s2"}  # every lock released
    for name in ("1_gcg_s1", "2_gcg_s2"):
        assert read_metrics(sweep_dir / name)[-1]["frames"] == 320


def test_a_jobs_lock_lasts_as_long_as_a_process_holding_it_and_no_longer(tmp_path):
    """The lock is the kernel's: held while the process that took it (or a child that inherited it) lives,
    free once it is killed, whatever its file says; a leftover lock file of a dead chain stops nothing."""
    from torchrl_decimsap.training import job_lock

    run_dir = tmp_path / "sweep" / "3_gcg_s3"
    job_lock.lock_path(run_dir).parent.mkdir(parents=True)
    job_lock.lock_path(run_dir).write_text('{"host": "vm", "pid": 1, "since": "yesterday"}')  # a dead chain's
    assert job_lock.holder(run_dir) is None and job_lock.acquire(run_dir)
    job_lock.release(run_dir)
    assert not job_lock.lock_path(run_dir).exists()
    holding = subprocess.Popen([sys.executable, "-c", (
        "import sys, time; from torchrl_decimsap.training import job_lock; "
        f"job_lock.acquire({str(run_dir)!r}); print('held', flush=True); time.sleep(60)")],
        stdout=subprocess.PIPE, text=True)
    try:
        assert holding.stdout.readline().strip() == "held"
        assert f"process {holding.pid} on" in job_lock.holder(run_dir)
        assert not job_lock.acquire(run_dir)
    finally:
        holding.kill()
        holding.wait()
    assert job_lock.lock_path(run_dir).exists()  # killed: its file stays, its lock does not
    assert job_lock.holder(run_dir) is None and job_lock.acquire(run_dir)
    job_lock.release(run_dir)
