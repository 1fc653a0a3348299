"""TorchRL's own multi-agent PPO recipe (tutorials/sphinx-tutorials/multiagent_ppo.py) runs on the goal stack.

``recipe`` is the snippet of docs/TORCHRL_RECIPE.md, call for call (its sizes as arguments, the test's hook where
the snippet prints): the tutorial unchanged except for names (``Collector``, ``entropy_coeff``, ``action_spec_unbatched``,
``critic_network_params``, ``append_transform`` on the already transformed env, the env itself) and the action
distribution (one categorical of 9 per agent from logits instead of a TanhNormal), without the tutorial's
done-expansion lines (the env declares each agent's own done; expanding the world's done over the agents would
overwrite it), and with the episode-reward metric read on the agents' live steps (``("agents", "mask")``).

It runs twice: as in that document, and with every spawn pinned next to landmarks 0 and 2, so that many agents end
their own episodes on their first step while their worlds run on (a world ends when all its agents are done),
and the tutorial's unmasked metric would count them again on every later step.
"""

import math

import pytest
import torch
from tensordict.nn import TensorDictModule
from torchrl.collectors import Collector
from torchrl.data.replay_buffers import ReplayBuffer
from torchrl.data.replay_buffers.samplers import SamplerWithoutReplacement
from torchrl.data.replay_buffers.storages import LazyTensorStorage
from torchrl.envs import RewardSum
from torchrl.envs.utils import check_env_specs
from torchrl.modules import MultiAgentMLP, ProbabilisticActor
from torchrl.objectives import ClipPPOLoss, ValueEstimators

from torchrl_decimsap import LandmarksEnv, goal_env
from torchrl_decimsap.envs import LandmarksWorld

from scripted import A

EARLY_ENDS = [A[0], A[2]]  # spawns touching landmarks 0 and 2: goals 100, 001 and 101 end on step 0


def recipe(num_envs=24, max_steps=250, n_iters=5, num_epochs=30, minibatch_size=400, on_batch=None):
    """The snippet of docs/TORCHRL_RECIPE.md; ``on_batch(tensordict_data, losses, episode_reward_mean)`` is the test's hook."""
    frames_per_batch = num_envs * max_steps
    total_frames = frames_per_batch * n_iters
    lr = 3e-4
    max_grad_norm = 1.0
    clip_epsilon = 0.2
    gamma = 0.99
    lmbda = 0.9
    entropy_eps = 1e-4

    env = goal_env(LandmarksEnv("landmarks3", num_envs=num_envs, max_steps=max_steps, seed=0), "gcg", seed=0)
    env.append_transform(RewardSum(in_keys=[env.reward_key], out_keys=[("agents", "reward_sum")]))
    check_env_specs(env)

    share_parameters_policy = True
    policy_net = MultiAgentMLP(
        n_agent_inputs=env.observation_spec["agents", "observation"].shape[-1],
        n_agent_outputs=env.full_action_spec[env.action_key].space.n,  # 9 logits: one categorical per agent
        n_agents=env.n_agents,
        centralized=False,
        share_params=share_parameters_policy,
        depth=2,
        num_cells=256,
        activation_class=torch.nn.Tanh,
    )
    policy_module = TensorDictModule(policy_net, in_keys=[("agents", "observation")], out_keys=[("agents", "logits")])
    policy = ProbabilisticActor(
        module=policy_module,
        spec=env.action_spec_unbatched,
        in_keys=[("agents", "logits")],
        out_keys=[env.action_key],
        distribution_class=torch.distributions.Categorical,
        return_log_prob=True,
        log_prob_key=("agents", "sample_log_prob"),
    )

    share_parameters_critic = True
    mappo = True  # IPPO if False
    critic_net = MultiAgentMLP(
        n_agent_inputs=env.observation_spec["agents", "observation"].shape[-1],
        n_agent_outputs=1,
        n_agents=env.n_agents,
        centralized=mappo,
        share_params=share_parameters_critic,
        depth=2,
        num_cells=256,
        activation_class=torch.nn.Tanh,
    )
    critic = TensorDictModule(critic_net, in_keys=[("agents", "observation")], out_keys=[("agents", "state_value")])

    collector = Collector(env, policy, frames_per_batch=frames_per_batch, total_frames=total_frames)
    replay_buffer = ReplayBuffer(
        storage=LazyTensorStorage(frames_per_batch), sampler=SamplerWithoutReplacement(), batch_size=minibatch_size
    )

    loss_module = ClipPPOLoss(
        actor_network=policy,
        critic_network=critic,
        clip_epsilon=clip_epsilon,
        entropy_coeff=entropy_eps,
        normalize_advantage=False,  # Important to avoid normalizing across the agent dimension
    )
    loss_module.set_keys(
        reward=env.reward_key,
        action=env.action_key,
        sample_log_prob=("agents", "sample_log_prob"),
        value=("agents", "state_value"),
        done=("agents", "done"),  # each agent's own end, declared by the env: no expansion needed
        terminated=("agents", "terminated"),
    )
    loss_module.make_value_estimator(ValueEstimators.GAE, gamma=gamma, lmbda=lmbda)
    GAE = loss_module.value_estimator
    optim = torch.optim.Adam(loss_module.parameters(), lr)

    episode_reward_mean_list = []
    for tensordict_data in collector:
        # The tutorial's done-expansion lines are dropped: they would overwrite each agent's own done.
        with torch.no_grad():
            GAE(
                tensordict_data,
                params=loss_module.critic_network_params,
                target_params=loss_module.target_critic_network_params,
            )
        data_view = tensordict_data.reshape(-1)
        replay_buffer.extend(data_view)
        losses = []  # test only
        for _ in range(num_epochs):
            for _ in range(frames_per_batch // minibatch_size):
                subdata = replay_buffer.sample()
                loss_vals = loss_module(subdata)
                loss_value = loss_vals["loss_objective"] + loss_vals["loss_critic"] + loss_vals["loss_entropy"]
                loss_value.backward()
                torch.nn.utils.clip_grad_norm_(loss_module.parameters(), max_grad_norm)
                optim.step()
                optim.zero_grad()
                losses.append(loss_value.item())  # test only
        collector.update_policy_weights_()

        done = tensordict_data.get(("next", "agents", "done"))
        mask = tensordict_data.get(("agents", "mask")).unsqueeze(-1)  # live steps: each agent's end counts once
        episode_reward_mean = tensordict_data.get(("next", "agents", "reward_sum"))[done & mask].mean().item()
        episode_reward_mean_list.append(episode_reward_mean)
        if on_batch is not None:  # test only (the snippet prints episode_reward_mean)
            on_batch(tensordict_data, losses, episode_reward_mean)
    collector.shutdown()
    return episode_reward_mean_list


class FinishedEpisodes:
    """Each agent's own finished episodes, from the rewards and dones alone (no mask, no env sums): rewards
    accumulate per agent from its world's start, an agent's episode ends the first time its done is set, a
    world's episodes restart after its root done. Loops over time, vectorised over worlds."""

    def __init__(self):
        self.total = self.ended = None

    def rewards(self, batch) -> torch.Tensor:
        reward = batch["next", "agents", "reward"].squeeze(-1)  # [B, T, N]
        done = batch["next", "agents", "done"].squeeze(-1)
        world_done = batch["next", "done"].squeeze(-1)  # [B, T]
        if self.total is None:
            self.total = torch.zeros_like(reward[:, 0])
            self.ended = torch.zeros_like(done[:, 0])
        out = []
        for t in range(reward.shape[1]):
            self.total += reward[:, t]
            out.append(self.total[done[:, t] & ~self.ended])
            self.ended |= done[:, t]
            self.total[world_done[:, t]] = 0.0
            self.ended[world_done[:, t]] = False
        return torch.cat(out)


@pytest.mark.parametrize("early_ends", [False, True])
def test_torchrl_multiagent_ppo_recipe_runs_and_its_metric_counts_each_agents_end_once(monkeypatch, early_ends):
    if early_ends:
        pose = torch.tensor(EARLY_ENDS, dtype=torch.float64)
        monkeypatch.setattr(LandmarksWorld, "sample_spawn", lambda self, count, generator=None: (
            pose.expand(count, *pose.shape).clone(), torch.zeros(count, pose.shape[0], dtype=torch.float64)))
    torch.manual_seed(0)
    reference, seen = FinishedEpisodes(), []

    def on_batch(batch, losses, episode_reward_mean):
        assert losses and all(math.isfinite(x) for x in losses)
        expected = reference.rewards(batch)
        assert expected.numel() >= 16  # every world ends at least once in 10 steps
        assert math.isclose(episode_reward_mean, expected.mean().item(), rel_tol=1e-6, abs_tol=1e-7)
        ends = batch["next", "agents", "done"] & batch["agents", "mask"].unsqueeze(-1)
        assert int(ends.sum()) == expected.numel()
        # the env's own per-agent sums agree with RewardSum's at every agent's end
        assert torch.equal(batch["next", "agents", "episode_reward"][ends], batch["next", "agents", "reward_sum"][ends])
        unmasked = batch["next", "agents", "reward_sum"][batch["next", "agents", "done"]]
        seen.append((expected.numel(), unmasked.numel()))

    means = recipe(num_envs=16, max_steps=10, n_iters=3, num_epochs=2, minibatch_size=40, on_batch=on_batch)
    assert len(means) == len(seen) == 3 and all(math.isfinite(m) for m in means)
    if early_ends:  # agents ended before their worlds: the unmasked metric reads them on later steps too
        assert sum(counted for counted, _ in seen) + 10 < sum(unmasked for _, unmasked in seen)
