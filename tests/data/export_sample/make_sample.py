"""Regenerates this folder (the committed sample of an export that tests/test_export.py reports on):

    OMP_NUM_THREADS=1 .venv/bin/python tests/data/export_sample/make_sample.py

Three tiny runs (15 iterations of 32 frames, an evaluation every 4): gcg seed 0, gcg seed 1 killed during
iteration 9 (unfinished), independent seed 0; exported with ``python -m torchrl_decimsap.analysis.export``.
"""

import sys
import tempfile
from pathlib import Path

import pytest

HERE = Path(__file__).parent
sys.path.insert(0, str(HERE.parents[1]))
from test_runs import TINY, kill_at  # noqa: E402

from torchrl_decimsap.analysis.export import main  # noqa: E402
from torchrl_decimsap.hydra_config import compose_config  # noqa: E402
from torchrl_decimsap.training import train  # noqa: E402

SAMPLE = ["total_frames=480", "eval_every=4", "checkpoint_every=4"]

with tempfile.TemporaryDirectory() as tmp:
    root = Path(tmp) / "sweep"
    cfg = lambda name, *o: compose_config(TINY + SAMPLE + [f"run_dir={root / name}", *o])  # noqa: E731
    train(cfg("0_gcg_s0", "coordinator=gcg", "seed=0"))
    train(cfg("2_independent_s0", "coordinator=independent", "seed=0"))
    with pytest.MonkeyPatch.context() as mp:
        kill_at(mp, 9)
        try:
            train(cfg("1_gcg_s1", "coordinator=gcg", "seed=1"))
        except KeyboardInterrupt:
            pass
    main([str(root), "--out", str(HERE), "--force"])  # new runs replace the sample
