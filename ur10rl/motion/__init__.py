"""How a UR controller follows a joint-velocity command: the one model every simulator, the safety
filter, the exported policy and the robot backends share.

    from ur10rl.motion import CommandFollowing, speedj_cycle, speedj_follow, braking_distance
    follow = load_robot_model("ur10").motion          # conf/robot/ur10.yaml: motion
    q, qd = speedj_cycle(q, qd, qd_cmd, accel, follow.cycle_s)

The lowest layer of the package: it imports nothing else of ur10rl.
"""

from __future__ import annotations

from ur10rl.motion.model import CommandFollowing, PeriodTiming
from ur10rl.motion.speedj import (
    braking_distance,
    braking_time,
    speedj_at,
    speedj_cycle,
    speedj_follow,
    speedj_period,
)

__all__ = [
    "CommandFollowing",
    "PeriodTiming",
    "braking_distance",
    "braking_time",
    "speedj_at",
    "speedj_cycle",
    "speedj_follow",
    "speedj_period",
]
