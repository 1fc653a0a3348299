# Cooperative Landmarks, 6 landmarks (SPEC.md section 2): arguments of torchrl_decimsap.LandmarksEnv
layout: landmarks6
n_agents: 2
max_steps: 500
num_envs: 256
