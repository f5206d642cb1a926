# ur10rl-train: PPO on the reach task (curriculum=paper: the paper's stages). One group per concern;
# override from the CLI.
defaults:
  - train_schema
  - robot: ur10
  - env: kinematic
  - task: reach3d
  - safety: default
  - algo: ppo
  - collector: local
  - curriculum: none      # whole workspace from the start: 5 points above paper's in 15 min
  - logger: csv
  - _self_
  - optional experiment: null

# With 4096 parallel envs the paper's window of 20 finished episodes fills with the first quick
# finishers of one batch and skips stages on noise: the trainer's window is one episode per env
# (curriculum=paper; none has one stage, which never advances).
curriculum:
  window: 4096

seed: 0
total_frames: 60000000
time_budget_s: 760          # s of PPO iterations; + start, held-out eval and export: make train <= 15 min
checkpoint_every: 10        # iterations
eval_episodes: 1000         # held-out episodes at the end, whole workspace, per target set
eval_targets: [cell, workspace]  # side by side: the TCPs of configurations of the start's cell (as in
                            # training) and positions uniform over the workspace (as a user gives them;
                            # those the start's cell does not reach are reported apart); eval.json: the first
eval_seed: 12345            # never used for training
resume: null
# policy.pt (TorchScript, the latch inside) and policy.pt2 (torch.export, ~30 s); policy.onnx takes
# another ~100 s to write on a 2-core machine: ur10rl-export checkpoint=<run> formats=[onnx]
export_formats: [pt, pt2]

hydra:
  run:
    dir: outputs/train/${now:%Y-%m-%d_%H-%M-%S}
  sweep:
    dir: multirun/train/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${hydra.job.num}_seed${seed}
