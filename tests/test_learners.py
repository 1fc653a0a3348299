"""Learners: per-agent networks (CTDE critic inputs: ``test_ctde_critics.py``), masked PPO on each agent's own episode, the GRU state."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.collectors import Collector

from torchrl_decimsap import LandmarksEnv, goal_env
from torchrl_decimsap.config import AlgorithmConfig
from torchrl_decimsap.learners import PPOLearner, make_actor, make_critic
from torchrl_decimsap.learners.ppo import VALID
from torchrl_decimsap.learners.standardization import standardize
from torchrl_decimsap.learners.recurrent import MultiAgentGRUCell, RecurrentNet

from scripted import A, pin_spawn


def test_standardize_ignores_the_steps_after_an_agent_ended():
    g = torch.Generator().manual_seed(0)
    adv = torch.randn(6, 8, 2, 1, generator=g) * 3 + 1
    valid = torch.rand(6, 8, 2, 1, generator=g) > 0.3
    out = standardize(adv, valid)
    for n in range(2):
        v = out[..., n, :][valid[..., n, :]]
        assert abs(v.mean()) < 1e-5 and abs(v.std(unbiased=False) - 1) < 1e-4
    assert (out[~valid] == 0).all()
    assert torch.equal(standardize(adv, valid.squeeze(-1)), out)  # the env's mask [..., N] as is


def test_networks_are_per_agent():
    actor = make_actor(19, 2, hidden=16)
    obs = torch.zeros(3, 2, 19)
    obs[:, 1] = 1.0
    td = actor(TensorDict({("agents", "observation"): obs}, batch_size=[3]))
    assert td["agents", "logits"].shape == (3, 2, 9)
    # the same input to both agents gives different outputs: no parameter sharing
    same = actor(TensorDict({("agents", "observation"): torch.ones(1, 2, 19)}, batch_size=[1]))["agents", "logits"]
    assert not torch.allclose(same[0, 0], same[0, 1])


def test_the_loss_mask_is_the_envs_mask_true_on_each_agents_live_steps(monkeypatch):
    env = goal_env(LandmarksEnv("landmarks3", num_envs=16, max_steps=10, seed=0), "gcg", seed=0)
    pin_spawn(monkeypatch, env, [A[0], A[2]])  # goals 100, 001, 101 end on step 0, the others run on
    actor = make_actor(19, 2, hidden=16)
    collector = Collector(env, actor, frames_per_batch=16 * 30, total_frames=16 * 30)
    batch = next(iter(collector))
    collector.shutdown()
    assert VALID == ("agents", "mask")
    # what PPOLearner built before (~ the agent's done at the root of each transition) is the env's mask
    assert torch.equal(batch[VALID], ~batch["agents", "done"].squeeze(-1))
    ended = batch["next", "agents", "done"].squeeze(-1)
    assert (~batch[VALID]).any() and (ended & batch[VALID] & ~batch["next", "done"]).any()  # early ends
    # an agent's last step is live (it carries the reward); nothing is paid outside the live steps
    assert (batch["next", "agents", "reward"].squeeze(-1)[~batch[VALID]] == 0).all()
    assert (batch["next", "agents", "reward"].squeeze(-1)[batch[VALID] & ended] > 0).any()


def test_ppo_ignores_finished_agents_steps():
    env = goal_env(LandmarksEnv("landmarks3", num_envs=4, max_steps=20, seed=0), "independent", seed=0)
    actor, critic = make_actor(19, 2, hidden=16), make_critic("ippo", 19, 2, 3, hidden=16)
    learner = PPOLearner(AlgorithmConfig(epochs=1, minibatch_size=8, frames_per_batch=64), actor, critic)
    torch.manual_seed(0)
    with torch.no_grad():
        batch = env.rollout(16, actor, break_when_any_done=False)
        learner.loss.value_estimator(batch)
    batch.set(VALID, torch.rand(4, 16, 2, generator=torch.Generator().manual_seed(1)) > 0.5)
    a = learner.loss(batch.clone())
    poisoned = batch.clone()
    invalid = ~poisoned.get(VALID).unsqueeze(-1)
    poisoned.set("advantage", torch.where(invalid, torch.full_like(poisoned["advantage"], 1e3), poisoned["advantage"]))
    poisoned.set("value_target", torch.where(invalid, torch.full_like(poisoned["value_target"], 1e3),
                                             poisoned["value_target"]))
    b = learner.loss(poisoned)
    assert torch.allclose(a["loss_objective"], b["loss_objective"]) and torch.allclose(a["loss_critic"], b["loss_critic"])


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


def test_agent_mlp_is_bitwise_torchrls_vmapped_multiagent_mlp():
    """AgentMLP skips vmap (collection speed) but computes exactly MultiAgentMLP's outputs and gradients."""
    from torchrl.modules import MultiAgentMLP

    from torchrl_decimsap.learners.models import AgentMLP, _mlp

    torch.manual_seed(0)
    for n_agents, n_in, layers in ((2, 25, 2), (3, 31, 1)):
        net = _mlp(n_in, 9, n_agents, 16, layers, "tanh", "cpu")
        assert isinstance(net, AgentMLP) and isinstance(net, MultiAgentMLP)
        for lead in ((), (5,), (4, 3)):
            x = torch.randn(*lead, n_agents, n_in)
            grads = []
            for forward in (MultiAgentMLP.forward, AgentMLP.forward):
                net.zero_grad()
                out = forward(net, x)
                out.sin().sum().backward()
                grads.append((out.detach(), [p.grad.clone() for p in net.parameters()]))
            (ref, ref_grads), (got, got_grads) = grads
            assert got.shape == ref.shape == (*lead, n_agents, 9) and torch.equal(got, ref)
            assert all(torch.equal(a, b) for a, b in zip(ref_grads, got_grads))


def test_decoupled_objective_centres_on_the_current_policy_and_weights_by_its_age():
    """With stale batches the clip is centred on the policy at the update's start (its log-probs replace the
    behaviour's) and each live advantage is weighted by proximal / behaviour probability: a behaviour log-prob
    raised by d on the live steps scales their advantages by exp(-d); masked steps keep weight 1."""
    from torchrl_decimsap.learners.models import LOGITS
    from torchrl_decimsap.learners.ppo import ADVANTAGE, LOG_PROB

    env = goal_env(LandmarksEnv("landmarks3", num_envs=4, max_steps=20, seed=0), "independent", seed=0)
    actor, critic = make_actor(19, 2, hidden=16), make_critic("ippo", 19, 2, 3, hidden=16)
    cfg = AlgorithmConfig(epochs=1, minibatch_size=8, frames_per_batch=64, decoupled="auto")
    assert not PPOLearner(cfg, actor, critic).decoupled and PPOLearner(cfg, actor, critic, stale=True).decoupled
    learner = PPOLearner(cfg, actor, critic, stale=True)
    torch.manual_seed(0)
    with torch.no_grad():
        flat = env.rollout(16, actor, break_when_any_done=False).reshape(-1)
    flat.set(VALID, torch.rand(64, 2, generator=torch.Generator().manual_seed(1)) > 0.3)
    flat.set(ADVANTAGE, torch.randn(64, 2, 1, generator=torch.Generator().manual_seed(2)))
    on_policy = flat.clone()
    learner._centre_on_proximal(on_policy)  # collected by this very policy: nothing changes
    assert torch.allclose(on_policy[LOG_PROB], flat[LOG_PROB], atol=1e-5)
    assert torch.allclose(on_policy[ADVANTAGE], flat[ADVANTAGE], atol=1e-5)
    stale = flat.clone()
    d = 0.7
    stale.set(LOG_PROB, flat[LOG_PROB] + d)
    stale.set(LOGITS, torch.zeros_like(flat[LOGITS]))
    learner._centre_on_proximal(stale)
    live = flat[VALID].unsqueeze(-1)
    expected = torch.where(live, flat[ADVANTAGE] * torch.exp(torch.tensor(-d)), flat[ADVANTAGE])
    assert torch.allclose(stale[ADVANTAGE], expected, atol=1e-5)
    assert torch.allclose(stale[LOG_PROB], flat[LOG_PROB], atol=1e-5)  # the current policy's, not the stored
    assert torch.allclose(stale[LOGITS], flat[LOGITS], atol=1e-5)  # the KL's reference too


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


def test_minibatches_and_kl_are_bitwise_the_indexed_tensordict_and_torchs_kl():
    """PPO's minibatch gather (``index_select`` per entry) is ``flat[index]`` exactly, and its KL, from the old
    distribution normalised once per batch and the new one the loss built, is ``kl_divergence`` of the two
    ``Categorical`` to the bit, gradients included (an old action of probability 0 too)."""
    from torchrl_decimsap.learners.models import LOGITS
    from torchrl_decimsap.learners.ppo import ADVANTAGE

    env = goal_env(LandmarksEnv("landmarks3", num_envs=4, max_steps=20, seed=0), "independent", seed=0)
    actor, critic = make_actor(19, 2, hidden=16), make_critic("ippo", 19, 2, 3, hidden=16)
    learner = PPOLearner(AlgorithmConfig(epochs=1, minibatch_size=8, frames_per_batch=64, kl_coeff=0.2), actor,
                         critic)
    torch.manual_seed(0)
    g = torch.Generator().manual_seed(1)
    with torch.no_grad():
        flat = env.rollout(16, actor, break_when_any_done=False).reshape(-1)
    flat = flat.select(*learner._minibatch_keys, strict=False)
    flat.set(VALID, torch.rand(64, 2, generator=g) > 0.3)
    flat.set(ADVANTAGE, torch.randn(64, 2, 1, generator=g))
    flat.set(learner.loss.tensor_keys.value_target, torch.randn(64, 2, 1, generator=g))
    old = flat[LOGITS] + torch.randn(64, 2, 9, generator=g)
    old[::3, :, 4] = -float("inf")  # actions the old policy never takes
    flat.set(LOGITS, old)
    index = torch.randperm(64, generator=g)[:16]
    for data in (flat, flat.reshape(16, 4)):  # transitions, and chunks of steps (recurrent)
        rows = index[:4] % 16 if data.ndim == 2 else index
        got, expected = PPOLearner._minibatch(data, rows), data[rows]
        assert got.batch_size == expected.batch_size and got["agents"].batch_size == expected["agents"].batch_size
        assert set(got.keys(True, True)) == set(expected.keys(True, True))
        assert all(torch.equal(got[k], expected[k]) for k in expected.keys(True, True))
    mb = PPOLearner._minibatch(learner._with_old_distribution(flat), index)
    learner.loss(mb)
    new = learner.loss.last_dist
    reference = torch.distributions.kl_divergence(torch.distributions.Categorical(logits=old[index]), new)
    valid = mb[VALID].reshape(reference.shape)
    reference = (reference * valid).sum() / valid.sum().clamp(min=1)
    kl = learner._kl(mb)
    assert torch.isfinite(kl) and torch.equal(kl, reference)
    params = list(learner.loss.actor_network_params.values(True, True))
    assert all(torch.equal(a, b) for a, b in zip(torch.autograd.grad(kl, params, retain_graph=True),
                                                 torch.autograd.grad(reference, params, retain_graph=True)))
    learner.kl_coeff.zero_()  # no penalty: the KL is only measured, the same number without a graph
    measured = learner._kl(mb)
    assert not measured.requires_grad and torch.equal(measured, reference)
