# Local sweeps: Hydra's joblib launcher, runs side by side in processes sized to this 2-core machine
# (each preset sets threads=1). Raise n_jobs on a bigger machine: hydra.launcher.n_jobs=8
defaults:
  - joblib

n_jobs: 2
