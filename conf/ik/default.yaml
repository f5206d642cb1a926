# Singularity-aware IK (the paper's Algorithm 1, ur10rl.kinematics.ik). Units: m, rad (guesses in deg).
# Metrics are those of the unscaled 6x6 tool0 Jacobian in the controller Base frame (m and rad), as in
# Algorithm 5 of the paper and REFERENCE section 2.

# Acceptance thresholds (Algorithm 1, line 9). The paper leaves them open ("determined through extensive
# workspace analysis"); ours come from that analysis (ur10rl-workspace, docs/workspace.md): the boundary of
# Algorithm 5's NORMAL band (mu >= 0.05 and kappa <= 50: a goal where the safety monitor runs at full
# speed) still leaves an accepted configuration in 96.6% of the reachable volume outside the base column
# (99.7% for the CRITICAL band 0.01 / 100), above the 95% the analysis asks for. sigma_th is the bound that
# kappa_th implies (sigma_min >= sigma_max / kappa, sigma_max >= 1.73 over 200k configurations): 0.034.
mu_th: 0.05
kappa_th: 50.0
sigma_th: 0.034

# Starting points. "analytic": the best closed-form solutions (ur10rl.kinematics.ik.analytic): for a
# position target the num_guesses with the largest mu among analytic_samples points of its
# (q5, q2+q3+q4) self-motion x 4 branches; for a pose all 8. "guesses": the first num_guesses fixed
# postures below, q1 relative to the target azimuth (the paper uses 5 guesses, values not given).
# scripts/bench_ik.py (1000 targets): "analytic" reaches 100.0% of them, "guesses" 99.9%; mu relative to
# a dense 72 x 72 closed-form sampling of each self-motion: mean 1.000 / worst 0.996 for "analytic",
# mean 0.998 / worst 0.896 for "guesses"; "analytic" is also faster (12.9k vs 10.5k targets/s).
seeding: analytic
num_guesses: 5
analytic_samples: 32
# Postures [q1 - atan2(y, x), q2, q3, q4, q5, q6] (deg): the first 5 chosen greedily, from the 16
# combinations of shoulder (0/180), q2 (-45/-135), elbow (+-90) and wrist (+-90), for the best mu over
# 500 random targets; the rest of the greedy order follows.
guesses_deg:
  - [0.0, -45.0, -90.0, -90.0, 90.0, 0.0]
  - [0.0, -45.0, -90.0, -90.0, -90.0, 0.0]
  - [0.0, -45.0, 90.0, -90.0, -90.0, 0.0]
  - [180.0, -45.0, 90.0, -90.0, -90.0, 0.0]
  - [0.0, -135.0, 90.0, -90.0, -90.0, 0.0]
  - [0.0, -135.0, 90.0, -90.0, 90.0, 0.0]
  - [0.0, -45.0, 90.0, -90.0, 90.0, 0.0]
  - [0.0, -135.0, -90.0, -90.0, -90.0, 0.0]

# Levenberg-Marquardt with Sugihara's damping lambda = |e|^2 + damping (T. Sugihara, "Solvability-
# unconcerned inverse kinematics by the Levenberg-Marquardt method", IEEE T-RO 27(5), 2011). Measured from
# the fixed guesses on the benchmark targets: after 10 iterations every target has a start within
# 1.2e-7 m with damping 1e-3 (2e-11 m with 1e-4; 0.6% of targets still unsolved with 1e-2). Closed-form
# seeds start on the target and skip this phase.
iterations: 10
damping: 1.0e-3            # m^2
max_step: 0.5              # rad per iteration, the whole step scaled down to it
# Null-space ascent of log mu (position targets), gain adapted per row (x1.2 while mu rises, x0.5 when it
# falls). On the bench_ik targets from the analytic seeds, mu / dense optimum: without it mean 0.967,
# worst 0.813 (and 0.2% of targets below the thresholds); 20 steps: mean 1.000, worst 0.996; 30 steps:
# the same at 35% more time. "guesses" seeding gains more from 30 steps.
refine_iterations: 20
refine_gain: 0.3
polish_iterations: 5       # plain LM steps after the ascent, which leaves ~1e-5 m of second-order drift

# Acceptance: every returned solution is re-verified with FK against these. The benchmark counts success
# at 1 mm; 0.1 mm leaves an order of magnitude of margin (LM converges quadratically near the target).
tolerance: 1.0e-4          # m
rot_tolerance: 1.0e-4      # rad, pose targets
