# PyBullet (DIRECT) reach env: arms_per_world arms in one world per worker process, num_workers
# processes under TorchRL's ParallelEnv. Velocity motor control within the effort limits.
name: pybullet
num_workers: 2
arms_per_world: 16
physics_hz: 240           # physics steps per second: 2 per simulated controller cycle (dt / 6 = 8.33 ms on CB3)
self_collision: true
gui: false                # the PyBullet GUI window (needs a display); headless runs render with TinyRenderer
device: cpu
seed: 0
# How the arms follow commands (conf/robot: motion): speedJ's acceleration drawn per arm and episode,
# log-uniform in rad/s^2, and the latency in controller cycles (null: 0 to the robot's latency_cycles).
# A policy trained over the range is judged at fixed values (ur10rl-eval acceleration=...).
motion:
  acceleration: [2.0, 10.0]
  latency_cycles: null
