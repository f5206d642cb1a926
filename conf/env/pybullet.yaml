# PyBullet (DIRECT) reach env: arms_per_world arms in one world per worker process, num_workers
# processes under TorchRL's ParallelEnv. Velocity motor control within the effort limits.
name: pybullet
num_workers: 2
arms_per_world: 16
physics_hz: 240           # physics substeps per second (dt / (1 / physics_hz) substeps per control step)
self_collision: true
gui: false                # the PyBullet GUI window (needs a display); headless runs render with TinyRenderer
device: cpu
seed: 0
