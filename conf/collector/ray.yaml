# Collection on Ray (pip install 'ur10rl[distributed]'): TorchRL's RayCollector, `workers` remote
# collectors (Ray actors), each owning its envs; the learner stays in the driver. CPU only for now
# (env.device=cuda is refused with collector=ray).
# env=kinematic: env.num_envs arms split evenly over the workers; env=pybullet: one world of
# env.arms_per_world arms per worker. algo.frames_per_batch is the whole batch, split evenly.
backend: ray
workers: 2
cpus_per_worker: 1.0     # CPUs Ray reserves per worker (and its torch threads)
address: null            # null: start a local Ray; auto: the cluster of this node; host:6379 or ray://host:10001
num_cpus: null           # the local Ray's CPUs (null: all of this machine's); ignored with an address
