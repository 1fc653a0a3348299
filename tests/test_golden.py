"""The golden trajectory: the default runs give every number that the commit before populations (f4f1ee5) logged
with these configs, bit for bit on the machine that wrote them, to float32 rounding on another CPU; every value
logged then is compared (keys logged since are measures that change no training value)."""

import json
import math
from pathlib import Path

from torchrl_decimsap.hydra_config import compose_config
from torchrl_decimsap.training import train
from torchrl_decimsap.training.logging import read_metrics

GOLDEN = Path(__file__).parent / "data" / "default_metrics_before_populations.json"


def rows(path):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in read_metrics(path)]


def same_up_to_the_cpu(got: list[dict], want: list[dict]) -> list[str]:
    """The cells where ``got`` differs from ``want``: every key of ``want`` (what was logged when the golden rows
    were recorded; keys logged since, measures only, are not compared) and every non-float value exactly, every float
    within float32 rounding (1e-5 relative or 1e-7 absolute). On one machine the default run and the commit
    before populations agree bit for bit; on another CPU the same code rounds differently, which moves only
    the near-zero PPO statistics (``ppo/kl``, ``ppo/loss_objective``, by about 1e-8) in these tiny runs, while a
    changed computation (an extra random draw, another update) moves rewards, episodes and losses far more."""
    if len(got) != len(want):
        return [f"{len(got)} rows, want {len(want)}"]
    out = []
    for i, (a, b) in enumerate(zip(got, want)):
        if b.keys() - a.keys():
            out.append(f"row {i}: keys {sorted(b.keys() - a.keys())} are no longer logged")
        for key in b.keys() & a.keys():
            x, y = a[key], b[key]
            close = isinstance(x, float) and isinstance(y, float) and math.isclose(x, y, rel_tol=1e-5, abs_tol=1e-7)
            if x != y and not close:
                out.append(f"row {i} {key}: {x!r}, want {y!r}")
    return out


def test_the_default_is_identical_to_the_code_before_populations(tmp_path):
    """The golden rows were written by the commit before populations (f4f1ee5) with these configs; a default run
    (population=null) must give every number again (bit for bit on the machine that wrote them, which was checked
    by running f4f1ee5 itself; within float32 rounding on another CPU, see :func:`same_up_to_the_cpu`)."""
    golden = json.loads(GOLDEN.read_text())
    for name, case in golden["cases"].items():
        train(compose_config(golden["tiny"] + case["overrides"] + [f"run_dir={tmp_path / name}"]))
        assert same_up_to_the_cpu(rows(tmp_path / name), case["rows"]) == [], name


def test_the_golden_comparison_catches_a_changed_run():
    """The tolerance cannot hide a different run: one more episode, or a reward off in its 4th digit."""
    golden = json.loads(GOLDEN.read_text())["cases"]["gcg"]["rows"]
    assert same_up_to_the_cpu(golden, golden) == []
    last = dict(golden[-1])
    assert isinstance(last["train/reward"], float) and isinstance(last["train/episodes"], float)
    for key, change in (("train/episodes", 1.0), ("train/reward", 1e-4 * max(abs(last["train/reward"]), 1.0))):
        changed = golden[:-1] + [{**last, key: last[key] + change}]
        assert same_up_to_the_cpu(changed, golden) != [], key
