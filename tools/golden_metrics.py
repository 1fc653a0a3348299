"""Run the golden configs (tests/data/default_metrics_before_populations.json, plus three more) at their tiny budget and
write each metrics.jsonl (wall_time_s dropped) to OUT/<case>.json: run it on two commits (PYTHONPATH=<worktree>) and
compare the files with == to show that a change leaves Cooperative Landmarks runs bit-identical.

    python tools/golden_metrics.py OUT
"""
import json, sys
from pathlib import Path
from torchrl_decimsap.hydra_config import compose_config
from torchrl_decimsap.training import train
from torchrl_decimsap.training.logging import read_metrics
out = Path(sys.argv[1]); out.mkdir(parents=True, exist_ok=True)
golden = json.loads(Path("tests/data/default_metrics_before_populations.json").read_text())
extra = [["coordinator=gcg", "algorithm=mappo"], ["coordinator=both_goals", "algorithm=mappo_local"], ["coordinator=aligned", "sampler=learning_progress"]]
cases = {n: c["overrides"] for n, c in golden["cases"].items()}
for i, e in enumerate(extra): cases[f"extra{i}"] = e
for name, ov in cases.items():
    rd = out / "runs" / name
    train(compose_config(golden["tiny"] + ov + [f"run_dir={rd}"]))
    rows = [{k: v for k, v in r.items() if k != "wall_time_s"} for r in read_metrics(rd)]
    (out / f"{name}.json").write_text(json.dumps(rows))
    print(name, len(rows))
