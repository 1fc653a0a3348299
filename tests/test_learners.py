"""Learners: per-agent networks (CTDE critic inputs: ``test_ctde_critics.py``), masked PPO on each agent's own episode
(the GRU: ``test_recurrent_ppo.py``)."""

import torch
from tensordict import TensorDict
from torchrl.collectors import Collector

from torchrl_decimsap import LandmarksEnv, goal_env
from torchrl_decimsap.config import AlgorithmConfig
from torchrl_decimsap.learners import PPOLearner, make_actor, make_critic
from torchrl_decimsap.learners.ppo import VALID
from torchrl_decimsap.learners.standardization import standardize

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
