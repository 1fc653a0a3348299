"""CTDE critic inputs (SPEC 5): what each algorithm's critic reads, and that none reads the agent's own action."""

import pytest
import torch

from torchrl_decimsap.learners.models import critic_features


def test_ctde_critic_inputs():
    obs, goal = torch.randn(4, 2, 19), torch.rand(4, 2, 3)
    action = torch.randint(9, (4, 2))
    full = critic_features("mappo", obs, action, goal)
    assert full.shape == (4, 2, 2 * 19 + 9)
    assert torch.equal(full[:, 0, :38], obs.flatten(-2)) and torch.equal(full[:, 1, :38], obs.flatten(-2))
    other = action.clone()
    other[:, 0] = (other[:, 0] + 1) % 9  # agent 0's own action is not in its critic input, but in agent 1's
    changed = critic_features("mappo", obs, other, goal)
    assert torch.equal(changed[:, 0], full[:, 0]) and not torch.equal(changed[:, 1], full[:, 1])
    local = critic_features("mappo_local", obs, action, goal)
    assert local.shape == (4, 2, 19 + 3)
    assert torch.equal(local[:, 0, :19], obs[:, 0]) and torch.equal(local[:, 0, 19:], goal[:, 1])


@pytest.mark.parametrize("algorithm", ["mappo", "mappo_local"])
def test_no_critic_reads_the_agents_own_action(algorithm):
    """A value baseline that reads the agent's own action is Q(s, a): PPO's advantage of that action is then about
    0 and nothing is learned (study e' measured it: a critic with the own action stayed at the random policy's
    reward for 15 M env steps). Every agent's critic input is the same whatever that agent does."""
    obs, goal = torch.randn(4, 3, 19), torch.rand(4, 3, 3)
    action = torch.randint(9, (4, 3))
    base = critic_features(algorithm, obs, action, goal)
    for n in range(3):
        moved = action.clone()
        moved[:, n] = (moved[:, n] + 1) % 9
        assert torch.equal(critic_features(algorithm, obs, moved, goal)[:, n], base[:, n])
