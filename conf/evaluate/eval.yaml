# ur10rl-eval: a trained (checkpoint=) or exported (policy=) policy against the baselines on one held-out
# set (ur10rl.evaluation, docs/export_eval.md). Units m, rad, s; targets in the controller Base frame.
# This folder is ur10rl-eval's own config search path: in conf/ the robot backends' group conf/backend/
# would claim the key `backend` (Hydra reads `backend=...` as a group choice there). Everything else the
# evaluation needs (robot, task, safety) comes from the checkpoint or policy.json.
defaults:
  - eval_schema
  - _self_

checkpoint: null        # checkpoint.pt or a run directory; or:
policy: null            # an exported policy.pt (policy.json beside it)
backend: kinematic      # kinematic | pybullet (one in-process world of `episodes` arms)
episodes: null          # null: every row of the files, or 200 sampled pairs; N: the first N / N sampled
seed: 12345             # sampled pairs (the env's own sampler, whole workspace); no training seed uses it
eval:
  starts_file: null     # CSV, header q1,q2,q3,q4,q5,q6 (rad), one episode per row
  targets_file: null    # CSV, header x,y,z (m, Base frame), row i is the target of start i
baselines: [classical, no_safety]
classical:
  mode: joint           # joint: a straight line in joint space to Algorithm 1's goal; resolved_rate: DLS
  max_speed: 0.5        # rad/s per joint: Algorithm 5's qd_stop (conf/safety/default.yaml), so a critical
                        # warning never turns into an emergency stop by speed alone
  tcp_gain: 2.0         # 1/s, resolved_rate
  max_tcp_speed: 0.25   # m/s, resolved_rate
  damping: 0.05         # m, resolved_rate damped least squares
  null_gain: 1.0        # 1/s, resolved_rate: null-space pull toward the IK goal
plots: true
plot_episodes: 10
trajectories: true      # trajectories_<method>.npz: every step of every episode

hydra:
  run:
    dir: outputs/eval/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
