"""The recurrent baseline learns a task that needs memory (SPEC.md section 5, "Recurrent"), the MLP does not.

A tiny cue-recall env with the package's key layout: each agent sees a cue (one of two) on the first step of its
episode only, then distractor noise, and on the last step (marked by a flag) is paid 1 for the action equal to its
cue. Only a memory of the first step solves it; an MLP is at chance (1/2 at best). The delay (6 steps) and the
distractors (8 noise channels) wash the cue out of an untrained GRU's state, so the memory has to be learned.
Both are trained with the package's PPOLearner and model builders, the GRU by back-propagation through time over
chunks (:mod:`torchrl_decimsap.learners.ppo`). With ``sequence_length=1`` (the old one-step truncation: every
step trained from its stored hidden state, no gradient through time) the GRU does not learn it.
"""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.nn import TensorDictSequential
from torchrl.collectors import Collector
from torchrl.data import Categorical, Composite, Unbounded
from torchrl.envs import EnvBase, ExplorationType, InitTracker, TransformedEnv, set_exploration_type

from torchrl_decimsap import keys
from torchrl_decimsap.config import AlgorithmConfig
from torchrl_decimsap.envs.world import N_ACTIONS
from torchrl_decimsap.learners import PPOLearner, make_actor, make_critic, recurrent_primers

CUES, NOISE = 2, 8
OBS_DIM = CUES + 1 + NOISE  # cue one-hot (first step only), decision flag (last step only), distractors


class CueRecallEnv(EnvBase):
    """``[B]`` worlds of ``N`` agents; an episode is ``delay + 1`` steps: cue, ``delay - 1`` distractor steps,
    the decision. Reward 1 at the decision for the action equal to the agent's cue (``0..CUES-1``), else 0."""

    batch_locked = True

    def __init__(self, num_envs: int, n_agents: int = 2, delay: int = 6, seed: int = 0):
        super().__init__(batch_size=torch.Size([num_envs]))
        self.num_envs, self.n_agents, self.delay = num_envs, n_agents, delay
        self._rng = torch.Generator().manual_seed(seed)
        self._t = torch.zeros(num_envs, dtype=torch.long)
        self._cue = torch.zeros(num_envs, n_agents, dtype=torch.long)
        B, N = num_envs, n_agents
        group = dict(shape=(B, N))
        self.observation_spec = Composite(
            agents=Composite(observation=Unbounded((B, N, OBS_DIM)),
                             mask=Categorical(n=2, shape=(B, N), dtype=torch.bool), **group),
            shape=(B,))
        self.action_spec = Composite(agents=Composite(action=Categorical(N_ACTIONS, shape=(B, N)), **group),
                                     shape=(B,))
        self.reward_spec = Composite(agents=Composite(reward=Unbounded((B, N, 1)), **group), shape=(B,))
        flag, agent_flag = dict(n=2, shape=(B, 1), dtype=torch.bool), dict(n=2, shape=(B, N, 1), dtype=torch.bool)
        self.done_spec = Composite(
            done=Categorical(**flag), terminated=Categorical(**flag), truncated=Categorical(**flag),
            agents=Composite(done=Categorical(**agent_flag), terminated=Categorical(**agent_flag),
                             truncated=Categorical(**agent_flag), **group),
            shape=(B,))

    def _set_seed(self, seed):
        self._rng.manual_seed(0 if seed is None else int(seed))

    def _observation(self) -> torch.Tensor:
        B, N = self.num_envs, self.n_agents
        obs = torch.zeros(B, N, OBS_DIM)
        first = self._t == 0
        obs[first, :, :CUES] = torch.nn.functional.one_hot(self._cue[first], CUES).float()
        obs[:, :, CUES] = (self._t == self.delay).float().unsqueeze(-1)
        obs[:, :, CUES + 1:] = torch.randn(B, N, NOISE, generator=self._rng)
        return obs

    def _out(self, done: torch.Tensor, reward: torch.Tensor | None = None) -> TensorDict:
        B, N = self.num_envs, self.n_agents
        agents = {"observation": self._observation(), "mask": torch.ones(B, N, dtype=torch.bool),
                  "done": done.unsqueeze(-1).expand(B, N, 1).clone(),
                  "terminated": done.unsqueeze(-1).expand(B, N, 1).clone(),
                  "truncated": torch.zeros(B, N, 1, dtype=torch.bool)}
        if reward is not None:
            agents["reward"] = reward
        return TensorDict({keys.AGENTS: TensorDict(agents, batch_size=[B, N]), keys.DONE: done.clone(),
                           keys.TERMINATED: done.clone(), keys.TRUNCATED: torch.zeros_like(done)}, batch_size=[B])

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        ids = keys.reset_env_ids(tensordict, self.num_envs)
        self._t[ids] = 0
        self._cue[ids] = torch.randint(CUES, (len(ids), self.n_agents), generator=self._rng)
        return self._out(torch.zeros(self.num_envs, 1, dtype=torch.bool))

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        decide = (self._t == self.delay).unsqueeze(-1)  # [B, 1]: this step's action is the decision
        correct = (tensordict.get(keys.ACTION) == self._cue).unsqueeze(-1)
        reward = (decide.unsqueeze(-1) & correct).float()
        self._t = self._t + 1
        return self._out(decide, reward)


def train_and_evaluate(model: str, sequence_length: int | None = None, iterations: int = 25, seed: int = 0,
                       num_envs: int = 64, delay: int = 6, hidden: int = 32) -> float:
    """Train with the package's builders and PPOLearner; the greedy policy's success rate on fresh episodes."""
    torch.manual_seed(seed)
    n_agents, steps = 2, 4 * (delay + 1)

    def make_env(env_seed: int):
        env = TransformedEnv(CueRecallEnv(num_envs, n_agents, delay, seed=env_seed))
        if model == "gru":  # as training/components.py: the states travel with the data, zeroed at resets
            env.append_transform(InitTracker())
            env.append_transform(recurrent_primers(num_envs, n_agents, hidden))
        return env

    actor = make_actor(OBS_DIM, n_agents, hidden=hidden, layers=2, model=model)
    critic = make_critic("ippo", OBS_DIM, n_agents, 0, hidden=hidden, layers=2, model=model)
    policy = TensorDictSequential(actor, critic) if model == "gru" else actor  # the critic carries its state
    env = make_env(seed)
    frames = num_envs * steps
    cfg = AlgorithmConfig(frames_per_batch=frames, minibatch_size=frames // 4, epochs=4, lr=3e-3)
    learner = PPOLearner(cfg, actor, critic, sequence_length=sequence_length)
    generator = torch.Generator().manual_seed(seed)
    collector = Collector(env, policy, frames_per_batch=frames, total_frames=frames * iterations,
                          auto_register_policy_transforms=False)
    for batch in collector:
        learner.learn(batch, generator)
        collector.update_policy_weights_()
    collector.shutdown()
    with torch.no_grad(), set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = make_env(seed + 1).rollout(steps, policy, break_when_any_done=False)
    decisions = rollout.get(keys.AGENTS).get("observation")[..., CUES] == 1
    rewards = rollout.get(("next", *keys.REWARD)).squeeze(-1)
    return float(rewards[decisions].mean())


def test_the_gru_learns_to_recall_the_cue_and_the_mlp_cannot():
    gru = train_and_evaluate("gru", sequence_length=14)  # chunks of 2 episodes
    mlp = train_and_evaluate("mlp")
    assert gru > 0.9, gru
    assert mlp < 0.65, mlp


def test_one_step_truncation_does_not_learn_the_memory():
    """``sequence_length=1`` is the one-step truncation the GRU was trained with before (each step from its stored
    state, no gradient from the decision back to the cue): it stays near chance, so the test above needs BPTT."""
    assert train_and_evaluate("gru", sequence_length=1) < 0.75
