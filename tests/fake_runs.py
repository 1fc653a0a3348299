"""A finished run written by hand, for the report's tests."""

from pathlib import Path

from torchrl_decimsap.analysis.report import Run


def fake_run(name, authors, strategy="gcg", layout="landmarks6", seed=0, provenance=None):
    """A finished run of 400 env steps by hand: an evaluation every 100 env steps (ours: 0.5, 0.6, 0.7, 0.8), the
    authors' measure (SPEC 6) only where ``authors`` has a value (``{frames: value}``), as the trainer logs it."""
    rows = [{"iteration": i, "frames": 100 * i, "train/alignment": 0.5, "eval/reward_normalized": 0.4 + 0.1 * i}
            for i in range(1, 5)]
    for r in rows:
        if r["frames"] in authors:
            r["eval/reward_normalized_authors"] = authors[r["frames"]]
    config = {"seed": seed, "total_frames": 400, "beta": 2.0, "coordinator": {"strategy": strategy},
              "env": {"layout": layout, "goal_set": "all", "n_agents": 2}}
    return Run(Path(name), config, rows, {"frames": 400, "wall_time_s": 1.0}, method=strategy,
               provenance=provenance or [])
