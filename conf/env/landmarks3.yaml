# Cooperative Landmarks, 3 landmarks (SPEC.md section 2): arguments of torchrl_decimsap.LandmarksEnv
layout: landmarks3
n_agents: 2
max_steps: 250
num_envs: 256
