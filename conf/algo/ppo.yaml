# PPO (§III.D): LayerNorm + tanh MLPs, clipped objective, GAE, gradient-norm clipping, KL-adaptive lr.
frames_per_batch: 65536
epochs: 4
minibatches: 8
lr: 5.0e-4
lr_min: 1.0e-5
lr_max: 2.0e-3
target_kl: 0.02
gamma: 0.99
lmbda: 0.95
clip_epsilon: 0.2
entropy_coeff: 1.0e-3
critic_coeff: 0.5
max_grad_norm: 1.0
hidden: [128, 128]
init_std: 0.25
