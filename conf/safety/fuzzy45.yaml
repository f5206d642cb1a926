# The 45-rule fuzzy safety layer (Chen & Wu, §III.C, §IV.B, Algorithm 2 and the Appendix).
# Schema and semantics: ur10rl/safety/rules.py. Design, monotonicity analysis: docs/safety.md.
#
# An input x is transformed by its scale, clamped to its range, and each term is scikit-fuzzy's
# trimf over [a, b, c] in scaled units (0 outside (a, c), 1 at b, linear between); a term whose
# peak b sits on a range end is a shoulder (inputs beyond the range are clamped onto the peak).
#
# Structure, the same for the three inputs: the three base terms low | medium | high (good | fair |
# poor, slow | medium | fast) form a Ruspini partition (they sum to 1), and each "very" term is a
# hedge, a narrower shoulder inside its base term (very low implies low). For mu and kappa the medium
# peak is Algorithm 5's warning threshold, the dangerous range end its emergency-stop threshold and
# the dangerous hedge's ramp its critical band; the very-fast ramp starts at its 0.5 rad/s. The other
# numbers are percentiles of the workspace distribution of REFERENCE §2 (200k configurations uniform
# within the joint limits, unscaled 6x6 Jacobian at tool0), or ours where stated.
variables:
  manipulability:
    # log10 of mu: Algorithm 5's thresholds are decades apart (0.005, 0.01, 0.05) and the workspace
    # spans four (1st percentile 1e-4, median 0.0437, 99th 0.296).
    scale: log10
    range: [-2.30103, -0.52871]            # mu 0.005 (Algorithm 5 emergency stop) .. 0.296 (99th percentile)
    terms:
      very_low:  [-2.30103, -2.30103, -2.0]        # 1 at mu <= 0.005, 0 from 0.01 (Algorithm 5 critical band)
      low:       [-2.30103, -2.30103, -1.30103]    # 0 from mu 0.05 (Algorithm 5 warning threshold)
      medium:    [-2.30103, -1.30103, -0.52871]    # peak at mu 0.05, near the workspace median 0.0437
      high:      [-1.30103, -0.52871, -0.52871]    # from mu 0.05, 1 at 0.296
      very_high: [-0.71670, -0.52871, -0.52871]    # from the 90th percentile 0.192, 1 at the 99th 0.296
  condition_number:
    # log10 of kappa: thresholds 50 / 100 / 500, workspace 5.5 (1st percentile) .. 2916 (99th).
    scale: log10
    range: [0.74036, 2.69897]              # kappa 5.5 (1st percentile) .. 500 (Algorithm 5 emergency stop)
    terms:
      excellent: [0.74036, 0.74036, 0.85733]       # 1 at kappa <= 5.5, 0 from the 10th percentile 7.2
      good:      [0.74036, 0.74036, 1.69897]       # 0 from kappa 50 (Algorithm 5 warning threshold)
      fair:      [0.74036, 1.69897, 2.69897]       # peak at kappa 50
      poor:      [1.69897, 2.69897, 2.69897]       # from kappa 50, 1 at 500
      critical:  [2.0, 2.69897, 2.69897]           # 0 up to kappa 100, 1 at 500 (Algorithm 5 critical band)
  joint_velocity:
    # mean |qd| over the six joints, rad/s (Algorithm 2 line 1). The UR10's limits allow up to
    # 2.79 rad/s; a mean above 0.5 rad/s means some joint exceeds Algorithm 5's 0.5 rad/s.
    scale: linear
    range: [0.0, 1.0]                      # ours: 1 rad/s, about a third of the UR10's 2.79 rad/s mean limit
    terms:
      very_slow: [0.0, 0.0, 0.05]                  # ours: creeping, under 3 deg/s on average
      slow:      [0.0, 0.0, 0.25]
      medium:    [0.0, 0.25, 1.0]                  # ours: peak at 0.25 rad/s, half of Algorithm 5's 0.5 rad/s
      fast:      [0.25, 1.0, 1.0]
      very_fast: [0.5, 1.0, 1.0]                   # from Algorithm 5's 0.5 rad/s, 1 at 1.0 rad/s
classes:              # most severe first; the value is the class score of Algorithm 2 line 16
  emergency_stop: 0.0
  critical: 0.2
  warning: 0.4
  caution: 0.6
  safe: 0.8
  optimal: 1.0
rules:
  # Rules 1-23: the paper's Appendix, verbatim (conditions in the paper's order).
  # A. Critical safety rules
  - {id: 1, if: {manipulability: very_low, condition_number: critical}, then: emergency_stop, weight: 1.0, description: Critical singularity detected}
  - {id: 2, if: {manipulability: very_low, condition_number: poor}, then: critical, weight: 0.9, description: Very dangerous configuration}
  - {id: 3, if: {manipulability: low, condition_number: critical}, then: critical, weight: 0.9, description: High singularity risk}
  - {id: 4, if: {manipulability: very_low}, then: critical, weight: 0.9, description: Extremely low manipulability}
  - {id: 5, if: {condition_number: critical}, then: critical, weight: 0.9, description: Critical condition number}
  # B. High-speed safety rules
  - {id: 6, if: {joint_velocity: very_fast, manipulability: low}, then: warning, weight: 0.8, description: Fast motion near singularity}
  - {id: 7, if: {joint_velocity: fast, condition_number: poor}, then: warning, weight: 0.7, description: Fast motion with poor conditioning}
  - {id: 8, if: {joint_velocity: very_fast}, then: warning, weight: 0.5, description: High velocity requires caution}
  - {id: 9, if: {manipulability: very_low, joint_velocity: fast}, then: emergency_stop, weight: 1.0, description: Immediate stop required}
  - {id: 10, if: {condition_number: critical, joint_velocity: fast}, then: emergency_stop, weight: 1.0, description: Critical conditioning with high speed}
  # C. Moderate risk rules
  - {id: 11, if: {manipulability: low, condition_number: fair}, then: warning, weight: 0.7, description: Moderate singularity proximity}
  - {id: 12, if: {manipulability: medium, condition_number: poor}, then: caution, weight: 0.6, description: Acceptable but sub-optimal}
  - {id: 13, if: {manipulability: low, joint_velocity: very_slow}, then: caution, weight: 0.6, description: Low manipulability compensated by slow motion}
  - {id: 14, if: {manipulability: medium, condition_number: fair, joint_velocity: slow}, then: caution, weight: 0.6, description: Balanced but cautious operation}
  # D. Safe operation rules
  - {id: 15, if: {manipulability: high, condition_number: good}, then: safe, weight: 0.8, description: Good robot configuration}
  - {id: 16, if: {joint_velocity: very_slow, manipulability: medium}, then: safe, weight: 0.7, description: Slow motion provides safety margin}
  - {id: 17, if: {joint_velocity: slow, condition_number: good}, then: safe, weight: 0.6, description: Controlled motion with good conditioning}
  - {id: 18, if: {manipulability: high, joint_velocity: medium}, then: safe, weight: 0.7, description: Good manipulability with moderate speed}
  - {id: 19, if: {manipulability: medium, condition_number: good, joint_velocity: medium}, then: safe, weight: 0.8, description: Well-balanced operation}
  - {id: 20, if: {manipulability: low, condition_number: good, joint_velocity: slow}, then: caution, weight: 0.7, description: Compensated low manipulability}
  # E. Optimal operation rules
  - {id: 21, if: {manipulability: very_high, condition_number: excellent}, then: optimal, weight: 1.0, description: Optimal robot configuration}
  - {id: 22, if: {manipulability: very_high, condition_number: excellent, joint_velocity: medium}, then: optimal, weight: 1.0, description: Perfect operational conditions}
  - {id: 23, if: {manipulability: high, condition_number: good, joint_velocity: slow}, then: optimal, weight: 0.9, description: Excellent safe operation}
  # Rules 24-45: ours (docs/safety.md). Weight policy of the paper: critical 0.8-0.9, warning and
  # caution 0.6-0.7, optimal 0.9-1.0; it gives none for safe (the paper uses 0.6-0.8).
  # F1. Single-input verdicts, completing the paper's rules 4, 5 and 8 for the terms that had none.
  #     Weights sit below the paper's combination rules of the same class, so none of those is shadowed.
  - {id: 24, if: {manipulability: low}, then: warning, weight: 0.6, description: Low manipulability (Algorithm 5 warning band)}
  - {id: 25, if: {manipulability: high}, then: safe, weight: 0.6, description: High manipulability}
  - {id: 26, if: {manipulability: very_high}, then: optimal, weight: 0.9, description: Very high manipulability}
  - {id: 27, if: {condition_number: poor}, then: warning, weight: 0.6, description: Poor conditioning (Algorithm 5 warning band)}
  - {id: 28, if: {condition_number: good}, then: safe, weight: 0.5, description: Good conditioning}
  - {id: 29, if: {condition_number: excellent}, then: optimal, weight: 0.9, description: Excellent conditioning}
  - {id: 30, if: {joint_velocity: very_slow}, then: safe, weight: 0.6, description: Very slow motion leaves a safety margin}
  # F2. Speed near the singular region (Algorithm 5 line 7: fast motion escalates).
  - {id: 31, if: {manipulability: low, joint_velocity: fast}, then: critical, weight: 0.8, description: Fast motion at low manipulability}
  - {id: 32, if: {manipulability: low, condition_number: poor}, then: warning, weight: 0.7, description: Low manipulability with poor conditioning}
  - {id: 33, if: {manipulability: low, condition_number: good}, then: caution, weight: 0.6, description: Low manipulability offset by good conditioning}
  # F3. The configurations between the paper's rules.
  - {id: 34, if: {manipulability: medium, condition_number: fair, joint_velocity: medium}, then: caution, weight: 0.6, description: Fair conditioning at moderate speed}
  - {id: 35, if: {manipulability: medium, condition_number: good}, then: safe, weight: 0.7, description: Medium manipulability with good conditioning}
  - {id: 36, if: {manipulability: high, condition_number: fair}, then: safe, weight: 0.7, description: High manipulability with fair conditioning}
  - {id: 37, if: {manipulability: high, condition_number: poor}, then: caution, weight: 0.6, description: Poor conditioning despite high manipulability}
  - {id: 38, if: {manipulability: medium, condition_number: excellent}, then: safe, weight: 0.8, description: Medium manipulability with excellent conditioning}
  - {id: 39, if: {manipulability: very_high, condition_number: good, joint_velocity: slow}, then: optimal, weight: 1.0, description: Very high manipulability and good conditioning at low speed}
  - {id: 40, if: {manipulability: medium, condition_number: poor, joint_velocity: very_slow}, then: caution, weight: 0.7, description: Poor conditioning offset by very slow motion}
  - {id: 41, if: {condition_number: poor, joint_velocity: slow}, then: caution, weight: 0.6, description: Poor conditioning compensated by slow motion}
  # F4. Fast motion in otherwise good configurations: caution or warning, never safe.
  - {id: 42, if: {condition_number: good, joint_velocity: fast}, then: caution, weight: 0.7, description: Fast motion with good conditioning}
  - {id: 43, if: {manipulability: high, joint_velocity: fast}, then: caution, weight: 0.7, description: Fast motion with high manipulability}
  - {id: 44, if: {condition_number: fair, joint_velocity: fast}, then: warning, weight: 0.7, description: Fast motion with fair conditioning}
  - {id: 45, if: {manipulability: medium, joint_velocity: fast}, then: warning, weight: 0.6, description: Fast motion at medium manipulability}
