# SLURM through Hydra's submitit launcher: one job per run of a sweep. Adapt partition/account/time to the
# cluster, then: python -m torchrl_decimsap.train -m experiment=main_6landmarks hydra/launcher=slurm
defaults:
  - submitit_slurm

timeout_min: 120        # a 40 M-step 6-landmark run takes about 35 min on 2 cores (docs/EXPERIMENTS.md)
cpus_per_task: 2        # the learner and its collection worker (collector.workers=1), one thread each
mem_gb: 4               # peak 1.0-1.6 GB (learner + worker), 2.0 GB with algorithm=*_paper
nodes: 1
tasks_per_node: 1
gpus_per_node: 0
partition: null         # set to your partition
array_parallelism: 64
