# The safety layer (Chen & Wu, §III.C, §IV.B, §IV.D): Algorithm 5's emergency response, the action
# safety filter in front of every policy and robot, and the fuzzy layer of Algorithm 2.
# Schema: ur10rl/safety/config.py (SafetyConfig). Design: docs/safety.md.
emergency:
  # Algorithm 5 (§IV.D), strict inequalities as written: mu = 0.005 exactly is not an emergency stop.
  mu_stop: 0.005          # mu < 0.005 or kappa > 500 -> EMERGENCY_STOP
  kappa_stop: 500.0
  mu_critical: 0.01       # mu < 0.01 or kappa > 100 -> EMERGENCY_STOP if max|qd| > qd_stop, else CRITICAL_WARNING
  kappa_critical: 100.0
  qd_stop: 0.5            # rad/s, on max |qd| over the joints (Algorithm 5 line 7)
  mu_warning: 0.05        # mu < 0.05 or kappa > 50 -> WARNING; else NORMAL
  kappa_warning: 50.0
  scale_critical: 0.1     # CRITICAL_WARNING: "reduce velocity to 10% of current" (line 11)
  scale_warning: 0.5      # WARNING: "reduce velocity to 50% of current" (line 16)
  rate_normal_hz: 10.0    # Algorithm 4 monitors at 10 Hz (§IV.D)
  rate_warning_hz: 20.0   # WARNING: "increase monitoring frequency to 20Hz" (line 17)
  # The paper gives no rate for the two most severe responses; ours: never slower than WARNING's.
  rate_critical_hz: ${.rate_warning_hz}
  rate_stop_hz: ${.rate_warning_hz}
filter:
  dt: 0.05                # s a command is held: the policy period (conf/task: dt); callers pass their own
  barrier:
    # Singularity barrier (ours): remove the part of a command that would make mu fall faster than
    # d(mu)/dt >= -rate * (mu - floor); motion that raises mu is always allowed.
    enabled: true
    rate: 2.0             # 1/s: the margin above the floor may shrink by at most ~86% per second
    # The floor: Algorithm 5's mu_critical. The arm may cross WARNING zones (at half speed, as
    # Algorithm 5 says) but mu never falls into CRITICAL. A floor at mu_warning walls off more
    # than half of joint space (median mu 0.044, REFERENCE §2): arms stall against it.
    floor: ${...emergency.mu_critical}
  # Speed governor (ours): a command that would land in Algorithm 5's critical band (mu < 0.01 or
  # kappa > 100) faster than qd_stop is slowed to just under qd_stop first, instead of reaching
  # Algorithm 5 as an emergency stop for its speed alone. mu < mu_stop or kappa > kappa_stop still stop.
  speed_governor: true
  # Fuzzy class -> velocity scale (ours), applied to the hard label of the predicted state. Off by
  # default: the argmax label of Algorithm 2 jumps between far-apart classes when activations tie
  # (docs/safety.md, "Labels"), so the scale would jump too. To enable, map every class to [0, 1],
  # e.g. Algorithm 5's scales for the levels it names:
  #   class_scale: {emergency_stop: 0.0, critical: "${...emergency.scale_critical}",
  #                 warning: "${...emergency.scale_warning}", caution: 1.0, safe: 1.0, optimal: 1.0}
  # A fuzzy emergency_stop then zeroes the step without latching (only Algorithm 5 latches).
  class_scale: null
  # The braking-aware check (ours): the arm follows speedJ at a bounded acceleration (conf/robot:
  # motion), so a command passes only if the arm, following it for one period and then braking at
  # that bound, stays inside the limits, out of Algorithm 5's stop region, in its singularity-free cell
  # and clear of itself and the mounting surface. Otherwise the largest of `scales` x the command that
  # does; failing all, braking (which the previous period's check verified). docs/safety.md §6.
  braking:
    enabled: true
    limit_margin: 0.02    # rad kept from every joint limit, the stopping position included
    mu_margin: 2.0        # x mu_stop: mu >= 0.01 on the whole predicted motion (kappa <= 500 follows:
                          # no configuration with mu >= 0.01 has kappa > 392 among 400k sampled)
    critical_margin: 1.1  # where faster than speed_margin x qd_stop: mu >= 1.1 mu_critical, kappa <= kappa_critical / 1.1
    speed_margin: 0.9
    clearance: 0.01       # m between capsules (self-collision) and above the mounting surface
    collision: true       # check (d) with the capsule model of conf/robot geometry
    brake_samples: 3      # states sampled on the braking line (besides the stop); the period: 3 cycles
    scales: [1.0, 0.5, 0.25, 0.0]
    # Ours: where every scale fails on the capsule clearance, the command less its part that closes
    # the gaps nearest to contact (the same check decides), instead of braking the whole arm: a policy
    # that pushes one joint into a contact keeps moving the others (docs/safety.md §6).
    slide: true
fuzzy:
  rules: conf/safety/fuzzy45.yaml   # relative to the project root
  temperature: 0.05                 # soft-mode tau (membership units): shaping signal for the env
