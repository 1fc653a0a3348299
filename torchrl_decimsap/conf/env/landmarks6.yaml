# Cooperative Landmarks with 6 landmarks (SPEC.md section 2), episodes of 500 steps.
defaults:
  - base_env
  - _self_

layout: landmarks6
n_agents: 2
max_steps: 500
num_envs: 128
goal_set: all
