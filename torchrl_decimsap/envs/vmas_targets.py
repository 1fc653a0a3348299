"""The paper's goals in a second world: fixed targets in a VMAS scenario (``conf/env/vmas_targets.yaml``).

A factory for the app's ``env._target_`` (:mod:`torchrl_decimsap.env_factory`): VMAS's ``simple_spread`` with
``n_agents`` disc agents that collide with each other, and ``targets`` fixed points of the plane (not VMAS's own
landmarks, which it redraws at every reset and which stay in the observation as distractors). An agent reaches a
target when its centre is within ``radius`` of it (:class:`~torchrl_decimsap.transforms.PositionsToAchievement`
on the first two numbers of VMAS's observation, the agent's position); the goals are the paper's (SPEC 3): one
target alone, or a pair of targets held by two distinct agents at once. Episodes last ``max_steps`` steps
(TorchRL's ``StepCounter``, so a time limit is a truncation for GAE). Discrete actions are VMAS's five (0: no
force, the null action to give a finished agent), continuous ones a 2-D force.

VMAS (GPLv3) is imported, never copied: ``pip install torchrl_decimsap[worlds]``.
"""

from __future__ import annotations

TARGETS = ((-0.5, -0.5), (0.5, -0.5), (0.0, 0.5))
"""Three targets 1 apart, inside the square [-1, 1]^2 where VMAS's simple_spread spawns its agents."""


def vmas_targets(num_envs: int, device="cpu", seed: int = 0, max_steps: int = 60, *, scenario: str = "simple_spread",
                 n_agents: int = 2, targets=TARGETS, radius: float = 0.2, continuous_actions: bool = False,
                 **scenario_kwargs):
    """``num_envs`` worlds of the VMAS ``scenario`` with the achievement key ``("agents", "touches")`` ``[B, N, L]``
    for the fixed ``targets`` (``[L, 2]``), reached within ``radius``; ``scenario_kwargs`` go to VMAS."""
    from torchrl.envs import Compose, StepCounter, TransformedEnv
    from torchrl.envs.libs.vmas import VmasEnv

    from ..transforms import PositionsToAchievement

    base = VmasEnv(scenario, num_envs=num_envs, device=device, seed=seed, continuous_actions=continuous_actions,
                   n_agents=n_agents, **scenario_kwargs)
    targets = [list(map(float, t)) for t in targets]
    return TransformedEnv(base, Compose(StepCounter(max_steps), PositionsToAchievement(targets, radius=radius)))


__all__ = ["TARGETS", "vmas_targets"]
