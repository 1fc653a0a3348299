# The paper's goals in a VMAS world (torchrl_decimsap/envs/vmas_targets.py; docs/YOUR_ENV.md "In the app"):
# 2 colliding agents of VMAS's simple_spread, 3 fixed targets reached within 0.2, episodes of 60 steps.
# Needs the worlds extra (pip install torchrl_decimsap[worlds]). Run: python -m torchrl_decimsap.train env=vmas_targets
defaults:
  - base_env
  - _self_

_target_: torchrl_decimsap.envs.vmas_targets.vmas_targets
layout: vmas_targets  # a name for the world (run names, titles, the report)
n_agents: 2
n_targets: 3
max_steps: 60
num_envs: 128
goal_set: all
null_action: 0  # VMAS's discrete action 0: no force
kwargs:
  scenario: simple_spread
  targets: [[-0.5, -0.5], [0.5, -0.5], [0.0, 0.5]]
  radius: 0.2
