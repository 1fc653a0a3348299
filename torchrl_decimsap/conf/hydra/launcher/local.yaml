# Local sweeps: Hydra's joblib launcher, runs side by side in processes. n_jobs is sized to the cores: cores //
# ((1 + collector.workers) * threads) (torchrl_decimsap.hydra_config.local_jobs), so that the runs' learners and
# collection workers never oversubscribe the machine (2 cores, 1 worker, 1 thread: one run at a time).
# Set it by hand to override: hydra.launcher.n_jobs=8
defaults:
  - joblib

n_jobs: ${decimsap_local_jobs:${collector.workers},${threads}}
