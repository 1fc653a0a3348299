# SLURM through Hydra's submitit launcher: one job per run of a sweep. Adapt partition/account/time to the
# cluster, then: python -m torchrl_decimsap.train -m experiment=main_6landmarks hydra/launcher=slurm
defaults:
  - submitit_slurm

timeout_min: 1440       # 6-landmark runs of 40 M env steps take about an hour at 16k steps/s on 2 cores
cpus_per_task: 2        # the learner and its collection worker (collector.workers=1), one thread each
mem_gb: 8
nodes: 1
tasks_per_node: 1
gpus_per_node: 0
partition: null         # set to your partition
array_parallelism: 64
