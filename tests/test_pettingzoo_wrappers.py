"""The PettingZoo ParallelEnv wrapped by others: TorchRL's ``PettingZooWrapper`` with the settings the README names
(the mask, per-agent done, the time limit, auto-reset, and why the defaults do not fit), and SuperSuit's vector env."""

import warnings

import numpy as np
import pytest
import torch
from torchrl.envs.libs.pettingzoo import PettingZooWrapper
from torchrl.envs.utils import MarlGroupMapType

import torchrl_decimsap
from torchrl_decimsap.envs import NULL_ACTION
from torchrl_decimsap.envs.pettingzoo import LandmarksParallelEnv

from conftest import AT_LANDMARK3, FREE3


def test_torchrl_wrapper_runs_it():
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        env = PettingZooWrapper(
            env=torchrl_decimsap.parallel_env("landmarks3", seed=0, max_steps=40),
            group_map=MarlGroupMapType.ALL_IN_ONE_GROUP,
        )
        td = env.rollout(100)
    assert td["next", "agents", "observation"].shape[-2:] == (2, 19)
    assert td["next", "done"][-1].all()


# ------------------------------------------------------ TorchRL's PettingZooWrapper with the README's settings
# agent_0 starts on landmark 0 with goal "100" (achieved on step 1); agent_1 drives from (290, 350) into
# landmark 2 (goal "001", right wall) with action 7 (full force forward), which takes 14 steps
ONE_THEN_THE_OTHER = {
    "goals": ["100", "001"],
    "positions": [AT_LANDMARK3[0], [290.0, 350.0]],
    "headings": [0.0, 0.0],
}


def _wrapped(max_steps=40, **settings):
    pz = torchrl_decimsap.parallel_env("landmarks3", seed=0, max_steps=max_steps)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return pz, PettingZooWrapper(env=pz, **settings)


README_SETTINGS = dict(use_mask=True, done_on_any=False, group_map=MarlGroupMapType.ALL_IN_ONE_GROUP)


def test_torchrl_wrapper_settings_mask_and_per_agent_done():
    pz, env = _wrapped(**README_SETTINGS)
    positions = []

    def policy(td):
        positions.append(pz.state()[:2].copy())
        # agent_0 stays still on its first step, then asks to drive: ignored once it is finished
        td.set(("agents", "action"), torch.tensor([NULL_ACTION if len(positions) == 1 else 8, 7]))
        return td

    td = env.rollout(40, policy, auto_reset=False, tensordict=env.reset(options=ONE_THEN_THE_OTHER))
    T = 14
    assert td.batch_size == (T,)  # the episode ran until the second agent's goal, not the first's
    mask, next_mask = td["agents", "mask"], td["next", "agents", "mask"]
    done = td["next", "agents", "done"].squeeze(-1)
    terminated = td["next", "agents", "terminated"].squeeze(-1)
    reward = td["next", "agents", "reward"].squeeze(-1)
    # agent_0 acts on step 0 only, is done from then on, and its one reward is paid on that step
    assert mask[:, 0].tolist() == [True] + [False] * (T - 1) and not next_mask[:, 0].any()
    assert done[:, 0].all() and terminated[:, 0].all()
    assert reward[:, 0].tolist() == [0.5] + [0.0] * (T - 1)
    assert (td["next", "agents", "observation"][1:, 0] == 0).all()  # a masked-out agent's entries are zeros
    # agent_1 acts on every step and is done only on the last
    assert mask[:, 1].all() and next_mask[:, 1].tolist() == [True] * (T - 1) + [False]
    assert done[:, 1].tolist() == [False] * (T - 1) + [True] and terminated[-1, 1]
    assert reward[:, 1].tolist() == [0.0] * (T - 1) + [0.5]
    # the episode (root done) ends only when both are done; it ended by goals, not by the time limit
    assert td["next", "done"].squeeze(-1).tolist() == [False] * (T - 1) + [True]
    assert td["next", "terminated"][-1].item() and not td["next", "truncated"][-1].item()
    # a finished agent's actions are ignored: agent_0 has not moved since its goal
    assert all(np.array_equal(p, positions[0]) for p in positions)
    assert pz.state()[:2].tolist() == list(AT_LANDMARK3[0])


def test_torchrl_wrapper_settings_time_limit():
    pz, env = _wrapped(max_steps=5, **README_SETTINGS)
    options = {"goals": ["100", "001"], "positions": [AT_LANDMARK3[0], FREE3]}
    td = env.rollout(40, lambda td: td.set(("agents", "action"), torch.tensor([4, 4])), auto_reset=False,
                     tensordict=env.reset(options=options))
    assert td.batch_size == (5,)
    assert td["next", "done"].squeeze(-1).tolist() == [False] * 4 + [True]
    assert td["next", "truncated"][-1].item() and not td["next", "terminated"][-1].item()
    assert td["next", "agents", "truncated"][-1, 1].item() and not td["next", "agents", "terminated"][-1, 1].item()
    assert td["next", "agents", "terminated"][:, 0].all()


def test_torchrl_wrapper_auto_resets_after_the_end():
    """A collector-style rollout: after every agent is done the wrapper resets, and the mask is all True again."""
    pz, env = _wrapped(max_steps=6, **README_SETTINGS)
    td = env.rollout(20, break_when_any_done=False)
    done = td["next", "done"].squeeze(-1)
    assert done.sum() >= 3  # episodes of at most 6 steps
    for t in torch.nonzero(done).flatten().tolist()[:-1]:
        assert td["agents", "mask"][t + 1].all()


def test_torchrl_wrapper_defaults_do_not_fit():
    """Why the README names the settings: the defaults end the episode at the first agent's goal, and without
    the mask a finished agent is an error."""
    _, env = _wrapped(group_map=MarlGroupMapType.ALL_IN_ONE_GROUP)  # done_on_any defaults to True for a ParallelEnv
    still = lambda td: td.set(("agents", "action"), torch.tensor([4, 7]))  # noqa: E731
    td = env.rollout(40, still, auto_reset=False, tensordict=env.reset(options=ONE_THEN_THE_OTHER))
    assert td.batch_size == (1,)
    _, env = _wrapped(done_on_any=False, group_map=MarlGroupMapType.ALL_IN_ONE_GROUP)
    with pytest.raises(ValueError, match="use_mask=True"):
        env.rollout(40, still, auto_reset=False, tensordict=env.reset(options=ONE_THEN_THE_OTHER))


# ----------------------------------------------------------------------------------- SuperSuit vector env
class _OneThenTheOther(LandmarksParallelEnv):
    """Every episode starts as ONE_THEN_THE_OTHER (SuperSuit's vector env resets without options)."""

    def reset(self, seed=None, options=None):
        return super().reset(seed=seed, options=ONE_THEN_THE_OTHER)


def test_supersuit_vector_env():
    """SuperSuit (not a dependency; skipped without it): black death, then a vector env of the agents of 2 envs."""
    ss = pytest.importorskip("supersuit")
    import cloudpickle

    env = _OneThenTheOther("landmarks3", seed=0, max_steps=40)
    cloudpickle.dumps(env)  # concat_vec_envs_v1 copies the env with cloudpickle, even with num_cpus=0
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        vec = ss.concat_vec_envs_v1(ss.pettingzoo_env_to_vec_env_v1(ss.black_death_v3(env)), 2, num_cpus=0,
                                    base_class="gymnasium")
        obs, _ = vec.reset(seed=0)
        assert vec.num_envs == 4 and obs.shape == (4, 19)  # [env 0: agent_0, agent_1, env 1: agent_0, agent_1]
        rewards, dones = [], []
        for _ in range(30):
            obs, rew, term, trunc, _ = vec.step(np.array([NULL_ACTION, 7, NULL_ACTION, 7]))
            rewards.append(rew.tolist())
            dones.append((term | trunc).tolist())
    # agent_0's reward on step 1, agent_1's on step 14; black death reports everyone done one step later
    # (SuperSuit then steps our finished env with {}), and the next episode repeats it
    expected_rewards = [[0.5, 0.0] * 2] + [[0.0] * 4] * 12 + [[0.0, 0.5] * 2] + [[0.0] * 4]
    assert rewards == (expected_rewards * 2)[:30]
    assert dones == ([[False] * 4] * 14 + [[True] * 4]) * 2
