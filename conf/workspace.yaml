# ur10rl-workspace: workspace singularity analysis (ur10rl.kinematics.workspace, docs/workspace.md).
# Units m, rad; the controller Base frame; metrics of the unscaled tool0 Jacobian.
defaults:
  - workspace_schema
  - robot: ur10             # ur10 | ur10e: conf/robot, the arm's DH parameters and limits
  - ik: default
  - _self_

seed: 0
joint_samples: 200000       # uniform within the joint limits; REFERENCE section 2 uses 200k
percentiles: [1.0, 5.0, 10.0, 25.0, 50.0, 75.0, 90.0, 95.0, 99.0]

# Self-motion of a position target: q5 x (q2+q3+q4) samples, x 4 branches each (1152 configurations).
self_motion:
  n_q5: 12
  n_phi: 24

# XZ plane, y = 0: beyond the UR10's reach (1.34 m from the shoulder at z = d1 = 0.127 m) on all sides.
xz:
  x_min: -1.45
  x_max: 1.45
  z_min: -1.3
  z_max: 1.55
  step: 0.025

shell:
  radii: [0.6, 1.0, 1.3]     # m about the shoulder: mid reach, and near the reach (1.34 m)
  n_azimuth: 73
  n_elevation: 37

# Threshold sets tried on the workspace, mildest first: the bands of Algorithm 5 (paper section IV.D):
# emergency stop below mu 0.005 / above kappa 500, critical warning 0.01 / 100, warning 0.05 / 50.
# sigma_min's threshold for each is derived (min sigma_max / kappa). The fuzzy proposal uses these names.
candidates:
  - {name: emergency, mu: 0.005, kappa: 500.0}
  - {name: critical, mu: 0.01, kappa: 100.0}
  - {name: warning, mu: 0.05, kappa: 50.0}
# The IK thresholds proposed: the strictest set under which at least this share of the reachable volume
# (outside the base column) still has an accepted configuration.
coverage_min: 0.95
# Fuzzy terms (layout of conf/safety/fuzzy45.yaml): the joint-space percentiles that end the mu range and
# start its very_high hedge, and that start the kappa range and end its excellent hedge.
fuzzy:
  mu_top: 99.0
  mu_very_high: 90.0
  kappa_bottom: 1.0
  kappa_excellent: 10.0

chunk: 100000              # configurations per batch (~1 kB each); larger batches run slower on a CPU
plots: true

hydra:
  run:
    dir: outputs/workspace/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
