"""The SLURM launcher config exercised without a cluster: a tiny sweep through ``hydra/launcher=slurm_local``
(Hydra's submitit launcher with submitit's local executor, the resources of ``slurm.yaml``), then the report on
its sweep directory. Every run must have gone through submitit, not Hydra's basic launcher."""

import json
import os
import subprocess
import sys
from pathlib import Path

import yaml

TOTAL_FRAMES = 512
SEEDS = (0, 1)
TINY = [f"total_frames={TOTAL_FRAMES}", "env.num_envs=8", "env.max_steps=16", "algorithm.frames_per_batch=256",
        "algorithm.minibatch_size=128", "algorithm.epochs=1", "model.hidden=8", "eval_every=1", "eval_episodes=1", "eval_authors_steps=20",
        "checkpoint_every=1", "coordinator=independent", "logger=none", "progress=false", "threads=1"]
ENV = {**os.environ, "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def rows(run_dir: Path) -> list[dict]:
    return [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines() if line.strip()]


def test_a_sweep_through_the_slurm_launcher_with_the_local_executor_and_its_report(tmp_path):
    sweep = tmp_path / "sweep"
    cmd = [sys.executable, "-m", "torchrl_decimsap.train", "-m", "hydra/launcher=slurm_local",
           f"seed={','.join(map(str, SEEDS))}", f"hydra.sweep.dir={sweep}", "hydra.launcher.timeout_min=5", *TINY]
    done = subprocess.run(cmd, cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, (done.stdout[-2000:], done.stderr[-3000:])

    # the launcher was submitit's local one, with slurm.yaml's resources
    launcher = yaml.safe_load((sweep / "multirun.yaml").read_text())["hydra"]["launcher"]
    assert launcher["_target_"].endswith("submitit_launcher.LocalLauncher")
    slurm = yaml.safe_load((Path(__file__).parents[1] / "torchrl_decimsap/conf/hydra/launcher/slurm.yaml").read_text())
    for key in ("cpus_per_task", "mem_gb", "nodes", "tasks_per_node", "gpus_per_node"):
        assert launcher[key] == slurm[key], key
    assert launcher["timeout_min"] == 5

    runs = sorted(p for p in sweep.iterdir() if p.is_dir() and not p.name.startswith("."))
    assert [p.name for p in runs] == [f"{n}_independent_s{seed}" for n, seed in enumerate(SEEDS)]
    submitit = sweep / ".submitit"
    assert submitit.is_dir(), "no .submitit folder: the sweep did not go through submitit"
    job_ids = set()
    for seed, run in zip(SEEDS, runs):
        summary = json.loads((run / "summary.json").read_text())
        assert summary["frames"] == TOTAL_FRAMES
        got = rows(run)
        assert got[-1]["frames"] == TOTAL_FRAMES and [r["iteration"] for r in got] == [1, 2]
        assert yaml.safe_load((run / "config.yaml").read_text())["seed"] == seed
        # each run is one submitit job: Hydra's job id is submitit's, whose folder holds its pickles and logs
        job_id = str(yaml.safe_load((run / ".hydra/hydra.yaml").read_text())["hydra"]["job"]["id"])
        job = submitit / job_id
        assert (job / f"{job_id}_submitted.pkl").exists() and (job / f"{job_id}_0_result.pkl").exists(), job_id
        log = (job / f"{job_id}_0_log.out").read_text()
        assert "Job completed successfully" in log and f"run: {run}" in log
        job_ids.add(job_id)
    assert len(job_ids) == len(SEEDS)
    configs = [(run / "config.yaml").read_text() for run in runs]
    assert configs[0] != configs[1]

    report = subprocess.run([sys.executable, "-m", "torchrl_decimsap.analysis.report", str(sweep), "--reps", "100"],
                            cwd=tmp_path, env=ENV, capture_output=True, text=True, timeout=300)
    assert report.returncode == 0, report.stderr[-3000:]
    text = (sweep / "report.md").read_text()
    assert f"report: {sweep / 'report.md'}" in report.stdout
    assert "# Report: 2 runs, 1 methods" in text and "| independent | 2 |" in text
    assert (sweep / "report_figures" / "curves.png").stat().st_size > 1000
