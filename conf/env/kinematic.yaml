# Batched differentiable kinematic env: q <- q + qd_safe * dt on tensors (CPU or CUDA).
name: kinematic
num_envs: 4096
device: cpu
seed: 0
