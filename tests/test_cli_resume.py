"""Kill and resume through the command line, as a long study is run in pieces: SIGKILL after a checkpoint, then
the same command with ``resume=true`` continues the same run (single runs) or the same sweep (multirun)."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

TINY = ["env.num_envs=4", "env.max_steps=10", "algorithm.frames_per_batch=32", "algorithm.minibatch_size=32",
        "algorithm.epochs=1", "eval_every=50", "eval_episodes=1", "eval_authors_steps=20", "checkpoint_every=2", "model.hidden=8",
        "logger=none", "progress=false", "coordinator=gcg"]
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def rows(run_dir: Path) -> list[dict]:
    path = run_dir / "metrics.jsonl"
    lines = path.read_text().splitlines() if path.exists() else []
    out = []
    for line in lines:
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            pass
    return out


def start(cwd: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "torchrl_decimsap.train", *args], cwd=cwd, env=ENV,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def kill_when(process: subprocess.Popen, ready, timeout: float = 180) -> None:
    """SIGKILL ``process`` as soon as ``ready()``; the test needs the kill to land before the run ends."""
    deadline = time.time() + timeout
    while not ready():
        assert process.poll() is None, f"the run ended before the kill: {process.stderr.read()[-2000:]}"
        assert time.time() < deadline, "the run never reached the kill point"
        time.sleep(0.02)
    process.send_signal(signal.SIGKILL)
    assert process.wait(30) == -signal.SIGKILL


def checkpointed(run_dir: Path, at_least: int):
    return lambda: (run_dir / "checkpoint.pt").exists() and len(rows(run_dir)) >= at_least


def assert_complete(run_dir: Path, iterations: int, frames: int) -> None:
    got = rows(run_dir)
    assert [r["iteration"] for r in got] == list(range(1, iterations + 1))  # nothing lost or duplicated
    assert got[-1]["frames"] == frames
    summary = run_dir / "summary.json"
    assert json.loads(summary.read_text())["frames"] == frames
    others = [p for p in run_dir.iterdir() if p.is_file() and p.suffix != ".log" and p != summary]
    assert all(p.stat().st_mtime <= summary.stat().st_mtime for p in others)  # summary.json written last


def test_a_killed_run_resumes_in_its_own_directory(tmp_path):
    args = [*TINY, "total_frames=3200"]  # 100 iterations
    process = start(tmp_path, *args)
    runs = lambda: list(tmp_path.glob("outputs/*/*"))  # noqa: E731
    kill_when(process, lambda: len(runs()) == 1 and checkpointed(runs()[0], 6)())
    (run_dir,) = runs()
    cut = rows(run_dir)
    assert not (run_dir / "summary.json").exists() and 6 <= len(cut) < 100
    done = subprocess.run([sys.executable, "-m", "torchrl_decimsap.train", *args, "resume=true"], cwd=tmp_path,
                          env=ENV, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert runs() == [run_dir]  # the same directory, no new one
    assert_complete(run_dir, 100, 3200)
    records = json.loads((run_dir / "provenance.json").read_text())
    kept = records[1]["resumed_at_iteration"]  # the checkpoint's iteration (every 2): rows up to it are kept as
    assert len(records) == 2 and len(cut) - 2 <= kept <= len(cut)  # they were, later ones were recomputed once
    assert rows(run_dir)[:kept] == cut[:kept]
    # nothing left to resume: an error, not a silent new run
    again = subprocess.run([sys.executable, "-m", "torchrl_decimsap.train", *args, "resume=true"], cwd=tmp_path,
                           env=ENV, capture_output=True, text=True, timeout=120)
    assert again.returncode == 1 and "no unfinished run with this config" in again.stderr
    assert runs() == [run_dir]


def test_a_killed_sweep_resumes_skipping_finished_jobs_and_starting_new_ones(tmp_path):
    args = ["-m", *TINY, "total_frames=1600", "seed=0,1,2", "hydra.sweep.dir=sweep"]  # 50 iterations per job
    sweep = tmp_path / "sweep"
    job = lambda n: next(iter(sweep.glob(f"{n}_*")), sweep / "missing")  # noqa: E731
    process = start(tmp_path, *args)
    kill_when(process, lambda: checkpointed(job(1), 4)())
    assert (job(0) / "summary.json").exists() and not (job(1) / "summary.json").exists()
    assert not job(2).exists()
    first = (job(0) / "summary.json").read_bytes(), (job(0) / "summary.json").stat().st_mtime_ns
    refused = subprocess.run([sys.executable, "-m", "torchrl_decimsap.train", *args], cwd=tmp_path, env=ENV,
                             capture_output=True, text=True, timeout=120)
    assert refused.returncode == 1 and "already holds runs of this sweep" in refused.stderr
    done = subprocess.run([sys.executable, "-m", "torchrl_decimsap.train", *args, "resume=true"], cwd=tmp_path,
                          env=ENV, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr[-3000:]
    assert ((job(0) / "summary.json").read_bytes(), (job(0) / "summary.json").stat().st_mtime_ns) == first  # skipped
    for n in (0, 1, 2):
        assert_complete(job(n), 50, 1600)
    assert len(json.loads((job(1) / "provenance.json").read_text())) == 2  # continued, not restarted
    assert len(json.loads((job(2) / "provenance.json").read_text())) == 1  # never ran: started
