"""Collection in worker processes (torchrl_decimsap/training/collection.py): the fixed one-batch staleness of the
weights and of the coordinator's learned state, determinism, resume of the workers' random streams, and workers
that die with the learner."""

import os
import signal
import subprocess
import sys
import textwrap
import time

import pytest
import torch

from torchrl_decimsap import keys
from torchrl_decimsap.hydra_config import compose_config
from torchrl_decimsap.training import train
from torchrl_decimsap.training.checkpoint import load_checkpoint
from torchrl_decimsap.training.collection import WorkerCollection
from torchrl_decimsap.training.components import build
from torchrl_decimsap.training.logging import read_metrics

TINY = ["env.num_envs=4", "env.max_steps=10", "algorithm.frames_per_batch=64", "algorithm.minibatch_size=32",
        "algorithm.epochs=1", "total_frames=256", "eval_every=2", "eval_episodes=1", "eval_authors_steps=20", "checkpoint_every=2",
        "model.hidden=8", "logger=none", "progress=false"]


def pieces(*overrides):
    cfg = compose_config(["coordinator=gcg", "env.num_envs=8", "env.max_steps=5", "algorithm.frames_per_batch=160",
                          "algorithm.minibatch_size=32", "model.hidden=8", "collector.workers=2", *overrides])
    return cfg, build(cfg)


def force_action(c, action: int) -> None:
    """Make the actor choose ``action`` with probability ~1 (its last layer: zero weights, a huge bias)."""
    state = c.actor.state_dict()
    last = [k for k, v in state.items() if k.endswith("bias") and v.shape[-1] == 9][-1]
    state[last.replace("bias", "weight")].zero_()
    state[last].fill_(-50.0)[..., action] = 50.0
    c.actor.load_state_dict(state)


@pytest.mark.parametrize("overlap", [True, False])
def test_weights_reach_the_workers_one_update_late(overlap):
    """Batch k+1 is collected with the weights after update k-1: weights changed while batch 1 is learned show
    in batch 3, not in batch 2. Without overlap, batch k+1 has the weights after update k."""
    cfg, c = pieces(f"collector.overlap={overlap}")
    collection = WorkerCollection(cfg, c, frames_to_collect=4 * 160)
    actions = []
    try:
        for k, batch in enumerate(collection, start=1):
            assert batch.batch_size == torch.Size([8, 20])  # both workers' worlds, side by side
            actions.append(batch.get(keys.ACTION))
            force_action(c, {1: 3, 2: 5}.get(k, 0))  # "update k"
    finally:
        collection.shutdown()
    assert len(actions) == 4
    assert len(actions[0].unique()) > 1  # the initial policy
    if overlap:
        assert len(actions[1].unique()) > 1  # the initial policy again
        assert (actions[2] == 3).all() and (actions[3] == 5).all()
    else:
        assert (actions[1] == 3).all() and (actions[2] == 5).all() and (actions[3] == 0).all()


def aligned_share(batch) -> float:
    """Share of worlds whose agents have the same goal at the batch's last step."""
    goals = batch.get(keys.GOAL_INDEX)[:, -1]
    return (goals == goals[:, :1]).all(-1).float().mean().item()


def test_coordinator_state_reaches_the_workers_one_update_late():
    """The game's matrices learned in the learner's process are what the workers' goals come from: matrices
    that make every follower decode the leader's goal, set while batch 1 is learned, align every episode
    started in batch 3 (episodes last 5 steps, a batch 20)."""
    cfg, c = pieces("env.num_envs=16", "algorithm.frames_per_batch=320")
    game = c.coordinator.strategy
    collection = WorkerCollection(cfg, c, frames_to_collect=3 * 320)
    shares = []
    try:
        for k, batch in enumerate(collection, start=1):
            shares.append(aligned_share(batch))
            if k == 1:
                N, G, M = game.matrices.shape
                game.matrices.zero_()
                game.matrices[:, torch.arange(G), torch.arange(G)] = 100.0  # goal g <-> message g
    finally:
        collection.shutdown()
    assert shares[0] < 0.8 and shares[1] < 0.8  # untrained matrices: goals drawn apart (1/6 chance each)
    assert shares[2] == 1.0


def test_resumed_workers_continue_their_random_streams():
    """A collection started from the workers' states after a batch is not the one started from the seed, and
    two started from the same states are the same."""
    cfg, c = pieces("collector.workers=1")
    first = WorkerCollection(cfg, c, frames_to_collect=160)
    try:
        batch0 = next(iter(first))
        states = first.rng_states()
    finally:
        first.shutdown()
    assert len(states) == 1 and all(isinstance(s, bytes) for s in states)
    batches = []
    for rng in (states, states, None):
        again = WorkerCollection(cfg, c, frames_to_collect=160, worker_rng=rng)
        try:
            batches.append(next(iter(again)))
        finally:
            again.shutdown()
    positions = [b.get(keys.POSITION)[:, 0] for b in (batch0, *batches)]
    assert torch.equal(positions[1], positions[2])  # the same restored states
    assert torch.equal(positions[0], positions[3])  # the seed's own start, again
    assert not torch.equal(positions[0], positions[1])


def test_same_seed_and_workers_give_the_same_run(tmp_path):
    rows = []
    for name in ("a", "b"):
        train(compose_config(TINY + ["collector.workers=2", f"run_dir={tmp_path / name}"]))
        rows.append([{k: v for k, v in r.items() if k != "wall_time_s"} for r in read_metrics(tmp_path / name)])
    assert rows[0] == rows[1]
    assert rows[0][-1]["frames"] == 256 and len(rows[0]) == 4
    state = load_checkpoint(tmp_path / "a")
    assert len(state["rng"]["workers"]) == 2  # what a resume restores
    in_process = tmp_path / "c"
    train(compose_config(TINY + ["collector.workers=0", f"run_dir={in_process}"]))
    assert [r["ppo/loss_objective"] for r in read_metrics(in_process)] != [r["ppo/loss_objective"] for r in rows[0]]


def test_recurrent_ctde_runs_through_workers(tmp_path):
    """GRU networks (hidden states carried by the workers' env stacks, the critic in the collecting policy) with
    the CTDE critic, through 2 workers."""
    out = train(compose_config(TINY + ["collector.workers=2", "model=gru", "algorithm=mappo", "model.hidden=8",
                                       "coordinator=gcg", f"run_dir={tmp_path}"]))
    rows = read_metrics(tmp_path)
    assert rows[-1]["frames"] == 256 and out["final"]["eval/reward_normalized"] is not None


def test_a_failing_worker_stops_the_run_with_its_error():
    cfg, c = pieces()
    collection = WorkerCollection(cfg, c, frames_to_collect=160)
    collection._conns[0].send(("collect", b"not a checkpoint"))
    with pytest.raises(RuntimeError, match="collection worker 0 failed"):
        collection._get(0, collection._conns[0])
    collection.shutdown()


def test_workers_die_with_the_learner(tmp_path):
    """A SIGKILLed learner leaves no worker behind."""
    script = textwrap.dedent(f"""
        import sys, time
        from torchrl_decimsap.hydra_config import compose_config
        from torchrl_decimsap.training.collection import WorkerCollection
        from torchrl_decimsap.training.components import build
        if __name__ == "__main__":
            cfg = compose_config(["env.num_envs=4", "algorithm.frames_per_batch=64", "algorithm.minibatch_size=32",
                                  "collector.workers=2"])
            collection = WorkerCollection(cfg, build(cfg), frames_to_collect=64)
            next(iter(collection))
            print(" ".join(str(p.pid) for p in collection._procs), flush=True)
            time.sleep(600)
    """)
    path = tmp_path / "learner.py"
    path.write_text(script)
    learner = subprocess.Popen([sys.executable, str(path)], stdout=subprocess.PIPE, text=True,
                               env={**os.environ, "OMP_NUM_THREADS": "1"})
    pids = [int(p) for p in learner.stdout.readline().split()]
    assert len(pids) == 2 and all(_alive(p) for p in pids)
    learner.send_signal(signal.SIGKILL)
    learner.wait()
    deadline = time.time() + 20
    while any(_alive(p) for p in pids) and time.time() < deadline:
        time.sleep(0.2)
    assert not any(_alive(p) for p in pids)


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as f:
            return f.read().split()[2] != "Z"
    except FileNotFoundError:
        return False
