"""The goal layer on envs this project did not write (issue 34): a batched VMAS scenario (discrete and continuous
actions), an unbatched PettingZoo parallel env through TorchRL's ``PettingZooWrapper``, and a nested
``ParallelEnv`` of Cooperative Landmarks (batch ``[W, B]``); Cooperative Landmarks itself is the golden test's
(tests/test_golden.py).

Each kind runs ``check_env_specs``, a rollout, ``coordinator.update`` on the batch (the game's matrices move), two
iterations of the package's PPO learner and of TorchRL's own ``ClipPPOLoss`` (the parameters move), and a scripted
achievement: every agent on every target pays each agent its goal's reward once and ends its own episode (its
mask goes False, its later actions become the null action), while no agent on any target pays nothing and ends
nobody.
"""

import functools
import warnings

import pytest
import torch
from tensordict.nn import TensorDictModule
from torchrl.envs import Compose, ParallelEnv, StepCounter, TransformedEnv
from torchrl.envs.utils import MarlGroupMapType, check_env_specs
from torchrl.modules import MultiAgentMLP
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from torchrl_decimsap import keys
from torchrl_decimsap.config import AlgorithmConfig
from torchrl_decimsap.envs import LandmarksEnv
from torchrl_decimsap.learners import PPOLearner, make_actor, make_critic
from torchrl_decimsap.transforms import PositionsToAchievement, goal_env, goal_layer

vmas = pytest.importorskip("torchrl.envs.libs.vmas")
pytest.importorskip("vmas")
pytest.importorskip("mpe2")
warnings.filterwarnings("ignore", category=UserWarning)

L = 2  # targets: the first two landmarks of simple_spread
REACH = {"everyone": 100.0, "nobody": 0.0}


def vmas_env(continuous=False, reach="nobody", strategy="gcg", **kwargs):
    """VMAS's simple_spread, 4 worlds of 2 agents; the targets are the landmarks relative to each agent
    (observation numbers 4..8), reached within ``REACH[reach]``."""
    base = vmas.VmasEnv("simple_spread", num_envs=4, continuous_actions=continuous, n_agents=2, device="cpu", seed=0)
    env = TransformedEnv(base, Compose(StepCounter(12), PositionsToAchievement(
        targets_key=("agents", "observation"), targets_slice=(4, 4 + 2 * L), relative=True, radius=REACH[reach])))
    return goal_env(env, strategy, null_action=0 if not continuous else 0.0, seed=0, **kwargs)


def pettingzoo_env(reach="nobody", strategy="gcg", **kwargs):
    """MPE's simple_spread (mpe2) through TorchRL's PettingZooWrapper: unbatched, the env's own per-agent ends
    and mask; the observation holds the landmarks relative to the agent at 4..8."""
    from mpe2 import simple_spread_v4
    from torchrl.envs.libs.pettingzoo import PettingZooWrapper

    base = PettingZooWrapper(simple_spread_v4.parallel_env(N=2, max_cycles=12), use_mask=True,
                             group_map=MarlGroupMapType.ALL_IN_ONE_GROUP, seed=0)
    env = TransformedEnv(base, PositionsToAchievement(targets_key=("agents", "observation"),
                                                      targets_slice=(4, 4 + 2 * L), relative=True,
                                                      radius=REACH[reach]))
    return goal_env(env, strategy, null_action=0, seed=0, **kwargs)


def make_landmarks(reach):
    """2 Cooperative Landmarks worlds whose achievement is read from the agents' positions (an achievement key of
    its own, ``("agents", "reached")``: two fixed targets in the room, reached within ``REACH[reach]`` pixels)."""
    return TransformedEnv(LandmarksEnv("landmarks3", num_envs=2, max_steps=12), PositionsToAchievement(
        [[100.0, 100.0], [300.0, 300.0]], positions_key=keys.POSITION, radius=REACH[reach] * 10,
        out_key=("agents", "reached")))


def nested_env(reach="nobody", strategy="gcg", **kwargs):
    """Two worker processes of 2 worlds each: batch [2, 2] under the goal layer."""
    return goal_env(ParallelEnv(2, functools.partial(make_landmarks, reach)), strategy, null_action=4, seed=0,
                    achievement_key=("agents", "reached"), **kwargs)


KINDS = {"vmas": vmas_env, "vmas_continuous": lambda **k: vmas_env(True, **k), "pettingzoo": pettingzoo_env,
         "parallel": nested_env}


@pytest.fixture(scope="module", params=list(KINDS))
def kind(request):
    return request.param


def test_specs_rollout_and_the_game_learns(kind):
    env = KINDS[kind](reach="everyone")
    try:
        check_env_specs(env, seed=0)
        td = env.rollout(30, break_when_any_done=False)
        coordinator, _ = goal_layer(env)
        before = coordinator.strategy.matrices.clone()
        assert td.get(("next", keys.DONE)).any(), "the time limit ends episodes"
        coordinator.update(td)
        assert not torch.equal(before, coordinator.strategy.matrices), "update changes the game's matrices"
        # every world's record: goals, messages and roles in the data, shaped like the group
        assert td.get(keys.GOAL_INDEX).shape == td.get(keys.AGENTS).batch_size
        assert (td.get(keys.MESSAGE) >= 0).all()
    finally:
        _close(env)


def test_a_scripted_achievement_pays_the_goal_and_ends_the_agent():
    """Every agent on every target: each gets its goal's reward (1 cooperative, 1/beta individual) on the first
    step, then its episode is over (mask False) and, every agent being done, the world ends.
    Nobody on a target: nothing paid, nobody done before the time limit."""
    for make in (vmas_env, pettingzoo_env, nested_env):
        env = make(reach="everyone", strategy="independent", beta=4.0)
        td = env.rollout(3, break_when_any_done=False)
        space = goal_layer(env)[1].goal_space
        reward = td.get(("next", keys.REWARD))[..., 0]  # [*batch, T, N]
        goal = td.get(keys.GOAL_INDEX)
        first = reward.select(-2, 0)
        assert torch.allclose(first, space.reward(goal.select(-2, 0))), make.__name__
        assert (first > 0).all()
        assert torch.equal(td.get(("next", keys.EPISODE_REWARD))[..., 0].select(-2, 0), first)
        assert not td.get(("next", keys.AGENT_MASK)).select(-2, 0).any()
        assert td.get(("next", keys.DONE)).select(-2, 0).all()
        _close(env)
        env = make(reach="nobody", strategy="independent")
        td = env.rollout(5, break_when_any_done=False)
        assert (td.get(("next", keys.REWARD)) == 0).all() and td.get(("next", keys.AGENT_MASK)).all(), make.__name__
        _close(env)


def test_the_null_action_replaces_a_finished_agents_action():
    """What the base env receives (the stack's inverse transforms): the policy's action while an agent runs, the
    null action (VMAS's 0: no move) once its own episode ended; a one-hot, a continuous and no null action too."""
    for reach, want in (("nobody", 3), ("everyone", 0)):
        env = vmas_env(reach=reach, strategy="independent")
        td = env.rand_step(env.reset())  # with reach "everyone" every agent achieves its goal on this step
        nxt = td.get("next").clone()
        nxt.set(keys.ACTION, torch.full_like(td.get(keys.ACTION), 3))
        assert (env.transform.inv(nxt).get(keys.ACTION) == want).all(), reach
    env = vmas_env(True, reach="everyone", strategy="independent")
    td = env.rand_step(env.reset())
    nxt = td.get("next").clone()
    nxt.set(keys.ACTION, torch.full_like(td.get(keys.ACTION), 0.5))
    assert (env.transform.inv(nxt).get(keys.ACTION) == 0.0).all()


def _close(env):
    if not getattr(env, "is_closed", False):
        env.close()


def _learner_batch(env, actor, frames=48):
    from torchrl.collectors import Collector

    collector = Collector(env, actor, frames_per_batch=frames, total_frames=2 * frames)
    return collector


def test_two_iterations_of_the_package_learner_and_of_torchrls_clip_ppo(kind):
    torch.manual_seed(0)
    env = KINDS[kind]()
    try:
        obs = env.observation_spec[keys.OBSERVATION].shape[-1]
        N = env.observation_spec[keys.AGENTS].shape[-1]
        spec = env.full_action_spec[keys.ACTION]
        actor = make_actor(obs, N, hidden=16, action_spec=spec)
        critic = make_critic("mappo", obs, N, L if kind != "parallel" else 2, hidden=16, action_spec=spec)
        learner = PPOLearner(AlgorithmConfig(name="mappo", frames_per_batch=48, minibatch_size=24, epochs=1), actor,
                             critic)
        assert actor.action_head.kind == ("tanh_normal" if kind == "vmas_continuous" else "categorical")
        from torchrl_decimsap.learners import add_critic_inputs

        start = [p.detach().clone() for p in learner.parameters()]
        frames = 48 if kind != "pettingzoo" else 24
        for batch in _learner_batch(env, actor, frames):
            add_critic_inputs("mappo", batch, actor)
            out = learner.learn(batch, torch.Generator().manual_seed(0))
            assert out["ppo/minibatches"] >= 1
        assert any(not torch.equal(a, b) for a, b in zip(start, learner.parameters())), "PPO moves the parameters"
        _torchrl_clip_ppo(env, actor, frames)
    finally:
        _close(env)


def _torchrl_clip_ppo(env, actor, frames):
    """TorchRL's ClipPPOLoss + GAE on the per-agent ends the goal layer declares (no done expansion needed)."""
    obs = env.observation_spec[keys.OBSERVATION].shape[-1]
    N = env.observation_spec[keys.AGENTS].shape[-1]
    critic = TensorDictModule(MultiAgentMLP(obs, 1, N, centralized=False, share_params=True, depth=1, num_cells=16),
                              in_keys=[keys.OBSERVATION], out_keys=[("agents", "state_value")])
    loss = ClipPPOLoss(actor, critic, normalize_advantage=False)
    loss.set_keys(reward=keys.REWARD, action=keys.ACTION, sample_log_prob=("agents", "action_log_prob"),
                  value=("agents", "state_value"), done=keys.AGENT_DONE, terminated=keys.AGENT_TERMINATED)
    loss.make_value_estimator(ValueEstimators.GAE, gamma=0.99, lmbda=0.9)
    optim = torch.optim.Adam(loss.parameters(), 1e-2)
    start = [p.detach().clone() for p in loss.parameters()]
    for batch in _learner_batch(env, actor, frames):
        with torch.no_grad():
            loss.value_estimator(batch, params=loss.critic_network_params,
                                 target_params=loss.target_critic_network_params)
        out = loss(batch.reshape(-1))
        total = out["loss_objective"] + out["loss_critic"] + out["loss_entropy"]
        optim.zero_grad()
        total.backward()
        optim.step()
    assert any(not torch.equal(a, b) for a, b in zip(start, loss.parameters())), "ClipPPOLoss moves the parameters"
