"""``python -m torchrl_decimsap.branch``: a run's checkpoint continued under a changed config in a new directory,
the source only read, bad changes refused before anything is written, replicates by ``--reseed``."""

import hashlib
import json

import pytest
import torch
from test_runs import TINY

from torchrl_decimsap.branch import branch, main
from torchrl_decimsap.config import ConfigError
from torchrl_decimsap.hydra_config import compose_config, load_config
from torchrl_decimsap.training import train
from torchrl_decimsap.training.logging import read_metrics


@pytest.fixture(scope="module")
def source(tmp_path_factory):
    src = tmp_path_factory.mktemp("branch") / "src"
    train(compose_config([*TINY, "coordinator=gcg", f"run_dir={src}"]))  # 160 env steps
    return src


def _hashes(run_dir):
    return {p.name: hashlib.sha256(p.read_bytes()).hexdigest() for p in run_dir.iterdir() if p.is_file()}


def _checkpoint(run_dir):
    return torch.load(run_dir / "checkpoint.pt", weights_only=False)


def _same_networks(a, b):
    return all(torch.equal(a["learner"][k], b["learner"][k]) for k in a["learner"])


def test_a_branch_trains_on_from_the_checkpoint_under_the_changed_knobs_and_leaves_the_source_alone(source, tmp_path):
    before = _hashes(source)
    out = tmp_path / "T01"
    result = branch(source, out, ["coordinator.temperature=0.01", "algorithm.lr=0.003", "total_frames=224"])
    assert _hashes(source) == before
    rows, parent = read_metrics(out), read_metrics(source)
    assert [r["frames"] for r in rows] == [r["frames"] for r in parent] + [192, 224]
    assert rows[:len(parent)] == parent  # the source's history, then the branch's own iterations
    cfg = load_config(out)
    assert (cfg.coordinator.temperature, cfg.algorithm.lr, cfg.total_frames) == (0.01, 0.003, 224)
    state = _checkpoint(out)
    assert state["frames"] == 224
    # trained at the new rate: the optimiser's saved rate (what a resume restores) is the branch's, not 0.001
    assert [g["lr"] for g in state["optimizer"]["param_groups"]] == [0.003]
    assert not _same_networks(state, _checkpoint(source))  # it learned
    record = result["branched_from"]
    assert (record["frames"], record["iteration"], record["reseed"]) == (160, 5, 0)
    assert record["changes"] == ["algorithm.lr: 0.001 -> 0.003", "coordinator.temperature: 0.03333333333333333 -> 0.01"]
    provenance = json.loads((out / "provenance.json").read_text())
    assert [r.get("branched_from") for r in provenance][-2] == record  # then the resume's own record
    assert provenance[-1].get("resumed_at_iteration") == 5


def test_the_same_command_continues_a_branch_and_another_one_is_refused_there(source, tmp_path, capsys):
    out = tmp_path / "lr"
    args = [str(source), str(out), "algorithm.lr=0.003", "total_frames=224"]
    assert main([*args, "--no-train"]) == 0
    assert _checkpoint(out)["frames"] == 160 and [r["frames"] for r in read_metrics(out)][-1] == 160
    assert main(args) == 0  # continued, not refused
    assert _checkpoint(out)["frames"] == 224
    before = _hashes(out)
    assert main([str(source), str(out), "algorithm.lr=0.01", "total_frames=224"]) == 1
    assert "holds no branch of" in capsys.readouterr().err
    assert _hashes(out) == before


@pytest.mark.parametrize("overrides, message", [
    (["coordinator.messages=5", "total_frames=224"], "does not fit the changes (coordinator.messages: 30 -> 5)"),
    (["model.hidden=16", "total_frames=224"], "does not fit the changes (model.hidden: 8 -> 16)"),
    (["seed=3", "total_frames=224"], "cannot change seed"),
    (["coordinator=centralized", "total_frames=224"], "coordinator=centralized: a branch changes keys"),
    (["coordinator.temperature=0.01"], "total_frames=160: a branch trains beyond its checkpoint, at 160"),
    (["coordinator.temprature=0.01", "total_frames=224"], "temprature"),
    (["coordinator.temperature=-1", "total_frames=224"], "coordinator.temperature=-1.0 is not allowed"),
])
def test_a_change_the_checkpoint_cannot_carry_is_refused_before_anything_is_written(source, tmp_path, capsys,
                                                                                     overrides, message):
    before = _hashes(source)
    assert main([str(source), str(tmp_path / "out"), *overrides]) == 1
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists() and _hashes(source) == before


def test_a_source_without_a_checkpoint_is_refused(tmp_path):
    with pytest.raises(ConfigError, match="holds no config.yaml or checkpoint.pt"):
        branch(tmp_path, tmp_path / "out", ["total_frames=224"])


def test_reseed_replaces_every_random_stream_and_the_same_k_gives_the_same_streams(source, tmp_path):
    for name, k in (("k1", 1), ("k1_again", 1), ("k0", 0)):
        branch(source, tmp_path / name, ["total_frames=224"], reseed=k, train=False)
    old, k1, again, k0 = (_checkpoint(d) for d in (source, tmp_path / "k1", tmp_path / "k1_again", tmp_path / "k0"))
    streams = lambda s: [*(s["rng"][k] for k in ("torch", "env", "ppo", "conditioning")),  # noqa: E731
                         s["coordinator"]["_extra_state"]["rng"]]
    assert all(not torch.equal(a, b) for a, b in zip(streams(old), streams(k1)))
    assert all(torch.equal(a, b) for a, b in zip(streams(k1), streams(again)))
    assert all(torch.equal(a, b) for a, b in zip(streams(old), streams(k0)))
    assert torch.equal(k1["coordinator"]["strategy.matrices"], old["coordinator"]["strategy.matrices"])
    branch(source, tmp_path / "k1", ["total_frames=224"], reseed=1)  # the reseeded branch trains on
    branch(source, tmp_path / "k0", ["total_frames=224"], reseed=0)
    assert not _same_networks(_checkpoint(tmp_path / "k1"), _checkpoint(tmp_path / "k0"))  # other batches
