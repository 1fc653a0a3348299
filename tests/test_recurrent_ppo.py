"""The recurrent learner (SPEC 5, issue 12 item 2): the GRU state carried and reset, sequence mode as the steps
unrolled with backpropagation through time, PPO on minibatches of whole chunks, the sequence length a model
setting. That a GRU learns what an MLP cannot: ``test_recurrent_memory.py``."""

import pytest
import torch
from tensordict import TensorDict

from torchrl_decimsap.learners import PPOLearner
from torchrl_decimsap.learners.ppo import VALID
from torchrl_decimsap.learners.recurrent import MultiAgentGRUCell, RecurrentNet


def test_gru_state_is_carried_and_reset():
    net = RecurrentNet("actor", ("agents", "observation"), ("agents", "logits"), 2, 5, 9, 8)
    x = torch.randn(3, 2, 5)
    td = TensorDict({("agents", "observation"): x, "is_init": torch.tensor([[True], [False], [True]]),
                     ("agents", "actor_hidden"): torch.ones(3, 2, 8)}, batch_size=[3])
    out = net(td)
    fresh = net.cell(x, torch.zeros(3, 2, 8))
    assert torch.allclose(out["next", "agents", "actor_hidden"][0], fresh[0])  # reset at an episode start
    assert not torch.allclose(out["next", "agents", "actor_hidden"][1], fresh[1])  # carried otherwise
    cell = MultiAgentGRUCell(2, 5, 8)
    gru = torch.nn.GRUCell(5, 8)
    with torch.no_grad():  # agent 1 of the batched cell is a torch GRUCell
        gru.weight_ih.copy_(cell.w_ih[1]); gru.weight_hh.copy_(cell.w_hh[1])
        gru.bias_ih.copy_(cell.b_ih[1]); gru.bias_hh.copy_(cell.b_hh[1])
    h = torch.randn(3, 2, 8)
    assert torch.allclose(cell(x, h)[:, 1], gru(x[:, 1], h[:, 1]), atol=1e-6)


def _step_by_step(net, x, h0, init):
    """``net`` in step mode, one call per step of ``x [C, L, N, I]`` (the state carried, reset at ``init``)."""
    h, outs, states = h0, [], []
    for t in range(x.shape[1]):
        td = net(TensorDict({("agents", "observation"): x[:, t], ("agents", "actor_hidden"): h,
                             "is_init": init[:, t]}, batch_size=[x.shape[0]]))
        h = td["next", "agents", "actor_hidden"]
        outs.append(td["agents", "logits"])
        states.append(h)
    return torch.stack(outs, 1), torch.stack(states, 1)


def test_gru_sequence_mode_is_the_steps_unrolled_with_resets_and_backpropagates_through_time():
    """In sequence mode (``set_recurrent_mode(True)``: PPO's minibatches of chunks) the GRU is unrolled over the
    tensordict's last dim from the state stored at the first step, reset where ``is_init``; the outputs are those of
    stepping it, and the gradient of the last step's output reaches the first step's input (a one-step truncation,
    each step from its stored state, gives zero)."""
    from torchrl.modules import set_recurrent_mode

    torch.manual_seed(0)
    C, L, N = 3, 6, 2
    net = RecurrentNet("actor", ("agents", "observation"), ("agents", "logits"), N, 5, 9, 8)
    x = torch.randn(C, L, N, 5, requires_grad=True)
    stored = torch.randn(C, L, N, 8)  # only step 0's is used in sequence mode
    init = torch.zeros(C, L, 1, dtype=torch.bool)
    init[1, 0] = True  # chunk 1: an episode starts at its first step
    init[2, 3] = True  # chunk 2: an episode starts inside it
    td = TensorDict({("agents", "observation"): x, ("agents", "actor_hidden"): stored, "is_init": init},
                    batch_size=[C, L])
    with set_recurrent_mode(True):
        out = net(td.clone())
    ref_logits, ref_states = _step_by_step(net, x, stored[:, 0], init)
    assert out["agents", "logits"].shape == (C, L, N, 9)
    assert torch.allclose(out["agents", "logits"], ref_logits, atol=1e-6)
    assert torch.allclose(out["next", "agents", "actor_hidden"], ref_states, atol=1e-6)
    other = td.clone()
    other["agents", "actor_hidden"][:, 1:] = 0.0  # the later stored states are not read
    with set_recurrent_mode(True):
        assert torch.equal(net(other)["agents", "logits"], out["agents", "logits"])
    # back-propagation through time: d(output at step L-1) / d(input at step 0)
    (grad,) = torch.autograd.grad(out["agents", "logits"][:, -1].sum(), x)
    assert (grad[0, 0].abs() > 0).all() and (grad[1, 0].abs() > 0).all()  # through 5 steps of recurrence
    assert (grad[2, :3] == 0).all() and (grad[2, 3].abs() > 0).all()  # the reset at step 3 cuts the memory
    # the one-step truncation: each step from its stored state, the input of step 0 does not reach step L-1
    flat = td.reshape(-1)
    (grad_one,) = torch.autograd.grad(net(flat)["agents", "logits"].reshape(C, L, N, 9)[:, -1].sum(), x)
    assert (grad_one[:, 0] == 0).all() and (grad_one[:, -1].abs() > 0).any()
    # step mode (collection, evaluation) is unchanged: [..., N, I] without a time dim
    step = net(td[:, 0].clone())
    assert torch.allclose(step["agents", "logits"], ref_logits[:, 0], atol=1e-6)


def _gru_learner_and_batch(sequence_length, frames=100, minibatch=20):
    from torchrl_decimsap.hydra_config import compose_config
    from torchrl_decimsap.training import build
    from torchrl_decimsap.training.collection import make_collection

    cfg = compose_config(["env.num_envs=4", "env.max_steps=10", f"algorithm.frames_per_batch={frames}",
                          f"algorithm.minibatch_size={minibatch}", "algorithm.epochs=1", "model=gru",
                          "model.hidden=8", "collector.workers=0", "logger=none", "progress=false"])
    c = build(cfg)
    collection = make_collection(cfg, c, frames)
    batch = next(iter(collection))
    collection.shutdown()
    learner = PPOLearner(cfg.algorithm, c.actor, c.critic, sequence_length=sequence_length)
    return c, learner, batch


def test_recurrent_ppo_trains_on_minibatches_of_whole_chunks(monkeypatch):
    """[B, T] = [4, 25] with sequence_length 8: chunks of 8 consecutive steps of one world (the last one padded
    with 7 masked steps), minibatches of 20 // 8 = 2 whole chunks; GAE's values are the critic unrolled over the
    batch, which with the collection's own weights are the values it computed step by step."""
    from torchrl_decimsap.learners.models import STATE_VALUE
    from torchrl_decimsap.learners.recurrent import recurrent_values

    c, learner, batch = _gru_learner_and_batch(sequence_length=8)
    assert learner.recurrent and batch.batch_size == (4, 25)
    unrolled = batch.clone()
    recurrent_values(c.critic, unrolled)
    assert torch.allclose(unrolled[STATE_VALUE], batch[STATE_VALUE], atol=1e-6)
    assert unrolled["next", STATE_VALUE].shape == batch[STATE_VALUE].shape
    chunks = learner._chunks(batch.select("step_count", "is_init", VALID))
    assert chunks.batch_size == (4 * 4, 8)
    steps = chunks["step_count"].squeeze(-1)
    assert torch.equal(steps[:3], batch["step_count"].squeeze(-1)[0, :24].reshape(3, 8))  # world 0, in order
    assert chunks[VALID][3, 1:].sum() == 0 and chunks[VALID][3, 0].equal(batch[VALID][0, 24])  # padded tail
    seen = []
    forward = type(learner.loss).forward
    monkeypatch.setattr(type(learner.loss), "forward", lambda self, td: seen.append(td.batch_size) or forward(self, td))
    out = learner.learn(batch, torch.Generator().manual_seed(0))
    assert set(seen) == {torch.Size([2, 8])} and out["ppo/minibatches"] == 8
    assert all(torch.isfinite(torch.tensor(v)) for v in out.values())


def test_sequence_length_is_a_model_setting():
    import pytest

    from torchrl_decimsap.config import ConfigError, ModelConfig, TrainConfig, validate
    from torchrl_decimsap.hydra_config import compose_config

    assert ModelConfig().sequence_length == 32 and compose_config(["model=gru"]).model.sequence_length == 32
    cfg = TrainConfig(model=ModelConfig(name="gru", sequence_length=0))
    with pytest.raises(ConfigError, match="model.sequence_length"):
        validate(cfg)
    with pytest.raises(ValueError, match="sequence_length"):
        _gru_learner_and_batch(sequence_length=0)


def test_the_run_builds_its_learner_with_the_model_sequence_length():
    from torchrl_decimsap.hydra_config import compose_config
    from torchrl_decimsap.training.components import build

    tiny = ["env.num_envs=4", "algorithm.frames_per_batch=64", "algorithm.minibatch_size=32", "model.hidden=8"]
    assert build(compose_config(tiny + ["model=gru", "model.sequence_length=8"])).learner.sequence_length == 8
    assert build(compose_config(tiny + ["model=gru"])).learner.sequence_length == 32
