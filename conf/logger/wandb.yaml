# Weights & Biases: offline (files in the run directory, sync later) unless online is requested.
name: wandb
project: ur10rl
online: false
