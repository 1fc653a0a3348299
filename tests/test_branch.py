"""``python -m torchrl_decimsap.branch``: a run's checkpoint continued under a changed config in a new directory,
the source only read, bad changes refused before anything is written, replicates by ``--reseed``."""

import hashlib
import io
import json
import shutil

import pytest
import torch
from test_runs import TINY

from torchrl_decimsap.branch import branch, main
from torchrl_decimsap.config import ConfigError
from torchrl_decimsap.hydra_config import compose_config, load_config
from torchrl_decimsap.training import build, train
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
    rows, parent = read_metrics(out), [r for r in read_metrics(source) if r["frames"] <= 160]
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
    assert (out / "snapshots.pt").exists()  # the game's matrices at every evaluation, the source's and its own
    assert record["changes"] == ["algorithm.lr: 0.001 -> 0.003", "coordinator.temperature: 0.03333333333333333 -> 0.01"]
    provenance = json.loads((out / "provenance.json").read_text())
    assert [r.get("branched_from") for r in provenance][-2] == record  # then the resume's own record
    assert provenance[-1].get("resumed_at_iteration") == 5


def test_the_same_command_continues_a_branch_and_another_one_is_refused_there(source, tmp_path, capsys):
    source = shutil.copytree(source, tmp_path / "src")  # trained on below
    out = tmp_path / "lr"
    args = [str(source), str(out), "algorithm.lr=0.003", "total_frames=224"]
    assert main([*args, "--no-train"]) == 0
    assert _checkpoint(out)["frames"] == 160 and [r["frames"] for r in read_metrics(out)][-1] == 160
    train(compose_config([*TINY, "coordinator=gcg", f"run_dir={source}", "total_frames=192", "resume=true"]))
    assert main(args) == 0  # continued, not refused, though the source has trained on since
    assert _checkpoint(out)["frames"] == 224
    assert [r["frames"] for r in read_metrics(out)] == [32 * i for i in range(1, 8)]
    before = _hashes(out)
    assert main([str(source), str(out), "algorithm.lr=0.01", "total_frames=224"]) == 1
    assert "holds no branch of" in capsys.readouterr().err
    assert _hashes(out) == before


@pytest.mark.parametrize("overrides, message", [
    (["coordinator.messages=5", "total_frames=224"], "may add messages to the run's 30, not remove them"),
    (["model.hidden=16", "coordinator.messages=40", "total_frames=224"], "does not fit the changes (coordinator.messages"),
    (["model.hidden=16", "total_frames=224"], "does not fit the changes (model.hidden: 8 -> 16)"),
    (["seed=3", "total_frames=224"], "cannot change seed"),
    (["collector.workers=1", "total_frames=224"], "cannot change collector.workers (the checkpoint holds one"),
    (["env.num_envs=8", "total_frames=224"], "cannot change env.num_envs"),
    (["model.activation=relu", "total_frames=224"], "cannot change model.activation"),
    (["coordinator=centralized", "total_frames=224"], "coordinator=centralized: a branch changes keys"),
    (["coordinator.temperature=0.01"], "total_frames=160: a branch trains beyond its checkpoint, at 160"),
    (["coordinator.temprature=0.01", "total_frames=224"], "Key 'temprature' not in 'GcgConfig'"),
    (["coordinator.temperature=-1", "total_frames=224"], "coordinator.temperature=-1.0 is not allowed"),
])
def test_a_change_the_checkpoint_cannot_carry_is_refused_before_anything_is_written(source, tmp_path, capsys,
                                                                                     overrides, message):
    before = _hashes(source)
    assert main([str(source), str(tmp_path / "out"), *overrides]) == 1
    assert message in capsys.readouterr().err
    assert not (tmp_path / "out").exists() and _hashes(source) == before


def test_more_messages_widen_the_game_with_cells_never_played_and_the_branch_trains_on(source, tmp_path):
    """The paper's deadlock test (M = G): free messages added to a trained game, its learned cells kept."""
    from torchrl_decimsap.analysis.misreadings import run_misreadings
    from torchrl_decimsap.analysis.runs import load_run_dir

    source = shutil.copytree(source, tmp_path / "src")
    state = _checkpoint(source)  # learned cells (160 env steps leave the game at its start): random values
    state["coordinator"]["strategy.matrices"] = torch.rand(state["coordinator"]["strategy.matrices"].shape)
    torch.save(state, source / "checkpoint.pt")
    out = tmp_path / "M40"
    branch(source, out, ["coordinator.messages=40", "total_frames=224"], train=False)
    old, new = (_checkpoint(d)["coordinator"]["strategy.matrices"] for d in (source, out))
    assert old.shape[-1] == 30 and new.shape == (*old.shape[:2], 40)
    assert torch.equal(new[..., :30], old) and torch.equal(new[..., 30:], torch.zeros(*old.shape[:2], 10))
    branch(source, out, ["coordinator.messages=40", "total_frames=224"])
    trained = _checkpoint(out)["coordinator"]["strategy.matrices"]
    assert trained.shape[-1] == 40 and not torch.equal(trained, new)
    run = load_run_dir(out)  # snapshots of both widths: the source's 30 messages, then the branch's 40
    widths = {tuple(torch.as_tensor(m).shape)[-1] for m in torch.load(out / "snapshots.pt")["snapshots"]}
    assert widths == {30, 40} and run_misreadings(run)[1] == 2
    optimistic = tmp_path / "M40_opt"
    branch(source, optimistic, ["coordinator.messages=40", "coordinator.initial_value=1.0",
                                "coordinator.keep_unvisited=true", "total_frames=224"], train=False)
    assert torch.equal(_checkpoint(optimistic)["coordinator"]["strategy.matrices"][..., 30:],
                       torch.ones(*old.shape[:2], 10))  # the new cells at the game's initial value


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


def test_every_knob_the_checkpoint_holds_takes_the_branchs_value(source, tmp_path):
    """The learner saves some of the config's values (the loss's coefficients, GAE's gamma and lambda, the KL
    coefficient) and a resume restores them: a branch writes its own there, as a fresh build of its config has."""
    knobs = ["algorithm.gamma=0.5", "algorithm.gae_lambda=0.5", "algorithm.entropy_coeff=0.2",
             "algorithm.clip_epsilon=0.1", "algorithm.critic_coeff=0.5", "algorithm.kl_coeff=0.5", "algorithm.lr=0.01"]
    branch(source, tmp_path / "knobs", [*knobs, "total_frames=224"], train=False)
    fresh = build(load_config(tmp_path / "knobs")).learner.state_dict()
    state = _checkpoint(tmp_path / "knobs")
    scalars = [k for k, v in fresh.items() if v.numel() == 1]
    assert len(scalars) == 6 and all(torch.equal(state["learner"][k], fresh[k]) for k in scalars)
    assert [g["lr"] for g in state["optimizer"]["param_groups"]] == [0.01]
    # the adaptive KL coefficient is the learned one unless the branch changes it
    branch(source, tmp_path / "lr_only", ["algorithm.lr=0.01", "total_frames=224"], train=False)
    assert torch.equal(_checkpoint(tmp_path / "lr_only")["learner"]["kl_coeff"], _checkpoint(source)["learner"]["kl_coeff"])


def test_a_recurrent_run_resumes_and_branches(tmp_path):
    """The GRU's checkpoint holds its critic once (it held it twice under GAE before 2026-12-15, and could not be
    resumed); a checkpoint of that form still loads."""
    run = [*TINY, "model=gru", f"run_dir={tmp_path / 'gru'}"]
    train(compose_config(run))
    state = _checkpoint(tmp_path / "gru")
    assert not [k for k in state["learner"] if "value_network" in k]
    train(compose_config([*run, "total_frames=192", "resume=true"]))
    branch(tmp_path / "gru", tmp_path / "gru_lr", ["algorithm.lr=0.003", "total_frames=224"])
    assert _checkpoint(tmp_path / "gru_lr")["frames"] == 224
    c = build(load_config(tmp_path / "gru"))  # an older checkpoint, with the second copy
    copy = {f"loss._value_estimator.value_network.{k}": v for k, v in c.learner.loss.critic_network.state_dict().items()}
    assert len(copy) == 6
    c.learner.load_state_dict({**state["learner"], **copy})  # strict: the second copy is dropped, the rest loads


def test_reseed_replaces_the_collection_workers_streams_too(tmp_path):
    run = [o for o in TINY if not o.startswith("collector")] + ["collector.workers=1", f"run_dir={tmp_path / 'w'}"]
    train(compose_config(run))
    branch(tmp_path / "w", tmp_path / "w_k2", ["total_frames=224"], reseed=2, train=False)
    old, new = (_checkpoint(d)["rng"]["workers"] for d in (tmp_path / "w", tmp_path / "w_k2"))
    old, new = (torch.load(io.BytesIO(x[0]), weights_only=False) for x in (old, new))
    assert old.keys() == new.keys() and all(not torch.equal(old[k], new[k]) for k in old)
