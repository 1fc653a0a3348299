# A SLURM sweep tried on a laptop or in CI: the same Hydra submitit launcher as slurm.yaml, but with submitit's
# *local* executor (each run of the sweep is a submitit job in a local process, all started at once; pickles and
# logs under ${hydra.sweep.dir}/.submitit/<job id>/). It carries slurm.yaml's resources where submitit_local
# accepts them (partition and array_parallelism are SLURM-only); the local executor enforces timeout_min and
# uses tasks_per_node, nodes (must be 1) and gpus_per_node (CUDA_VISIBLE_DEVICES), but ignores cpus_per_task
# and mem_gb. Keep it in step with slurm.yaml; tests/test_slurm_launcher.py runs a tiny sweep through it.
#   python -m torchrl_decimsap.train -m hydra/launcher=slurm_local seed=0,1
defaults:
  - submitit_local

timeout_min: 120
cpus_per_task: 2
mem_gb: 4
nodes: 1
tasks_per_node: 1
gpus_per_node: 0
