"""The branch script of issue 12 item 4 (docs/results/handed_intervention.sh): a gcg run continued with every
goal handed to both agents, then with the game again from the run's own matrices. The source run is never changed.
(Branches that change a knob: ``python -m torchrl_decimsap.branch``, tests/test_branch.py.)"""

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import torch
from test_runs import TINY

from torchrl_decimsap.hydra_config import compose_config
from torchrl_decimsap.training import train
from torchrl_decimsap.training.logging import read_metrics

SCRIPT = Path(__file__).parents[1] / "docs" / "results" / "handed_intervention.sh"
RUN = [o for o in TINY if not o.startswith(("total_frames", "progress", "env.max_steps"))] + ["seed=1", "env.max_steps=4"]


def _matrices(run_dir):
    return torch.load(Path(run_dir) / "checkpoint.pt", weights_only=False)["coordinator"].get("strategy.matrices")


def test_the_goal_is_handed_to_both_then_the_game_resumes_from_the_runs_own_matrices(tmp_path):
    src, out = tmp_path / "src", tmp_path / "out"
    train(compose_config([*RUN, "coordinator=gcg", "total_frames=160", f"run_dir={src}"]))
    before = {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in src.iterdir() if p.is_file()}
    # phase 2 of 0 env steps: its checkpoint is phase 1's with the matrices put back, untrained
    env = {**os.environ, "PYTHON": sys.executable, "OMP_NUM_THREADS": "1"}
    subprocess.run(["bash", str(SCRIPT), str(Path.cwd()), str(src), str(out), "64", "0", *RUN], check=True, env=env,
                   capture_output=True)
    handed = [r for r in read_metrics(out / "phase1") if r["frames"] > 160]
    aligned = [r["train/alignment"] for r in handed if r["train/alignment"] == r["train/alignment"]]  # not NaN
    assert [r["frames"] for r in handed] == [192, 224] and aligned and all(a == 1.0 for a in aligned)
    assert "strategy: centralized" in (out / "phase1" / "config.yaml").read_text()
    assert _matrices(out / "phase1") is None  # set aside while the goals are handed
    assert torch.equal(_matrices(out / "phase2"), _matrices(src))  # the run's own matrices, back
    assert torch.load(out / "phase2" / "checkpoint.pt", weights_only=False)["frames"] == 224
    assert "strategy: gcg" in (out / "phase2" / "config.yaml").read_text()
    assert {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in src.iterdir() if p.is_file()} == before
    # the out dir is never overwritten
    again = subprocess.run(["bash", str(SCRIPT), str(Path.cwd()), str(src), str(out), "64", "0", *RUN], env=env,
                           capture_output=True, text=True)
    assert again.returncode == 1 and "exists" in again.stderr

