"""CUDA smoke test (issue 34): two PPO iterations of the goal stack on a VMAS env with ``device=cuda``; the goal
layer's per-step path (the transforms' ``_step`` and ``_inv_call``) runs under
``torch.cuda.set_sync_debug_mode("error")``, so any host synchronisation there fails the test. Skipped without a
GPU (``pytest -m cuda`` runs it alone)."""

import contextlib

import pytest
import torch

pytestmark = [pytest.mark.cuda, pytest.mark.skipif(not torch.cuda.is_available(), reason="needs a CUDA device")]


@contextlib.contextmanager
def no_sync():
    torch.cuda.set_sync_debug_mode("error")
    try:
        yield
    finally:
        torch.cuda.set_sync_debug_mode("default")


def strict(method):
    def wrapped(*args, **kwargs):
        with no_sync():
            return method(*args, **kwargs)
    return wrapped


def test_two_iterations_on_cuda_without_a_host_sync_per_step(monkeypatch):
    from torchrl.collectors import Collector
    from torchrl.envs import Compose, StepCounter, TransformedEnv
    from torchrl.envs.libs.vmas import VmasEnv

    from torchrl_decimsap import keys
    from torchrl_decimsap.config import AlgorithmConfig
    from torchrl_decimsap.learners import PPOLearner, add_critic_inputs, make_actor, make_critic
    from torchrl_decimsap.transforms import GoalConditioning, GoalCoordinator, PositionsToAchievement, goal_env, goal_layer

    for cls in (GoalConditioning, GoalCoordinator, PositionsToAchievement):
        monkeypatch.setattr(cls, "_step", strict(cls._step))
    monkeypatch.setattr(GoalConditioning, "_inv_call", strict(GoalConditioning._inv_call))
    device = torch.device("cuda")
    base = VmasEnv("simple_spread", num_envs=64, n_agents=2, continuous_actions=False, device=device, seed=0)
    env = TransformedEnv(base, Compose(StepCounter(20), PositionsToAchievement(
        targets_key=("agents", "observation"), targets_slice=(4, 8), relative=True, radius=0.3)))
    env = goal_env(env, "gcg", null_action=0, seed=0)
    coordinator, conditioning = goal_layer(env)
    assert coordinator._rng.device.type == "cuda" and conditioning.episodes.done.is_cuda
    obs = env.observation_spec[keys.OBSERVATION].shape[-1]
    spec = env.full_action_spec[keys.ACTION]
    actor = make_actor(obs, 2, hidden=16, device=device, action_spec=spec)
    critic = make_critic("mappo", obs, 2, 2, hidden=16, device=device, action_spec=spec)
    learner = PPOLearner(AlgorithmConfig(name="mappo", frames_per_batch=1280, minibatch_size=640, epochs=1), actor,
                         critic)
    start = [p.detach().clone() for p in learner.parameters()]
    generator = torch.Generator(device=device).manual_seed(0)
    for batch in Collector(env, actor, frames_per_batch=1280, total_frames=2560, device=device):
        assert all(v.is_cuda for v in batch.values(True, True))
        measures = coordinator.update(batch)
        add_critic_inputs("mappo", batch, actor)
        learner.learn(batch, generator)
    assert measures["gcg/agreement"] >= 0
    assert any(not torch.equal(a, b) for a, b in zip(start, learner.parameters()))
