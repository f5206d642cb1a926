# Seeds and sweeps on a SLURM cluster: ur10rl-train -m hydra/launcher=slurm seed=0,1,2,3
#   hydra.launcher.partition=<yours> hydra.launcher.timeout_min=30
# (hydra-submitit-launcher, `pip install 'ur10rl[sweep]'`). One job per run, one GPU (or CPU node) each;
# the run directories land in the shared multirun/ folder, submitit's logs under .submitit/.
defaults:
  - submitit_slurm
  - _self_

timeout_min: 30           # make train's budget (~15 min) plus the queue's start-up
cpus_per_task: 8          # the env batch and the update share them
gpus_per_node: 1          # env.device=cuda: the learner and the kinematic env on the GPU
tasks_per_node: 1
mem_gb: 32
nodes: 1
partition: null           # your cluster's
array_parallelism: 64     # jobs of one sweep running at once
