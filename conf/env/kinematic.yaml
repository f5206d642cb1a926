# Batched differentiable kinematic env: arms that follow speedJ at a bounded acceleration (ur10rl.motion),
# integrated every controller cycle, with the capsule self-collision model; tensors on CPU or CUDA.
name: kinematic
num_envs: 4096
device: cpu
seed: 0
# How the arms follow commands (conf/robot: motion): speedJ's acceleration drawn per arm and episode,
# log-uniform in rad/s^2, and the latency in controller cycles (null: 0 to the robot's latency_cycles).
# A policy trained over the range is judged at fixed values (ur10rl-eval acceleration=...).
motion:
  acceleration: [2.0, 10.0]
  latency_cycles: null
