# One TorchRL Collector in the training process, stepping the env (a kinematic batch, or the PyBullet
# ParallelEnv's worker processes). collector=ray spreads collection over Ray actors (docs/scaling.md).
backend: local
