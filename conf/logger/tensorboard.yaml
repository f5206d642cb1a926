# TensorBoard event files in the run directory (tensorboard --logdir <run dir>).
name: tensorboard
