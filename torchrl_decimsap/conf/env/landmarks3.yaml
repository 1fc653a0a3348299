# Cooperative Landmarks with 3 landmarks (SPEC.md section 2), episodes of 250 steps.
defaults:
  - base_env
  - _self_

layout: landmarks3
n_agents: 2
max_steps: 250
num_envs: 128
goal_set: all
