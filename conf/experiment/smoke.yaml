# @package _global_
# A first look and the test of the whole job: end to end in well under 2 minutes.
env:
  num_envs: 256
algo:
  frames_per_batch: 16384
  epochs: 2
  minibatches: 4
curriculum:
  window: 20
total_frames: 81920
time_budget_s: 90
checkpoint_every: 2
eval_episodes: 64
export_formats: [pt, pt2]   # ONNX adds ~25 s here; make train writes it
