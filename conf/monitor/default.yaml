# The real-time safety monitor (Algorithm 4, ur10rl.robot.SafetyMonitor). Its rates, thresholds and
# scales are Algorithm 5's, in conf/safety/default.yaml. Schema: ur10rl/robot/config.py (MonitorConfig).
enabled: true
events: monitor.jsonl    # JSON lines, one per monitor cycle, relative to the run directory; null: none
console: true            # the live rich view (a non-terminal stdout gets its final frame only)
velocity_warning: null   # rad/s, Algorithm 4's v_threshold; null: Algorithm 5's qd_stop (0.5 rad/s)
